"""LeadThroughController: the paper's Fig. 2 assembled, one ``step()`` per control cycle.

    measurement -> MomentumObserver (eq. 7) -> VotingSystem -> AxisStateMachine (Fig. 3)
      -> admittance (eqs. 10-13) -> task target -> MotionQP (26) -> RedundancyQP (27)
      -> references (28), (29) -> anti-windup (30), (31)

Everything is evaluated at the *references* (q_ref, qd_ref), which the joint servo follows;
only the observer sees the measured q, qd, tau. ``step`` never raises for a bad measurement
or a failed solve: the :class:`~leadthrough.controller.supervisor.Supervisor` checks every
sample and result (hold, brake, protective stop; see its table) and the cycle returns a
:class:`Command` with a status and logs an event.

Motion along an axis (accurate mode): when the state machine takes an axis (from Stop, at
rest) the admittance filter starts from the commanded pose. While in the axis state it
integrates the projected push; in Stop or Disabled it brakes along the same axis at the task
acceleration limit (the tool stays on its line while it stops), and once at rest the pose is
held (Gamma = 0: the CLIK holds all six directions).

Plain mode (``accurate = False``, the paper's Experiment 4): voting and the state machine are
bypassed and a 6-D admittance of the whole wrench moves the TCP. The paper also switched its
optimisation off; here the QP still keeps the joint, speed and obstacle limits (a library
should not offer an unsafe mode), which changes nothing about the inaccuracy it shows. The
force and moment deadbands apply to the wrench's norms, so a resting arm does not drift.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..estimation.observer import MomentumObserver, ObserverConfig
from ..guidance.admittance import PlainAdmittance6D, RotationAdmittance, TranslationAdmittance
from ..guidance.state_machine import AxisStateMachine, State
from ..guidance.voting import VotingSystem
from ..motion.joint_bounds import JointAccelerationBounds
from ..motion.kinematics import ReferenceKinematics
from ..motion.motion_qp import SPEED_MARGIN, MotionQP, MotionStatus, TaskTarget
from ..motion.references import ReferenceIntegrator
from ..motion.safety_rows import SafetyConstraints
from ..motion.task import AxisTask
from ..robot.model import RobotModel
from .command import Command, CycleStatus, Measurement
from .config import ControllerConfig
from .supervisor import Outcome, Supervisor, SupervisorConfig

_perf = time.perf_counter
_AXIS_STATES = (State.TRANSLATE_X, State.TRANSLATE_Y, State.TRANSLATE_Z,
                State.ROTATE_X, State.ROTATE_Y, State.ROTATE_Z)
_STATUS_OF_MOTION = {MotionStatus.OPTIMAL: CycleStatus.OK, MotionStatus.RELAXED: CycleStatus.RELAXED,
                     MotionStatus.BRAKING: CycleStatus.BRAKING}


class LeadThroughController:
    """The sensorless lead-through controller.

    Args:
        model: the robot (Pinocchio). config: :class:`ControllerConfig` (validated).
        friction: friction used by the observer: ``"nominal"``, ``"none"`` or
            FrictionParameters (e.g. identified).
        obstacles: obstacles (``leadthrough.motion.obstacles``) or their scenario tables.
        observer_model: the model the observer uses (e.g. with identified inertias);
            default ``model``.
        recorder: optional QPRecorder receiving every QP solved.

    Use: ``reset(q)`` once with the measured pose, then ``step(measurement)`` every cycle.
    """

    def __init__(self, model: RobotModel, config: ControllerConfig | None = None, *,
                 friction="nominal", obstacles=(), observer_model: RobotModel | None = None,
                 recorder=None):
        self.model = model
        self.config = cfg = config or ControllerConfig()
        self.n = n = model.n
        self.dt = dt = cfg.dt
        self.observer = MomentumObserver(observer_model or model, dt, friction,
                                         ObserverConfig(gain=cfg.observer_gain))
        self.voting = VotingSystem(cfg.voting())
        self.fsm = AxisStateMachine()
        self.translation = TranslationAdmittance(cfg.admittance_mass, cfg.admittance_damping, dt=dt)
        self.rotation = RotationAdmittance(cfg.admittance_inertia, cfg.admittance_rot_damping, dt=dt)
        self.plain = PlainAdmittance6D(cfg.admittance_mass, cfg.admittance_damping,
                                       cfg.admittance_inertia, cfg.admittance_rot_damping, dt=dt)
        self.kin = ReferenceKinematics(model)
        # the references use a share of each joint's velocity limit: the servo needs headroom
        # to correct its tracking error without exceeding the limit itself
        self.qd_max = cfg.joint_speed_share * np.asarray(model.qd_max)
        self.bounds = JointAccelerationBounds(model.q_min, model.q_max, self.qd_max, model.qdd_max,
                                              dt, position_margin=cfg.joint_margin)
        obstacles = tuple(obstacles)
        self.safety = (SafetyConstraints(model, obstacles, cfg.clearance, cfg.braking_time, dt,
                                         formulation=cfg.obstacle_rows,
                                         activation_distance=cfg.activation_distance)
                       if obstacles else None)
        self.qp = MotionQP(n, dt, v_max=cfg.v_max, w_max=cfg.w_max, a_max=cfg.task_acceleration,
                           alpha_max=cfg.task_angular_acceleration, kp=cfg.clik_kp, kd=cfg.clik_kd,
                           weight_position=cfg.weight_position, weight_velocity=cfg.weight_velocity,
                           max_obstacle_rows=self.safety.max_rows if self.safety else 0,
                           backend=cfg.qp_backend, recorder=recorder)
        self.qp.set_joint_limits(self.bounds.q_min, self.bounds.q_max, self.qd_max, model.qdd_max)
        self.rest_posture = None
        self.task = AxisTask()
        self.target = TaskTarget()
        self.references = ReferenceIntegrator(n, dt)
        self.command = Command(q_ref=self.references.q, qd_ref=self.references.qd, u=self.references.u)
        self.events: list[dict] = []
        self.supervisor = Supervisor(model, dt, SupervisorConfig(max_force=cfg.collision_force,
                                                                 max_moment=cfg.collision_moment))
        self._last_good = Measurement.zeros(n)
        self._no_push = np.zeros(6)
        self._forced_disable: set[float] = set()
        self._brake_next = False
        self._released_since_stop = False
        self._observer_armed = False
        # The deadline check uses the wall clock; a simulation on a shared host sets this
        # False (its clock is not the robot's) and injects overruns through
        # injected_compute_time [s] instead.
        self.wall_clock_deadline = True
        self.injected_compute_time = 0.0
        self._was_enabled = True
        self._was_orientation = False
        self.cycle = 0
        self._motion: str | None = None  # "translation" / "rotation": an axis filter is moving
        self._last_status = CycleStatus.OK
        self._accel = np.zeros(6)
        self._twist_limit = np.array([cfg.v_max, cfg.w_max]) * (1.0 - SPEED_MARGIN)
        self._accel_limit = np.array([cfg.task_acceleration, cfg.task_angular_acceleration])
        self._no_rows = (None, None)

    # -- set-up -------------------------------------------------------------------------------
    def reset(self, q: np.ndarray, qd: np.ndarray | None = None, t: float = 0.0) -> None:
        """Start at the measured pose q [rad] (robot at rest unless qd [rad/s] is given) at
        time t [s]; the first sample may carry the same time stamp."""
        qd = np.zeros(self.n) if qd is None else np.asarray(qd, dtype=float)
        self.references.reset(q, qd)
        self.rest_posture = np.array(q, dtype=float)
        self.qp.set_rest_posture(self.rest_posture, self.config.rest_gain)
        self.observer.reset(q, qd)
        self.voting.reset()
        self.fsm.reset()
        self.kin.update(self.references.q, self.references.qd)
        self.task.hold(self.kin.position, self.kin.rotation)
        self.plain.start(self.kin.position, self.kin.rotation)
        self.qp.reset_warm_start()
        # a new session: forget every event, latch and sample of the previous one (this also
        # clears a protective stop: resetting the controller is the explicit reset)
        self.supervisor.reset(q)  # no sample seen yet: the first one may be stamped t
        self.supervisor.pop_events()
        self.fsm.pop_events()
        self.events = []
        self._forced_disable.clear()
        good = self._last_good
        good.t, good.enabled, good.orientation = t, True, False
        good.q[:] = q
        good.qd[:] = qd
        good.tau[:] = 0.0
        self._was_enabled, self._was_orientation = True, False
        cmd = self.command
        cmd.wrench[:] = 0.0
        cmd.status, cmd.safety, cmd.protective_stop = CycleStatus.OK, Outcome.CONTINUE, False
        cmd.majority = cmd.axis = None
        cmd.slack, cmd.min_distance = 0.0, float("inf")
        self._brake_next = False
        self._released_since_stop = False
        self._observer_armed = False
        self._motion = None
        self.cycle = 0
        self._last_status = CycleStatus.OK
        self.command.state = self.fsm.state

    def pop_events(self) -> list[dict]:
        """Events since the last call: state changes and fallbacks, each with t [s] and kind."""
        for tr in self.fsm.pop_events():
            cause = tr.cause
            if cause == "enable_released" and tr.t in self._forced_disable:
                cause = "supervisor"  # the supervisor braked or stopped, the device was held
            self.events.append({"t": tr.t, "kind": "state", "from": tr.from_state.name.lower(),
                                "to": tr.to_state.name.lower(), "cause": cause})
        self._forced_disable.clear()
        self.events += self.supervisor.pop_events()
        events, self.events = self.events, []
        events.sort(key=lambda e: e["t"])
        return events

    # -- the cycle ----------------------------------------------------------------------------
    def step(self, m: Measurement) -> Command:
        """One control cycle; never raises for bad measurements (see the module docstring)."""
        start = _perf()
        cmd = self.command
        timing = cmd.timing
        cfg = self.config
        sup = self.supervisor
        outcome = sup.check_measurement(m)
        t_now = m.t if math.isfinite(m.t) else self._last_good.t
        if not sup.sample_ok:  # unusable: the cycle runs on the last good sample, seeing no push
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
            self._remember(m)
        if self._brake_next:
            outcome = max(outcome, Outcome.BRAKE)
            self._brake_next = False
        enabled = self._enabled(m, outcome)
        t1 = _perf()
        timing[0] = t1 - start
        if cfg.accurate:
            majority = self.voting.update(mu, m.orientation)
            t2 = _perf()
            at_rest = self._at_rest()
            self._note_changes(m, enabled, at_rest)
            state = self.fsm.update(enabled, m.orientation, majority, at_rest, t_now)
            if enabled != m.enabled:
                self._forced_disable.add(t_now)
            t3 = _perf()
            self._axis_reference(state, mu, enabled)
            cmd.majority = None if majority is None else int(majority)
        else:
            t2 = t3 = t1
            state = State.STOP if enabled else State.DISABLED
            if state != cmd.state:
                self.events.append({"t": t_now, "kind": "state", "from": cmd.state.name.lower(),
                                    "to": state.name.lower(),
                                    "cause": "enabled" if enabled else ("supervisor" if m.enabled else
                                                                        "enable_released")})
            self._plain_reference(enabled, mu)
            cmd.majority = None
        t4 = _perf()
        timing[1], timing[2], timing[3] = t2 - t1, t3 - t2, t4 - t3

        refs = self.references
        if self.safety is not None:
            rows = self.safety.update(refs.q, refs.qd, self.kin)
            obstacle_A, obstacle_b = rows.A, rows.b
            cmd.min_distance = rows.min_distance
            if not rows.ok:  # no rows could be built: never move on without them
                outcome = max(outcome, Outcome.BRAKE)
                self._brake_next = True
        else:
            obstacle_A, obstacle_b = self._no_rows
        lo, hi = self.bounds.update(refs.q, refs.qd)
        t5 = _perf()
        result = self.qp.solve(self.kin, refs.q, refs.qd, lo, hi, self.target, obstacle_A,
                               obstacle_b, cycle=self.cycle)
        t6 = _perf()
        refs.step(result.u)
        self.kin.update(refs.q, refs.qd)
        self._anti_windup()
        end = _perf()
        timing[4] = t5 - t4
        timing[6] = result.redundancy_time
        timing[5] = (t6 - t5) - result.redundancy_time
        timing[7] = end - t6

        status = _STATUS_OF_MOTION[result.status]
        if status != self._last_status:
            sup.note(m.t, "qp_fallback" if status else "qp_recovered", status=status.name.lower(),
                     slack=result.slack)
            self._last_status = status
        cmd.status = status
        cmd.safety = outcome
        cmd.protective_stop = sup.stopped
        cmd.slack = result.slack
        cmd.state = state
        cmd.axis = self.fsm.axis if cfg.accurate else None
        cmd.wrench[:] = mu
        self.cycle += 1
        cmd.cycle_time = _perf() - start
        budget_used = (cmd.cycle_time if self.wall_clock_deadline else 0.0) + self.injected_compute_time
        if sup.check_cycle(m.t, budget_used) == Outcome.BRAKE:
            self._brake_next = True
        return cmd

    def _resync(self, m: Measurement) -> None:
        """References restart from the measured state (clipped into the limits)."""
        refs = self.references
        np.clip(m.q, self.bounds.q_min, self.bounds.q_max, out=refs.q)
        np.clip(m.qd, -self.qd_max, self.qd_max, out=refs.qd)
        self.kin.update(refs.q, refs.qd)
        self._anti_windup()
        self.qp.reset_warm_start()

    def reset_protective_stop(self, t: float | None = None) -> bool:
        """The explicit reset of a protective stop; refused (False) while the robot moves."""
        if not self.supervisor.stopped or not self._at_rest():
            return False
        self.supervisor.reset(self._last_good.q, t)
        self._observer_armed = False
        self.voting.reset()
        self.supervisor.note(self._last_good.t if t is None else t, "protective_stop_reset")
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

    def _note_changes(self, m: Measurement, enabled: bool, at_rest: bool) -> None:
        if not at_rest:
            if self._was_enabled and not m.enabled:
                self.supervisor.note(m.t, "enable_released_moving")
            if m.orientation != self._was_orientation and self.fsm.state >= State.TRANSLATE_X:
                self.supervisor.note(m.t, "orientation_toggled_moving")
        self._was_enabled = m.enabled
        self._was_orientation = m.orientation

    def _remember(self, m: Measurement) -> None:
        good = self._last_good
        good.t = m.t
        good.q[:] = m.q
        good.qd[:] = m.qd
        good.tau[:] = m.tau
        good.enabled = m.enabled
        good.orientation = m.orientation

    # -- references ---------------------------------------------------------------------------
    def _at_rest(self) -> bool:
        twist = self.kin.twist
        cfg = self.config
        return (math.sqrt(twist[0] ** 2 + twist[1] ** 2 + twist[2] ** 2) < cfg.rest_speed and
                math.sqrt(twist[3] ** 2 + twist[4] ** 2 + twist[5] ** 2) < cfg.rest_angular_speed)

    def _axis_reference(self, state: State, mu: np.ndarray, enabled: bool) -> None:
        fsm, kin = self.fsm, self.kin
        if fsm.entered_axis:
            self.qp.reset_warm_start()  # the speed cap's history belongs to the last axis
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
        if np.linalg.norm(wrench[:3]) <= self.config.force_deadband:
            wrench[:3] = 0.0
        if np.linalg.norm(wrench[3:]) <= self.config.moment_deadband:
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
