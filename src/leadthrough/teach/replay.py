"""Replay a taught program on the simulated robot, safely.

Three stages (``docs/programs.md``, "Replay"):

1. **Plan** every move, from the start pose, as joint references at the control rate:

   * joint move: the time-optimal jerk-limited trajectory to the waypoint's joint values
     (ruckig, all joints synchronised in time), with the joint limits scaled by the waypoint's
     speed fraction f (velocity f, acceleration f^2, jerk f^3 of the limits: the same path, 1/f
     slower); jerk limits are qdd_max / ``jerk_time``. If the TCP would then move faster than
     the scenario's v_max or w_max, the whole move is slowed down uniformly (``speed_scale``).
   * linear move: a straight TCP path (position on the segment, orientation on the SO(3)
     geodesic) with a jerk-limited time law at min(program speed, v_max), tracked by the
     controller's motion QP (eq. 26, CLIK with feed-forward) under the same joint-limit
     bounds (26c), TCP speed limits (26d) and obstacle rows (26f), with the redundancy QP (27)
     resolving the null space; the references are integrated as eqs. (28), (29).

2. **Check** the whole program before anything moves: every move's path is sampled densely
   (no capsule end point travels more than ``check_resolution`` between two samples), and at
   every sample the controller's capsules are measured against the obstacles (coal, through
   :class:`~leadthrough.motion.distances.DistanceQuery`), the joints against their limits and
   the TCP against its speed limits. A linear move must keep to its straight path (within
   ``path_tolerance``: if the QP had to bend it, e.g. because an obstacle row held the arm back,
   it is not a straight move any more). The first violation raises :class:`ReplayRefused`
   naming the waypoint; nothing has moved.

3. **Execute** the references on the MuJoCo plant (its own truth: inertia errors, friction,
   servo), waiting at each waypoint until the true TCP is within the tolerances, and measure
   what the robot did: per waypoint the reached pose error and the times, over the run the
   smallest robot–obstacle distance (MuJoCo geometry), the largest TCP speeds and every limit
   breach.

Zones (blend radii) are exported, but replay treats every waypoint as a stop point (``fine``):
it stops at each waypoint to measure how well it was reached (an event says so).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import pinocchio as pin

from .. import _checks
from .._files import json_safe
from ..controller.config import ControllerConfig
from ..errors import ConfigError, LeadThroughError
from ..motion.distances import DistanceQuery
from ..motion.joint_bounds import JointAccelerationBounds
from ..motion.kinematics import ReferenceKinematics
from ..motion.motion_qp import MotionQP, MotionStatus, TaskTarget
from ..motion.obstacles import obstacles_from_list
from ..motion.references import ReferenceIntegrator
from ..motion.safety_rows import SafetyConstraints
from ..motion.task import fill_pose_task
from ..robot.model import RobotModel
from ..sim.distance_schedule import DistanceSchedule
from ..sim.plant import Plant, PlantConfig
from .program import Program, Waypoint

REPLAY_FORMAT_VERSION = 1
LINK_SPEED_BOUND = 3.0  # [m/s] no point of the arm moves faster in replay (for that schedule)
_EPS_LENGTH = 1e-9  # [m] a linear move shorter than this has no translation
_EPS_ANGLE = 1e-9  # [rad]
_CONVERGED_POSITION = 1e-6  # [m] a planned linear move has arrived when its CLIK error is below
_CONVERGED_ANGLE = 1e-6  # [rad]
_CONVERGED_JOINT_SPEED = 1e-4  # [rad/s] ... and every joint has (numerically) stopped


class ReplayRefused(LeadThroughError):
    """The program would break a limit; nothing was moved. ``index`` (0-based), ``waypoint``,
    ``reason`` and ``details`` (numbers) say where and why."""

    def __init__(self, index: int, waypoint: Waypoint, reason: str, details: dict | None = None):
        self.index = index
        self.waypoint = waypoint
        self.reason = reason
        self.details = details or {}
        super().__init__(f"replay refused at waypoint {waypoint.name!r} (waypoints[{index}], "
                         f"{waypoint.motion} move): {reason}; nothing was moved")


@dataclass(frozen=True)
class ReplayConfig:
    """Replay parameters (units in brackets).

    jerk_time [s]: joint jerk limits are qdd_max / jerk_time (the time to reach full acceleration).
    tcp_jerk_time [s]: the same for the time law of linear moves.
    limit_margin: linear moves plan at (1 - margin) of v_max, w_max and the task acceleration
        limits, and no joint move uses more than (1 - margin) of a joint limit.
    position_tolerance [m], orientation_tolerance_deg [deg]: a waypoint is reached when the true
        TCP is this close to it; settle_hold [s]: and stays so for this long; settle_max [s]: the
        longest wait after the references have arrived.
    check_resolution [m]: the largest travel of any capsule end point between two checked samples.
    path_tolerance [m], path_tolerance_deg [deg]: how far a planned linear move may leave its
        straight path (reference) before it is refused.
    pose_tolerance [m], pose_tolerance_deg [deg]: a joint waypoint's stored pose must be the
        forward kinematics of its joint values within these.
    """

    jerk_time: float = 0.05
    tcp_jerk_time: float = 0.1
    limit_margin: float = 0.02
    position_tolerance: float = 1e-4
    orientation_tolerance_deg: float = 0.05
    settle_hold: float = 0.1
    settle_max: float = 1.0
    check_resolution: float = 1e-3
    path_tolerance: float = 1e-4
    path_tolerance_deg: float = 0.01
    pose_tolerance: float = 1e-4
    pose_tolerance_deg: float = 0.01

    def __post_init__(self):
        for name in ("jerk_time", "tcp_jerk_time", "position_tolerance", "orientation_tolerance_deg",
                     "settle_max", "check_resolution", "path_tolerance", "path_tolerance_deg",
                     "pose_tolerance", "pose_tolerance_deg"):
            _checks.positive(f"replay.{name}", getattr(self, name))
        _checks.non_negative("replay.settle_hold", self.settle_hold)
        _checks.in_range("replay.limit_margin", self.limit_margin, 0.0, 0.5, hi_open=True)


@dataclass(frozen=True)
class ReplaySetup:
    """Where the program is replayed: the robot, the controller's limits (v_max, w_max,
    clearance, rates, QP settings), the plant's truth, the obstacles (Obstacle objects or
    scenario tables) and the start pose [rad] (default: the robot's home)."""

    model: RobotModel
    controller: ControllerConfig
    plant: PlantConfig
    obstacles: tuple = ()
    start: np.ndarray | None = None
    scenario: str | None = None

    def __post_init__(self):
        obstacles = tuple(self.obstacles)
        if obstacles and isinstance(obstacles[0], dict):
            obstacles = tuple(obstacles_from_list(obstacles))
        object.__setattr__(self, "obstacles", obstacles)
        start = _checks.vector("start", self.model.home if self.start is None else self.start, self.model.n)
        object.__setattr__(self, "start", _checks.frozen_array(start))

    @classmethod
    def from_scenario(cls, scenario, model: RobotModel | None = None) -> "ReplaySetup":
        """The scenario's robot, plant, obstacles, controller limits and start pose (q0)."""
        from ..scenario.runner import build_model, initial_pose, plant_config

        model = model or build_model(scenario)
        obstacles = obstacles_from_list(scenario.obstacles) if scenario.obstacles else ()
        return cls(model=model, controller=scenario.controller, plant=plant_config(scenario, model),
                   obstacles=obstacles, start=initial_pose(scenario, model), scenario=scenario.name)

    @classmethod
    def default(cls, robot: str = "panda", model: RobotModel | None = None) -> "ReplaySetup":
        """No scenario: a bundled robot at home, the default controller limits and plant
        truth of a scenario file that sets nothing, no obstacles."""
        from ..scenario.runner import plant_config
        from ..scenario.schema import scenario_from_dict

        scenario = scenario_from_dict({"name": "replay", "duration": 1.0, "robot": {"model": robot}})
        model = model or RobotModel.load(robot)
        return cls(model=model, controller=scenario.controller, plant=plant_config(scenario, model),
                   obstacles=(), start=np.array(model.home), scenario=None)


@dataclass
class PathCheck:
    """What the dense check of one move found (capsule geometry, planned references)."""

    samples: int = 0
    min_distance: float = math.inf  # [m] capsule surface to obstacle
    min_distance_time: float = 0.0  # [s] into the move
    min_link: str | None = None
    min_obstacle: int | None = None
    tcp_speed_max: float = 0.0  # [m/s]
    tcp_angular_speed_max: float = 0.0  # [rad/s]
    path_deviation: float = 0.0  # [m] linear moves: largest planned TCP deviation from the path
    path_deviation_angle: float = 0.0  # [rad]


@dataclass
class PlannedMove:
    """One move's references at the control instants t_k = k dt (k = 0..K): q [rad], qd
    [rad/s], qdd [rad/s^2] (held over the cycle, eqs. 28-29); the last row is the target at
    rest. ``sample(t) -> (q, qd)`` evaluates the path continuously (for the check)."""

    index: int
    waypoint: Waypoint
    dt: float
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    duration: float  # [s] of the reference motion
    target_position: np.ndarray
    target_rotation: np.ndarray
    sample: Callable[[float], tuple[np.ndarray, np.ndarray]] = field(repr=False)
    bound: float | None = None  # [s] joint moves: time-optimal duration at the fraction-scaled limits
    speed_scale: float = 1.0  # joint moves: uniform slow-down for the TCP speed limits
    speed: float = 0.0  # linear moves: TCP speed used [m/s]
    check: PathCheck = field(default_factory=PathCheck)
    states: list = field(default_factory=list, repr=False)  # the checked samples (q, qd)

    @property
    def cycles(self) -> int:
        return self.q.shape[0] - 1


@dataclass
class ReplayResult:
    """``report`` is what replay.json holds; ``moves`` the planned moves."""

    report: dict
    moves: list[PlannedMove]
    wall_time: float


# -- the engine -----------------------------------------------------------------------------
class Replayer:
    """Plans, checks and executes programs for one :class:`ReplaySetup`.

    ``plan(program)`` -> moves (raises :class:`ReplayRefused` if the check fails);
    ``execute(program, moves)`` -> replay.json's dict; ``run(program)`` does both.
    """

    def __init__(self, setup: ReplaySetup, config: ReplayConfig | None = None):
        self.setup = setup
        self.config = config or ReplayConfig()
        self.model = model = setup.model
        cfg = setup.controller
        self.dt = cfg.dt
        self.n = model.n
        self._margin = 1.0 - self.config.limit_margin
        self._query = (DistanceQuery(model, setup.obstacles, witnesses=False) if setup.obstacles else None)
        self._capsule_links = [c.link for c in model.capsules]

    # -- validation ---------------------------------------------------------------------------
    def validate(self, program: Program) -> None:
        """The program belongs to this robot and its joint waypoints are self-consistent."""
        model, robot = self.model, program.robot
        if tuple(robot.joints) != tuple(model.joint_names):
            raise ConfigError("robot.joints", list(robot.joints),
                              f"the program was taught on {robot.name!r}; the replay robot "
                              f"{model.name!r} has joints {list(model.joint_names)}")
        if robot.tcp != model.tcp_frame:
            raise ConfigError("robot.tcp", robot.tcp, f"the replay robot's TCP frame is {model.tcp_frame!r}")
        cfg = self.config
        for i, w in enumerate(program.waypoints):
            if w.motion != "joint":
                continue
            pose = model.tcp_pose(np.array(w.q))
            dp = float(np.linalg.norm(pose.position - w.position))
            da = float(np.linalg.norm(pin.log3(w.rotation @ pose.rotation.T)))
            if dp > cfg.pose_tolerance or math.degrees(da) > cfg.pose_tolerance_deg:
                raise ConfigError(f"waypoints[{i}].position", w.position,
                                  f"a joint move's pose must be the TCP pose of its q; it is "
                                  f"{dp * 1e3:.3f} mm / {math.degrees(da):.4f} deg away from it")

    # -- planning -----------------------------------------------------------------------------
    def plan(self, program: Program, start: np.ndarray | None = None) -> list[PlannedMove]:
        """Plan and check every move from ``start`` (default: the setup's start pose)."""
        self.validate(program)
        q = np.array(self.setup.start if start is None else start, dtype=float)
        moves = []
        for i, w in enumerate(program.waypoints):
            move = self._plan_joint(i, w, q) if w.motion == "joint" else self._plan_linear(i, w, q)
            self._check_limits(move)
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
        bound_traj = _ruckig(q0, target, model.qd_max * f, model.qdd_max * f * f,
                             model.qdd_max / self.config.jerk_time * f ** 3)
        bound = bound_traj.duration
        scale = min(1.0, self._margin / f)  # never more than (1 - margin) of a joint limit
        traj = bound_traj if scale == 1.0 else self._scaled(q0, target, f * scale)
        move = self._joint_move(index, w, traj, f * scale)
        move.bound = bound
        self._check_path(move)
        cfg = self.setup.controller
        peak_v, peak_w = move.check.tcp_speed_max, move.check.tcp_angular_speed_max
        cap = min(1.0, self._margin * cfg.v_max / peak_v if peak_v > 0 else 1.0,
                  self._margin * cfg.w_max / peak_w if peak_w > 0 else 1.0)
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
        return _ruckig(q0, target, model.qd_max * fraction, model.qdd_max * fraction ** 2,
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

    def _plan_linear(self, index: int, w: Waypoint, q0: np.ndarray, obstacles: bool = True) -> PlannedMove:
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
        speed = min(w.speed, cfg.v_max) * self._margin
        limits = []  # (velocity, acceleration) limits of the path parameter s in [0, 1]
        if length > _EPS_LENGTH:
            limits.append((speed / length, cfg.task_acceleration * self._margin / length))
        if theta > _EPS_ANGLE:
            limits.append((cfg.w_max * self._margin / theta, cfg.task_angular_acceleration * self._margin / theta))
        if limits:
            vs = min(v for v, _ in limits)
            as_ = min(a for _, a in limits)
            law = _ruckig(np.zeros(1), np.ones(1), np.array([vs]), np.array([as_]),
                          np.array([as_ / rc.tcp_jerk_time]))
            duration = float(law.duration)
        else:
            law, duration = None, 0.0

        kin = ReferenceKinematics(model)
        bounds = JointAccelerationBounds(model.q_min, model.q_max, model.qd_max * self._margin,
                                         model.qdd_max * self._margin, dt, position_margin=cfg.joint_margin)
        safety = (SafetyConstraints(model, self.setup.obstacles, cfg.clearance, cfg.braking_time, dt,
                                    formulation=cfg.obstacle_rows, activation_distance=cfg.activation_distance)
                  if obstacles and self.setup.obstacles else None)
        qp = MotionQP(n, dt, v_max=cfg.v_max, w_max=cfg.w_max, a_max=cfg.task_acceleration,
                      alpha_max=cfg.task_angular_acceleration, kp=cfg.clik_kp, kd=cfg.clik_kd,
                      weight_position=cfg.weight_position, weight_velocity=cfg.weight_velocity,
                      max_obstacle_rows=safety.max_rows if safety else 0, backend=cfg.qp_backend)
        qp.set_joint_limits(bounds.q_min, bounds.q_max, model.qd_max, model.qdd_max)
        qp.set_rest_posture(np.array(w.q), cfg.rest_gain)  # the null space drifts to the taught arm
        pulling = cfg.rest_gain > 0.0
        refs = ReferenceIntegrator(n, dt)
        refs.reset(q0)
        kin.update(refs.q, refs.qd)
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
                    qp.set_rest_posture(None, 0.0)  # arrived: let the null space stop too
                    pulling = False
                if (e_p < _CONVERGED_POSITION and e_a < _CONVERGED_ANGLE and
                        float(np.max(np.abs(refs.qd))) < _CONVERGED_JOINT_SPEED):
                    break
            if k >= limit:
                failure = "does not settle on its target"
                break
            fill_pose_task(kin, target, p_ref, R_ref, twist_ref, accel_ref)
            if safety is not None:
                rows = safety.update(refs.q, refs.qd, kin)
                A, b = rows.A, rows.b
            else:
                A = b = None
            lo, hi = bounds.update(refs.q, refs.qd)
            result = qp.solve(kin, refs.q, refs.qd, lo, hi, target, A, b, cycle=k)
            if result.status is not MotionStatus.OPTIMAL:
                failure = ("the motion QP had to relax its straight-line task" if result.status is
                           MotionStatus.RELAXED else "the motion QP found no solution and braked")
                failure += f" {t:.3f} s into the move"
                qs.append(refs.q.copy())
                qds.append(refs.qd.copy())
                us.append(result.u.copy())
                worst_t = t
                break
            qs.append(refs.q.copy())
            qds.append(refs.qd.copy())
            us.append(result.u.copy())
            refs.step(result.u)
            kin.update(refs.q, refs.qd)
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
                           sample=sample, speed=speed)
        move.check.path_deviation = deviation
        move.check.path_deviation_angle = deviation_angle
        self._check_path(move)
        if failure is None and (deviation > rc.path_tolerance or
                                math.degrees(deviation_angle) > rc.path_tolerance_deg):
            failure = (f"the planned TCP leaves its straight path by {deviation * 1e3:.3f} mm / "
                       f"{math.degrees(deviation_angle):.3f} deg ({worst_t:.3f} s into the move)")
        if failure is not None:
            raise self._linear_failure(index, w, q0, failure, obstacles, move)
        return move

    def _linear_failure(self, index, w, q0, failure, obstacles, move) -> ReplayRefused:
        """Say why a straight move failed: if the plan without obstacle rows comes closer than
        the clearance, that is the reason."""
        clearance = self.setup.controller.clearance
        if obstacles and self.setup.obstacles:
            try:
                free = self._plan_linear(index, w, q0, obstacles=False)
                check = free.check
            except ReplayRefused as exc:
                check = exc.details.get("check")
            if check is not None and check.min_distance < clearance:
                return self._distance_refusal(index, w, check, straight=True)
        details = {"check": move.check, "reason": failure}
        return ReplayRefused(index, w, f"the straight path cannot be followed within the joint and "
                             f"speed limits: {failure}", details)

    def _distance_refusal(self, index, w, check: PathCheck, straight: bool = False) -> ReplayRefused:
        clearance = self.setup.controller.clearance
        d = check.min_distance
        gap = (f"would come within {d * 1e3:.1f} mm of" if d >= 0.0 else
               f"would penetrate {-d * 1e3:.1f} mm into")
        where = (f"capsule {check.min_link} {gap} obstacles[{check.min_obstacle}] "
                 f"{check.min_distance_time:.3f} s into the move")
        what = "the straight path" if straight else "the path"
        return ReplayRefused(index, w, f"{what} comes closer than the clearance {clearance:g} m: {where}",
                             {"check": check, "distance": check.min_distance, "clearance": clearance,
                              "link": check.min_link, "obstacle": check.min_obstacle})

    # -- the dense check ------------------------------------------------------------------------
    def _check_path(self, move: PlannedMove) -> None:
        """Sample the move so that no capsule end point travels more than check_resolution
        between samples; record distances and TCP speeds into move.check."""
        model, rc = self.model, self.config
        T = move.duration
        times = list(np.arange(0.0, T, self.dt)) + [T] if T > 0 else [0.0]
        states = [move.sample(t) for t in times]
        segments = [model.capsule_segments(q) for q, _ in states]
        for _ in range(12):  # refine where the capsules travel too far between samples
            new_t, new_s, new_g = [times[0]], [states[0]], [segments[0]]
            refined = False
            for i in range(1, len(times)):
                travel = float(np.max(np.linalg.norm(segments[i] - segments[i - 1], axis=-1))) \
                    if segments[i].size else 0.0
                if travel > rc.check_resolution:
                    tm = 0.5 * (times[i - 1] + times[i])
                    sm = move.sample(tm)
                    new_t.append(tm)
                    new_s.append(sm)
                    new_g.append(model.capsule_segments(sm[0]))
                    refined = True
                new_t.append(times[i])
                new_s.append(states[i])
                new_g.append(segments[i])
            times, states, segments = new_t, new_s, new_g
            if not refined:
                break
        check = move.check
        check.samples = len(times)
        for t, (q, qd), seg in zip(times, states, segments):
            twist = model.tcp_jacobian(q) @ qd
            check.tcp_speed_max = max(check.tcp_speed_max, float(np.linalg.norm(twist[:3])))
            check.tcp_angular_speed_max = max(check.tcp_angular_speed_max, float(np.linalg.norm(twist[3:])))
            if self._query is not None:
                out = self._query.compute(seg)
                dmin = float(out.distance.min())
                if dmin < check.min_distance:
                    link, obstacle = np.unravel_index(int(np.argmin(out.distance)), out.distance.shape)
                    check.min_distance = dmin
                    check.min_distance_time = float(t)
                    check.min_link = self._capsule_links[int(link)]
                    check.min_obstacle = int(obstacle)
        move.states = states  # kept for the joint-limit check

    def _check_limits(self, move: PlannedMove) -> None:
        model = self.model
        cfg = self.setup.controller
        w, index = move.waypoint, move.index
        if move.check.min_distance < cfg.clearance:
            raise self._distance_refusal(index, w, move.check, straight=w.motion == "linear")
        for q, qd in move.states:
            bad = np.flatnonzero((q < model.q_min - 1e-9) | (q > model.q_max + 1e-9))
            if bad.size:
                j = bad[0]
                raise ReplayRefused(index, w, f"joint {model.joint_names[j]} would leave its limits "
                                    f"[{model.q_min[j]:.6g}, {model.q_max[j]:.6g}] rad (reaches {q[j]:.6g})")
            bad = np.flatnonzero(np.abs(qd) > model.qd_max * (1.0 + 1e-9))
            if bad.size:
                j = bad[0]
                raise ReplayRefused(index, w, f"joint {model.joint_names[j]} would exceed its velocity "
                                    f"limit {model.qd_max[j]:.6g} rad/s")
        if move.check.tcp_speed_max > cfg.v_max * (1.0 + 1e-9):
            raise ReplayRefused(index, w, f"the TCP would move at {move.check.tcp_speed_max:.4f} m/s, "
                                f"faster than v_max = {cfg.v_max:g} m/s")
        if move.check.tcp_angular_speed_max > cfg.w_max * (1.0 + 1e-9):
            raise ReplayRefused(index, w, f"the TCP would turn at "
                                f"{math.degrees(move.check.tcp_angular_speed_max):.2f} deg/s, faster than "
                                f"w_max = {math.degrees(cfg.w_max):g} deg/s")
        move.states = []

    # -- execution ------------------------------------------------------------------------------
    def execute(self, program: Program, moves: Sequence[PlannedMove], *, program_file: str | None = None,
                progress: bool = False) -> dict:
        """Play the planned moves on the plant; returns replay.json's dict."""
        setup, rc, model = self.setup, self.config, self.model
        cfg = setup.controller
        plant = Plant(model, setup.plant, setup.obstacles)
        q0 = moves[0].q[0] if moves else setup.start
        plant.reset(q0)
        ratio = setup.plant.rate_hz / cfg.rate_hz
        substeps = int(round(ratio))
        if abs(ratio - substeps) > 1e-9 or substeps < 1:
            raise ConfigError("controller.rate_hz", cfg.rate_hz, f"must divide plant.rate_hz "
                              f"({setup.plant.rate_hz:g} Hz) into a whole number of steps")
        distances = DistanceSchedule(plant, LINK_SPEED_BOUND)
        tol_p, tol_a = rc.position_tolerance, math.radians(rc.orientation_tolerance_deg)
        hold_cycles = int(math.ceil(rc.settle_hold / self.dt - 1e-9))
        settle_cycles = int(math.ceil(rc.settle_max / self.dt))
        stats = _RunStats(model, cfg)
        rows, events = [], []
        zero = np.zeros(self.n)
        for move in moves:
            w = move.waypoint
            if w.zone > 0.0:
                events.append({"t": plant.time, "kind": "zone_ignored", "name": w.name, "zone": w.zone,
                               "reason": "replay stops at every waypoint (fine) to measure it"})
            t0 = plant.time
            K = move.cycles
            streak = 0
            streak_start = None
            reached_at = None
            c = 0
            while True:
                k = min(c, K)
                plant.set_reference(move.q[k], move.qd[k] if k < K else zero, move.qdd[k] if k < K else zero)
                contacts = 0
                for _ in range(substeps):
                    contacts += plant.step().contacts > 0
                c += 1
                now = plant.time
                position, rotation = plant.tcp_pose()
                e_p = float(np.linalg.norm(position - move.target_position))
                e_a = float(np.linalg.norm(pin.log3(move.target_rotation @ rotation.T)))
                stats.cycle(plant, distances.measure(now), contacts)
                if e_p <= tol_p and e_a <= tol_a:
                    if streak == 0:
                        streak_start = now
                    streak += 1
                else:
                    streak = 0
                    streak_start = None
                if c >= K:
                    if streak_start is not None and streak >= hold_cycles and c >= K + 1:
                        reached_at = streak_start
                        break
                    if c >= K + settle_cycles:
                        break
            # the move is complete when its references have arrived and the robot is there
            move_time = None if reached_at is None else max(move.duration, reached_at - t0)
            row = {
                "index": move.index, "name": w.name, "motion": w.motion, "speed": w.speed, "zone": w.zone,
                "t_start": t0, "t_end": plant.time,
                "planned_duration": move.duration,
                "time_to_reach": None if reached_at is None else reached_at - t0,
                "move_time": move_time,
                "time_optimal_bound": move.bound,
                "time_ratio": None if move_time is None or not move.bound else move_time / move.bound,
                "speed_scale": move.speed_scale if w.motion == "joint" else None,
                "linear_speed": move.speed if w.motion == "linear" else None,
                "reached": reached_at is not None,
                "position_error": e_p, "orientation_error_deg": math.degrees(e_a),
                "planned_min_distance": _finite(move.check.min_distance),
                "planned_tcp_speed_max": move.check.tcp_speed_max,
                "planned_path_deviation": move.check.path_deviation if w.motion == "linear" else None,
                "check_samples": move.check.samples,
            }
            rows.append(row)
            if progress:
                print(f"  {w.name}: {w.motion} move, error {e_p * 1e3:.4f} mm / {math.degrees(e_a):.4f} deg")
        planned_min = min((m.check.min_distance for m in moves), default=math.inf)
        report = {
            "replay": REPLAY_FORMAT_VERSION,
            "program": program.name,
            "program_file": program_file,
            "robot": model.name,
            "scenario": setup.scenario,
            "status": "ok" if all(r["reached"] for r in rows) else "not reached",
            "start": [float(v) for v in (moves[0].q[0] if moves else setup.start)],
            "waypoints": rows,
            "duration": plant.time,
            "all_reached": all(r["reached"] for r in rows),
            "max_position_error": max((r["position_error"] for r in rows), default=0.0),
            "max_orientation_error_deg": max((r["orientation_error_deg"] for r in rows), default=0.0),
            "tolerance": {"position": tol_p, "orientation_deg": rc.orientation_tolerance_deg},
            **stats.report(bool(setup.obstacles)),
            "planned_min_obstacle_distance": _finite(planned_min) if setup.obstacles else None,
            "events": events,
        }
        return report

    def run(self, program: Program, *, program_file: str | None = None, progress: bool = False) -> ReplayResult:
        start = time.perf_counter()
        moves = self.plan(program)
        report = self.execute(program, moves, program_file=program_file, progress=progress)
        return ReplayResult(report=report, moves=moves, wall_time=time.perf_counter() - start)


def replay_program(program: Program, setup: ReplaySetup, config: ReplayConfig | None = None, *,
                   program_file: str | None = None, progress: bool = False) -> ReplayResult:
    """Plan, check and play ``program`` (raises :class:`ReplayRefused` before moving if unsafe)."""
    return Replayer(setup, config).run(program, program_file=program_file, progress=progress)


# -- helpers --------------------------------------------------------------------------------
def _ruckig(q0, q1, v_max, a_max, j_max):
    """Time-optimal, jerk-limited, time-synchronised trajectory from rest at q0 to rest at q1."""
    from ruckig import InputParameter, Result, Ruckig, Trajectory

    n = len(q0)
    inp = InputParameter(n)
    inp.current_position = [float(v) for v in q0]
    inp.current_velocity = [0.0] * n
    inp.current_acceleration = [0.0] * n
    inp.target_position = [float(v) for v in q1]
    inp.target_velocity = [0.0] * n
    inp.target_acceleration = [0.0] * n
    inp.max_velocity = [float(v) for v in v_max]
    inp.max_acceleration = [float(v) for v in a_max]
    inp.max_jerk = [float(v) for v in j_max]
    traj = Trajectory(n)
    result = Ruckig(n).calculate(inp, traj)
    if result not in (Result.Working, Result.Finished):
        raise LeadThroughError(f"ruckig could not compute the trajectory ({result})")
    return traj


def _law_at(law, duration: float, t: float) -> tuple[float, float, float]:
    """(s, ds/dt, d2s/dt2) of a linear move's time law (s from 0 to 1) at t [s]."""
    if law is None:
        return 0.0, 0.0, 0.0
    if t >= duration:
        return 1.0, 0.0, 0.0
    p, v, a = law.at_time(t)
    return p[0], v[0], a[0]


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


class _RunStats:
    """Per-cycle truth: TCP speeds, joint limits, obstacle distance, contacts."""

    def __init__(self, model: RobotModel, cfg: ControllerConfig):
        self.model, self.cfg = model, cfg
        self.speed = self.angular = 0.0
        self.min_distance = math.inf
        self.joint_position = self.joint_velocity = self.tcp_speed = self.tcp_angular = 0
        self.clearance = self.collisions = self.cycles = 0

    def cycle(self, plant: Plant, distance: float, contacts: int) -> None:
        m, cfg = self.model, self.cfg
        s = plant._sample
        twist = plant.tcp_twist()
        v, w = float(np.linalg.norm(twist[:3])), float(np.linalg.norm(twist[3:]))
        self.speed, self.angular = max(self.speed, v), max(self.angular, w)
        self.tcp_speed += v > cfg.v_max
        self.tcp_angular += w > cfg.w_max
        q, qd = s.q_true, s.qd_true
        self.joint_position += bool(np.any(q < m.q_min) or np.any(q > m.q_max))
        self.joint_velocity += bool(np.any(np.abs(qd) > m.qd_max))
        if math.isfinite(distance):
            self.min_distance = min(self.min_distance, distance)
            self.clearance += distance < cfg.clearance
        self.collisions += contacts > 0
        self.cycles += 1

    def report(self, has_obstacles: bool) -> dict[str, Any]:
        cfg = self.cfg
        breaches = {"joint_position": self.joint_position, "joint_velocity": self.joint_velocity,
                    "tcp_speed": self.tcp_speed, "tcp_angular_speed": self.tcp_angular,
                    "clearance": self.clearance, "collisions": self.collisions}
        return {
            "cycles": self.cycles,
            "min_obstacle_distance": _finite(self.min_distance) if has_obstacles else None,
            "clearance": cfg.clearance,
            "tcp_speed_max": self.speed, "tcp_speed_limit": cfg.v_max,
            "tcp_angular_speed_max_deg": math.degrees(self.angular),
            "tcp_angular_speed_limit_deg": math.degrees(cfg.w_max),
            "limit_breaches": breaches,
            "breached": any(breaches.values()),
        }


def write_report(report: dict, path: str | Path) -> Path:
    """Write replay.json (NaN/inf become null)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(json_safe(report), indent=2) + "\n")
    return path
