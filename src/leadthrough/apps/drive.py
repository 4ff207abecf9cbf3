"""``leadthrough drive``: lead-through on the scenario's robot, through its driver.

The same control loop as ``run`` (:class:`~leadthrough.loop.ControlLoop`), paced by the robot
(a real driver) or by the wall clock (the simulated robot), for ``duration`` or until Ctrl-C.
Ctrl-C ends the session cleanly: the loop stops, the driver brakes the robot to rest within
its limits and finishes the motion, and everything recorded is written. A second Ctrl-C ends
the braking as fast as the robot allows. A robot-side error (a libfranka exception, EGM
silence) ends the session with a protective-stop event; the outputs are written all the same.

Writes ``log.csv`` (one row per control cycle; on a real robot the TCP columns are the
measured joints through the model and the applied wrench is empty), ``metrics.json`` (the
contract's keys, computed from the measurements; the intended axis of a segment is that of
the *estimated* push, there being no other measure of it) and ``program.toml`` when
``[[store]]`` stored poses.
"""

from __future__ import annotations

import copy
import json
import signal
import threading
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..events import Event
from ..io.files import json_safe
from ..io.output_dir import OutputDirectory
from ..loop import LoopObserver, LoopResult
from ..motion.stage import MotionStatus
from ..scenario.metrics import compute_metrics
from ..scenario.robot_setup import RobotSession, robot_session
from ..scenario.runlog import RunLog
from ..scenario.runner import STATE_NAMES, STATUS_NAMES, RunWatchers
from ..scenario.schema import Scenario
from .interrupts import deferred_interrupt
from .run import DERIVED_FILES

DRIVE_FILES = ("metrics.json", "log.csv", "program.toml")


@dataclass
class DriveResult:
    """What a drive session did: metrics (metrics.json), the log, events, the loop's result,
    the files written and the exit code (0 clean, including Ctrl-C; 1 robot-side failure)."""

    metrics: dict
    log: RunLog
    events: list[Event]
    loop: LoopResult
    session: RobotSession
    files: list[Path] = field(default_factory=list)
    removed: list[str] = field(default_factory=list)  # stale files of an earlier command
    interrupted: bool = False

    @property
    def exit_code(self) -> int:
        return 1 if self.loop.status == "robot_error" else 0


class _Interrupt:
    """Ctrl-C asks the loop to stop (the robot brakes to rest); a second one interrupts."""

    def __init__(self):
        self.requested = False
        self._previous = None

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def _handle(self, signum, frame):
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True

    def __exit__(self, *exc):
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
        return False


def open_drive_directory(out: str | Path) -> OutputDirectory:
    """The session's output directory, checked before the robot moves: writable, and holding
    no file a session writes that leadthrough did not write there."""
    directory = OutputDirectory.open(out, flag="--out", command="drive")
    directory.refuse_unowned(DRIVE_FILES + DERIVED_FILES)
    return directory


def run_drive(scenario: Scenario, out: Path | OutputDirectory, *, hand=None, progress: bool = False, observers=(),
              session: RobotSession | None = None) -> DriveResult:
    """Drive ``scenario``'s robot and write the outputs to ``out`` (a path is opened with
    :func:`open_drive_directory`). ``hand``: the operator's enabling device and orientation
    flag (default: the scenario's ``[[operator]]`` entries)."""
    directory = out if isinstance(out, OutputDirectory) else open_drive_directory(out)
    session = session or robot_session(scenario, hand=hand, progress=progress)
    _warm_up(session)
    w = RunWatchers.of(scenario, session.model, progress=progress, observers=observers)
    cycles, log, store, event_log = w.cycles, w.log, w.store, w.event_log
    loop = session.loop(w.watchers, real_time=True)
    with _Interrupt() as interrupt:
        result = loop.run(cycles, should_stop=lambda: interrupt.requested)
    interrupted = interrupt.requested or result.status == "interrupted"
    if interrupted and result.status == "ok":
        result.status = "interrupted"
    events = event_log.events
    metrics = drive_metrics(scenario, session, log, result, [e.as_dict() for e in events],
                            waypoints=len(store.recorder.waypoints) if store is not None else 0)
    drive = DriveResult(metrics, log, events, result, session, interrupted=interrupted)
    drive.files, drive.removed = write_drive(drive, directory,
                                             store.recorder.program() if store is not None else None)
    return drive


def _warm_up(session: RobotSession) -> None:
    """One reset and step of the controller before the robot starts: its first real cycles
    then take their usual time (a real robot's clock is already running by then)."""
    from ..controller.command import Measurement

    model, controller = session.model, session.controller
    lo = np.where(np.isfinite(model.q_min), model.q_min, -1.0)
    hi = np.where(np.isfinite(model.q_max), model.q_max, 1.0)
    q = 0.5 * (lo + hi)
    controller.reset(q)
    m = Measurement.zeros(model.n)
    m.q[:] = q
    m.t = controller.dt
    controller.step(m)
    controller.pop_events()


def drive_metrics(scenario: Scenario, session: RobotSession, log: RunLog, result: LoopResult, events: list[dict],
                  waypoints: int = 0) -> dict:
    """metrics.json of a drive session, from the measurements (real robot) or the truth (sim)."""
    model, robot = session.model, session.robot
    real = scenario.robot.real
    measured = log
    if real:  # no applied wrench is known: a segment's intended axis is that of the estimated push
        measured = copy.copy(log)
        measured.wrench_applied = log.wrench_estimate
    metrics = compute_metrics(
        scenario, measured, robot_label=model.name, q_min=model.q_min, q_max=model.q_max, qd_max=model.qd_max,
        qp_failure_codes={int(MotionStatus.RELAXED), int(MotionStatus.BRAKING)}, status=result.status,
        events=events,
        extra={"driver": scenario.robot.driver,
               "friction": scenario.friction,
               "identified_parameters": None if session.parameters_from is None else str(session.parameters_from),
               "protective_stops": sum(1 for e in events if e.get("outcome") == "protective_stop"),
               "model_min_obstacle_distance": _finite_min(log.model_distance[:log.count])
               if scenario.obstacles else None,
               "waypoints_stored": waypoints,
               "robot_period_s": getattr(robot, "robot_period", robot.period),
               "control_period_s": robot.period,
               "missed_deadlines": int(result.missed_cycles),
               "late_cycles": int(result.late_cycles),
               "wall_time_s": result.wall_time,
               "error": result.error})
    if real:
        metrics["wrench_error_rms"] = {"force": None, "moment": None}
        metrics["intended_axis_from"] = "estimated wrench"
    return metrics


def write_drive(drive: DriveResult, directory: OutputDirectory, program=None) -> tuple[list[Path], list[str]]:
    """Stage metrics.json, log.csv and program.toml (when poses were stored), then put them in
    place at once; the files an earlier command wrote there that this session did not rewrite
    (another session's program.toml, a program.mod exported from it) are removed. Returns
    (written paths, removed names)."""
    try:
        with deferred_interrupt():  # the robot is at rest: a Ctrl-C now must not lose the session
            directory.stage_text("metrics.json", json.dumps(json_safe(drive.metrics), indent=2) + "\n")
            drive.log.write_csv(directory.stage("log.csv"), STATUS_NAMES, STATE_NAMES)
            if program is not None:
                program.save(directory.stage("program.toml"))
            return directory.commit()
    finally:
        directory.discard()


def _finite_min(values: np.ndarray) -> float | None:
    finite = values[np.isfinite(values)]
    return float(finite.min()) if finite.size else None
