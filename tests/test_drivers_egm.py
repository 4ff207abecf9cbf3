"""The EGM driver end to end: ``leadthrough drive`` through abb-robot-client against a robot-side
EGM emulator (tests/egm_robot.py: our MuJoCo plant behind EGM's UDP protocol, on loopback).

Checked: the wire format (degrees, message types, joint counts: every sensor message the
emulator received), the timing (the robot's 4 ms period in the driver's time stamps and in the
replies), guided motion on the plant's truth, a lost-feedback burst (the driver holds and
brakes, then a protective stop after its timeout, exit code 1) and the refusal to start without
the torque channels.
"""

from __future__ import annotations

import json
import socket
from pathlib import Path

import jsonschema
import numpy as np
import pytest

pytest.importorskip("abb_robot_client")

import egm_robot  # noqa: E402 (tests/egm_robot.py)

from leadthrough.cli import main  # noqa: E402
from leadthrough.io import load_robot  # noqa: E402
from leadthrough.io.friction_file import save_friction  # noqa: E402
from leadthrough.robot.friction import FrictionParameters  # noqa: E402

ROBOT_FILE = Path(__file__).parents[1] / "src" / "leadthrough" / "robots" / "ur5.toml"
Q0 = [0.0, -1.3, 1.6, -1.9, -1.5708, 0.0]
VISCOUS = [0.5, 0.5, 0.5, 0.2, 0.2, 0.2]
STATIC = [0.8, 0.8, 0.6, 0.3, 0.3, 0.3]
TORQUE_SIGNALS = [5, 4, 3, 2, 1, 0]  # reversed: the mapping must be followed
TORQUE_SCALE = 0.5                   # [N m per unit]
SCHEMA = json.loads((Path(__file__).parents[1] / "docs" / "contract" / "metrics.schema.json").read_text())
V_MAX = 0.1                          # [m/s]


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def scenario(tmp_path: Path, port: int, *, duration: float, operator: str = "", signals=TORQUE_SIGNALS) -> Path:
    friction = tmp_path / "params"
    friction.mkdir(exist_ok=True)
    model = load_robot("ur5")
    save_friction(FrictionParameters(np.array(VISCOUS), np.array(STATIC)), friction / "friction.toml",
                  tuple(model.joint_names), robot="ur5")
    path = tmp_path / "egm.toml"
    path.write_text(f"""
name = "egm-guided"
duration = {duration}
[robot]
model = "{ROBOT_FILE}"
driver = "egm"
port = {port}
torque_signals = {list(signals)}
torque_scale = {TORQUE_SCALE}
[controller]
rate_hz = 250
friction = "params"
v_max = {V_MAX}
{operator}
""")
    return path


def emulate(tmp_path: Path, port: int, **extra):
    cfg = dict(robot="ur5", q0=Q0, period=0.004, sensor_port=port, torque_signals=TORQUE_SIGNALS,
               torque_scale=TORQUE_SCALE, viscous=VISCOUS, static=STATIC, comm_timeout=0.3,
               max_deviation_deg=5.0, out=str(tmp_path / "robot.npz"), wall_limit=40.0)
    cfg.update(extra)
    proc, _ = egm_robot.start(cfg)
    return proc, tmp_path / "robot.npz"


def record(path: Path) -> dict:
    with np.load(path) as data:
        return {k: data[k] for k in data.files}


PUSH = """
[[operator]]
from = 0.5
to = 2.5
orientation = false
"""


# Real time on a shared 2-core VM: a stall of the emulated robot's or the driver's vCPU (6-16 ms
# between messages, measured) bends the guided path by 0.1-0.8 mm and costs deadlines, while a
# run without one gives 20 um off the axis every time (12 runs, 2026-12-25). Five reruns (6 s
# each): a regression fails all six (docs/decisions.md, "Reruns of the real-time end-to-end tests").
@pytest.mark.flaky(reruns=5)
@pytest.mark.timeout(90)
def test_guided_motion_through_egm(tmp_path, capsys):
    port = free_udp_port()
    # the world pushes the TCP along +x with cross-talk, 0.5 .. 2.5 s after the first reply
    proc, npz = emulate(tmp_path, port, pushes=[(0.5, 2.5, (15.0, 3.0, -2.0), (0.0, 0.0, 0.0))])
    try:
        code = main(["drive", str(scenario(tmp_path, port, duration=3.5, operator=PUSH)),
                     "--out", str(tmp_path / "out"), "--quiet"])
    finally:
        egm_robot.stop(proc)
    assert code == 0, capsys.readouterr().err
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    jsonschema.validate(metrics, SCHEMA)  # the contract's keys, from the measurements
    rob = record(npz)
    # wire format: every sensor message was a correction in degrees with 6 joints and speeds
    assert int(rob["stat_wire_errors"]) == 0, str(rob["stat_first_error"])
    assert int(rob["stat_received"]) >= 0.9 * 3.5 / 0.004
    # timing: the robot's 4 ms period in the driver's time stamps; replies once per feedback
    t = np.loadtxt(tmp_path / "out" / "log.csv", delimiter=",", skiprows=1, usecols=0)
    assert np.median(np.diff(t)) == pytest.approx(0.004, abs=2e-4)
    rx = np.diff(rob["rx_at"])
    assert np.median(rx) == pytest.approx(0.004, abs=3e-4)
    assert int(rob["stat_received"]) <= int(rob["stat_sent"]) + 1
    # guided motion on the plant's truth: along x, straight, within the speed limit
    seg = metrics["segments"][0]
    assert seg["selected_axis"] == "x" and seg["intended_axis"] == "x"
    inside = (rob["t"] >= 0.5) & (rob["t"] < 2.5)
    p = rob["tcp"][inside]
    d = p - p[0]
    assert d[-1, 0] > 0.05, "the push moved the TCP along +x"
    off_axis = np.linalg.norm(d[:, 1:], axis=1).max()
    assert off_axis < 0.5e-3, off_axis
    # the robot's servo (40 Hz, integral action), fed 4 ms samples of position and speed,
    # overshoots a speed step by 4-5 % (measured); at steady speed it holds the limit
    speed = np.linalg.norm(np.diff(rob["tcp"], axis=0), axis=1) / 0.004
    assert speed.max() <= 1.08 * V_MAX, speed.max()
    assert np.median(speed[speed > 0.5 * V_MAX]) <= 1.01 * V_MAX
    assert metrics["tcp_speed_max"] <= 1.05 * V_MAX
    assert metrics["status"] == "ok" and metrics["driver"] == "egm"
    # the torques arrived through the mapping and the scale: the estimated push is the applied one
    log = np.genfromtxt(tmp_path / "out" / "log.csv", delimiter=",", names=True)
    full = (log["t"] > 1.0) & (log["t"] < 2.2)
    assert np.median(log["est_fx"][full]) == pytest.approx(15.0, abs=1.5)
    assert np.median(log["est_fy"][full]) == pytest.approx(3.0, abs=1.0)


@pytest.mark.timeout(90)
def test_lost_feedback_holds_then_stops(tmp_path, capsys):
    port = free_udp_port()
    # a 40 ms burst (held through) at 1 s, then the feedback stops for good at 2 s
    proc, npz = emulate(tmp_path, port, bursts=[(1.0, 0.04), (2.0, 30.0)], comm_timeout=0.3)
    try:
        code = main(["drive", str(scenario(tmp_path, port, duration=4.0)), "--out", str(tmp_path / "out"),
                     "--quiet"])
    finally:
        egm_robot.stop(proc)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1
    assert len(err) == 1 and err[0].startswith("leadthrough drive: protective stop: egm: no feedback from the robot")
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert metrics["status"] == "robot_error"
    stops = [e for e in metrics["events"] if e["kind"] == "robot_error"]
    assert len(stops) == 1 and stops[0]["outcome"] == "protective_stop"
    assert 2.0 < stops[0]["t"] < 2.3
    # the short burst was held through: ~10 periods without feedback, counted as missed
    assert metrics["missed_deadlines"] >= 9
    rob = record(npz)
    # during the long burst the driver kept answering with a braking reference: the last
    # references the robot got ask for no speed, and the plant came to rest
    assert np.abs(rob["qd_ref"][-1]).max() < 1e-9
    assert np.abs(rob["qd"][-1]).max() < 0.01


@pytest.mark.timeout(60)
def test_refuses_to_start_without_the_torque_channels(tmp_path, capsys):
    port = free_udp_port()
    proc, _ = emulate(tmp_path, port, wall_limit=8.0)
    try:
        code = main(["drive", str(scenario(tmp_path, port, duration=1.0, signals=[0, 1, 2, 3, 4, 9])),
                     "--out", str(tmp_path / "out"), "--quiet"])
    finally:
        egm_robot.stop(proc)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1
    assert err[0].startswith("leadthrough drive: error: robot.torque_signals = [0, 1, 2, 3, 4, 9]: the robot's EGM "
                             "feedback carries 8 testSignals")
