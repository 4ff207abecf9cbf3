"""The simulated robot: an unstable simulation is a robot fault (never a good run), and the
plant geometry's distances at a pose."""

import math

import mujoco
import numpy as np
import pytest

from leadthrough.controller import ControllerConfig, LeadThroughController
from leadthrough.loop import ControlLoop, EventLog, SimulatedClock
from leadthrough.motion.obstacles import BoxObstacle, PointObstacle
from leadthrough.sim.hand import OperatorSegment, ScriptedOperator
from leadthrough.sim.plant import PlantConfig
from leadthrough.sim.sim_robot import SimRobot


def _push(force):
    return ScriptedOperator((OperatorSegment(start=0.02, end=1.0, kind="push", force=np.array(force, dtype=float),
                                             torque=np.zeros(3), orientation=False, goal=None, stiffness=200.0,
                                             max_force=25.0, enable=True, ramp=0.0),))


def _session(model, robot, cycles=250):
    controller = LeadThroughController(model, ControllerConfig(), friction="nominal")
    events = EventLog()
    result = ControlLoop(robot, controller, SimulatedClock(), [events]).run(cycles)
    return result, events.events


@pytest.mark.parametrize("robot_name", ["panda", "ur5"])
def test_an_impossible_push_ends_the_session_as_a_robot_error(robot_name, request, tmp_path, monkeypatch, capfd):
    """1e9 N at the TCP blows MuJoCo up: the robot reports a fault within a few cycles (before
    MuJoCo's silent reset could make time run backwards), nothing is printed, and no
    MUJOCO_LOG.TXT appears."""
    model = request.getfixturevalue(robot_name)
    monkeypatch.chdir(tmp_path)
    robot = SimRobot(model, PlantConfig(), rate_hz=250, hand=_push([1e9, 0.0, 0.0]))
    result, events = _session(model, robot)
    assert result.status == "robot_error" and result.cycles < 30
    assert result.error.startswith("the simulation became unstable at t = ")
    unstable = [e for e in events if e.kind == "simulation_unstable"]
    assert len(unstable) == 1 and unstable[0]["reason"]
    assert [e.kind for e in result.events if e.kind == "robot_error"] == ["robot_error"]
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def test_a_reasonable_push_is_not_unstable(panda):
    robot = SimRobot(panda, PlantConfig(), rate_hz=250, hand=_push([20.0, 0.0, 0.0]))
    result, events = _session(panda, robot)
    assert result.status == "ok" and result.cycles == 250 and robot.fault is None
    assert not [e for e in events if e.kind == "simulation_unstable"]


def _started(model):
    robot = SimRobot(model, PlantConfig(), rate_hz=250)
    robot.start()
    robot.read()
    return robot


def test_non_finite_state_mujoco_warnings_and_a_clock_that_jumps_are_faults(panda):
    robot = _started(panda)
    robot.plant.mj_data.qvel[0] = np.nan  # MuJoCo warns (bad qvel) and resets itself
    robot.write(None)
    assert robot.fault is not None and "unstable" in robot.fault
    assert "MuJoCo: Nan, Inf or huge value in" in robot.fault or "not finite" in robot.fault

    robot = _started(panda)
    for _ in range(3):
        robot.write(None)
    plant, step = robot.plant, robot.plant.step

    def step_and_reset():  # what MuJoCo does after an instability it does not warn about here
        sample = step()
        mujoco.mj_resetData(plant.mj_model, plant.mj_data)
        return sample

    plant.step = step_and_reset
    robot.write(None)
    assert robot.fault is not None and robot.fault.endswith("the simulated time went from 0.012 s to 0 s in one period")

    robot = _started(panda)
    robot.write(None)
    assert robot.fault is None
    kinds = [e.kind for e in robot.pop_events()]
    assert "simulation_unstable" not in kinds


@pytest.mark.parametrize("plant", ["compiled", "python"])
def test_an_error_mujoco_raises_in_a_period_is_named_as_mujocos(plant, panda, monkeypatch):
    """mj_step's own errors (mju_error: here an invalid integrator) reach the fault as
    "MuJoCo: <function>: <subject>" from either plant period, compiled or the Python loop."""
    from conftest import plant_period_calls

    calls = plant_period_calls(monkeypatch, plant)
    robot = SimRobot(panda, PlantConfig(), rate_hz=250, hand=_push([0.0, 0.0, 0.0]))
    robot.start()
    robot.read()
    robot.plant.mj_model.opt.integrator = 99
    robot.write(None)
    assert (len(calls) > 0) == (plant == "compiled")
    assert robot.fault == "the simulation failed at t = 0 s: MuJoCo: mj_step: invalid integrator"
    assert [e.kind.value for e in robot.pop_events()] == ["simulation_unstable"]


def test_a_new_session_clears_the_fault(panda):
    robot = _started(panda)
    robot.plant.mj_data.qvel[0] = np.inf
    robot.write(None)
    assert robot.fault is not None
    robot.start()
    assert robot.fault is None and robot.pop_events() == []


def test_obstacle_clearances_name_the_body_and_the_fixed_base(panda):
    tcp = panda.tcp_pose(np.array(panda.home)).position
    obstacles = (BoxObstacle(center=[-0.12, 0.0, 0.03], size=[0.06, 0.06, 0.06]),  # into the base
                 PointObstacle(tcp + [0.0, 0.0, 0.5]),                                # above the hand
                 BoxObstacle(center=[0.0, 0.9, 0.3], size=[0.1, 0.1, 0.1]))           # far away
    robot = SimRobot(panda, PlantConfig(), rate_hz=250, obstacles=obstacles)
    rows = robot.obstacle_clearances(np.array(panda.home))
    assert [r[0] for r in rows] == [0, 1, 2]
    index, distance, body, fixed = rows[0]
    assert distance < -0.05 and body == "panda_link0" and fixed
    _, distance, body, fixed = rows[1]
    assert 0.1 < distance < 0.5 and not fixed
    assert rows[2][1] > rows[1][1] or math.isclose(rows[2][1], 1.0, abs_tol=1e-9)


def test_a_period_without_a_command_brakes_the_reference_along_its_path(panda):
    """Seed 1081: a zero-velocity hold stopped every servo at its own bandwidth and took the tool
    0.55 mm off its axis. Without a command the reference now slows down with every joint at the
    same rate (its direction in joint space kept) and no joint beyond its acceleration limit."""
    from types import SimpleNamespace

    robot = SimRobot(panda, PlantConfig(), rate_hz=250)
    robot.start()
    dt = robot.period
    qd = 0.3 * np.asarray(panda.qd_max) * np.array([1.0, -0.5, 0.8, 0.6, -1.0, 0.4, 0.2])
    q = robot.q0 + dt * qd
    robot.write(SimpleNamespace(q_ref=q, qd_ref=qd, u=np.zeros(panda.n)))
    servo, previous = robot.plant.servo, qd.copy()
    for _ in range(200):
        robot.write(None)
        start = servo.qd_ref.copy()
        np.testing.assert_allclose(start, previous, rtol=0, atol=1e-12)  # continues where it was
        decel = -servo.qdd_ref
        assert np.all(np.abs(decel) <= np.asarray(panda.qdd_max) * (1 + 1e-9))
        if np.any(start):
            moving = start != 0
            k = decel[moving] / start[moving]  # the same rate for every moving joint
            np.testing.assert_allclose(k, k[0], rtol=1e-9)
        previous = start + dt * servo.qdd_ref
    assert not np.any(previous)  # at rest
