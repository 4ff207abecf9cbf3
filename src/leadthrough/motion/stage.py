"""The motion stage of Fig. 2: from the task of one cycle to the next joint references.

    kinematics at (q_ref, qd_ref) -> obstacle rows (26f) and joint bounds (26c)
      -> motion QP (26) [-> relaxed (26) -> braking] -> redundancy QP (27)
      -> references (28), (29) -> kinematics at the new references

Never a failed cycle: if the motion QP is infeasible the equality gets a heavily weighted
slack (RELAXED); if even that fails, the arm brakes (BRAKING) as hard as the acceleration
bounds and the obstacle rows allow, or, should even that fail, joint by joint.

The controller and replay's linear moves both drive the arm through one of these.
"""

from __future__ import annotations

import enum
import time
from dataclasses import dataclass, field

import numpy as np

from ..robot.model import RobotModel
from .axis_speed_cap import AxisSpeedCap
from .braking_qp import BrakingQP, brake_joints
from .config import MotionConfig, SafetyConfig
from .joint_bounds import JointAccelerationBounds
from .kinematics import ReferenceKinematics
from .motion_qp import CAP_DECELERATION_SHARE, TASK_ROWS, MotionQP
from .obstacles import Obstacle, check_obstacles
from .redundancy_qp import RedundancyQP
from .references import ReferenceIntegrator
from .relaxed_qp import NUMERICAL_SLACK, RelaxedMotionQP
from .safety_rows import SafetyConstraints
from .task_target import TaskTarget

_perf = time.perf_counter
# [m] the redundancy QP (27) may let a row's point sink this far inside clearance + margin
# (its rows' right sides are raised by max(0, tolerance - depth)): holding a row exactly can
# take a null-space motion far larger than anything it buys (a wrist face at the clearance
# with joints 1 and 3 nearly aligned: they spun up to their velocity limits to avoid an
# approach of 25 um/s); the point never goes deeper than this.
REDUNDANCY_ROW_TOLERANCE = 2e-5
# [m] the same for the motion QP (26), smaller (so (27) stays feasible at (26)'s answer): a row
# at its limit whose value the equalities (26b) fix (its normal orthogonal to the axis) can be
# infeasible by the first-order prediction's error, 0.3-9.5 um in the campaigns, and the relaxed
# QP then took the tool off its axis for it (docs/decisions.md, "The motion QP's row tolerance").
# It fades out over MOTION_ROW_DEPTH of depth (tolerance (1 - depth / MOTION_ROW_DEPTH)): a point
# sliding along a face settles where the tolerance left covers that error, ~0.1 mm at most,
# against a margin of dt ACTIVATION_SPEED (4 mm at 250 Hz). (27)'s tolerance is kept at least
# (26)'s, so (27) stays feasible at (26)'s answer.
MOTION_ROW_TOLERANCE = 1e-5
MOTION_ROW_DEPTH = 1e-4


class MotionStatus(enum.IntEnum):
    """What the motion stage did this cycle (higher is worse)."""

    OPTIMAL = 0
    RELAXED = 1  # the CLIK equality needed a slack: the TCP may leave its axis slightly
    BRAKING = 2  # no QP solution: every joint brakes within its acceleration limit


@dataclass
class MotionResult:
    """The joint accelerations of the step and how they were obtained (reused every cycle).

    Attributes:
        u [rad/s^2]: joint accelerations of the step. task_acceleration: a of (26b).
        status: :class:`MotionStatus`. slack [m/s^2]: norm of the (26b) slack when RELAXED.
        redundancy_ok: the redundancy QP (27) was solved (else u is the motion QP's u0).
        rows_ok: the obstacle rows could be built (False: q or qd were not finite).
        min_distance [m]: smallest link–obstacle distance computed this cycle (inf: none).
        motion_time, redundancy_time [s]: solver time of the QPs.
        timing [s]: wall time of (constraints, motion QP, redundancy QP, references).
    """

    u: np.ndarray
    task_acceleration: float = 0.0
    status: MotionStatus = MotionStatus.OPTIMAL
    slack: float = 0.0
    redundancy_ok: bool = True
    rows_ok: bool = True
    min_distance: float = float("inf")
    motion_time: float = 0.0
    redundancy_time: float = 0.0
    timing: np.ndarray = field(default_factory=lambda: np.zeros(4))


class MotionStage:
    """Kinematics, joint bounds, obstacle rows, the QPs and the references of one arm.

    Args:
        model: the robot. dt [s]: control period. config: the motion QP's limits and gains.
        safety: the obstacle rows' settings. obstacles: typed obstacles (none: no rows).
        velocity_limits [rad/s], acceleration_limits [rad/s^2]: what the references may use
            (default: ``config.joint_speed_share`` of the model's velocity limits, its
            acceleration limits).
        recorder: optional QPRecorder receiving every QP solved.
        backend: ``"python"`` or ``"native"``: the compiled obstacle rows, kinematics, joint
            bounds, references and axis speed cap (``motion/native_rows.py``,
            ``motion/native.py``), with the same interfaces, and the QPs built and solved in C++
            with DAQP's C code when ``config.qp_backend`` is "daqp" (``motion/native_qp.py``).
        single_call: with the native back end, DAQP and no recorder, :meth:`step` and
            :meth:`solve` are one native call each (``motion/native_stage.py``, the same
            blocks composed in C++); False: the blocks are called one by one from here.

    Use: :meth:`reset` with the start state, then :meth:`step` every cycle with the task.
    """

    def __init__(self, model: RobotModel, dt: float, config: MotionConfig | None = None,
                 safety: SafetyConfig | None = None, obstacles: tuple[Obstacle, ...] = (), *,
                 velocity_limits=None, acceleration_limits=None, recorder=None, backend: str = "python",
                 single_call: bool = True):
        self.model = model
        self.backend = backend
        Kinematics, Bounds, Cap = ReferenceKinematics, JointAccelerationBounds, AxisSpeedCap
        References = ReferenceIntegrator
        if backend == "native":  # the compiled blocks, same interfaces (tests/test_native_*.py)
            from .native import NativeAxisSpeedCap as Cap
            from .native import NativeJointAccelerationBounds as Bounds
            from .native import NativeReferenceIntegrator as References
            from .native import NativeReferenceKinematics as Kinematics
        self.n = n = model.n
        self.dt = dt
        self.config = config = config or MotionConfig()
        self.safety_config = safety = safety or SafetyConfig()
        obstacles = check_obstacles(obstacles)
        self.qd_max = (config.joint_speed_share * np.asarray(model.qd_max) if velocity_limits is None
                       else np.asarray(velocity_limits, dtype=float))
        self.qdd_max = np.asarray(model.qdd_max if acceleration_limits is None else acceleration_limits,
                                  dtype=float)
        self.kin = Kinematics(model)
        self.bounds = Bounds(model.q_min, model.q_max, self.qd_max, self.qdd_max, dt,
                             position_margin=config.joint_margin)
        rows_class = SafetyConstraints
        if backend == "native":  # the compiled rows, same interface (tests/test_native_safety_rows.py)
            from .native_rows import NativeSafetyConstraints as rows_class
        self.safety = (rows_class(model, obstacles, safety.clearance, safety.braking_time, dt,
                                  formulation=safety.obstacle_rows,
                                  activation_distance=safety.activation_distance,
                                  geometry=safety.geometry)
                       if obstacles else None)
        max_rows = self.safety.max_rows if self.safety else 0
        qps = (MotionQP, RelaxedMotionQP, RedundancyQP, BrakingQP)
        if backend == "native" and config.qp_backend == "daqp":  # built and solved in C++ (native_qp.py)
            from .native_qp import native_qps
            qps = native_qps()
        self.qp = qps[0](n, dt, config, max_obstacle_rows=max_rows, recorder=recorder)
        self.relaxed = qps[1](n, TASK_ROWS + max_rows + n, config.qp_backend, recorder)  # + n: effort rows
        self.redundancy = qps[2](n, dt, max_rows, config.qp_backend, recorder) if n > 6 else None
        self.braking = qps[3](n, dt, max_rows, config.qp_backend, recorder)
        self.cap = Cap(self.bounds.q_min_inner, self.bounds.q_max_inner, self.qd_max, self.qdd_max, dt,
                       safety.braking_time)
        self.references = References(n, dt)
        self.result = MotionResult(u=np.zeros(n))
        self._redundancy_b = np.zeros(max_rows)
        self._motion_b = np.zeros(max_rows)
        self._no_rows = (None, None)
        self._native = None  # the one-call stage (native_stage.py)
        self.torque_rows = None  # the effort rows (use_effort_limits)
        if single_call and backend == "native" and config.qp_backend == "daqp" and recorder is None:
            from .native_stage import NativeStage
            self._native = NativeStage(self)
            self.result = self._native.result

    def task_target(self) -> TaskTarget:
        """A TaskTarget for :meth:`step`: with the one-call native stage its own buffer (it
        reaches C++ with no copy), else a new one."""
        return self._native.target if self._native is not None else TaskTarget()

    # -- set-up -------------------------------------------------------------------------------
    def reset(self, q: np.ndarray, qd: np.ndarray | None = None) -> None:
        """Start the references at q [rad], qd [rad/s] (default: at rest)."""
        self.references.reset(q, qd)
        self.bounds.reset(self.references.q)
        self.kin.update(self.references.q, self.references.qd)
        self.reset_warm_start()

    def use_effort_limits(self, model: RobotModel, friction, residual: np.ndarray) -> None:
        """Keep the references within the effort limits (torque_rows.py) in (26) and (27), with
        the observer's ``model`` and ``friction`` and its untared residual ``residual`` [N m]
        (an array it updates in place)."""
        from .torque_rows import NativeTorqueRows, TorqueRows
        if hasattr(self.qp, "attach_torque_rows"):  # the Python QPs (the specification)
            rows = TorqueRows(model, friction, residual)
            self.qp.attach_torque_rows(rows, self.references.q)
            if self.redundancy is not None:
                self.redundancy.torque_rows = rows
        else:  # the native QPs (native_qp.py): filled in C++
            rows = NativeTorqueRows(model, friction, residual)
            rows.attach(self.qp, self.references.q, self.redundancy)
        self.torque_rows = rows

    def set_rest_posture(self, q_rest: np.ndarray | None, gain: float) -> None:
        """The posture [rad] the redundancy QP pulls the null space towards, gain [1/s]."""
        if self.redundancy is not None:
            self.redundancy.set_rest_posture(q_rest, gain)

    def set_pull_scale(self, scale: float) -> None:
        """Scale the rest-posture pull by ``scale`` in [0, 1] (0: the null space comes to rest)."""
        if self.redundancy is not None:
            self.redundancy.set_pull_scale(scale)

    def resync(self, q: np.ndarray, qd: np.ndarray) -> None:
        """Restart the references from a measured state q [rad], qd [rad/s], clipped into the
        limits (after missed samples the servo has held the robot meanwhile)."""
        refs = self.references
        self.bounds.reset(q)  # a joint held inside the margin band stays where it is
        np.clip(q, self.bounds.q_lo, self.bounds.q_hi, out=refs.q)
        np.clip(qd, -self.qd_max, self.qd_max, out=refs.qd)
        self.kin.update(refs.q, refs.qd)
        self.reset_warm_start()

    def reset_warm_start(self) -> None:
        """Forget the previous cycle (warm starts and the axis-speed cap's history)."""
        self.qp.reset_warm_start()
        if self.redundancy is not None:
            self.redundancy.reset_warm_start()
        self.cap.reset()

    # -- the cycle ------------------------------------------------------------------------------
    def step(self, target: TaskTarget, cycle: int = -1) -> MotionResult:
        """One cycle: solve for the task ``target`` (filled at the current references),
        integrate the references (28), (29) and update the kinematics there."""
        native = self._native
        if native is not None:  # one native call (native_stage.py)
            if target is native.target:
                native.step()
                return self.result
            return native.step_with(target)
        start = _perf()
        refs, kin, result = self.references, self.kin, self.result
        if self.safety is not None:
            rows = self.safety.update(refs.q, refs.qd, kin)
            obstacle_A, obstacle_b, room, depth = rows.A, rows.b, rows.room, rows.depth
            result.min_distance = rows.min_distance
            result.rows_ok = rows.ok
        else:
            obstacle_A, obstacle_b = self._no_rows
            room = depth = None
            result.rows_ok = True
        lo, hi = self.bounds.update(refs.q, refs.qd)
        t1 = _perf()
        self.solve(lo, hi, target, obstacle_A, obstacle_b, cycle, room, depth)
        t2 = _perf()
        refs.step(result.u)
        kin.update(refs.q, refs.qd)
        timing = result.timing
        timing[0] = t1 - start
        timing[2] = result.redundancy_time
        timing[1] = (t2 - t1) - result.redundancy_time
        timing[3] = _perf() - t2
        return result

    def _tolerant_rows(self, b: np.ndarray | None, depth: np.ndarray | None):
        """[m] the rows' right sides for (26) and for (27): b + MOTION_ROW_TOLERANCE clip(1 -
        depth / MOTION_ROW_DEPTH, 0, 1), and b + the larger of that tolerance and clip(
        REDUNDANCY_ROW_TOLERANCE - depth, 0, REDUNDANCY_ROW_TOLERANCE); b itself for both
        without depths."""
        if depth is None or b is None or not b.shape[0]:
            return b, b
        m = b.shape[0]
        motion, red = self._motion_b[:m], self._redundancy_b[:m]
        np.divide(depth, MOTION_ROW_DEPTH, out=motion)
        np.subtract(1.0, motion, out=motion)
        np.clip(motion, 0.0, 1.0, out=motion)
        motion *= MOTION_ROW_TOLERANCE
        np.subtract(REDUNDANCY_ROW_TOLERANCE, depth, out=red)
        np.clip(red, 0.0, REDUNDANCY_ROW_TOLERANCE, out=red)
        np.maximum(red, motion, out=red)
        motion += b
        red += b
        return motion, red

    def solve(self, u_lower: np.ndarray, u_upper: np.ndarray, target: TaskTarget,
              obstacle_A: np.ndarray | None, obstacle_b: np.ndarray | None, cycle: int = -1,
              obstacle_room: np.ndarray | None = None, obstacle_depth: np.ndarray | None = None) -> MotionResult:
        """The QP sequence at the current references: strict, relaxed, braking; then (27).
        ``obstacle_room`` [m]: the rows' room at rest (``SafetyRows.room``), for the axis cap;
        ``obstacle_depth`` [m] (``SafetyRows.depth``): gives (27) its row tolerance (see
        ``REDUNDANCY_ROW_TOLERANCE``)."""
        if self._native is not None:
            return self._native.solve(u_lower, u_upper, target, obstacle_A, obstacle_b, obstacle_room, obstacle_depth)
        refs, kin, result = self.references, self.kin, self.result
        n = self.n
        if target.has_axis:
            a_max = self.config.task_angular_acceleration if target.rotational else self.config.task_acceleration
            cap = self.cap.update(kin.J, refs.q, target, CAP_DECELERATION_SHARE * a_max,
                                  obstacle_A if obstacle_room is not None else None, obstacle_room)
        else:
            cap = np.inf
        motion_b, red_b = self._tolerant_rows(obstacle_b, obstacle_depth)
        qp = self.qp.build(kin, refs.qd, u_lower, u_upper, target, obstacle_A, motion_b, cap)
        sol = self.qp.solve(cycle)
        result.motion_time = sol.solve_time
        result.slack = 0.0
        if sol.ok:
            result.status = MotionStatus.OPTIMAL
            result.u[:] = sol.x[:n]
            result.task_acceleration = float(sol.x[n])
        else:
            relaxed = self.relaxed.solve(qp, cycle)
            result.motion_time += relaxed.solve_time
            if relaxed.ok:
                result.u[:] = relaxed.x[:n]
                result.task_acceleration = float(relaxed.x[n])
                result.slack = self.relaxed.slack(relaxed)
                result.status = (MotionStatus.RELAXED if result.slack > NUMERICAL_SLACK
                                 else MotionStatus.OPTIMAL)
            else:
                result.status = MotionStatus.BRAKING
                result.motion_time += self.braking.solve(refs.qd, u_lower, u_upper, obstacle_A, obstacle_b,
                                                         result.u, cycle)
                result.task_acceleration = 0.0
                result.redundancy_ok = True
                result.redundancy_time = 0.0
                return result
        if self.redundancy is not None:
            rsol = self.redundancy.solve(self.qp.J_next, refs.q, refs.qd, result.u, u_lower, u_upper,
                                         obstacle_A, red_b, cycle)
            result.redundancy_time = rsol.solve_time
            result.redundancy_ok = rsol.ok
            if rsol.ok:
                result.u[:] = rsol.x
        else:
            result.redundancy_ok = True
            result.redundancy_time = 0.0
        return result

    def brake(self, u_lower: np.ndarray, u_upper: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Per-joint braking at the current references (see :func:`brake_joints`)."""
        return brake_joints(self.references.qd, self.dt, u_lower, u_upper, out)
