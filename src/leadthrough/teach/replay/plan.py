"""Plan every move of a program, from the start pose, as joint references at the control rate.

* joint move: the time-optimal jerk-limited trajectory to the waypoint's joint values
  (ruckig, all joints synchronised in time), with the joint limits scaled by the waypoint's
  speed fraction f (velocity f, acceleration f^2, jerk f^3 of the limits: the same path, 1/f
  slower); jerk limits are qdd_max / ``jerk_time``. If the TCP would then move faster than
  the scenario's v_max or w_max, the whole move is slowed down uniformly (``speed_scale``).
* linear move: a straight TCP path (position on the segment, orientation on the SO(3)
  geodesic) with a jerk-limited time law at min(program speed, v_max), tracked by the
  controller's :class:`~leadthrough.motion.stage.MotionStage` (the motion QP of eq. 26 with
  the CLIK's feed-forward, under the same joint-limit bounds (26c), TCP speed limits (26d)
  and obstacle rows (26f), with the redundancy QP (27) resolving the null space). A linear
  move must keep to its straight path (within ``path_tolerance``: if the QP had to bend it,
  e.g. because an obstacle row held the arm back, it is not a straight move any more).

Every planned move is checked (:mod:`.check`) before the next one is planned.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from ...motion.stage import MotionStage, MotionStatus
from ...motion.task import fill_pose_task
from ...motion.task_target import TaskTarget
from ..program import Program, Waypoint
from ..rest_to_rest import rest_to_rest
from ..program_check import WaypointRejected, check_waypoints
from .check import PathChecker, PlannedMove
from .setup import ReplayConfig, ReplayRefused, ReplaySetup

_EPS_LENGTH = 1e-9  # [m] a linear move shorter than this has no translation
_EPS_ANGLE = 1e-9  # [rad]
_CONVERGED_POSITION = 1e-6  # [m] a planned linear move has arrived when its CLIK error is below
_CONVERGED_ANGLE = 1e-6  # [rad]
_CONVERGED_JOINT_SPEED = 1e-4  # [rad/s] ... and every joint has (numerically) stopped
# time laws tried for a linear move: (acceleration scale, speed scale), gentlest last
TIME_LAW_SCALES = ((1.0, 1.0), (0.5, 1.0), (0.25, 1.0), (0.125, 1.0), (0.125, 0.5), (0.0625, 0.25))


class _LinearFailure(Exception):
    """A planned straight move the motion QP could not track (``reason``), and the plan so far."""

    def __init__(self, reason: str, move: PlannedMove):
        super().__init__(reason)
        self.reason = reason
        self.move = move


class Planner:
    """Plans (and checks) the moves of programs for one :class:`ReplaySetup`."""

    def __init__(self, setup: ReplaySetup, config: ReplayConfig | None = None):
        self.setup = setup
        self.config = config or ReplayConfig()
        self.model = setup.model
        self.dt = setup.controller.dt
        self.n = self.model.n
        self._margin = 1.0 - self.config.limit_margin
        self.checker = PathChecker(setup, self.config)

    def validate(self, program: Program) -> None:
        """The program belongs to this robot and its waypoints are consistent with it (the
        checks export runs too: joint limits, pose = forward kinematics of q, quaternion sign)."""
        cfg = self.config
        try:
            check_waypoints(program, self.model, "replay", pose_tolerance=cfg.pose_tolerance,
                            pose_tolerance_deg=cfg.pose_tolerance_deg)
        except WaypointRejected as exc:
            raise ReplayRefused(exc.index, exc.waypoint, exc.reason) from None

    # -- planning -----------------------------------------------------------------------------
    def plan(self, program: Program, start: np.ndarray | None = None) -> list[PlannedMove]:
        """Plan and check every move from ``start`` (default: the setup's start pose)."""
        self.validate(program)
        q = np.array(self.setup.start if start is None else start, dtype=float)
        moves = []
        for i, w in enumerate(program.waypoints):
            move = self._plan_joint(i, w, q) if w.motion == "joint" else self._plan_linear(i, w, q)
            self.checker.check_limits(move)
            moves.append(move)
            q = move.q[-1].copy()
        return moves

    def _plan_joint(self, index: int, w: Waypoint, q0: np.ndarray) -> PlannedMove:
        model = self.model
        f = w.speed
        target = np.array(w.q)
        outside = np.flatnonzero((target < model.q_min) | (target > model.q_max))
        if outside.size:
            j = outside[0]
            raise ReplayRefused(index, w, f"joint {model.joint_names[j]} = {target[j]:.6g} rad is outside "
                                f"its limits [{model.q_min[j]:.6g}, {model.q_max[j]:.6g}]")
        bound_traj = rest_to_rest(q0, target, model.qd_max * f, model.qdd_max * f * f,
                             model.qdd_max / self.config.jerk_time * f ** 3)
        bound = bound_traj.duration
        scale = min(1.0, self._margin / f)  # never more than (1 - margin) of a joint limit
        traj = bound_traj if scale == 1.0 else self._scaled(q0, target, f * scale)
        move = self._joint_move(index, w, traj, f * scale)
        move.bound = bound
        self.checker.sample_path(move)
        cfg = self.setup.controller
        peak_v, peak_w = move.check.tcp_speed_max, move.check.tcp_angular_speed_max
        cap = min(1.0, self._margin * cfg.motion.v_max / peak_v if peak_v > 0 else 1.0,
                  self._margin * cfg.motion.w_max / peak_w if peak_w > 0 else 1.0)
        if cap < 1.0:  # uniform time scaling: same path, TCP speeds times cap
            traj = self._scaled(q0, target, f * scale * cap)
            check, states = move.check, move.states
            move = self._joint_move(index, w, traj, f * scale * cap)
            move.bound = bound
            move.check = check
            move.states = [(q, qd * cap) for q, qd in states]
            check.tcp_speed_max *= cap
            check.tcp_angular_speed_max *= cap
            check.min_distance_time /= cap
        move.speed_scale = scale * cap
        return move

    def _scaled(self, q0, target, fraction: float):
        model = self.model
        return rest_to_rest(q0, target, model.qd_max * fraction, model.qdd_max * fraction ** 2,
                       model.qdd_max / self.config.jerk_time * fraction ** 3)

    def _joint_move(self, index: int, w: Waypoint, traj, fraction: float) -> PlannedMove:
        dt, n = self.dt, self.n
        duration = float(traj.duration)
        K = int(math.ceil(duration / dt - 1e-9))
        q = np.zeros((K + 1, n))
        qd = np.zeros((K + 1, n))
        qdd = np.zeros((K + 1, n))
        for k in range(K + 1):
            t = min(k * dt, duration)
            p, v, a = traj.at_time(t)
            q[k], qd[k], qdd[k] = p, v, a
        q[K] = np.array(w.q)
        qd[K] = 0.0
        qdd[K] = 0.0

        def sample(t: float, traj=traj, duration=duration):
            p, v, _ = traj.at_time(min(max(t, 0.0), duration))
            return np.array(p), np.array(v)

        pose = self.model.tcp_pose(np.array(w.q))
        return PlannedMove(index=index, waypoint=w, dt=dt, q=q, qd=qd, qdd=qdd, duration=duration,
                           target_position=pose.position, target_rotation=pose.rotation, sample=sample)

    def _plan_linear(self, index: int, w: Waypoint, q0: np.ndarray) -> PlannedMove:
        """The straight move, at the program's speed if the motion QP can track it; else with
        a gentler time law (a lower acceleration, then a lower speed too: TIME_LAW_SCALES), as
        a robot controller slows down near a singularity or the reach limit. Only if the
        gentlest one fails too is the move refused."""
        first = None
        for scale, slow in TIME_LAW_SCALES:
            try:
                return self._plan_linear_once(index, w, q0, scale=scale, slow=slow)
            except _LinearFailure as failure:
                if first is None:
                    first = failure
                    blocked = self._obstacle_refusal(index, w, q0)
                    if blocked is not None:  # the straight path itself is too close: no speed helps
                        raise blocked from None
        raise self._linear_failure(first.reason, index, w, first.move)

    def _plan_linear_once(self, index: int, w: Waypoint, q0: np.ndarray, obstacles: bool = True,
                          scale: float = 1.0, slow: float = 1.0) -> PlannedMove:
        """One plan of the straight move: accelerations times ``scale``, speeds times ``slow``."""
        model, cfg, rc = self.model, self.setup.controller, self.config
        dt, n = self.dt, self.n
        start = model.tcp_pose(q0)
        p0, R0 = start.position, start.rotation
        p1, R1 = np.array(w.position), w.rotation
        d = p1 - p0
        length = float(np.linalg.norm(d))
        phi = np.array(pin.log3(R0.T @ R1))  # body-frame rotation of the whole move
        theta = float(np.linalg.norm(phi))
        omega_dir = R0 @ phi  # base-frame angular velocity per unit ds
        speed = min(w.speed, cfg.motion.v_max) * self._margin * slow
        limits = []  # (velocity, acceleration) limits of the path parameter s in [0, 1]
        if length > _EPS_LENGTH:
            limits.append((speed / length, cfg.motion.task_acceleration * self._margin * scale / length))
        if theta > _EPS_ANGLE:
            limits.append((cfg.motion.w_max * self._margin * slow / theta,
                           cfg.motion.task_angular_acceleration * self._margin * scale / theta))
        if limits:
            vs = min(v for v, _ in limits)
            as_ = min(a for _, a in limits)
            law = rest_to_rest(np.zeros(1), np.ones(1), np.array([vs]), np.array([as_]),
                          np.array([as_ / rc.tcp_jerk_time]))
            duration = float(law.duration)
        else:
            law, duration = None, 0.0

        stage = MotionStage(model, dt, cfg.motion, cfg.safety,
                            self.setup.obstacles if obstacles else (),
                            velocity_limits=model.qd_max * self._margin,
                            acceleration_limits=model.qdd_max * self._margin, backend=cfg.backend)
        stage.set_rest_posture(np.array(w.q), cfg.motion.rest_gain)  # the null space drifts to the taught arm
        pulling = cfg.motion.rest_gain > 0.0
        stage.reset(q0)
        refs, kin = stage.references, stage.kin
        target = TaskTarget()
        p_ref, twist_ref, accel_ref = np.zeros(3), np.zeros(6), np.zeros(6)
        qs, qds, us = [], [], []
        deviation = deviation_angle = 0.0
        worst_t = 0.0
        failure = None
        limit = int(math.ceil((duration + rc.settle_max) / dt))
        k = 0
        while True:
            t = k * dt
            s_, sd_, _ = _law_at(law, duration, t)
            # feed-forward: the reference's mean acceleration over the step, so that the twist
            # of the next cycle (what (26b) commands) is the reference's there
            sdd_ = (_law_at(law, duration, t + dt)[1] - sd_) / dt
            np.multiply(d, s_, out=p_ref)
            p_ref += p0
            R_ref = R0 @ pin.exp3(s_ * phi)
            twist_ref[:3] = d * sd_
            twist_ref[3:] = omega_dir * sd_
            accel_ref[:3] = d * sdd_
            accel_ref[3:] = omega_dir * sdd_
            e_p = float(np.linalg.norm(p_ref - kin.position))
            e_a = float(np.linalg.norm(pin.log3(R_ref @ kin.rotation.T)))
            if e_p > deviation or e_a > deviation_angle:
                worst_t = t
            deviation, deviation_angle = max(deviation, e_p), max(deviation_angle, e_a)
            if t >= duration:
                if pulling:
                    stage.set_rest_posture(None, 0.0)  # arrived: let the null space stop too
                    pulling = False
                if (e_p < _CONVERGED_POSITION and e_a < _CONVERGED_ANGLE and
                        float(np.max(np.abs(refs.qd))) < _CONVERGED_JOINT_SPEED):
                    break
            if k >= limit:
                failure = "does not settle on its target"
                break
            fill_pose_task(kin, target, p_ref, R_ref, twist_ref, accel_ref)
            q_before, qd_before = refs.q.copy(), refs.qd.copy()
            result = stage.step(target, cycle=k)
            if result.status is not MotionStatus.OPTIMAL:
                failure = ("the motion QP had to relax its straight-line task" if result.status is
                           MotionStatus.RELAXED else "the motion QP found no solution and braked")
                failure += f" {t:.3f} s into the move"
                qs.append(q_before)
                qds.append(qd_before)
                us.append(result.u.copy())
                worst_t = t
                break
            qs.append(q_before)
            qds.append(qd_before)
            us.append(result.u.copy())
            k += 1
        qs.append(refs.q.copy())
        qds.append(np.zeros(n))
        us.append(np.zeros(n))
        q_arr, qd_arr, u_arr = np.array(qs), np.array(qds), np.array(us)

        def sample(t: float, q=q_arr, qd=qd_arr, u=u_arr, dt=dt):
            K = q.shape[0] - 1
            k = min(max(int(t // dt), 0), K)
            if k >= K:
                return q[K].copy(), np.zeros(q.shape[1])
            tau = t - k * dt
            return q[k] + qd[k] * tau + 0.5 * u[k] * tau * tau, qd[k] + u[k] * tau

        move = PlannedMove(index=index, waypoint=w, dt=dt, q=q_arr, qd=qd_arr, qdd=u_arr,
                           duration=q_arr.shape[0] * dt - dt, target_position=p1, target_rotation=R1,
                           sample=sample, speed=speed, time_law_scale=scale)
        move.check.path_deviation = deviation
        move.check.path_deviation_angle = deviation_angle
        self.checker.sample_path(move)
        if failure is None and (deviation > rc.path_tolerance or
                                math.degrees(deviation_angle) > rc.path_tolerance_deg):
            failure = (f"the planned TCP leaves its straight path by {deviation * 1e3:.3f} mm / "
                       f"{math.degrees(deviation_angle):.3f} deg ({worst_t:.3f} s into the move)")
        if failure is not None:
            raise _LinearFailure(failure, move)
        return move

    def _obstacle_refusal(self, index, w, q0) -> ReplayRefused | None:
        """If the straight path planned without obstacle rows comes closer than the clearance,
        the refusal that says so (the rows, not the limits, are what stopped the move)."""
        if not self.setup.obstacles:
            return None
        try:
            check = self._plan_linear_once(index, w, q0, obstacles=False).check
        except _LinearFailure as free:
            check = free.move.check
        if check.min_distance < self.setup.controller.safety.clearance:
            return self.checker.distance_refusal(index, w, check, straight=True)
        return None

    def _linear_failure(self, failure, index, w, move) -> ReplayRefused:
        """The refusal of a straight move no time law could follow."""
        details = {"check": move.check, "reason": failure}
        return ReplayRefused(index, w, f"the straight path cannot be followed within the joint and "
                             f"speed limits, not even at {TIME_LAW_SCALES[-1][1]:g} of its speed and "
                             f"{TIME_LAW_SCALES[-1][0]:g} of the acceleration: "
                             f"{failure}", details)



# -- helpers --------------------------------------------------------------------------------
def _law_at(law, duration: float, t: float) -> tuple[float, float, float]:
    """(s, ds/dt, d2s/dt2) of a linear move's time law (s from 0 to 1) at t [s]."""
    if law is None:
        return 0.0, 0.0, 0.0
    if t >= duration:
        return 1.0, 0.0, 0.0
    p, v, a = law.at_time(t)
    return p[0], v[0], a[0]
