"""The compiled plant period (sim/native_period.py) computes the bits of the Python loop it
replaces (SimRobot._steps: JointServo.torque, Plant.set_wrench, Plant.step): two simulated
robots, one stepping each period in the compiled core and one in Python, are driven with the
same commands, pushes and disturbances, and every state, measurement and truth they expose is
compared byte for byte after every period: ramped pushes and torques, a noisy plant (noise
blocks refilled), saturated torques (conditional integration), periods without a command
(the brake hold, references off the prepared table), contacts with obstacles, joint torques."""

from __future__ import annotations

import numpy as np
import pytest

from leadthrough.controller.command import Command
from leadthrough.io.robot_files import load_robot
from leadthrough.motion.obstacles import BoxObstacle
from leadthrough.sim.hand import OperatorSegment, ScriptedOperator
from leadthrough.sim.plant import PlantConfig
from leadthrough.sim.sim_robot import SimRobot

from conftest import DATA

pytest.importorskip("leadthrough._native")


def _operator():
    push = dict(kind="push", orientation=False, goal=None, stiffness=200.0, max_force=25.0, enable=True)
    return ScriptedOperator((
        OperatorSegment(start=0.05, end=0.5, force=np.array([-16.0, 5.0, -5.0]), torque=np.zeros(3), ramp=0.2, **push),
        OperatorSegment(start=0.55, end=0.9, force=np.zeros(3), torque=np.array([1.2, 0.36, -0.36]), ramp=0.1,
                        **push),
        OperatorSegment(start=0.95, end=1.2, force=np.array([0.0, 30.0, 10.0]), torque=np.zeros(3), ramp=0.0,
                        **push),
    ))


def _pair(model, cfg, obstacles=(), tabulate=False):
    robots = [SimRobot(model, cfg, rate_hz=250, obstacles=obstacles, hand=_operator()) for _ in range(2)]
    assert robots[0]._native_period is not None and not robots[0].plant.servo.tabulate
    robots[0].plant.servo.tabulate = tabulate  # (the compiled period looks the table up when there is one)
    robots[1]._native_period = None  # the Python loop, the specification, with its reference table
    robots[1].plant.servo.tabulate = True
    return robots


def _state(robot):
    plant, servo, d = robot.plant, robot.plant.servo, robot.plant.mj_data
    s = plant._sample
    arrays = [d.qpos, d.qvel, d.qacc, d.ctrl, d.qfrc_applied, d.act, plant._tau_cmd, plant._wrench, servo.integral,
              s.q, s.qd, s.tau, s.q_true, s.qd_true, s.tau_ext_true, robot.truth.q, robot.truth.qd,
              robot.truth.tcp_position, robot.truth.tcp_rotation, robot.truth.tcp_twist, robot.truth.wrench, d.xpos,
              d.xmat, d.cvel]
    scalars = (d.time, plant._synced_time, s.t, s.contacts, robot.truth.contacts, bool(plant._pushing), plant._noise_index,
               robot.fault)
    return b"".join(np.ascontiguousarray(a).tobytes() for a in arrays), repr(scalars)


@pytest.mark.parametrize("case", ["noisy", "saturating", "contacts", "tabulated"])
def test_the_compiled_period_computes_the_python_loops_bits(panda, case):
    rng = np.random.default_rng({"noisy": 1, "saturating": 2, "contacts": 3, "tabulated": 4}[case])
    n = panda.n
    obstacles = ()
    cfg = PlantConfig(inertia_error=0.05, viscous=0.1, static=0.2, torque_noise=0.05, seed=7)
    if case in ("noisy", "tabulated"):
        cfg = PlantConfig(inertia_error=0.05, viscous=0.1, static=0.2, torque_noise=0.05, encoder_noise=1e-5,
                          velocity_noise=1e-3, seed=7)
    if case == "contacts":
        tcp = panda.tcp_pose(np.array(panda.home)).position
        obstacles = (BoxObstacle(center=tcp + [0.0, 0.0, -0.12], size=[0.3, 0.3, 0.05]),)
    robots = _pair(panda, cfg, obstacles, tabulate=case == "tabulated")
    for r in robots:
        r.start()
    q = np.array(panda.home, dtype=float)
    qd = np.zeros(n)
    saturated = contacts = holds = 0
    for k in range(400):  # 1.6 s: every push segment, and 1600 noise draws (a block refilled)
        if k == 120:
            for r in robots:
                r.plant.set_joint_torque(np.linspace(-2.0, 2.0, n))
        if k == 260:
            for r in robots:
                r.plant.set_joint_torque(np.zeros(n))
        reads = [r.read() for r in robots]
        assert (reads[0] is None) == (reads[1] is None)
        scale = 400.0 if case == "saturating" and k % 9 < 3 else 2.0
        u = rng.normal(0.0, scale, n)
        if case == "contacts":
            u[1] = 20.0 if k < 200 else -20.0  # down onto the box, then up off it
        qd_next = np.clip(qd + u * 0.004, -np.asarray(panda.qd_max), np.asarray(panda.qd_max))
        q = q + 0.004 * qd_next
        qd = qd_next
        command = None if k % 23 in (5, 6) else Command(q_ref=q.copy(), qd_ref=qd.copy(), u=u)
        holds += command is None
        for r in robots:
            r.write(command)
        a, b = _state(robots[0]), _state(robots[1])
        assert a == b, f"cycle {k}: the compiled period differs from the Python loop"
        saturated += bool(np.any(np.abs(robots[1].plant._tau_cmd) >= np.asarray(panda.tau_max)))
        contacts += robots[1].truth.contacts
    assert holds > 20
    if case == "saturating":
        assert saturated > 20
    if case == "contacts":
        assert contacts > 20


@pytest.mark.parametrize("arm", ["z1", str(DATA / "robots" / "pr2_left.toml")])
def test_the_compiled_period_s_tcp_twist_is_the_tcp_frame_s(arm):
    """On arms whose TCP link has its centre of mass away from the TCP (z1 48 mm, PR2 0.18 m):
    the compiled period's truth twist is the Python loop's, and J qd at the TCP."""
    model = load_robot(arm)
    robots = _pair(model, PlantConfig(seed=3))
    for r in robots:
        r.start()
    rng = np.random.default_rng(5)
    q, qd = np.array(model.home, dtype=float), np.zeros(model.n)
    for k in range(60):
        for r in robots:
            r.read()
        qd = np.clip(qd + 0.004 * rng.normal(0.0, 3.0, model.n), -np.asarray(model.qd_max), np.asarray(model.qd_max))
        q = q + 0.004 * qd
        for r in robots:
            r.write(Command(q_ref=q.copy(), qd_ref=qd.copy(), u=np.zeros(model.n)))
        assert _state(robots[0]) == _state(robots[1]), f"cycle {k}"
    truth = robots[0].truth
    expected = model.tcp_jacobian(truth.q) @ truth.qd
    assert np.abs(truth.tcp_twist).max() > 1e-3  # the arm moves
    np.testing.assert_allclose(truth.tcp_twist, expected, atol=1e-12)
