"""Replay a taught program on the simulated robot, safely (``docs/programs.md``, "Replay").

Three stages:

1. **Plan** every move (:mod:`.plan`): ruckig joint moves and straight linear moves tracked by
   the controller's motion stage.
2. **Check** the whole program before anything moves (:mod:`.check`): distances, joint and
   speed limits, the straightness of linear moves. The first violation raises
   :class:`ReplayRefused` naming the waypoint; nothing has moved.
3. **Execute** through the control loop (:mod:`.execute`) on the MuJoCo plant (its own truth:
   inertia errors, friction, servo), with the same supervisor as guiding, waiting at each
   waypoint until the TCP is within the tolerances, and measure what the robot did.

Zones (blend radii) are exported, but replay treats every waypoint as a stop point (``fine``):
it stops at each waypoint to measure how well it was reached (an event says so).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from ...io.files import write_json
from ...events import Event, EventKind
from ...loop import ControlLoop, SimulatedClock
from ...loop.observer import LoopObserver
from ...sim.sim_robot import SimRobot
from ..program import Program
from .check import PathCheck, PlannedMove
from .execute import ReplayStats, TrajectoryPlayer, finite
from .plan import Planner
from .setup import ReplayConfig, ReplayRefused, ReplaySetup

REPLAY_FORMAT_VERSION = 1

__all__ = ["PathCheck", "PlannedMove", "ReplayConfig", "ReplayRefused", "ReplayResult", "ReplaySetup",
           "Replayer", "replay_program", "write_report"]


@dataclass
class ReplayResult:
    """``report`` is what replay.json holds; ``moves`` the planned moves."""

    report: dict
    moves: list[PlannedMove]
    wall_time: float


class Replayer:
    """Plans, checks and executes programs for one :class:`ReplaySetup`.

    ``plan(program)`` -> moves (raises :class:`ReplayRefused` if the check fails);
    ``execute(program, moves)`` -> replay.json's dict; ``run(program)`` does both.
    """

    def __init__(self, setup: ReplaySetup, config: ReplayConfig | None = None):
        self.setup = setup
        self.config = config or ReplayConfig()
        self.model = setup.model
        self.dt = setup.controller.dt
        self.planner = Planner(setup, self.config)

    def validate(self, program: Program) -> None:
        self.planner.validate(program)

    def plan(self, program: Program, start: np.ndarray | None = None) -> list[PlannedMove]:
        """Plan and check every move from ``start`` (default: the setup's start pose)."""
        return self.planner.plan(program, start)

    def execute(self, program: Program, moves: Sequence[PlannedMove], *, program_file: str | None = None,
                progress: bool = False, robot: SimRobot | None = None, clock=None, observers=()) -> dict:
        """Play the planned moves on the simulated robot through the control loop; returns
        replay.json's dict. ``robot``: play on this simulated robot (started at the moves'
        start pose) instead of a new one with the setup's plant; ``clock``: the loop's clock
        (default: simulated, as fast as it goes); ``observers`` watch the loop too (the
        pendant)."""
        setup, rc, model = self.setup, self.config, self.model
        cfg = setup.controller
        q0 = moves[0].q[0] if moves else setup.start
        if robot is None:
            robot = SimRobot(model, setup.plant, rate_hz=cfg.rate_hz, obstacles=setup.obstacles, q0=q0)
        else:
            robot.q0 = np.array(q0, dtype=float)
        player = TrajectoryPlayer(model, moves, self.dt, rc, cfg.supervisor)
        stats = ReplayStats(model, player, cfg.motion.v_max, cfg.motion.w_max, cfg.safety.clearance,
                            setup.obstacles, geometry=cfg.safety.geometry)
        budget = sum(m.cycles + 2 + int(math.ceil(rc.settle_max / self.dt)) for m in moves) + 1
        watchers = [stats] + ([_ProgressBar(budget, program.name)] if progress else []) + list(observers)
        loop = ControlLoop(robot, player, clock or SimulatedClock(), watchers)
        result = loop.run(budget, should_stop=lambda: player.done)
        events = [Event.of(record.t_start, EventKind.ZONE_IGNORED, name=w.name, zone=w.zone,
                           reason="replay stops at every waypoint (fine) to measure it")
                  for record in player.records if (w := moves[record.index].waypoint).zone > 0.0]
        rows = []
        for i, record in enumerate(player.records):
            move = moves[i]
            w = move.waypoint
            e_p, e_a = stats.errors.get(i, (math.nan, math.nan))
            reached_at = record.reached_at
            move_time = None if reached_at is None else max(move.duration, reached_at - record.t_start)
            rows.append({
                "index": move.index, "name": w.name, "motion": w.motion, "speed": w.speed, "zone": w.zone,
                "t_start": record.t_start, "t_end": record.t_end,
                "planned_duration": move.duration,
                "time_to_reach": None if reached_at is None else reached_at - record.t_start,
                "move_time": move_time,
                "time_optimal_bound": move.bound,
                "time_ratio": None if move_time is None or not move.bound else move_time / move.bound,
                "speed_scale": move.speed_scale if w.motion == "joint" else None,
                "linear_speed": move.speed if w.motion == "linear" else None,
                "time_law_scale": move.time_law_scale if w.motion == "linear" else None,
                "reached": reached_at is not None,
                "position_error": e_p, "orientation_error_deg": math.degrees(e_a),
                "planned_min_distance": finite(move.check.min_distance),
                "planned_tcp_speed_max": move.check.tcp_speed_max,
                "planned_path_deviation": move.check.path_deviation if w.motion == "linear" else None,
                "check_samples": move.check.samples,
            })
        all_reached = len(rows) == len(moves) and all(r["reached"] for r in rows)
        if player.stop_cause is not None:
            status = f"stopped ({player.stop_cause})"
        elif result.status != "ok":
            status = result.status
        else:
            status = "ok" if all_reached else "not reached"
        planned_min = min((m.check.min_distance for m in moves), default=math.inf)
        events += player.pop_events()
        return {
            "replay": REPLAY_FORMAT_VERSION,
            "program": program.name,
            "program_file": program_file,
            "robot": model.name,
            "scenario": setup.scenario,
            "status": status,
            "start": [float(v) for v in q0],
            "waypoints": rows,
            "duration": stats.duration,
            "all_reached": all_reached,
            "max_position_error": max((r["position_error"] for r in rows), default=0.0),
            "max_orientation_error_deg": max((r["orientation_error_deg"] for r in rows), default=0.0),
            "tolerance": {"position": rc.position_tolerance, "orientation_deg": rc.orientation_tolerance_deg},
            **stats.report(bool(setup.obstacles)),
            "planned_min_obstacle_distance": finite(planned_min) if setup.obstacles else None,
            "events": [e.as_dict() for e in sorted(events, key=lambda e: e.t)],
        }

    def run(self, program: Program, *, program_file: str | None = None, progress: bool = False) -> ReplayResult:
        start = time.perf_counter()
        moves = self.plan(program)
        report = self.execute(program, moves, program_file=program_file, progress=progress)
        return ReplayResult(report=report, moves=moves, wall_time=time.perf_counter() - start)


class _ProgressBar(LoopObserver):
    """A progress bar (stderr) over the replay's cycle budget (it usually ends earlier)."""

    def __init__(self, cycles: int, name: str):
        from tqdm import tqdm

        self.bar = tqdm(total=cycles, desc=f"replay {name}", unit="cycle", leave=False, mininterval=0.25)

    def on_cycle(self, loop, record) -> None:
        if record.k % 50 == 0:
            self.bar.update(min(50, self.bar.total - self.bar.n))

    def on_stop(self, loop, result) -> None:
        self.bar.close()


def replay_program(program: Program, setup: ReplaySetup, config: ReplayConfig | None = None, *,
                   program_file: str | None = None, progress: bool = False) -> ReplayResult:
    """Plan, check and play ``program`` (raises :class:`ReplayRefused` before moving if unsafe)."""
    return Replayer(setup, config).run(program, program_file=program_file, progress=progress)


def write_report(report: dict, path: str | Path) -> Path:
    """Write replay.json atomically (NaN/inf become null)."""
    return write_json(path, report)
