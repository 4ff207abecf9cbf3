"""Execute planned moves through the control loop, with the same supervisor as guiding.

:class:`TrajectoryPlayer` stands where the lead-through controller stands in the
:class:`~leadthrough.loop.ControlLoop`: every cycle the :class:`~leadthrough.controller.Supervisor`
checks the sample (hold, brake, protective stop, exactly as when guiding), and the player
hands out the next planned reference. At each waypoint it waits until the measured TCP is
within the tolerances for ``settle_hold`` (or ``settle_max`` has passed). Should the
supervisor brake or stop, the player abandons the program and brakes every joint to rest
within its acceleration limit.

:class:`ReplayStats` watches the loop and measures what the robot did (per waypoint the
reached pose error and the times; over the run the smallest robot–obstacle distance of the
plant's geometry, the largest TCP speeds and every limit breach).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
import pinocchio as pin

from ...controller.command import Command, Measurement, Status, overall_status
from ...controller.supervisor import Outcome, Supervisor, SupervisorConfig
from ...events import Event
from ...loop.observer import LoopObserver
from ...motion.braking_qp import brake_reference
from ...motion.distances import DistanceQuery
from ...motion.stage import MotionStatus
from ...robot.model import RobotModel
from .check import PlannedMove
from .setup import ReplayConfig

_perf = time.perf_counter


@dataclass
class MoveRecord:
    """How one planned move went: start and end times [s] (measurement time), when the
    measured TCP was first within the tolerances for good (None: never)."""

    index: int
    t_start: float
    t_end: float | None = None
    reached_at: float | None = None


class TrajectoryPlayer:
    """Plays ``moves`` (planned at the period dt [s]) for ``model`` in the control loop."""

    def __init__(self, model: RobotModel, moves: Sequence[PlannedMove], dt: float, config: ReplayConfig,
                 supervisor: SupervisorConfig | None = None):
        self.model = model
        self.moves = list(moves)
        self.dt = dt
        self.config = config
        self.n = n = model.n
        self.supervisor = Supervisor(model, dt, supervisor or SupervisorConfig())
        self.command = Command(q_ref=np.zeros(n), qd_ref=np.zeros(n), u=np.zeros(n))
        self._tol_p = config.position_tolerance
        self._tol_a = math.radians(config.orientation_tolerance_deg)
        self._hold_cycles = int(math.ceil(config.settle_hold / dt - 1e-9))
        self._settle_cycles = int(math.ceil(config.settle_max / dt))
        self._u_lo, self._u_hi = -np.asarray(model.qdd_max), np.asarray(model.qdd_max)
        self.records: list[MoveRecord] = []
        self.stop_cause: str | None = None
        self.done = False
        self.move_index = 0
        self.cycle = 0

    # -- the controller interface of the loop -------------------------------------------------
    def reset(self, q: np.ndarray, qd: np.ndarray | None = None, t: float = 0.0) -> None:
        cmd = self.command
        cmd.q_ref[:] = q
        cmd.qd_ref[:] = 0.0
        cmd.u[:] = 0.0
        self.supervisor.reset(q)
        self.supervisor.pop_events()
        self.records, self.stop_cause, self.done = [], None, not self.moves
        self.move_index, self._c, self._streak, self._streak_start = 0, 0, 0, None
        self.cycle = 0

    def account_compute_time(self, t: float, seconds: float) -> None:
        self.supervisor.check_cycle(t, seconds)

    def pop_events(self) -> list[Event]:
        return self.supervisor.pop_events()

    def step(self, m: Measurement) -> Command:
        start = _perf()
        sup, cmd = self.supervisor, self.command
        outcome = sup.check_measurement(m)
        if outcome >= Outcome.BRAKE and self.stop_cause is None:
            self.stop_cause = sup.stop_cause or "missed_samples"
            self._close_move(m.t)
        if self.stop_cause is not None:
            self._brake()
        else:
            if sup.sample_ok:
                self._follow(m)
            self._next_reference(m.t)
        cmd.safety = outcome
        cmd.protective_stop = sup.stopped
        cmd.motion_status = MotionStatus.BRAKING if self.stop_cause else MotionStatus.OPTIMAL
        cmd.status = overall_status(cmd.motion_status, outcome, sup.stopped)
        cmd.at_rest = not cmd.qd_ref.any()
        self.cycle += 1
        cmd.cycle_time = _perf() - start
        return cmd

    # -- internals ----------------------------------------------------------------------------
    def _follow(self, m: Measurement) -> None:
        """The measured TCP against the current move's target, once its first command ran."""
        if self.done or self._c == 0:
            return
        move = self.moves[self.move_index]
        pose = self.model.tcp_pose(m.q)
        e_p = float(np.linalg.norm(pose.position - move.target_position))
        e_a = float(np.linalg.norm(pin.log3(move.target_rotation @ pose.rotation.T)))
        if e_p <= self._tol_p and e_a <= self._tol_a:
            if self._streak == 0:
                self._streak_start = m.t
            self._streak += 1
        else:
            self._streak, self._streak_start = 0, None
        K = move.cycles
        if self._c >= K:
            record = self.records[-1]
            if self._streak_start is not None and self._streak >= self._hold_cycles and self._c >= K + 1:
                record.reached_at = self._streak_start
                self._advance(m.t)
            elif self._c >= K + self._settle_cycles:
                self._advance(m.t)

    def _advance(self, t: float) -> None:
        self._close_move(t)
        self.move_index += 1
        self._c, self._streak, self._streak_start = 0, 0, None
        if self.move_index >= len(self.moves):
            self.done = True

    def _close_move(self, t: float) -> None:
        if self.records and self.records[-1].t_end is None:
            self.records[-1].t_end = t

    def _next_reference(self, t: float) -> None:
        cmd = self.command
        if self.done:  # hold the last target at rest
            cmd.qd_ref[:] = 0.0
            cmd.u[:] = 0.0
            return
        move = self.moves[self.move_index]
        if self._c == 0:
            self.records.append(MoveRecord(move.index, t))
        K = move.cycles
        k = min(self._c, K)
        dt = self.dt
        if k < K:  # the end of this step by eqs. (28), (29), from the planned start of the step
            np.copyto(cmd.u, move.qdd[k])
            np.multiply(move.qdd[k], dt, out=cmd.qd_ref)
            cmd.qd_ref += move.qd[k]
            np.multiply(move.qdd[k], 0.5 * dt * dt, out=cmd.q_ref)
            cmd.q_ref += dt * move.qd[k]
            cmd.q_ref += move.q[k]
        else:
            cmd.q_ref[:] = move.q[K]
            cmd.qd_ref[:] = 0.0
            cmd.u[:] = 0.0
        self._c += 1

    def _brake(self) -> None:
        """Every joint to rest within its acceleration limit, then hold."""
        cmd = self.command
        if brake_reference(cmd.q_ref, cmd.qd_ref, cmd.u, self.dt, self._u_lo, self._u_hi):
            self.done = True


class ReplayStats(LoopObserver):
    """Per-cycle truth of the replay: TCP speeds, joint limits, obstacle distance, contacts,
    and each move's pose error when it ended."""

    def __init__(self, model: RobotModel, player: TrajectoryPlayer, v_max: float, w_max: float,
                 clearance: float, obstacles=(), *, geometry: str):
        self.model, self.player = model, player
        # the controller's own link geometry (``geometry``: its SafetyConfig.geometry) at the
        # true joints, beside the plant's meshes
        self._query = DistanceQuery(model, obstacles, witnesses=False, geometry=geometry) if obstacles else None
        self.model_min_distance = math.inf
        self.v_max, self.w_max, self.clearance = v_max, w_max, clearance
        self.speed = self.angular = 0.0
        self.min_distance = math.inf
        self.joint_position = self.joint_velocity = self.tcp_speed = self.tcp_angular = 0
        self.clearance_breaches = self.collisions = self.cycles = 0
        self.errors: dict[int, tuple[float, float]] = {}  # move -> (position [m], angle [rad])
        self._move = 0
        self.duration = 0.0

    def on_cycle(self, loop, record) -> None:
        truth, m = record.truth, self.model
        player = self.player
        moves = player.moves
        while self._move < min(player.move_index, len(moves)):  # moves that ended at this sample
            self.errors[self._move] = _pose_error(truth, moves[self._move])
            self._move += 1
        if player.stop_cause is not None and self._move < len(moves) and self._move not in self.errors:
            self.errors[self._move] = _pose_error(truth, moves[self._move])
        twist = truth.tcp_twist
        v, w = float(np.linalg.norm(twist[:3])), float(np.linalg.norm(twist[3:]))
        self.speed, self.angular = max(self.speed, v), max(self.angular, w)
        self.tcp_speed += v > self.v_max
        self.tcp_angular += w > self.w_max
        q, qd = truth.q, truth.qd
        self.joint_position += bool(np.any(q < m.q_min) or np.any(q > m.q_max))
        self.joint_velocity += bool(np.any(np.abs(qd) > m.qd_max))
        if self._query is not None:
            self.model_min_distance = min(self.model_min_distance,
                                          float(self._query.compute_at(q).distance.min()))
        distance = truth.min_distance
        if math.isfinite(distance):
            self.min_distance = min(self.min_distance, distance)
            self.clearance_breaches += distance < self.clearance
        self.collisions += truth.contacts > 0
        self.cycles += 1
        self.duration = record.t

    def report(self, has_obstacles: bool) -> dict[str, Any]:
        breaches = {"joint_position": self.joint_position, "joint_velocity": self.joint_velocity,
                    "tcp_speed": self.tcp_speed, "tcp_angular_speed": self.tcp_angular,
                    "clearance": self.clearance_breaches, "collisions": self.collisions}
        return {
            "cycles": self.cycles,
            "min_obstacle_distance": finite(self.min_distance) if has_obstacles else None,
            "model_min_obstacle_distance": finite(self.model_min_distance) if has_obstacles else None,
            "clearance": self.clearance,
            "tcp_speed_max": self.speed, "tcp_speed_limit": self.v_max,
            "tcp_angular_speed_max_deg": math.degrees(self.angular),
            "tcp_angular_speed_limit_deg": math.degrees(self.w_max),
            "limit_breaches": breaches,
            "breached": any(breaches.values()),
        }


def _pose_error(truth, move: PlannedMove) -> tuple[float, float]:
    e_p = float(np.linalg.norm(truth.tcp_position - move.target_position))
    e_a = float(np.linalg.norm(pin.log3(move.target_rotation @ truth.tcp_rotation.T)))
    return e_p, e_a


def finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None
