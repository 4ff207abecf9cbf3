"""Check a planned move before anything moves: densely sampled distances, joint and speed limits.

Every move's path is sampled densely (no capsule end point travels more than
``check_resolution`` between two samples), and at every sample the controller's link geometry
(``safety.link_geometry``: its capsules or its convex bodies, the distances the controller's
rows keep at the clearance) is measured against the obstacles (coal, through
:class:`~leadthrough.motion.distances.DistanceQuery`), the joints against their limits and
the TCP against its speed limits. The first violation raises :class:`ReplayRefused` naming
the waypoint.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import pinocchio as pin

from ...motion.distances import DistanceQuery
from ..program import Waypoint
from .setup import ReplayConfig, ReplayRefused, ReplaySetup

MAX_REFINEMENTS = 12  # halvings of the sampling interval where capsules travel too far


@dataclass
class PathCheck:
    """What the dense check of one move found (the controller's link geometry, planned references)."""

    samples: int = 0
    min_distance: float = math.inf  # [m] link surface (capsule or convex body) to obstacle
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
    time_law_scale: float = 1.0  # linear moves: acceleration scale of the time law (1: as planned)
    check: PathCheck = field(default_factory=PathCheck)
    states: list = field(default_factory=list, repr=False)  # the checked samples (q, qd)

    @property
    def cycles(self) -> int:
        return self.q.shape[0] - 1


class PathChecker:
    """The dense check of :class:`PlannedMove` paths for one setup."""

    def __init__(self, setup: ReplaySetup, config: ReplayConfig):
        self.setup = setup
        self.config = config
        self.model = setup.model
        self.dt = setup.controller.dt
        # the geometry the controller keeps at the clearance: a convex-geometry controller guides
        # the arm closer than its capsules, and a capsule check refused every move from there
        self.geometry = setup.controller.safety.geometry
        self._query = (DistanceQuery(self.model, setup.obstacles, witnesses=False, geometry=self.geometry)
                       if setup.obstacles else None)
        self._data = self.model.new_data() if self.geometry == "convex" else None

    def sample_path(self, move: PlannedMove) -> None:
        """Sample the move so that no capsule end point travels more than check_resolution
        between samples; record distances and TCP speeds into move.check."""
        model, rc = self.model, self.config
        T = move.duration
        times = list(np.arange(0.0, T, self.dt)) + [T] if T > 0 else [0.0]
        states = [move.sample(t) for t in times]
        segments = [model.capsule_segments(q) for q, _ in states]
        for _ in range(MAX_REFINEMENTS):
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
                out = self._distances(q, seg)
                dmin = float(out.distance.min())
                if dmin < check.min_distance:
                    link, obstacle = np.unravel_index(int(np.argmin(out.distance)), out.distance.shape)
                    check.min_distance = dmin
                    check.min_distance_time = float(t)
                    check.min_link = self._query.body_link[int(link)]
                    check.min_obstacle = int(obstacle)
        move.states = states  # kept for the joint-limit check

    def _distances(self, q: np.ndarray, segments: np.ndarray):
        if self._data is None:
            return self._query.compute(segments)
        pin.forwardKinematics(self.model.pin_model, self._data, self.model.configuration(q))
        return self._query.compute_from_kinematics(self._data)

    def check_limits(self, move: PlannedMove) -> None:
        """Refuse the move if its samples break the clearance, a joint or a TCP speed limit."""
        model = self.model
        cfg = self.setup.controller
        clearance, v_max, w_max = cfg.safety.clearance, cfg.motion.v_max, cfg.motion.w_max
        w, index = move.waypoint, move.index
        if move.check.min_distance < clearance:
            raise self.distance_refusal(index, w, move.check, straight=w.motion == "linear")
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
        if move.check.tcp_speed_max > v_max * (1.0 + 1e-9):
            raise ReplayRefused(index, w, f"the TCP would move at {move.check.tcp_speed_max:.4f} m/s, "
                                f"faster than v_max = {v_max:g} m/s")
        if move.check.tcp_angular_speed_max > w_max * (1.0 + 1e-9):
            raise ReplayRefused(index, w, f"the TCP would turn at "
                                f"{math.degrees(move.check.tcp_angular_speed_max):.2f} deg/s, faster than "
                                f"w_max = {math.degrees(w_max):g} deg/s")
        move.states = []

    def distance_refusal(self, index, w, check: PathCheck, straight: bool = False) -> ReplayRefused:
        clearance = self.setup.controller.safety.clearance
        d = check.min_distance
        gap = (f"would come within {d * 1e3:.1f} mm of" if d >= 0.0 else
               f"would penetrate {-d * 1e3:.1f} mm into")
        body = "capsule" if self.geometry == "capsules" else "convex body of"
        where = (f"{body} {check.min_link} {gap} obstacles[{check.min_obstacle}] "
                 f"{check.min_distance_time:.3f} s into the move")
        what = "the straight path" if straight else "the path"
        return ReplayRefused(index, w, f"{what} comes closer than the clearance {clearance:g} m: {where}",
                             {"check": check, "distance": check.min_distance, "clearance": clearance,
                              "link": check.min_link, "obstacle": check.min_obstacle})
