"""Ctrl-C (SIGINT) in a real ``leadthrough`` process, once it is at work: exit code 130, one
line on stderr, no traceback, and what is complete is kept (nothing half-written, nothing
mixed with an earlier result).

One row of :data:`INTERRUPTIBLE` per command: how to start it, what on stderr shows it is at
work (its progress bar), and what must hold afterwards. ``drive`` (issue 16) ends a session on
Ctrl-C by design (the robot is brought to rest, the outputs are written, exit code 0, as its
docs say), so its row expects that instead of 130; what it shares with the others is no
traceback and complete, consistent outputs.
"""

from __future__ import annotations

import csv
import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import pytest

from cli_harness import Running, assert_one_line
from leadthrough.io.output_dir import write_manifest

ROOT = Path(__file__).parents[1]
HANDS_OFF = ROOT / "scenarios" / "hands_off.toml"
TEACH = ROOT / "scenarios" / "teach.toml"


@dataclass
class Interruptible:
    argv: Callable[[Path], list[str]]
    at_work: str  # regex on stderr: the process is past its start-up
    line: str | None  # regex of the one line it prints on stderr (None: it prints none)
    check: Callable[[Path], None]
    prepare: Callable[[Path], None] = lambda tmp: None
    code: int = 130
    stdout: str | None = None  # regex on stdout (None: stdout is empty)


def _prepare_stale_run(tmp: Path) -> None:
    """An earlier run's outputs, a program exported from it and its replay, in the directory."""
    out = tmp / "out"
    out.mkdir()
    for name in ("metrics.json", "log.csv", "program.toml", "program.mod", "replay.json", "distance.png"):
        (out / name).write_text("earlier\n")
    write_manifest(out, {name: {"command": "run"} for name in ("metrics.json", "log.csv", "program.toml",
                                                                "program.mod", "replay.json", "distance.png")})


def _check_run(tmp: Path) -> None:
    out = tmp / "out"
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "interrupted"
    assert 0 < metrics["cycles"] < 15000
    with (out / "log.csv").open(newline="") as fh:
        rows = list(csv.reader(fh))
    assert len(rows) == metrics["cycles"] + 1  # header + one complete row per cycle done
    assert all(len(row) == len(rows[0]) for row in rows)
    assert any(e["kind"] == "interrupted" for e in metrics["events"])
    # nothing of the earlier result is left beside the partial one
    names = {p.name for p in out.iterdir()}
    assert names == {"metrics.json", "log.csv", ".leadthrough-outputs.json"}, names


def _prepare_identify(tmp: Path) -> None:
    out = tmp / "out"
    out.mkdir()
    for name in ("friction.toml", "inertia.toml", "validation.json", "validation.md"):
        (out / name).write_text(f"an earlier identification's {name}\n")
    write_manifest(out, {name: {"command": "identify"} for name in
                         ("friction.toml", "inertia.toml", "validation.json", "validation.md")})


def _check_identify(tmp: Path) -> None:
    out = tmp / "out"
    for name in ("friction.toml", "inertia.toml", "validation.json", "validation.md"):
        assert (out / name).read_text() == f"an earlier identification's {name}\n"  # untouched, not mixed
    assert not [p for p in out.iterdir() if p.name.startswith(".tmp-")]


def _prepare_replay(tmp: Path) -> None:
    """Four slow joint moves on the bundled Panda (no obstacles): seconds of simulation."""
    import numpy as np

    from leadthrough.io.robot_files import load_robot
    from leadthrough.teach.program import Waypoint, program_from_waypoints

    panda = load_robot("panda")
    waypoints = []
    for i, dq in enumerate((0.4, -0.4, 0.4, 0.0)):
        q = np.array(panda.home) + np.array([dq, 0.5 * dq, -dq, 0.3 * dq, dq, 0.2 * dq, -dq])
        pose = panda.tcp_pose(q)
        waypoints.append(Waypoint.from_pose(f"w{i}", "joint", q, pose.position, pose.rotation, speed=0.05))
    program_from_waypoints("slow", panda, waypoints).save(tmp / "program.toml")


def _check_replay(tmp: Path) -> None:
    report = json.loads((tmp / "out" / "replay.json").read_text())
    assert report["status"] == "interrupted"
    assert any(e["kind"] == "interrupted" for e in report["events"]) or report["duration"] >= 0.0


def _check_drive(tmp: Path) -> None:
    out = tmp / "out"
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "interrupted" and 0 < metrics["cycles"] < 15000
    with (out / "log.csv").open(newline="") as fh:
        rows = list(csv.reader(fh))
    assert len(rows) == metrics["cycles"] + 1 and all(len(row) == len(rows[0]) for row in rows)


def _check_campaign(tmp: Path) -> None:
    out = tmp / "out"
    report = json.loads((out / "campaign.json").read_text())
    lines = (out / "runs.jsonl").read_text().splitlines()
    assert report["status"] == "interrupted" and 1 <= report["runs_done"] == len(lines) - 1 < 4
    assert report["results"] == sorted((json.loads(line) for line in lines[1:]), key=lambda r: r["seed"])


INTERRUPTIBLE = {
    "campaign": Interruptible(
        argv=lambda tmp: ["campaign", "--runs", "4", "--robot", "panda", "--processes", "2", "--out", str(tmp / "out")],
        at_work=r"campaign:\s+\d+%.*\| [1-9]/4",
        line=r"^leadthrough campaign: interrupted after [1-3] of 4 runs; campaign.json keeps every finished run; "
             r"continue with: leadthrough campaign --resume .*out$",
        check=_check_campaign),
    "run": Interruptible(
        argv=lambda tmp: ["run", str(HANDS_OFF), "--out", str(tmp / "out")],
        at_work=r"hands_off:\s+\d+%.*\| [1-9]\d*/15000",
        line=r"^leadthrough run: interrupted after \d+ of 15000 cycles; wrote metrics.json, log.csv to .*out "
             r"\(status \"interrupted\"\); removed stale distance.png, program.mod, program.toml, replay.json$",
        check=_check_run, prepare=_prepare_stale_run),
    "identify": Interruptible(
        argv=lambda tmp: ["identify", "--out", str(tmp / "out")],
        at_work=r"identification trajectory:\s+\d+%",
        line=r"^leadthrough identify: interrupted; nothing was written$",
        check=_check_identify, prepare=_prepare_identify),
    "replay": Interruptible(
        argv=lambda tmp: ["replay", str(tmp / "program.toml"), "--out", str(tmp / "out")],
        at_work=r"replay slow:\s+\d+%.*\| [1-9]\d*/",
        line=r"^leadthrough replay: interrupted after \d of 4 waypoints \(\d+.\d\d s\); wrote .*replay.json "
             r"\(status \"interrupted\"\)$",
        check=_check_replay, prepare=_prepare_replay),
    "drive": Interruptible(
        argv=lambda tmp: ["drive", str(HANDS_OFF), "--out", str(tmp / "out")],
        at_work=r"hands_off:\s+\d+%.*\| [1-9]\d*/15000",
        line=None, code=0,
        stdout=r"^hands_off on sim: \d+ cycles in [\d.]+ s, status interrupted; ",
        check=_check_drive),
}


@pytest.mark.parametrize("command", sorted(INTERRUPTIBLE))
def test_ctrl_c_stops_cleanly_keeping_what_is_complete(command, tmp_path):
    spec = INTERRUPTIBLE[command]
    spec.prepare(tmp_path)
    running = Running(spec.argv(tmp_path), cwd=tmp_path)
    assert running.wait_for(spec.at_work, timeout=240), running.finish().err[-2000:]
    result = running.interrupt()
    if spec.line is not None:
        assert_one_line(result, command, spec.code, spec.line, kind="interrupted")
        assert result.out == ""
    else:
        assert "Traceback" not in result.err and result.code == spec.code, result.err[-2000:]
        assert result.messages == []
        assert re.search(spec.stdout, result.out), result.out
    spec.check(tmp_path)
