"""Every bundled arm behaves like a geared industrial arm and meets Experiment 1's goals.

Parametrised over all robot files in src/leadthrough/robots (issue 14): the joint servo holds
10 % of each joint's effort limit within a milliradian, pushes twice as hard as normal never
take a joint outside its limits, and the Experiment-1-style pushes of scenario/pushes.py, with
identified parameters, keep the tool on its axis.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from leadthrough.io.robot_files import bundled_robot_names, load_robot, robot_from_urdf
from leadthrough.errors import ConfigError, RobotModelError
from leadthrough.scenario import run_scenario, scenario_from_dict
from leadthrough.scenario.pushes import PUSH_FORCE, PUSH_TORQUE, axis_pushes
from leadthrough.sim.plant import Plant, PlantConfig

from conftest import MY_ARM_URDF, USER_ARMS

# the bundled arms, and the arms of mobile manipulators (TIAGo, TIAGo Pro, PR2, Centauro) and
# humanoids (G1, Alex) given as a user's robot files
ROBOT_FILES = Path(__file__).parent / "data" / "robots"
ARMS = [*bundled_robot_names(), *USER_ARMS]
HOLD_SHARE = 0.10           # of each joint's effort limit
HOLD_DEFLECTION = 1e-3      # [rad]
OFF_AXIS = 1e-4             # [m]
TOOL_TURN = 0.05            # [deg]
# Issue 14's goal, 1 N. Measured (K = 50 1/s, the paper's gain; docs/measure_arms.py) with
# each joint's static-friction transition velocity identified: Panda 0.70, UR3 0.78, UR5 0.87,
# UR10 0.95, xArm7 0.71, Z1 0.72, Kinova 0.70, TALOS arm 0.62 N (with one fixed 0.01 rad/s
# width: 0.76, 0.95, 1.11, 1.25, 0.84, 0.90, 0.71, 1.09 N). What is left is mostly the
# observer's lag on the hand's 0.2 s ramps (~ (75 N/s) / K) and the stiction that takes part of
# a push before the heavy joints break away (docs/decisions.md, "Friction transition").
FORCE_RMS = 1.0             # [N]


@pytest.fixture(scope="module", params=ARMS, ids=lambda a: Path(a).stem)
def arm(request):
    return load_robot(request.param)


def test_the_bundled_arms_include_every_serial_arm_we_ship():
    assert {"panda", "ur3", "ur5", "ur10", "xarm7", "z1", "kinova", "talos_arm"} <= set(ARMS)


def test_every_joint_holds_a_tenth_of_its_effort_limit_within_a_milliradian(arm):
    plant = Plant(arm, PlantConfig(viscous=0.0, static=0.0))  # no friction to help it hold
    q0 = np.array(arm.home)
    for j in range(arm.n):
        plant.reset(q0)
        for _ in range(100):
            plant.step()
        disturbance = np.zeros(arm.n)
        disturbance[j] = HOLD_SHARE * arm.tau_max[j]  # a step: the worst a disturbance can be
        plant.set_joint_torque(disturbance)
        worst = 0.0
        for _ in range(int(1.0 / plant.dt)):
            sample = plant.step()
            worst = max(worst, float(np.max(np.abs(sample.q_true - q0))))
            assert np.all(np.abs(sample.qd_true) <= arm.qd_max)
        assert worst <= HOLD_DEFLECTION, f"joint {arm.joint_names[j]}: {worst * 1e3:.3f} mrad"
        assert np.max(np.abs(sample.q_true - q0)) < 0.05 * HOLD_DEFLECTION  # and comes back


def _hard_pushes(model, seed: int, segments: int = 8) -> dict:
    """Twice a normal push (force, or moment with or without the orientation flag) in random
    directions, one after the other: the controller sees Stop, axes and limits."""
    rng = np.random.default_rng(seed)
    operator, t = [], 0.3
    for i in range(segments):
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        rotational = bool(i % 2)
        segment = {"from": round(t, 3), "to": round(t + 0.9, 3),
                   ("torque" if rotational else "force"):
                       [float(v) for v in direction * 2.0 * (PUSH_TORQUE if rotational else PUSH_FORCE)]}
        if rotational and rng.random() < 0.5:
            segment["orientation"] = True
        operator.append(segment)
        t += 1.1
    return {"name": f"{model.name}-twice-{seed}", "duration": round(t, 3),
            "robot": {"model": model.name, "q0": [float(v) for v in model.home]},
            "controller": {"friction": "nominal"}, "operator": operator}


@pytest.mark.parametrize("seed", [0, 1])
def test_pushes_twice_as_hard_keep_every_joint_and_the_tool_inside_their_limits(arm, seed):
    metrics = run_scenario(scenario_from_dict(_hard_pushes(arm, seed)), model=arm).metrics
    assert metrics["status"] == "ok"
    assert metrics["joint_limit_violations"] == 0
    assert metrics["collisions"] == 0
    assert metrics["tcp_speed_max"] <= metrics["tcp_speed_limit"] * 1.01
    assert metrics["tcp_angular_speed_max_deg"] <= metrics["tcp_angular_speed_limit_deg"] * 1.01


@pytest.fixture(scope="module")
def exp1_metrics(arm):
    return run_scenario(scenario_from_dict(axis_pushes(arm, friction="identified")), model=arm).metrics


def test_exp1_pushes_select_each_axis_and_keep_the_tool_on_it(arm, exp1_metrics):
    m = exp1_metrics
    segments = m["segments"]
    assert [s["selected_axis"] for s in segments] == ["x", "y", "z", "x", "y", "z"]
    for s in segments:
        assert s["off_axis_max"] <= OFF_AXIS, s
        assert s["orientation_dev_max_deg"] <= TOOL_TURN, s
    for s in segments[:3]:
        assert abs(s["travel"]) > 0.02      # it moved (at least 2 cm) ...
    for s in segments[3:]:
        assert abs(s["rotation"]) > 2.0     # ... and turned (at least 2 deg)
    assert m["joint_limit_violations"] == 0
    assert m["qp_failures"] == 0
    assert m["protective_stops"] == 0
    assert m["wrench_error_rms"]["force"] <= FORCE_RMS
    assert m["wrench_error_rms"]["moment"] <= 0.3


def _edited_my_arm(tmp_path, old: str, new: str):
    package = tmp_path / "my_arm_description"
    shutil.copytree(MY_ARM_URDF.parents[1], package)
    urdf = package / "urdf" / MY_ARM_URDF.name
    urdf.write_text(MY_ARM_URDF.read_text().replace(old, new))
    return urdf


def test_an_arm_without_effort_limits_is_refused_naming_the_joint_and_the_key(tmp_path):
    urdf = _edited_my_arm(tmp_path, 'effort="20"', 'effort="0"')
    with pytest.raises(RobotModelError, match=r"joint '\w+' has no effort limit in the URDF \(0.0\); "
                                              r"give effort_limits in a robot file"):
        robot_from_urdf(urdf, tcp="tool", locked_joints=["gripper_joint"])


def test_an_arm_that_can_barely_hold_itself_is_refused_naming_the_joint():
    """Baxter's URDF leaves out its shoulder's gravity spring: left_s1 needs 92 % of its 50 N m
    only to stand at home, and any push overpowered it (a 16-run campaign: 3513 speed and 701
    joint-limit breaches). Such an arm is refused; with the effort a spring adds, it loads."""
    from leadthrough.robot.model import HOLDING_SHARE

    panda = load_robot("panda")
    g = np.abs(panda.gravity(np.array(panda.home)))
    j = int(np.argmax(g))
    weak = np.array(panda.tau_max, dtype=float)
    weak[j] = g[j] / (HOLDING_SHARE + 0.05)
    urdf = panda.urdf_path
    with pytest.raises(RobotModelError, match=rf"^joint '{panda.joint_names[j]}' needs {g[j]:.3g} N m of its "
                                              rf"{weak[j]:.3g} N m effort limit to hold the arm against gravity at "
                                              r"the home pose \(80%; at most 75%, the rest is for the operator's push "
                                              r"and for braking\); give effort_limits in a robot file \(a joint with a "
                                              r"gravity spring holds more than its motor alone\) or another home$"):
        robot_from_urdf(urdf, tcp=panda.tcp_frame, home=panda.home, effort_limits=weak,
                        package_dirs=panda.spec.package_dirs, locked_joints=panda.spec.locked_joints)
    weak[j] = g[j] / (HOLDING_SHARE - 0.05)  # holds itself; a push on top is the next check's
    with pytest.raises(RobotModelError, match=rf"^joint '{panda.joint_names[j]}' cannot resist a normal push"):
        robot_from_urdf(urdf, tcp=panda.tcp_frame, home=panda.home, effort_limits=weak,
                        package_dirs=panda.spec.package_dirs, locked_joints=panda.spec.locked_joints)


def test_an_arm_a_normal_push_overpowers_is_refused_naming_the_joint():
    """A joint that gravity and a normal push at the tool (22 N or 1.6 N m, its worst direction)
    need more of than its effort limit cannot keep the tool on its axis (Romeo's wrist pitch:
    0.6 N m; its tool left the axis by 12 mm and 24 deg). Just below that need it loads."""
    from leadthrough.robot.model import NORMAL_PUSH_FORCE, NORMAL_PUSH_TORQUE

    panda = load_robot("panda")
    q = np.array(panda.home)
    J = panda.tcp_jacobian(q)
    need = np.abs(panda.gravity(q)) + np.maximum(NORMAL_PUSH_FORCE * np.linalg.norm(J[:3], axis=0),
                                                 NORMAL_PUSH_TORQUE * np.linalg.norm(J[3:], axis=0))
    j = panda.n - 2  # a wrist joint: the push, not gravity, is most of its need
    weak = np.array(panda.tau_max, dtype=float)
    weak[j] = need[j] / 1.05
    kwargs = dict(tcp=panda.tcp_frame, home=panda.home, package_dirs=panda.spec.package_dirs,
                  locked_joints=panda.spec.locked_joints)
    with pytest.raises(RobotModelError, match=rf"^joint '{panda.joint_names[j]}' cannot resist a normal push at "
                                              rf"the tool: gravity and 22 N or 1.6 N m need up to {need[j]:.3g} N m "
                                              rf"of its {weak[j]:.3g} N m effort limit at the home pose; give "
                                              r"effort_limits in a robot file \(if the URDF understates them\), "
                                              r"another home, or a TCP closer to the wrist$"):
        robot_from_urdf(panda.urdf_path, effort_limits=weak, **kwargs)
    weak[j] = need[j] / 0.95
    robot_from_urdf(panda.urdf_path, effort_limits=weak, **kwargs)


def test_romeos_arm_is_refused_for_its_wrist():
    with pytest.raises(RobotModelError, match=r"^joint 'LWristPitch' cannot resist a normal push at the tool: "
                                              r"gravity and 22 N or 1.6 N m need up to 2.05 N m of its 0.6 N m "):
        load_robot(str(ROBOT_FILES / "romeo_left.toml"))


def test_a_home_near_a_singularity_is_refused(tmp_path):
    """Centauro's arm at [-1.48, 1.57, -0.89, -0.84, -0.85, -0.14] has a smallest singular value
    of 0.016: the observer damped its wrench estimate and not one of Exp. 1's pushes took an axis."""
    from leadthrough.estimation.observer import DEFAULT_SINGULAR_EPS
    from leadthrough.robot.model import HOME_SINGULAR_MIN

    assert HOME_SINGULAR_MIN >= 2 * DEFAULT_SINGULAR_EPS
    text = (ROBOT_FILES / "centauro_left.toml").read_text()
    bad = tmp_path / "centauro_bad_home.toml"
    bad.write_text(text.replace("home = [-2.75, 2.86, 2.01, -2.15, -0.01, 0.35]",
                                "home = [-1.48, 1.57, -0.89, -0.84, -0.85, -0.14]"))
    assert bad.read_text() != text
    with pytest.raises(ConfigError, match=r"^robot.home = \[-1.48, 1.57, -0.89, -0.84, -0.85, -0.14\]: the TCP "
                                          r"Jacobian's smallest singular value there is 0.0162 \(at least 0.08\): "
                                          r"near a singularity the observer damps its wrench estimate and no axis "
                                          r"is taken; choose a home away from singularities$"):
        load_robot(str(bad))


def test_the_simulated_joints_deliver_the_robot_files_effort_limits():
    """MuJoCo reads a URDF's effort as the joint's actuator force range; PR2's robot file raises
    its shoulder lift to 100 N m (its URDF: 30 N m, the counterbalance left out). The plant used
    to clip at 30 N m and the arm fell from its home."""
    from leadthrough.sim.mujoco_model import build_mujoco

    pr2 = load_robot(str(ROBOT_FILES / "pr2_left.toml"))
    mj, _, _ = build_mujoco(pr2, 0.001)
    np.testing.assert_array_equal(mj.jnt_actfrcrange, np.column_stack([-pr2.tau_max, pr2.tau_max]))
    assert pr2.tau_max[1] == 100.0


def test_an_arm_without_velocity_limits_is_refused_naming_the_joint_and_the_key(tmp_path):
    urdf = _edited_my_arm(tmp_path, 'velocity="3.0"', 'velocity="0"')
    with pytest.raises(RobotModelError, match=r"joint '\w+' has no velocity limit in the URDF \(0.0\); "
                                              r"give velocity_limits in a robot file"):
        robot_from_urdf(urdf, tcp="tool", locked_joints=["gripper_joint"])
