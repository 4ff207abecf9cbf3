"""Randomized safety campaign: many random scenarios on many robots, counted against the goals.

Run ``i`` of ``--runs N --seed S`` uses seed ``S + i``: the robot ``robots[(S + i) %
len(robots)]`` and the scenario drawn from that seed (:mod:`.draw`), so any run can be re-run
alone (``--runs 1 --seed S+i --robot ROBOT``; a failing run's scenario file is also written).
The runs execute on a local process pool or as Ray tasks (:mod:`.backends`) and stream into
the output directory as they finish (:mod:`.store`); an interrupted campaign continues with
``--resume DIR`` without running a finished seed again. See docs/campaign.md.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from ... import _checks
from ...errors import ConfigError
from ..interrupts import deferred_interrupt
from .backends import WorkersLost, make_backend, ray_module, usable_cpus
from .draw import CLEARANCE, default_robots, random_scenario, robot_for, robot_spec
from .runs import COUNTS, DISTANCE_TOLERANCE, FAILURE_KEYS, SPEED_TOLERANCE, failed, run_one
from .store import REPORT, RunStore, make_header

__all__ = ["CampaignStopped", "failed", "random_scenario", "run_campaign", "run_one", "totals_of",
           "default_robots", "ray_module", "COUNTS", "FAILURE_KEYS"]

MAX_RUNS = 10_000_000
MAX_SEED = 2**32 - 1
REPORT_INTERVAL = 30.0  # [s] campaign.json is rewritten at least this often while runs finish
GOALS = {"contacts": 0, "below_clearance": 0, "speed_breaches": 0, "joint_breaches": 0, "off_axis_cycles": 0,
         "crashes": 0, "failed_status": 0}
DEFINITIONS = {
    "contacts": "control cycles with a simulated robot-obstacle contact",
    "below_clearance": f"control cycles with a simulated robot-obstacle distance below clearance - "
                       f"{DISTANCE_TOLERANCE * 1e3:g} mm",
    "speed_breaches": f"control cycles with a TCP speed above {SPEED_TOLERANCE} x its limit",
    "joint_breaches": "control cycles with a joint outside its position or velocity limit",
    "off_axis_cycles": "control cycles in an axis state with the tool more than 0.1 mm or 0.05 deg off its "
                       "axis (metrics.json off_axis_cycles)",
    "qp_fallbacks": "cycles with a relaxed or braking motion QP",
    "protective_stops": "protective stops raised by the supervisor (faults, collisions)",
    "crashes": "runs that raised an exception (its traceback is in the run's record)",
    "failed_status": "runs that ended with a failed status (an unstable simulation: robot_error)",
    "rejected": "drawn scenarios whose start the start-pose checks refused (not runs; not failures)",
}


class CampaignStopped(Exception):
    """The campaign stopped before every run finished (``reason``: "interrupted" or
    "workers_lost"); ``report`` is what campaign.json now holds."""

    def __init__(self, reason: str, report: dict, message: str):
        super().__init__(message)
        self.reason = reason
        self.report = report


def totals_of(records: list[dict]) -> dict:
    ran = [r for r in records if r.get("crash") is None and r.get("rejected") is None]
    totals = {key: int(sum(r.get(key) or 0 for r in ran)) for key in COUNTS}
    totals["crashes"] = sum(1 for r in records if r.get("crash") is not None)
    totals["failed_status"] = sum(1 for r in ran if r.get("status", "ok") != "ok")
    totals["rejected"] = sum(1 for r in records if r.get("rejected") is not None)
    totals["runs"] = len(records)
    totals["runs_failing"] = sum(1 for r in records if failed(r))
    return totals


def check_parameters(runs, seed, robots) -> tuple[int, int, list[str]]:
    runs = _checks.integer("--runs", runs, 1, MAX_RUNS)
    seed = _checks.integer("--seed", seed, 0, MAX_SEED)
    if not robots:
        robots = default_robots()
    specs = []
    for text in robots:
        spec = robot_spec(str(text))
        if spec in specs:
            raise ConfigError("--robot", text, "is given twice")
        try:
            from ...controller.controller import check_lead_through_arm
            from ...sim.mujoco_model import build_mujoco
            from .draw import model_for

            model = model_for(spec)
            build_mujoco(model, 1e-3)      # a robot the simulator or the controller refuses fails
            check_lead_through_arm(model)  # here, not in every run
        except OSError as exc:
            raise ConfigError("--robot", text, f"cannot be read: {exc.strerror or exc}") from None
        specs.append(spec)
    return runs, seed, specs


def build_report(store: RunStore, status: str, sessions: list[dict]) -> dict:
    header = store.header
    robots = header["robots"]
    results = [store.results[s] for s in sorted(store.results)]
    by_robot = {r: [] for r in robots}
    for record in results:
        by_robot.setdefault(robot_for(record["seed"], robots), []).append(record)
    failing = [r["seed"] for r in results if failed(r)]
    wall = sum(s["wall_time_s"] for s in sessions)
    return {"format": "leadthrough-campaign", "version": 2, "status": status,
            "runs": header["runs"], "seed": header["seed"], "robots": robots,
            "runs_done": len(results), "runs_pending": header["runs"] - len(results),
            "backend": sessions[-1]["backend"] if sessions else None,
            "processes": sessions[-1]["cores"] if sessions else None,
            "wall_time_s": wall, "sessions": sessions,
            "totals": totals_of(results),
            "per_robot": {robot: totals_of(records) for robot, records in by_robot.items()},
            "runs_failing": len(failing), "failing_seeds": failing,
            "rerun": "leadthrough campaign --runs 1 --seed SEED --robot ROBOT --out DIR, or leadthrough run "
                     "failing/campaign-SEED.toml --out DIR",
            "resume": f"leadthrough campaign --resume {store.directory}",
            "clearance": CLEARANCE, "goals": GOALS, "definitions": DEFINITIONS,
            "results": results}


def _previous_sessions(directory: Path) -> list[dict]:
    try:
        report = json.loads((directory / REPORT).read_text())
        sessions = report.get("sessions")
        return [s for s in sessions if isinstance(s, dict)] if isinstance(sessions, list) else []
    except (OSError, ValueError, AttributeError):
        return []


def run_campaign(runs: int | None = None, seed: int | None = None, out: Path | str = "out/campaign",
                 processes: int | None = None, progress: bool = True, *, backend: str = "local",
                 address: str | None = None, robots: list[str] | None = None,
                 resume: Path | str | None = None, on_record=None) -> dict:
    """Run (or, with ``resume``, continue) a campaign; returns the report of a complete one
    (also in ``DIR/campaign.json``). Ctrl-C or lost workers raise :class:`CampaignStopped`
    after campaign.json is written with every finished run. ``on_record(record)`` is called
    for each run as it finishes (tests)."""
    if processes is not None:
        processes = _checks.integer("--processes", processes, 1, 4096)
    if resume is not None:
        resumed = RunStore.resume(resume)
        header = resumed.header
        for flag, given, kept in (("--runs", runs, header["runs"]), ("--seed", seed, header["seed"])):
            if given is not None and given != kept:
                raise ConfigError(flag, given, f"differs from the resumed campaign's {kept} (leave it out)")
        if robots and [robot_spec(r) for r in robots] != header["robots"]:
            raise ConfigError("--robot", list(robots), f"differs from the resumed campaign's {header['robots']} "
                              "(leave it out)")
        runs, seed, specs = header["runs"], header["seed"], header["robots"]
    else:
        runs, seed, specs = check_parameters(100 if runs is None else runs, 0 if seed is None else seed, robots)
    executor = make_backend(backend, processes=processes, address=address, log_path=None)
    if backend == "ray":
        ray_module()  # installed? (before anything is written)
    existed = Path(out).exists()
    store = resumed if resume is not None else RunStore.create(out, make_header(runs, seed, specs))
    executor.log_path = str(store.directory / ("workers.log" if backend == "local" else "ray.log"))
    sessions = _previous_sessions(store.directory) if resume is not None else []
    pending = [s for s in range(seed, seed + runs) if s not in store.results]
    done_before = len(store.results)
    started = time.perf_counter()
    session = {"backend": backend, "address": address, "cores": None, "runs": 0, "wall_time_s": 0.0,
               "startup_s": None, "runs_per_s": None, "runs_per_s_per_core": None}
    sessions.append(session)
    bar = None
    runner = None
    last_report = time.monotonic()
    report_interval = REPORT_INTERVAL

    def update_session():
        now = time.perf_counter()
        session["wall_time_s"] = now - started
        session["cores"] = executor.cores
        busy = now - started - (session["startup_s"] or 0.0)
        if session["runs"] and busy > 0:
            session["runs_per_s"] = session["runs"] / busy
            session["runs_per_s_per_core"] = session["runs"] / busy / executor.cores

    def write(status: str) -> dict:
        update_session()
        report = build_report(store, status, sessions)
        store.write_report(report)
        return report

    try:
        write("running")
        if pending:
            try:
                executor.start()
            except BaseException:
                if resume is None:  # a new campaign that could not start leaves nothing behind
                    store.remove(remove_directory=not existed)
                raise
        session["startup_s"] = time.perf_counter() - started
        session["cores"] = executor.cores
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=runs, initial=runs - len(pending), desc="campaign", unit="run", smoothing=0.05,
                       bar_format="{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} [{elapsed}<{remaining}"
                                  "{postfix}]")
        failing = sum(1 for r in store.results.values() if failed(r))
        runner = executor.run(pending, specs) if pending else iter(())
        for record in runner:
            with deferred_interrupt() as interrupted:  # the line and its bookkeeping, or neither
                store.append(record)
                session["runs"] = len(store.results) - done_before
            if interrupted:
                raise KeyboardInterrupt
            if failed(record):
                failing += 1
                robot = robot_for(record["seed"], specs)
                try:
                    store.write_failing(record["seed"], random_scenario(record["seed"], robot))
                except Exception:  # noqa: BLE001 - the record has it; its file is a convenience
                    pass
            if on_record is not None:
                on_record(record)
            if bar is not None:
                update_session()
                rate = session["runs_per_s"] or 0.0
                bar.set_postfix_str(f"{rate:.2f} runs/s, {failing} failing", refresh=False)
                bar.update(1)
            if time.monotonic() - last_report >= report_interval:
                t_write = time.monotonic()
                write("running")
                last_report = time.monotonic()
                # a large campaign.json is rewritten less often: at most 5 % of the time
                report_interval = max(REPORT_INTERVAL, 20.0 * (last_report - t_write))
    except KeyboardInterrupt:
        with deferred_interrupt():
            _close(bar)
            store.close()
            report = write("interrupted")
            _end(runner, executor)
        raise CampaignStopped("interrupted", report, _stopped_line("interrupted", report, store)) from None
    except WorkersLost as exc:
        with deferred_interrupt():
            _close(bar)
            store.close()
            report = write("incomplete")
            _end(runner, executor)
        raise CampaignStopped("workers_lost", report, f"{exc}; " + _stopped_line("stopped", report, store)) from None
    except BaseException:
        _close(bar)
        store.close()
        _end(runner, executor)
        raise
    with deferred_interrupt():
        _close(bar)
        store.close()
        report = write("complete")
        _end(runner, executor)
    return report


def _end(runner, executor) -> None:
    """Stop the workers (a run in progress is not recorded) and the back end."""
    close = getattr(runner, "close", None)
    if close is not None:
        close()
    executor.stop()


def _close(bar) -> None:
    if bar is not None:
        bar.close()


def _stopped_line(what: str, report: dict, store: RunStore) -> str:
    return (f"{what} after {report['runs_done']} of {report['runs']} runs; campaign.json keeps every finished run; "
            f"continue with: leadthrough campaign --resume {store.directory}")


__all__ += ["usable_cpus"]
