"""SimRobot: the MuJoCo plant behind the robot interface of the control loop.

Per control period of ``1 / rate_hz``:

* ``read()`` samples the plant (measured q, qd, tau with the plant's noise), takes the
  operator's enabling device and orientation flag, applies the injected faults (which may
  drop the sample), and records the truth at that instant (true joints and TCP, the push,
  the plant-geometry distance to the obstacles);
* ``write(command)`` hands the references to the servo as the quadratic hold of eqs. (28),
  (29) from the step's start, and runs the ``plant.rate_hz / rate_hz`` physics steps of the
  period, applying the operator's push at each (a hand's pull follows the TCP position of
  the control cycle), counting contacts. ``write(None)`` (no command): the drive's
  interpolator brakes the last commanded reference to rest along its path (see
  :meth:`SimRobot._hold`).

The controller never sees the truth; observers (the run log, metrics) do.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from ..controller.command import Command, Measurement
from ..errors import ConfigError
from ..events import Event, EventKind
from ..loop.robot_interface import RobotInterface, RobotTruth
from ..robot.model import RobotModel
from .distance_schedule import DistanceSchedule
from .faults import Fault, FaultInjector
from .hand import ScriptedOperator
from .mujoco_model import POINT_OBSTACLE_RADIUS, obstacle_kind
from .mujoco_warnings import last_message
from .native_period import plant_period
from .plant import Plant, PlantConfig

UNSTABLE_SPEED_FACTOR = 20.0  # |qd| above this many times qd_max: the simulation blew up
UNSTABLE_ACCELERATION_FACTOR = 1e4  # |qdd| above this many times qdd_max: likewise
_FINITE_SUM_BOUND = 1e300  # [rad] |q| below this for every joint: the sum of q is finite
_WARNINGS = (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
             mujoco.mjtWarning.mjWARN_BADQACC)


class SimRobot(RobotInterface):
    """Args:
        model: the robot (the plant is built from its URDF, with the truth of ``plant``).
        plant: the plant's truth and rate. rate_hz [Hz]: the control rate (divides plant.rate_hz).
        obstacles: typed obstacles (geoms of the plant). hand: the operator (default: nobody
            pushes, the enabling device is held). faults: injected faults. q0 [rad]: start pose
            (default: the model's home).
    """

    def __init__(self, model: RobotModel, plant: PlantConfig, *, rate_hz: float, obstacles=(),
                 hand=None, faults: tuple[Fault, ...] = (), q0: np.ndarray | None = None):
        ratio = plant.rate_hz / rate_hz
        substeps = int(round(ratio))
        if abs(ratio - substeps) > 1e-9 or substeps < 1:
            raise ConfigError("controller.rate_hz", rate_hz,
                              f"must divide plant.rate_hz ({plant.rate_hz:g} Hz) into a whole number of steps")
        self.model = model
        self.n = n = model.n
        self.period = 1.0 / rate_hz
        self.substeps = substeps
        self.joint_names = tuple(model.joint_names)
        self.plant = Plant(model, plant, obstacles)
        self.plant.servo.steps_ahead = substeps  # the references of a period's plant steps, once
        self.hand = hand if hand is not None else ScriptedOperator(())
        self.faults = FaultInjector(tuple(faults), n, self.period)
        self.distances = DistanceSchedule(self.plant, self.period)
        self.q0 = np.array(model.home if q0 is None else q0, dtype=float)
        self.truth = RobotTruth(q=np.zeros(n), qd=np.zeros(n))
        self.measurement = Measurement.zeros(n)
        self._k = 0
        self._tcp = np.zeros(3)
        self._hand_time = math.nan  # [s] when read() last evaluated the hand
        self._q_hold = self.q0.copy()
        self._qd_hold = np.zeros(n)  # [rad/s] the reference velocity where the last command ended
        self._qdd_max = np.asarray(model.qdd_max, dtype=float)
        self._q_min = np.asarray(model.q_min, dtype=float)
        self._q_max = np.asarray(model.q_max, dtype=float)
        self._q_start = np.zeros(n)
        self._qd_start = np.zeros(n)
        self._zero = np.zeros(n)
        # dt and dt^2 / 2 [s, s^2] per joint (numpy multiplies by an array faster than by a float)
        self._dt = np.full(n, self.period)
        self._half_dt2 = np.full(n, 0.5 * self.period * self.period)
        self._tmp = np.zeros(n)
        self.fault: str | None = None
        self._events: list[Event] = []
        self._speed_limit = UNSTABLE_SPEED_FACTOR * np.asarray(model.qd_max, dtype=float)
        self._acceleration_limit = UNSTABLE_ACCELERATION_FACTOR * np.asarray(model.qdd_max, dtype=float)
        self._warned = [0] * len(_WARNINGS)
        mj = self.plant.mj_model
        self._dofs = np.array([mj.jnt_dofadr[mj.joint(j).id] for j in self.joint_names], dtype=int)
        # the stability check's quick pass (see _check_stability): |q|, |qd|, |qdd| against bounds
        # under which none of its tests can fail
        self._warning_counts = self.plant.mj_data.warning.number  # a live view
        self._counts_at_start = b""  # (before start(): never the quick pass)
        self._state = np.zeros(3 * n)
        self._state_parts = (self.plant._qpos_view, self.plant._qvel_view, self.plant._qacc_view)
        self._state_bound = np.concatenate([np.full(n, _FINITE_SUM_BOUND), self._speed_limit,
                                            self._acceleration_limit])
        self._state_ok = np.zeros(3 * n, dtype=bool)
        # the period's plant steps compiled (None: the Python loop of _steps), same bits
        self._native_period = plant_period(self)

    def obstacle_clearances(self, q: np.ndarray) -> list[tuple[int, float, str, bool]]:
        """At the pose ``q`` [rad], per obstacle: (index, smallest distance [m] to the plant's
        robot geometry (negative: penetration), the robot body that is closest, whether that
        body is fixed to the base). Leaves the plant reset at ``q``."""
        plant = self.plant
        m, d = plant.mj_model, plant.mj_data
        plant.reset(np.asarray(q, dtype=float))
        robot_geoms = [g for g in range(m.ngeom) if m.geom_contype[g] == 1 and m.geom_conaffinity[g] == 0]
        fromto = np.zeros(6)
        out = []
        for i, obstacle in enumerate(plant.obstacles):
            geom = m.geom(f"obstacle_{i}").id
            offset = POINT_OBSTACLE_RADIUS if obstacle_kind(obstacle) == "point" else 0.0
            best, body = math.inf, 0
            for g in robot_geoms:
                dist = mujoco.mj_geomDistance(m, d, g, geom, 1.0, fromto) + offset
                if dist < best:
                    best, body = dist, int(m.geom_bodyid[g])
            out.append((i, float(best), m.body(body).name, bool(m.body_weldid[body] == 0)))
        return out

    @property
    def injected_compute_time(self) -> float:
        """[s] the compute-time overrun injected into the current cycle (scenario faults)."""
        return self.faults.compute_time

    # -- the robot interface ----------------------------------------------------------------
    def start(self) -> Measurement:
        """Place the robot at q0 (at rest, held there); the first sample is the exact pose."""
        self.plant.reset(self.q0)
        self.hand.reset()
        self._hand_time = math.nan
        self.fault = None
        self._events.clear()
        self._warned = [self.plant.mj_data.warning[w].number for w in _WARNINGS]
        self._counts_at_start = self._warning_counts.tobytes()
        self._k = 0
        self._q_hold[:] = self.q0
        self._qd_hold[:] = 0.0
        first = Measurement.zeros(self.n)
        first.t = self.plant.time
        first.q[:] = self.q0
        return first

    def read(self) -> Measurement | None:
        try:
            return self._read()
        except Exception as exc:  # noqa: BLE001 (a robot-side failure never raises out of read)
            self._failed(self.plant.time, exc)
            return None

    def _read(self) -> Measurement | None:
        plant, hand, truth, meas = self.plant, self.hand, self.truth, self.measurement
        t = plant.time
        native = self._native_period
        if native is not None and native.reads_truth():  # the TCP's pose and twist in one call
            native.tcp_state()
        else:
            plant.tcp_pose_into(truth.tcp_position, truth.tcp_rotation)
            plant.tcp_twist_into(truth.tcp_twist)
        self._tcp[:] = truth.tcp_position
        wrench = hand.at(t, self._tcp)
        self._hand_time = t  # (the period's first step, at this time, needs no new evaluation)
        sample = plant._sample
        truth.t = t
        truth.q[:] = sample.q_true
        truth.qd[:] = sample.qd_true
        truth.wrench[:] = wrench
        truth.min_distance = self.distances.measure(t, sample.qd_true)
        truth.segment = hand.segment
        truth.enabled = hand.enable
        truth.orientation = hand.orientation
        meas.t = t
        meas.q[:] = sample.q
        meas.qd[:] = sample.qd
        meas.tau[:] = sample.tau
        meas.enabled = hand.enable
        meas.orientation = hand.orientation
        delivered = self.faults.apply(self._k, t, meas)
        self._k += 1
        return meas if delivered else None

    def write(self, command: Command | None) -> None:
        plant, hand = self.plant, self.hand
        if command is None:  # no command this cycle: brake the last reference along its path
            self._hold()
        else:
            # the step's start, from the command by eqs. (28), (29) (it is not the previous
            # command after the controller restarted its references from the measurement)
            qd_start, q_start, dt, tmp = self._qd_start, self._q_start, self._dt, self._tmp
            np.multiply(command.u, dt, out=qd_start)
            np.subtract(command.qd_ref, qd_start, out=qd_start)
            np.multiply(command.u, self._half_dt2, out=q_start)
            np.multiply(qd_start, dt, out=tmp)
            q_start += tmp
            np.subtract(command.q_ref, q_start, out=q_start)
            plant.set_reference(q_start, qd_start, command.u)
            self._q_hold[:] = command.q_ref
            self._qd_hold[:] = command.qd_ref
        t_start = plant.time
        native = self._native_period
        try:
            if native is not None and native.applies():
                self.truth.contacts, state_ok = native.run()
            else:
                self.truth.contacts, state_ok = self._steps(hand), None
        except Exception as exc:  # noqa: BLE001 (a robot-side failure never raises out of write)
            self._failed(t_start, exc)
            return
        if self.fault is None:
            self._check_stability(t_start, state_ok)

    def _failed(self, t_start: float, exc: Exception) -> None:
        """The period's simulation raised (a MuJoCo error, a callback's exception, a singular
        servo matrix): the simulated robot has failed, like a drive that faults. ``fault`` and
        an event say why; the loop ends the session with a protective stop."""
        reason = f"MuJoCo: {exc}" if isinstance(exc, mujoco.FatalError) else f"{type(exc).__name__}: {exc}"
        if self.fault is None:  # (the first failure is the one to report)
            self.fault = f"the simulation failed at t = {t_start:.4g} s: {reason}"
        self._events.append(Event.of(t_start, EventKind.SIMULATION_UNSTABLE, reason=reason, t_end=t_start))

    def _steps(self, hand) -> int:
        """The plant steps of the period (the specification of NativePeriod.run); returns how
        many ended in contact."""
        plant = self.plant
        contacts = 0
        last = self.substeps - 1
        for sub in range(self.substeps):
            # the push is evaluated at every plant step while it ramps; between ramps it is constant
            if sub == 0 or hand.ramping:
                wrench = hand.at(plant.time, self._tcp)
                plant.set_wrench(wrench[:3], wrench[3:])
            if sub != last:  # the measured signals are read after the period's last step only
                plant.skip_measurement()
            contacts += plant.step().contacts > 0
        return contacts

    def _hold(self) -> None:
        """A period without a command: the reference (q_hold [rad], qd_hold [rad/s], where the
        last command left it) slows down with every joint at the same rate, qdd = -k qd_hold,
        k [1/s] the largest at which no joint exceeds its acceleration limit (raised if a joint
        would otherwise pass its position limit; at most 1 / period: at rest within it), and
        the servo follows that quadratic hold. A drive's setpoint interpolator brakes within
        the axes' acceleration limits and synchronously, as a path-maintaining stop does
        (IEC 60204-1 stop category 1/2, "stop on path"), so the tool keeps to the path it was
        commanded on. Holding the last position at zero velocity instead (what this did
        before) asked the servos for a stop at their own bandwidth, far past any joint's
        acceleration limit and different in every joint: four dropped samples at 0.19 m/s
        took the Panda's tool 0.55 mm off its axis (campaign seed 1081)."""
        q, qd = self._q_hold, self._qd_hold
        speed = np.abs(qd)
        if not speed.any():
            self.plant.set_reference(q, self._zero)
            return
        with np.errstate(divide="ignore", invalid="ignore"):
            k = float(np.min(self._qdd_max / speed))  # inf for joints at rest
            room = np.where(qd > 0.0, self._q_max - q, q - self._q_min)
            need = speed / (2.0 * np.maximum(room, 1e-12))  # stop within the position limit
        k = max(k, float(np.max(need)))
        k = min(k, 1.0 / self.period)
        qdd = self._tmp
        np.multiply(qd, -k, out=qdd)
        self.plant.set_reference(q, qd, qdd)
        # where the hold is at the end of the period, for the next one
        q += self.period * (qd + 0.5 * self.period * qdd)
        qd += self.period * qdd

    def _check_stability(self, t_start: float, state_ok: bool | None = None) -> None:
        """Set ``fault`` if the last period's simulation went wrong (module docstring).
        ``state_ok``: the quick pass's bounds test, done already (by the compiled period)."""
        plant = self.plant
        # quick pass: no new warning, and every |q| (so their sum is finite), |qd|, |qdd| within
        # the bounds, and the clock right: none of the tests below can fail
        if self._warning_counts.tobytes() == self._counts_at_start:  # no warning of any kind since start()
            if state_ok is None:
                state = self._state
                np.concatenate(self._state_parts, out=state)
                np.abs(state, out=state)
                np.less_equal(state, self._state_bound, out=self._state_ok)
                state_ok = np.count_nonzero(self._state_ok) == state.size
            if (state_ok
                    and abs(plant.time - (t_start + self.substeps * plant.dt)) <= 0.5 * plant.dt):
                return
        d = plant.mj_data
        reason = None
        for i, w in enumerate(_WARNINGS):
            if d.warning[w].number > self._warned[i]:
                text = last_message(mujoco.mjtWarning(w).name)
                reason = "MuJoCo: " + text.split(". ")[0].rstrip(".")  # "Nan, Inf or huge value in QACC at DOF 0"
                break
        if reason is None:
            expected = t_start + self.substeps * plant.dt
            q, qd = plant._sample.q_true, plant._sample.qd_true
            if not (math.isfinite(float(q.sum())) and math.isfinite(float(qd.sum()))):
                reason = "the joint state is not finite"
            elif abs(plant.time - expected) > 0.5 * plant.dt:
                reason = f"the simulated time went from {t_start:.6g} s to {plant.time:.6g} s in one period"
            else:
                j = int(np.argmax(np.abs(qd) / self._speed_limit))
                if abs(qd[j]) > self._speed_limit[j]:
                    reason = (f"joint {self.joint_names[j]} moves at {abs(qd[j]):.4g} rad/s, more than "
                              f"{UNSTABLE_SPEED_FACTOR:g} times its limit")
                else:
                    qdd = d.qacc[self._dofs]
                    j = int(np.argmax(np.abs(qdd) / self._acceleration_limit))
                    if abs(qdd[j]) > self._acceleration_limit[j]:
                        reason = (f"joint {self.joint_names[j]} accelerates at {abs(qdd[j]):.4g} rad/s^2, "
                                  f"more than {UNSTABLE_ACCELERATION_FACTOR:g} times its limit")
        if reason is not None:
            t = t_start + self.substeps * plant.dt
            self.fault = f"the simulation became unstable at t = {t:.4g} s: {reason.rstrip('.')}"
            self._events.append(Event.of(t_start, EventKind.SIMULATION_UNSTABLE, reason=reason,
                                         t_end=t))

    def stop(self) -> None:
        """The simulated robot simply stays where it is (the session is over)."""

    def pop_events(self) -> list[Event]:
        events = self.faults.pop_events()
        if self._events:
            events += self._events
            self._events = []
        return events
