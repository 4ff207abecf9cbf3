"""LeadThroughController: the blocks of Fig. 2 assembled, on the simulated robot."""

import numpy as np
import pytest

from leadthrough.controller import ControllerConfig, LeadThroughController, Measurement, Status
from leadthrough.controller.supervisor import SupervisorConfig
from leadthrough.errors import ConfigError
from leadthrough.guidance import AdmittanceConfig
from leadthrough.motion import MotionConfig, SafetyConfig
from leadthrough.guidance import State
from leadthrough.scenario import run_scenario, scenario_from_dict


def push_scenario(robot="panda", rate=250, force=(14.0, 4.0, 0.0), duration=2.5, **controller):
    return scenario_from_dict({
        "name": "push", "duration": duration, "robot": {"model": robot},
        "controller": {"friction": "nominal", "rate_hz": rate, **controller},
        "operator": [{"from": 0.3, "to": 1.8, "force": list(force)}]})


@pytest.mark.parametrize("rate", [250, 1000])
def test_a_push_moves_the_tool_along_the_pushed_axis_at_both_rates(panda, rate):
    m = run_scenario(push_scenario(rate=rate), model=panda).metrics
    seg = m["segments"][0]
    assert m["cycles"] == int(2.5 * rate)
    assert seg["selected_axis"] == "x" and seg["travel"] > 0.1
    assert seg["off_axis_max"] < 1e-4 and m["qp_failures"] == 0


def test_a_six_joint_arm_is_guided_too(ur5):
    m = run_scenario(push_scenario(robot="ur5", force=(0.0, 12.0, 3.0)), model=ur5).metrics
    seg = m["segments"][0]
    assert seg["selected_axis"] == "y" and seg["travel"] > 0.05 and seg["off_axis_max"] < 1e-4


@pytest.mark.parametrize("locked, joints", [
    (["panda_joint7"], None),                                   # 6 joints: accepted
    (["panda_joint6", "panda_joint7"], "panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5"),
    (["panda_joint2", "panda_joint4", "panda_joint6", "panda_joint7"], "panda_joint1, panda_joint3, panda_joint5"),
])
@pytest.mark.parametrize("backend", ["python", "native"])
def test_an_arm_of_fewer_than_six_joints_is_refused_naming_them(panda, locked, joints, backend):
    """The tool moves along one axis while the other five coordinates of its pose are held (eq.
    26): with n < 6 joints the 6 x n Jacobian cannot, so the controller refuses the arm."""
    from leadthrough.errors import RobotModelError
    from leadthrough.io.robot_files import robot_from_urdf

    fingers = ["panda_finger_joint1", "panda_finger_joint2"]
    arm = robot_from_urdf(panda.urdf_path, tcp=panda.tcp_frame, locked_joints=fingers + locked, name="arm")
    cfg = ControllerConfig(backend=backend)
    if joints is None:
        assert arm.n == 6
        LeadThroughController(arm, cfg).reset(arm.home)
        return
    n = joints.count(",") + 1
    with pytest.raises(RobotModelError) as info:
        LeadThroughController(arm, cfg)
    assert str(info.value) == (f"robot 'arm' has {n} joints ({joints}): lead-through moves the tool along one "
                               "Cartesian axis while it holds the other five coordinates of its pose, which needs "
                               "at least 6 joints")


def test_events_record_each_transition_with_its_cause(panda):
    m = run_scenario(push_scenario(), model=panda).metrics
    states = [(e["from"], e["to"], e["cause"]) for e in m["events"] if e["kind"] == "state"]
    assert states[0] == ("disabled", "stop", "enabled")
    assert ("stop", "translate_x", "majority") in states
    assert states[-1][1] == "stop"
    times = [e["t"] for e in m["events"]]
    assert times == sorted(times)


def test_releasing_the_enabling_device_brakes_within_the_limits(panda):
    cfg = ControllerConfig(rate_hz=250)
    ctrl = LeadThroughController(panda, cfg, friction="none")
    q = np.array(panda.home)
    ctrl.reset(q)
    meas = Measurement.zeros(panda.n)
    meas.q[:] = q
    meas.tau[:] = panda.gravity(q)
    J = panda.tcp_jacobian(q)
    meas.tau -= J.T @ np.array([15.0, 0, 0, 0, 0, 0])  # the servo holds against a 15 N push
    for k in range(150):
        meas.t = k * cfg.dt
        ctrl.step(meas)
    speed = np.linalg.norm(ctrl.kin.twist[:3])
    assert ctrl.command.state == State.TRANSLATE_X and speed > 0.05
    meas.enabled = False
    previous = ctrl.references.qd.copy()
    for k in range(150, 250):
        meas.t = k * cfg.dt
        cmd = ctrl.step(meas)
        accel = (cmd.qd_ref - previous) / cfg.dt
        assert np.all(np.abs(accel) <= panda.qdd_max * (1 + 1e-9))
        previous = cmd.qd_ref.copy()
    assert ctrl.command.state == State.DISABLED
    assert np.linalg.norm(ctrl.kin.twist) < 1e-5  # at rest: what is left is the hold CLIK's micrometres


def test_a_non_finite_measurement_does_not_raise(panda):
    ctrl = LeadThroughController(panda, ControllerConfig(), friction="none")
    ctrl.reset(panda.home)
    meas = Measurement.zeros(panda.n)
    meas.q[:] = panda.home
    meas.tau[:] = np.nan
    cmd = ctrl.step(meas)
    assert np.all(np.isfinite(cmd.q_ref)) and np.all(np.isfinite(cmd.qd_ref))
    assert cmd.status is Status.HOLDING and cmd.safety.name == "HOLD"


@pytest.mark.parametrize("keys, message", [
    ({"clik_kp": 20000.0}, r"^controller.clik_kp = 20000.0: must be < 0.25 / dt\^2 = 15625 1/s\^2 at rate_hz = 250$"),
    ({"activation_distance": 0.054}, r"^controller.activation_distance = 0.054: must be > clearance \+ margin "
                                     r"\(0.054 m: 0.05 m \+ one step at 1 m/s\)$"),
    ({"collision_moment": 0.4}, r"^controller.collision_moment = 0.4: must be > moment_deadband \(0.5 N m\)$"),
    ({"joint_margin": 0.5}, r"^controller.joint_margin = 0.5: must be in \[0, 0.2\] rad$"),
    ({"rate_hz": 20}, r"^controller.rate_hz = 20: must be in \[50, 2000\] Hz$"),
    ({"obstacle_rows": "gjk"}, r"^controller.obstacle_rows = 'gjk': must be one of 'damper' or 'vertex'$"),
    ({"admittance_mass": 0.1}, r"^controller.admittance_mass = 0.1: must be > dt \* admittance_damping = 0.24 "
                               r"at rate_hz = 250"),
])
def test_config_errors_name_the_file_key(keys, message):
    """The scenario's flat keys map onto the nested block configs; errors name the file's key."""
    with pytest.raises(ConfigError, match=message):
        scenario_from_dict({"name": "x", "duration": 1.0, "controller": keys})


@pytest.mark.parametrize("config, message", [
    (lambda: ControllerConfig(motion=MotionConfig(clik_kp=20000.0)),
     r"^motion.clik_kp = 20000.0: must be < 0.25 / dt\^2 = 15625 1/s\^2 at rate_hz = 250$"),
    (lambda: ControllerConfig(safety=SafetyConfig(activation_distance=0.054)),
     r"^safety.activation_distance = 0.054: must be > clearance \+ margin"),
    (lambda: ControllerConfig(supervisor=SupervisorConfig(max_moment=0.4)),
     r"^supervisor.max_moment = 0.4: must be > moment_deadband \(0.5 N m\)$"),
    (lambda: ControllerConfig(admittance=AdmittanceConfig(mass=0.1)),
     r"^admittance.mass = 0.1: must be > dt \* admittance.damping = 0.24 at rate_hz = 250"),
    (lambda: ControllerConfig(motion="fast"), r"^controller.motion = 'fast': must be a MotionConfig$"),
])
def test_nested_config_errors_name_the_block_field(config, message):
    with pytest.raises(ConfigError, match=message):
        config()


def test_the_default_config_nests_every_block_once():
    cfg = ControllerConfig(rate_hz=500)
    assert cfg.dt == 0.002 and cfg.motion.v_max == 0.25 and cfg.safety.clearance == 0.05
    assert cfg.voting.buffer == 50 and cfg.observer.gain == 50.0 and cfg.supervisor.max_force == 60.0


def _pushed(panda, ctrl, cycles, force=(15.0, 0.0, 0.0)):
    """Step ``ctrl`` with the servo holding against a push at the TCP (friction-free model)."""
    meas = Measurement.zeros(panda.n)
    q = np.array(panda.home)
    meas.q[:] = q
    meas.tau[:] = panda.gravity(q) - panda.tcp_jacobian(q).T @ np.r_[force, 0.0, 0.0, 0.0]
    start = ctrl.cycle
    for k in range(start, start + cycles):
        meas.t = k * ctrl.dt
        ctrl.step(meas)
    return meas


def test_a_reset_is_refused_while_moving_and_granted_at_rest(panda):
    ctrl = LeadThroughController(panda, ControllerConfig(), friction="none")
    ctrl.reset(panda.home)
    meas = _pushed(panda, ctrl, 150)
    assert ctrl.command.state == State.TRANSLATE_X and not ctrl.command.at_rest
    ctrl.supervisor.stop(meas.t, "excessive_wrench")  # e.g. a collision estimate
    assert ctrl.reset_protective_stop(meas.t) is False  # still moving: refused
    for k in range(ctrl.cycle, ctrl.cycle + 200):  # the stop brakes the references to rest
        meas.t = k * ctrl.dt
        cmd = ctrl.step(meas)
        assert cmd.status is Status.PROTECTIVE_STOP
    assert ctrl.command.at_rest
    assert ctrl.reset_protective_stop(meas.t) is True
    assert [e.kind for e in ctrl.pop_events()].count("protective_stop_reset") == 1


def test_non_finite_references_stop_and_hold_where_the_robot_is(panda):
    """The obstacle rows cannot be built at non-finite references: the cycle brakes, says so,
    and the references restart from the measured pose under a protective stop."""
    from leadthrough.motion import BoxObstacle

    box = BoxObstacle(center=[0.6, 0.0, 0.2], size=[0.1, 0.1, 0.1])
    ctrl = LeadThroughController(panda, ControllerConfig(), friction="none", obstacles=(box,))
    ctrl.reset(panda.home)
    meas = _pushed(panda, ctrl, 20)
    ctrl.references.q[2] = np.nan  # what no cycle may ever pass on
    meas.t += ctrl.dt
    cmd = ctrl.step(meas)
    assert np.all(np.isfinite(cmd.q_ref)) and np.all(np.isfinite(cmd.qd_ref))
    assert np.allclose(cmd.q_ref, meas.q, atol=1e-3) and cmd.status is Status.PROTECTIVE_STOP
    kinds = [e.kind for e in ctrl.pop_events()]
    assert "rows_unavailable" in kinds and "references_non_finite" in kinds
