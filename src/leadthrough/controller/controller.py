"""LeadThroughController: the paper's Fig. 2 assembled, one ``step()`` per control cycle.

    measurement -> MomentumObserver (eq. 7) -> VotingSystem -> AxisStateMachine (Fig. 3)
      -> admittance (eqs. 10-13) -> task target -> MotionStage: MotionQP (26)
      -> RedundancyQP (27) -> references (28), (29) -> anti-windup (30), (31)

Everything is evaluated at the *references* (q_ref, qd_ref), which the joint servo follows;
only the observer sees the measured q, qd, tau. ``step`` never raises for a bad measurement
or a failed solve: the :class:`~leadthrough.controller.supervisor.Supervisor` checks every
sample and result (hold, brake, protective stop; see its table) and the cycle returns a
:class:`Command` with a status and logs an event.

Motion along an axis (accurate mode): when the state machine takes an axis (from Stop, at
rest, and with the observer undamped: near a singularity a push along the singular direction
is invisible, so no new axis is taken there) the admittance filter starts from the commanded
pose. While in the axis state it
integrates the projected push; in Stop or Disabled it brakes along the same axis at the task
acceleration limit (the tool stays on its line while it stops), and once at rest the pose is
held (Gamma = 0: the CLIK holds all six directions).

Plain mode (``accurate = False``, the paper's Experiment 4): voting and the state machine are
bypassed and a 6-D admittance of the whole wrench moves the TCP. The paper also switched its
optimisation off; here the QP still keeps the joint, speed and obstacle limits (a library
should not offer an unsafe mode), which changes nothing about the inaccuracy it shows. The
force and moment deadbands apply to the wrench's norms, so a resting arm does not drift.

Deadlines: the controller cannot know whether its host's clock is the robot's, so the loop
that runs it reports the compute time of each cycle with :meth:`account_compute_time`.

Native back end: when every block is native (``backend = "native"``, DAQP, no recorder) and
no tracer is attached, ``step`` is one call of ``src/native/controller.cpp``, which mirrors
this module's ``step`` method by method (same names, same order) over the same C++ blocks;
the Command's arrays are the blocks' buffers and its scalars are read from C++ when read
(``controller/native.py``, NativeCommand). The state kept between cycles (``_brake_next``,
``_motion``, ``cycle``, ...) then lives in C++ and the attributes below read and write it, so
this module's ``step`` (the specification; used with a tracer) and the native one can take
turns on one controller (tests/test_native_controller.py).
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..estimation.observer import MomentumObserver, ObserverStatus
from ..events import Event, EventKind
from ..guidance.admittance import PlainAdmittance6D, RotationAdmittance, TranslationAdmittance
from ..guidance.state_machine import AxisStateMachine, State
from ..guidance.voting import VotingSystem
from ..motion.motion_qp import SPEED_MARGIN
from ..motion.obstacles import Obstacle
from ..motion.stage import MotionStage, MotionStatus
from ..motion.task import AxisTask
from ..robot.model import RobotModel
from .command import Command, Measurement, Status, overall_status
from .config import ControllerConfig
from .supervisor import Outcome, Supervisor

_perf = time.perf_counter
# the rest-posture pull is full from this many times the rest speeds up (0 at rest, see _pull_scale)
PULL_RAMP = 10.0
# the tool's pose has six coordinates: one moves along the axis, the other five are held
MIN_JOINTS = 6
_AXIS_STATES = (State.TRANSLATE_X, State.TRANSLATE_Y, State.TRANSLATE_Z,
                State.ROTATE_X, State.ROTATE_Y, State.ROTATE_Z)


def _cycle_state(core_name: str, from_core=None, to_core=None):
    """A state the cycle keeps between calls: the fused native cycle's (controller.cpp) when
    the controller has one, so this module's step (the reference; with a tracer) and the native
    one share it, else the instance's own."""
    own = "_own_" + core_name

    def get(self):
        fused = self._fused
        if fused is None:
            return getattr(self, own)
        value = getattr(fused, core_name)
        return value if from_core is None else from_core(value)

    def put(self, value):
        fused = self._fused
        if fused is None:
            setattr(self, own, value)
        else:
            setattr(fused, core_name, value if to_core is None else to_core(value))

    return property(get, put)


_MOTIONS = (None, "translation", "rotation")  # controller.cpp AxisMotion, by value


def check_lead_through_arm(model: RobotModel) -> None:
    """Raise RobotModelError unless ``model`` has the MIN_JOINTS joints lead-through needs: the
    tool moves along one Cartesian axis while the other five coordinates of its pose are held
    (eq. 26), which a 6 x n TCP Jacobian of rank n < 6 cannot do along most axes."""
    if model.n < MIN_JOINTS:
        from ..errors import RobotModelError
        raise RobotModelError(
            f"robot {model.name!r} has {model.n} joint{'s' if model.n != 1 else ''} "
            f"({', '.join(model.joint_names)}): lead-through moves the tool along one Cartesian axis "
            f"while it holds the other five coordinates of its pose, which needs at least {MIN_JOINTS} joints")


class LeadThroughController:
    """The sensorless lead-through controller.

    Args:
        model: the robot (Pinocchio). config: :class:`ControllerConfig` (validated).
        friction: friction used by the observer: ``"nominal"``, ``"none"`` or
            FrictionParameters (e.g. identified).
        obstacles: typed obstacles (``leadthrough.motion.obstacles``).
        observer_model: the model the observer uses (e.g. with identified inertias);
            default ``model``.
        recorder: optional QPRecorder receiving every QP solved.
        tracer: optional :class:`~leadthrough.controller.trace.BlockTracer` recording every
            block's inputs and outputs.

    Use: ``reset(q)`` once with the measured pose, then ``step(measurement)`` every cycle.
    """

    def __init__(self, model: RobotModel, config: ControllerConfig | None = None, *,
                 friction="nominal", obstacles: tuple[Obstacle, ...] = (),
                 observer_model: RobotModel | None = None, recorder=None, tracer=None):
        self._fused = None  # the whole cycle in one native call (see _cycle_state), set below
        self.model = model
        self.config = cfg = config or ControllerConfig()
        if not isinstance(cfg, ControllerConfig):
            from ..errors import ConfigError
            raise ConfigError("config", cfg, "must be a ControllerConfig")
        self.n = n = model.n
        check_lead_through_arm(model)
        self.dt = dt = cfg.dt
        self.backend = cfg.backend
        if cfg.backend == "native":  # the compiled blocks, same interfaces (tests/test_native_equivalence.py)
            from ..estimation.native import NativeMomentumObserver
            from ..guidance.native import NativeAxisStateMachine, NativeVotingSystem
            self.observer = NativeMomentumObserver(observer_model or model, dt, friction, cfg.observer)
            self.voting = NativeVotingSystem(cfg.voting)
            self.fsm = NativeAxisStateMachine()
        else:
            self.observer = MomentumObserver(observer_model or model, dt, friction, cfg.observer)
            self.voting = VotingSystem(cfg.voting)
            self.fsm = AxisStateMachine()
        adm = cfg.admittance
        translation, rotation, plain, task = TranslationAdmittance, RotationAdmittance, PlainAdmittance6D, AxisTask
        if cfg.backend == "native":
            from ..guidance.native import ADMITTANCES
            from ..motion.native import NativeAxisTask as task
            translation, rotation, plain = ADMITTANCES
        self.translation = translation(adm.mass, adm.damping, dt=dt)
        self.rotation = rotation(adm.inertia, adm.rot_damping, dt=dt)
        self.plain = plain(adm.mass, adm.damping, adm.inertia, adm.rot_damping, dt=dt)
        self.motion = MotionStage(model, dt, cfg.motion, cfg.safety, tuple(obstacles), recorder=recorder,
                                  backend=cfg.backend)
        # references within the effort limits (motion/torque_rows.py)
        self.motion.use_effort_limits(observer_model or model, self.observer.friction, self.observer.residual_raw)
        self.kin = self.motion.kin
        self.references = self.motion.references
        self.rest_posture = None
        self.task = task()
        self.target = self.motion.task_target()  # native one-call stage: its own buffer (no copy)
        self.command = Command(q_ref=self.references.q, qd_ref=self.references.qd, u=self.references.u,
                               tcp_position=self.kin.position, tcp_rotation=self.kin.rotation)
        self.events: list[Event] = []
        if cfg.backend == "native":
            from .native import NativeSupervisor
            self.supervisor = NativeSupervisor(model, dt, cfg.supervisor)
        else:
            self.supervisor = Supervisor(model, dt, cfg.supervisor)
        self.tracer = tracer
        self._last_good = Measurement.zeros(n)
        self._no_push = np.zeros(6)
        self._brake_next = False
        self._rows_failing = False
        self._released_since_stop = False
        self._observer_armed = False
        self._was_enabled = True
        self._was_orientation = False
        self.cycle = 0
        self._motion: str | None = None  # "translation" / "rotation": an axis filter is moving
        self._last_motion_status = MotionStatus.OPTIMAL
        self._accel = np.zeros(6)
        mc = cfg.motion
        self._twist_limit = np.array([mc.v_max, mc.w_max]) * (1.0 - SPEED_MARGIN)
        self._accel_limit = np.array([mc.task_acceleration, mc.task_angular_acceleration])
        self._rest_speed = (mc.rest_speed, mc.rest_angular_speed)
        self._deadband = (cfg.voting.force_deadband, cfg.voting.moment_deadband)
        if cfg.backend == "native":  # every block native: step() is one call (src/native/controller.cpp)
            from .native import fused_cycle
            fused = fused_cycle(self)
            if fused is not None:
                self._fused, self.command, self._last_good = fused
                self._fused_step = self._fused.step

    # the state kept between cycles (in C++ with the fused native cycle)
    _brake_next = _cycle_state("brake_next", None, bool)
    _rows_failing = _cycle_state("rows_failing", None, bool)
    _released_since_stop = _cycle_state("released_since_stop", None, bool)
    _observer_armed = _cycle_state("observer_armed", None, bool)
    _was_enabled = _cycle_state("was_enabled", None, bool)
    _was_orientation = _cycle_state("was_orientation", None, bool)
    cycle = _cycle_state("cycle", None, int)
    _motion = _cycle_state("motion", _MOTIONS.__getitem__, _MOTIONS.index)
    _last_motion_status = _cycle_state("last_motion_status", MotionStatus, int)

    # -- set-up -------------------------------------------------------------------------------
    def reset(self, q: np.ndarray, qd: np.ndarray | None = None, t: float = 0.0) -> None:
        """Start at the measured pose q [rad] (robot at rest unless qd [rad/s] is given) at
        time t [s]; the first sample may carry the same time stamp."""
        qd = np.zeros(self.n) if qd is None else np.asarray(qd, dtype=float)
        self.motion.reset(q, qd)
        self.rest_posture = np.array(q, dtype=float)
        self.motion.set_rest_posture(self.rest_posture, self.config.motion.rest_gain)
        self.observer.reset(q, qd)
        self.voting.reset()
        self.fsm.reset()
        self.task.hold(self.kin.position, self.kin.rotation)
        self.plain.start(self.kin.position, self.kin.rotation)
        # a new session: forget every event, latch and sample of the previous one (this also
        # clears a protective stop: resetting the controller is the explicit reset)
        self.supervisor.reset(q)  # no sample seen yet: the first one may be stamped t
        self.supervisor.pop_events()
        self.fsm.pop_events()
        self.events = []
        good = self._last_good
        good.t, good.enabled, good.orientation = t, True, False
        good.q[:] = q
        good.qd[:] = qd
        good.tau[:] = 0.0
        self._was_enabled, self._was_orientation = True, False
        cmd = self.command
        cmd.wrench[:] = 0.0
        cmd.status, cmd.motion_status = Status.OK, MotionStatus.OPTIMAL
        cmd.safety, cmd.protective_stop = Outcome.CONTINUE, False
        cmd.majority = cmd.axis = None
        cmd.slack, cmd.min_distance = 0.0, float("inf")
        cmd.at_rest = self._at_rest()
        self._brake_next = False
        self._rows_failing = False
        self._released_since_stop = False
        self._observer_armed = False
        self._motion = None
        self.cycle = 0
        self._last_motion_status = MotionStatus.OPTIMAL
        self.command.state = self.fsm.state

    def pop_events(self) -> list[Event]:
        """Events since the last call: state changes, fallbacks and the supervisor's, in time order."""
        for tr in self.fsm.pop_events():
            self.events.append(Event.of(tr.t, EventKind.STATE, **{"from": tr.from_state.name.lower(),
                                                                   "to": tr.to_state.name.lower(),
                                                                   "cause": tr.cause}))
        self.events += self.supervisor.pop_events()
        events, self.events = self.events, []
        events.sort(key=lambda e: e.t)
        return events

    # -- the cycle ----------------------------------------------------------------------------
    def step(self, m: Measurement) -> Command:
        """One control cycle; never raises for bad measurements (see the module docstring)."""
        if self._fused is not None and self.tracer is None:  # native: the cycle below in C++
            try:
                self._fused_step(m.t, m.enabled, m.orientation, m.q, m.qd, m.tau)
            except TypeError:  # not a float time and float64 vectors: checked in Python first
                from .native import fused_step_other
                fused_step_other(self, m)
            return self.command
        start = _perf()
        cmd = self.command
        timing = cmd.timing
        cfg = self.config
        sup = self.supervisor
        arrived = m
        outcome = sup.check_measurement(m)
        sample_ok = sup.sample_ok
        t_now = m.t if math.isfinite(m.t) else self._last_good.t
        if not sample_ok:  # unusable: the cycle runs on the last good sample, seeing no push
            m = self._last_good
            mu = self._no_push
        else:
            if outcome == Outcome.BRAKE:  # samples were missed: the observer's integral is off,
                self._observer_armed = False  # and the servo has held the robot meanwhile:
                self.voting.reset()           # restart the references from where it is
                self._resync(m)
            if self._observer_armed:
                mu = self.observer.update(m.q, m.qd, m.tau)
                outcome = max(outcome, sup.check_wrench(m.t, mu))
            else:
                # (re)start the residual from this sample: eq. (7) integrates from p_0 to the
                # *next* sample, so this cycle has no estimate yet (no push seen)
                self.observer.reset(m.q, m.qd)
                mu = self.observer.wrench
                self._observer_armed = True
            self._last_good.copy_from(m)
        if self._brake_next:
            outcome = max(outcome, Outcome.BRAKE)
            self._brake_next = False
        enabled = self._enabled(m, outcome)
        tracer = self.tracer
        if tracer is not None:
            tracer.front(arrived, mu)
        t1 = _perf()
        timing[0] = t1 - start
        if cfg.accurate:
            majority = self.voting.update(mu, m.orientation)
            t2 = _perf()
            at_rest = self._at_rest()
            self._note_changes(m, at_rest)
            # a new axis only from an estimate that sees every direction: near a singularity a
            # push along the singular direction makes no joint torque (it is invisible), and
            # the cross-talk would win the vote
            ready = at_rest and not (self.observer.status & ObserverStatus.DAMPED)
            state = self.fsm.update(enabled, m.orientation, majority, ready, t_now,
                                    disable_cause="enable_released" if enabled == m.enabled else "supervisor")
            t3 = _perf()
            self._axis_reference(state, mu)
            cmd.majority = None if majority is None else int(majority)
        else:
            t2 = t3 = t1
            state = State.STOP if enabled else State.DISABLED
            if state != cmd.state:
                self.events.append(Event.of(t_now, EventKind.STATE, **{
                    "from": cmd.state.name.lower(), "to": state.name.lower(),
                    "cause": "enabled" if enabled else ("supervisor" if m.enabled else "enable_released")}))
            self._plain_reference(enabled, mu)
            cmd.majority = None
        t4 = _perf()
        timing[1], timing[2], timing[3] = t2 - t1, t3 - t2, t4 - t3
        if tracer is not None:
            tracer.guidance(self, enabled, state)

        self.motion.set_pull_scale(self._pull_scale())
        result = self.motion.step(self.target, cycle=self.cycle)
        if not result.rows_ok:  # no rows could be built: never move on without them
            outcome = max(outcome, Outcome.BRAKE)
            if not self._rows_failing:
                sup.note(t_now, EventKind.ROWS_UNAVAILABLE, outcome="brake",
                         reason="the obstacle rows could not be built at non-finite references")
            self._brake_next = True
        self._rows_failing = not result.rows_ok
        refs = self.references
        if not (math.isfinite(float(refs.q @ refs.q)) and math.isfinite(float(refs.qd @ refs.qd))):
            # never hand a non-finite reference to the servo: hold where the robot was measured
            outcome = max(outcome, sup.stop(t_now, "references_non_finite"))
            self.motion.resync(self._last_good.q, 0.0 * self._last_good.qd)
            self._anti_windup()
        t5 = _perf()
        self._anti_windup()
        end = _perf()
        timing[4:7] = result.timing[:3]
        timing[7] = result.timing[3] + (end - t5)
        if tracer is not None:
            tracer.motion(self, result)

        if result.status != self._last_motion_status:
            sup.note(m.t, "qp_fallback" if result.status else "qp_recovered",
                     status=_MOTION_NAMES[result.status], slack=result.slack)
            self._last_motion_status = result.status
        cmd.motion_status = result.status
        cmd.safety = outcome
        cmd.protective_stop = sup.stopped
        cmd.status = overall_status(result.status, outcome, sup.stopped)
        cmd.slack = result.slack
        cmd.min_distance = result.min_distance if self.motion.safety is not None else cmd.min_distance
        cmd.state = state
        cmd.axis = self.fsm.axis if cfg.accurate else None
        cmd.wrench[:] = mu
        cmd.at_rest = self._at_rest()
        if tracer is not None:
            tracer.supervisor(sample_ok, outcome, sup.stopped)
        self.cycle += 1
        cmd.cycle_time = _perf() - start
        return cmd

    def account_compute_time(self, t: float, seconds: float) -> None:
        """The loop reports the compute time [s] of the cycle stamped t [s]; overruns of the
        supervisor's deadline, ``overrun_limit`` in a row, brake the next cycle."""
        if self.tracer is not None:
            self.tracer.compute_time(seconds)
        if self.supervisor.check_cycle(t, seconds) == Outcome.BRAKE:
            self._brake_next = True

    def _resync(self, m: Measurement) -> None:
        """References restart from the measured state (clipped into the limits)."""
        self.motion.resync(m.q, m.qd)
        self._anti_windup()

    def reset_protective_stop(self, t: float | None = None) -> bool:
        """The explicit reset of a protective stop; refused (False) while the robot moves."""
        if not self.supervisor.stopped or not self._at_rest():
            return False
        self.supervisor.reset(self._last_good.q, t)
        self._observer_armed = False
        self.voting.reset()
        self.supervisor.note(self._last_good.t if t is None else t, EventKind.PROTECTIVE_STOP_RESET)
        self._released_since_stop = False
        return True

    def _enabled(self, m: Measurement, outcome: Outcome) -> bool:
        """The enabling device as the state machine sees it: released while the supervisor
        brakes or stops. A protective stop is reset by releasing the enabling device and
        pressing it again with the robot at rest."""
        if self.supervisor.stopped:
            if not m.enabled:
                self._released_since_stop = True
            elif self._released_since_stop and self.reset_protective_stop(m.t):
                return True
            return False
        return m.enabled and outcome < Outcome.BRAKE

    def _note_changes(self, m: Measurement, at_rest: bool) -> None:
        if not at_rest:
            if self._was_enabled and not m.enabled:
                self.supervisor.note(m.t, EventKind.ENABLE_RELEASED_MOVING)
            if m.orientation != self._was_orientation and self.fsm.state >= State.TRANSLATE_X:
                self.supervisor.note(m.t, EventKind.ORIENTATION_TOGGLED_MOVING)
        self._was_enabled = m.enabled
        self._was_orientation = m.orientation

    # -- references ---------------------------------------------------------------------------
    def _at_rest(self) -> bool:
        """The commanded TCP moves slower than both rest speeds."""
        twist = self.kin.twist
        rest_v, rest_w = self._rest_speed
        return (math.sqrt(twist[0] ** 2 + twist[1] ** 2 + twist[2] ** 2) < rest_v and
                math.sqrt(twist[3] ** 2 + twist[4] ** 2 + twist[5] ** 2) < rest_w)

    def _pull_scale(self) -> float:
        """The rest-posture pull's share (redundancy QP, eq. 27): 0 while the commanded TCP is
        at rest, rising linearly to 1 at ``PULL_RAMP`` times the rest speeds (continuous, so
        the null space neither jumps when guiding starts nor keeps moving once the arm is let go)."""
        twist = self.kin.twist
        rest_v, rest_w = self._rest_speed
        s = max(math.sqrt(twist[0] ** 2 + twist[1] ** 2 + twist[2] ** 2) / rest_v,
                math.sqrt(twist[3] ** 2 + twist[4] ** 2 + twist[5] ** 2) / rest_w)
        return min(max((s - 1.0) / (PULL_RAMP - 1.0), 0.0), 1.0)

    def _axis_reference(self, state: State, mu: np.ndarray) -> None:
        fsm, kin = self.fsm, self.kin
        if fsm.entered_axis:
            self.motion.reset_warm_start()  # the speed cap's history belongs to the last axis
            rotational = fsm.mode == "rotation"
            if rotational:
                self.rotation.start(kin.rotation, fsm.axis)
            else:
                self.translation.start(kin.position, fsm.axis)
            self.task.start(kin.position, kin.rotation, fsm.axis, rotational)
            self._motion = fsm.mode
        if self._motion is None:
            self.task.fill(kin, self.target, 0.0, 0.0, 0.0, 0.0)
            return
        rotational = self._motion == "rotation"
        admittance = self.rotation if rotational else self.translation
        flt = admittance.filter
        sigma, sigma_dot = flt.sigma, flt.sigma_dot
        if state in _AXIS_STATES:
            admittance.update(float(fsm.n @ mu))  # publishes its reference too (anti-windup uses it)
        else:  # Stop / Disabled: brake along the axis at the task acceleration limit
            limit = self._accel_limit[1 if rotational else 0] * self.dt
            speed = max(abs(sigma_dot) - limit, 0.0)
            next_dot = math.copysign(speed, sigma_dot)
            braked = sigma + 0.5 * self.dt * (sigma_dot + next_dot)
            if rotational:
                self.rotation.overwrite(braked, next_dot)
            else:
                flt.overwrite(braked, next_dot)
            if speed == 0.0 and self._at_rest():
                self._motion = None
                self.task.hold(kin.position, kin.rotation)
                self.task.fill(kin, self.target, 0.0, 0.0, 0.0, 0.0)
                return
        self.task.fill(kin, self.target, sigma, sigma_dot, flt.sigma, flt.sigma_dot)

    def _plain_reference(self, enabled: bool, mu: np.ndarray) -> None:
        """6-D admittance; the target is its acceleration over the step (errors are zero
        after the anti-windup overwrite), limited in speed and acceleration."""
        kin, dt = self.kin, self.dt
        accel = self._accel
        if enabled:
            wrench = self._deadbanded(mu)
            self.plain.update(wrench)
            np.subtract(self.plain.twist_ref, kin.twist, out=accel)
            accel /= dt
            # never ask for more than the speed limits allow at the end of the step
            for part, limit in ((slice(0, 3), self._twist_limit[0]), (slice(3, 6), self._twist_limit[1])):
                target = kin.twist[part] + dt * accel[part]
                speed = float(np.linalg.norm(target))
                if speed > limit:
                    accel[part] = (target * (limit / speed) - kin.twist[part]) / dt
        else:  # brake
            accel[:] = kin.twist
            accel /= -dt
        for part, limit in ((slice(0, 3), self._accel_limit[0]), (slice(3, 6), self._accel_limit[1])):
            size = float(np.linalg.norm(accel[part]))
            if size > limit:
                accel[part] *= limit / size
        target = self.target
        target.gamma[:] = 0.0
        target.error[:] = 0.0
        target.error_dot[:] = 0.0
        target.feedforward[:] = accel
        target.sigma = target.sigma_dot = target.sigma_ref = target.sigma_dot_ref = 0.0

    def _deadbanded(self, mu: np.ndarray) -> np.ndarray:
        wrench = mu.copy()
        if not np.all(np.isfinite(wrench)):
            wrench[:] = 0.0
        if np.linalg.norm(wrench[:3]) <= self._deadband[0]:
            wrench[:3] = 0.0
        if np.linalg.norm(wrench[3:]) <= self._deadband[1]:
            wrench[3:] = 0.0
        return wrench

    def _anti_windup(self) -> None:
        """Eqs. (30), (31): the admittance state becomes the projection of the command."""
        kin = self.kin
        if not self.config.accurate:
            self.plain.overwrite(kin.position, kin.rotation, kin.twist)
        elif self._motion == "translation":
            self.translation.overwrite_from_position(kin.position, kin.twist[:3])
        elif self._motion == "rotation":
            self.rotation.overwrite_from_orientation(kin.rotation, kin.twist[3:])


_MOTION_NAMES = {MotionStatus.OPTIMAL: "ok", MotionStatus.RELAXED: "relaxed", MotionStatus.BRAKING: "braking"}
