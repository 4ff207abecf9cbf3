"""The Franka driver end to end: ``leadthrough identify --scenario`` then ``leadthrough drive``
through pylibfranka against franky-sim 1.0.4 (MuJoCo's FR3 behind the libfranka protocol, in its
own spawned process, tests/franka_sim.py), judged on franky-sim's own MuJoCo truth.

The client runs as a subprocess with a timeout: libfranka has waits that no timeout of its own
covers. Identification must find the hand (0.73 kg in the simulator, missing from
fr3_clean.urdf); guiding is pushed by the world (xfrc_applied on the hand, with cross-talk).
The figures are written to ``franka_figures.json`` in the test's directory (the report quotes
them); the thresholds here hold on a loaded 2-core CI machine, the issue's goals are compared
in docs/robots.md.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import jsonschema
import numpy as np
import pinocchio as pin
import pytest

pytest.importorskip("pylibfranka")
pytest.importorskip("franky_sim")

import franka_sim  # noqa: E402 (tests/franka_sim.py)
from cli_harness import default_sigint  # noqa: E402

SCHEMA = json.loads((Path(__file__).parents[1] / "docs" / "contract" / "metrics.schema.json").read_text())
V_MAX = 0.1  # [m/s]
# the world's pushes in the drive session (session 2; the identification is session 1)
SEGMENTS = [  # (from, to, force [N], intended axis)
    (0.5, 2.0, (3.0, 15.0, -2.0), 1),
    (2.5, 3.8, (2.0, -2.0, -15.0), 2),
]


def scenario(path: Path, host: str, friction: str, duration: float = 4.5) -> Path:
    operator = "".join(f"[[operator]]\nfrom = {a}\nto = {b}\n" for a, b, _, _ in SEGMENTS)
    path.write_text(f"""name = "franka-guided"
duration = {duration}
[robot]
urdf = "{franka_sim.urdf_path()}"
tcp = "link8"
driver = "franka"
host = "{host}"
[controller]
rate_hz = 250
friction = "{friction}"
v_max = {V_MAX}
{operator}""")
    return path


def cli(*args, timeout: float):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.run([sys.executable, "-m", "leadthrough.cli", *args], capture_output=True, text=True,
                          timeout=timeout, env=env)


def truth_figures(rec: dict, session: int) -> dict:
    s = rec["session"] == session
    t, pos, rot = rec["t"][s], rec["pos"][s], rec["rot"][s]
    speed = np.linalg.norm(np.diff(pos, axis=0), axis=1) / np.diff(t)
    out = {"tcp_speed_max": float(speed.max()), "segments": []}
    for a, b, _, axis in SEGMENTS:
        inside = (t >= a) & (t < b)
        d = pos[inside] - pos[inside][0]
        e = np.eye(3)[axis]
        along = d @ e
        R0 = rot[inside][0]
        turn = max(np.linalg.norm(pin.log3(R @ R0.T)) for R in rot[inside])
        out["segments"].append({"travel": float(along[-1]),
                                "off_axis_max": float(np.linalg.norm(d - np.outer(along, e), axis=1).max()),
                                "turn_max_deg": float(np.degrees(turn))})
    return out


# Real time on a shared 2-core VM: vCPU stalls cost deadlines (20-28 of 1125 in failing runs,
# 2026-12-25) and, with many, the first push's axis. Three reruns: a regression fails all four
# (docs/decisions.md, "Reruns of the real-time end-to-end tests").
@pytest.mark.flaky(reruns=3)
@pytest.mark.timeout(1200)
def test_identify_then_guide_on_franky_sim(tmp_path):
    pushes = [(2, a, b, force, (0.0, 0.0, 0.0)) for a, b, force, _ in SEGMENTS]
    sim = franka_sim.FrankaSim(dict(pushes=pushes, out=str(tmp_path / "truth.npz"),
                                    wall_limit=1100.0))
    host = sim.start()
    figures = {}
    try:
        ident = tmp_path / "identified"
        start = time.monotonic()
        r = cli("identify", "--scenario", str(scenario(tmp_path / "id.toml", host, "nominal")), "--out", str(ident),
                "--yes", "--excitation", "4", "--quiet", timeout=600)  # resumes after long gaps take longer
        figures["identify_wall_s"] = time.monotonic() - start
        assert r.returncode == 0, r.stderr[-2000:]
        report = json.loads((ident / "validation.json").read_text())
        # gaps longer than MAX_GAP (the CI VM's 100 ms vCPU stalls) braked and joined the
        # trajectory again a little before the cut: listed, and every trajectory covered
        source = report["source"]
        for key in ("excitation_resumes", "excitation_reruns", "excitation_coverage", "fit_segments"):
            figures[key] = source[key]
        assert all(r["trajectory"] in ("identification", "validation") and r["missed"] > 20
                   for r in source["excitation_resumes"] + source["excitation_reruns"]), source["excitation_resumes"]
        assert all(c == pytest.approx(1.0, abs=2e-3) for c in source["excitation_coverage"].values()), \
            source["excitation_coverage"]
        start = time.monotonic()
        r = cli("drive", str(scenario(tmp_path / "drive.toml", host, str(ident))), "--out", str(tmp_path / "drive"),
                "--quiet", timeout=240)
        figures["drive_wall_s"] = time.monotonic() - start
        assert r.returncode == 0, r.stderr[-2000:]
        # Ctrl-C: the robot is braked to rest, the motion finished, the files written, exit 0
        proc = subprocess.Popen([sys.executable, "-m", "leadthrough.cli", "drive",
                                 str(scenario(tmp_path / "long.toml", host, str(ident), duration=60.0)),
                                 "--out", str(tmp_path / "interrupted"), "--quiet"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=default_sigint)
        try:
            deadline = time.monotonic() + 120.0
            while sim.session.value < 3 and proc.poll() is None and time.monotonic() < deadline:
                time.sleep(0.1)
            time.sleep(2.0)  # a few seconds of the session
            proc.send_signal(signal.SIGINT)
            out, err = proc.communicate(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
        assert proc.returncode == 0, err[-2000:]
    finally:
        sim.stop()
    rec = sim.record()

    # identification found the hand that the URDF lacks (0.73 kg + 2 x 0.015 kg fingers)
    payload = report["payload"]
    figures["payload_kg"] = payload["mass_kg"]
    assert 0.6 <= payload["mass_kg"] <= 1.0, payload
    table = report["table2"]
    g_joints = [1, 3, 5]  # joints 2, 4, 6 carry the hand's weight
    nominal = np.array(table["identified friction"]["rms_Nm"])[g_joints]
    identified = np.array(table["identified friction + inertia"]["rms_Nm"])[g_joints]
    figures["table2_rms_Nm"] = {"nominal inertia": nominal.tolist(), "identified": identified.tolist()}
    assert np.all(identified < 0.7 * nominal), figures["table2_rms_Nm"]

    # guiding, on MuJoCo's truth
    metrics = json.loads((tmp_path / "drive" / "metrics.json").read_text())
    jsonschema.validate(metrics, SCHEMA)  # the contract's keys, from the measurements
    truth = truth_figures(rec, 2)
    figures.update(truth=truth, missed_deadlines=metrics["missed_deadlines"], cycles=metrics["cycles"],
                   cycle_time_us=metrics["cycle_time_us"], measured_segments=metrics["segments"])
    assert metrics["status"] == "ok"
    assert [s["selected_axis"] for s in metrics["segments"]] == ["y", "z"]
    for seg, (_, _, force, axis) in zip(truth["segments"], SEGMENTS):
        assert seg["travel"] * np.sign(force[axis]) > 0.02, seg
        assert seg["off_axis_max"] <= 0.5e-3, seg
        assert seg["turn_max_deg"] <= 0.2, seg
    assert truth["tcp_speed_max"] <= 1.05 * V_MAX  # the goal is 1.01x: 1.001-1.030x measured (CI load)
    assert metrics["missed_deadlines"] <= 0.01 * metrics["cycles"]
    # the interrupted session ended at rest, with its files written
    interrupted = json.loads((tmp_path / "interrupted" / "metrics.json").read_text())
    assert interrupted["status"] == "interrupted"
    s3 = rec["session"] == 3
    assert np.abs(rec["qd"][s3][-1]).max() < 0.01
    figures["interrupted_after_s"] = float(rec["t"][s3][-1])
    (tmp_path / "franka_figures.json").write_text(json.dumps(figures, indent=1))
    print(json.dumps(figures, indent=1))
