"""RobotModel: dynamics identities, Jacobians against finite differences, loading errors."""

import numpy as np
import pinocchio as pin
import pytest

from leadthrough.errors import ConfigError, RobotModelError
from leadthrough.robot import RobotModel
from leadthrough.robot.capsules import capsule_contains, geometry_spheres

from conftest import MY_ARM_URDF, random_configurations
from leadthrough.io.robot_files import load_robot, robot_from_urdf

N_CONFIGS = 50


def test_mass_matrix_symmetric_positive_definite(any_robot):
    for q in random_configurations(any_robot, N_CONFIGS):
        B = any_robot.mass_matrix(q)
        assert np.allclose(B, B.T, atol=1e-12)
        assert np.linalg.eigvalsh(B).min() > 0.0


def test_armature_is_on_the_mass_matrix_diagonal(panda):
    q = panda.home
    bare = load_robot("panda")
    bare.pin_model.armature[:] = 0.0
    assert np.allclose(np.diag(panda.mass_matrix(q) - bare.mass_matrix(q)), panda.armature, atol=1e-12)


def test_bdot_minus_two_c_is_skew_symmetric(any_robot):
    rng = np.random.default_rng(1)
    h = 1e-6
    for q in random_configurations(any_robot, N_CONFIGS, seed=1):
        qd = rng.normal(0.0, 1.0, any_robot.n)
        Bdot = (any_robot.mass_matrix(q + h * qd) - any_robot.mass_matrix(q - h * qd)) / (2 * h)
        N = Bdot - 2.0 * any_robot.coriolis_matrix(q, qd)
        assert np.abs(N + N.T).max() < 1e-6 * max(1.0, np.abs(Bdot).max())


def test_gravity_is_the_gradient_of_potential_energy(any_robot):
    h = 1e-6
    for q in random_configurations(any_robot, N_CONFIGS, seed=2):
        grad = np.array([(any_robot.potential_energy(q + h * e) - any_robot.potential_energy(q - h * e)) / (2 * h)
                         for e in np.eye(any_robot.n)])
        assert np.allclose(any_robot.gravity(q), grad, atol=1e-6)


def test_inverse_dynamics_is_the_sum_of_its_terms(any_robot):
    rng = np.random.default_rng(3)
    for q in random_configurations(any_robot, 10, seed=3):
        qd, qdd = rng.normal(size=(2, any_robot.n))
        expected = (any_robot.mass_matrix(q) @ qdd + any_robot.coriolis_matrix(q, qd) @ qd
                    + any_robot.gravity(q) + any_robot.friction_torque(qd))
        assert np.allclose(any_robot.inverse_dynamics(q, qd, qdd), expected, atol=1e-9)


def _rotation_fd(model, q, dq, h):
    R1 = model.tcp_pose(q + h * dq).rotation
    R0 = model.tcp_pose(q - h * dq).rotation
    return pin.log3(R1 @ R0.T) / (2 * h)


def test_tcp_jacobian_matches_finite_differences(any_robot):
    h = 1e-6
    for q in random_configurations(any_robot, N_CONFIGS, seed=4):
        J = any_robot.tcp_jacobian(q)
        for i, e in enumerate(np.eye(any_robot.n)):
            dp = (any_robot.tcp_pose(q + h * e).position - any_robot.tcp_pose(q - h * e).position) / (2 * h)
            assert np.allclose(J[:3, i], dp, atol=1e-7)
            assert np.allclose(J[3:, i], _rotation_fd(any_robot, q, e, h), atol=1e-7)


def test_jdot_qd_matches_finite_differences(any_robot):
    rng = np.random.default_rng(5)
    h = 1e-6
    for q in random_configurations(any_robot, N_CONFIGS, seed=5):
        qd = rng.normal(0.0, 1.0, any_robot.n)
        Jdot = (any_robot.tcp_jacobian(q + h * qd) - any_robot.tcp_jacobian(q - h * qd)) / (2 * h)
        assert np.allclose(any_robot.tcp_jdot_qd(q, qd), Jdot @ qd, atol=1e-6)


def test_capsule_point_jacobians_match_finite_differences(any_robot):
    rng = np.random.default_rng(6)
    h = 1e-6
    for q in random_configurations(any_robot, N_CONFIGS, seed=6):
        index = int(rng.integers(len(any_robot.capsules)))
        s = float(rng.uniform())

        def point(qq):
            seg = any_robot.capsule_segments(qq)[index]
            return seg[0] + s * (seg[1] - seg[0])

        J = any_robot.capsule_point_jacobian(q, index, s)
        fd = np.column_stack([(point(q + h * e) - point(q - h * e)) / (2 * h) for e in np.eye(any_robot.n)])
        assert np.allclose(J, fd, atol=1e-7)


def test_capsules_enclose_the_collision_geometry(panda):
    model = panda.pin_model
    for obj in panda.geometry_model.geometryObjects:
        if obj.parentJoint == 0:
            continue
        frame = model.frames[obj.parentFrame]
        link = panda._owner_link(frame.name)
        capsule = next(c for c in panda.capsules if c.link == link)
        link_in_joint = model.frames[model.getFrameId(link, pin.FrameType.BODY)].placement
        spheres = geometry_spheres(obj.geometry, (link_in_joint.inverse() * obj.placement).homogeneous)
        assert capsule_contains(capsule.a, capsule.b, capsule.radius, spheres, tol=1e-9), obj.name


def test_panda_is_built_as_specified(panda):
    assert panda.n == 7
    assert panda.tcp_frame == "panda_hand_tcp"
    assert "panda_finger_joint1" not in panda.joint_names
    assert {c.link for c in panda.capsules} == {f"panda_link{i}" for i in range(1, 8)} | {"panda_hand"}
    assert np.all(panda.qdd_max > 0) and np.all(panda.tau_max == [87, 87, 87, 87, 12, 12, 12])


def test_ur5_loads_with_six_joints(ur5):
    assert ur5.n == 6 and ur5.tcp_frame == "tool0"


def test_continuous_joint_coordinates_round_trip(my_arm):
    assert my_arm.nq_pinocchio == my_arm.n + 1
    assert my_arm.continuous.tolist() == [True, False, False]
    assert my_arm.q_min[0] == -np.inf and my_arm.q_max[0] == np.inf
    q = np.array([2.5, 0.3, -0.4])
    config = my_arm.configuration(q)
    assert np.allclose(config[:2], [np.cos(2.5), np.sin(2.5)])
    assert np.allclose(my_arm.coordinates(config), q)


def test_bad_robot_name_lists_the_bundled_robots():
    with pytest.raises(RobotModelError, match=r"unknown robot 'pandaa'; bundled robots are 'kinova', 'panda', 'talos_arm', 'ur10', 'ur3', 'ur5', 'xarm7' or 'z1' \(or give a URDF path and a TCP frame\)"):
        load_robot("pandaa")


def test_missing_tcp_frame_lists_the_links():
    with pytest.raises(RobotModelError) as err:
        robot_from_urdf(MY_ARM_URDF, tcp="flange", locked_joints=["gripper_joint"])
    assert str(err.value).startswith("TCP frame 'flange' is not a link of my_arm.urdf; links are ")
    assert "'tool'" in str(err.value) and "'link3'" in str(err.value)


def test_missing_urdf_file_is_named(tmp_path):
    missing = tmp_path / "nope.urdf"
    with pytest.raises(RobotModelError, match=f"URDF file '{missing}' does not exist"):
        robot_from_urdf(missing, tcp="tool")


def test_unknown_locked_joint_lists_movable_joints():
    with pytest.raises(RobotModelError, match=r"locked joint 'grip' is not a movable joint of my_arm.urdf; "
                                              r"movable joints are 'j1', 'j2', 'j3' or 'gripper_joint'"):
        robot_from_urdf(MY_ARM_URDF, tcp="tool", locked_joints=["grip"])


def test_robot_file_with_explicit_capsules(tmp_path):
    robot = tmp_path / "arm.toml"
    robot.write_text(f'''
name = "arm"
urdf = "{MY_ARM_URDF}"
tcp = "tool"
locked_joints = ["gripper_joint"]
acceleration_limits = [4.0, 5.0, 6.0]
[[capsules]]
link = "link2"
a = [0.0, 0.0, 0.0]
b = [0.0, 0.0, 0.3]
radius = 0.05
''')
    model = load_robot(robot)
    assert [c.link for c in model.capsules] == ["link2"]
    assert np.allclose(model.qdd_max, [4, 5, 6])
    seg = model.capsule_segments(np.zeros(3))[0]
    assert np.allclose(seg, [[0, 0, 0.3], [0, 0, 0.6]])


def test_robot_file_errors_name_the_key(tmp_path):
    robot = tmp_path / "arm.toml"
    robot.write_text(f'name = "arm"\nurdf = "{MY_ARM_URDF}"\ntcp = "tool"\nacceleration_limit = 3\n')
    with pytest.raises(ConfigError, match=r"^arm.toml: acceleration_limit = 3: unknown key; allowed keys are "):
        load_robot(robot)
    robot.write_text(f'name = "arm"\nurdf = "{MY_ARM_URDF}"\ntcp = "tool"\n'
                     'locked_joints = ["gripper_joint"]\nacceleration_limits = [1, 2]\n')
    with pytest.raises(ConfigError, match=r"robot.acceleration_limits = \[1.0, 2.0\]: must have 3 entries, has 2"):
        load_robot(robot)


# -- every robot model is checked on load: moving links need a mass and an inertia ------------
_INERTIA = '<inertia ixx="0.002" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.0005"/>'


def _two_link_urdf(l2: str, welded: str = "") -> str:
    return f"""<robot name="mini">
  <link name="base"><inertial><mass value="2"/>{_INERTIA}</inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.1"/>
    <axis xyz="0 0 1"/><limit lower="-2" upper="2" effort="20" velocity="2"/></joint>
  <link name="l1"><inertial><origin xyz="0 0 0.1"/><mass value="0.5"/>{_INERTIA}</inertial></link>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0 0 0.2"/>
    <axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="20" velocity="2"/></joint>
  <link name="l2">{l2}<collision><origin xyz="0 0 0.1"/><geometry><box size="0.05 0.05 0.2"/></geometry></collision></link>
  <joint name="tool_joint" type="fixed"><parent link="l2"/><child link="tool"/><origin xyz="0 0 0.2"/></joint>
  <link name="tool">{welded}</link>
</robot>
"""


@pytest.mark.parametrize("l2, message", [
    ("", r"^link 'l2' of a.urdf is moved by joint 'j2' but has no <inertial> \(nor does anything welded to it\)"),
    (f'<inertial><mass value="0"/>{_INERTIA.replace("0.002", "0").replace("0.0005", "0")}</inertial>',
     r"^link 'l2' of a.urdf is moved by joint 'j2' but has mass 0 kg and principal inertias 0, 0, 0 kg m\^2"),
    (f'<inertial><mass value="-2"/>{_INERTIA}</inertial>', r"^link 'l2' of a.urdf has mass -2 kg: a mass must be"),
    ('<inertial><mass value="1"/>' + _INERTIA.replace('ixx="0.002"', 'ixx="0.05"') + '</inertial>',
     r"^link 'l2' of a.urdf has an inertia tensor with principal moments .* A \+ B >= C"),
    ('<inertial><mass value="1"/><inertia ixx="a"/></inertial>', r"^link 'l2' of a.urdf: its <inertial> holds a value"),
])
def test_a_moving_link_without_mass_or_inertia_is_an_error_naming_it(tmp_path, l2, message):
    path = tmp_path / "a.urdf"
    path.write_text(_two_link_urdf(l2))
    with pytest.raises(RobotModelError, match=message):
        robot_from_urdf(path, tcp="tool")


def test_mass_welded_to_a_moving_link_counts_and_the_plant_matches_the_model(tmp_path):
    """l2 has no <inertial> but its welded tool has one: accepted. The simulated robot makes up
    no mass from collision geometry (the link without <inertial> has none there either), so
    plant and model weigh the same."""
    from leadthrough.sim.mujoco_model import build_mujoco

    path = tmp_path / "a.urdf"
    path.write_text(_two_link_urdf("", welded=f'<inertial><mass value="0.7"/>{_INERTIA}</inertial>'))
    model = robot_from_urdf(path, tcp="tool")
    mj, _, _ = build_mujoco(model, 1e-3)
    pin_mass = sum(model.pin_model.inertias[j].mass for j in range(1, model.pin_model.njoints))
    assert pin_mass == pytest.approx(1.2)
    assert float(mj.body_mass[2:].sum()) == pytest.approx(pin_mass, abs=1e-12)


_NOT_PHYSICAL = ('<inertial><mass value="0.01"/><inertia ixx="-3.5e-8" ixy="0" ixz="0" iyy="3.5e-8" iyz="0" '
                 'izz="9e-8"/></inertial>')  # TIAGo's base_antenna_left_link
_L2 = f'<inertial><origin xyz="0 0 0.1"/><mass value="0.5"/>{_INERTIA}</inertial>'


def _with_antenna(text: str) -> str:
    return text.replace("</robot>", '<joint name="antenna_joint" type="fixed"><parent link="base"/>'
                        f'<child link="antenna"/></joint><link name="antenna">{_NOT_PHYSICAL}</link></robot>')


def test_a_link_welded_to_the_base_may_carry_any_inertia(tmp_path):
    """The antenna never moves: the model and the simulated robot take the URDF; the same
    inertia on the tool (it moves with j2) is refused, and locking j1 welds l1 to the base."""
    from leadthrough.sim.mujoco_model import build_mujoco

    path = tmp_path / "a.urdf"
    path.write_text(_with_antenna(_two_link_urdf(_L2)))
    model = robot_from_urdf(path, tcp="tool")
    mj, _, _ = build_mujoco(model, 1e-3)
    assert model.n == 2 and mj.nv == 2
    moving = mj.body_weldid != 0
    assert float(mj.body_mass[moving].sum()) == pytest.approx(0.5 + 0.5, abs=1e-12)
    assert float(mj.body_mass[~moving].sum()) == 0.0  # the base and the antenna act on nothing
    path.write_text(_with_antenna(_two_link_urdf(_L2, welded=_NOT_PHYSICAL)))
    with pytest.raises(RobotModelError, match=r"^link 'tool' of a.urdf has an inertia tensor with principal moments"):
        robot_from_urdf(path, tcp="tool")
    bad_l1 = _two_link_urdf(_L2).replace(f'<mass value="0.5"/>{_INERTIA}</inertial></link>\n  <joint name="j2"',
                                        f'<mass value="0.01"/>{_NOT_PHYSICAL[28:]}</link>\n  <joint name="j2"', 1)
    assert bad_l1 != _two_link_urdf(_L2)
    path.write_text(bad_l1)
    with pytest.raises(RobotModelError, match=r"^link 'l1' of a.urdf has an inertia tensor"):
        robot_from_urdf(path, tcp="tool")
    locked = robot_from_urdf(path, tcp="tool", locked_joints=["j1"])
    assert locked.n == 1 and build_mujoco(locked, 1e-3)[0].nv == 1


def test_static_links_are_the_ones_welded_to_the_root():
    from leadthrough.robot.urdf_tree import static_links

    tree = {"a": ("fixed", "world", "base"), "j1": ("revolute", "base", "l1"), "f": ("fixed", "l1", "tool"),
            "g": ("fixed", "base", "antenna"), "w": ("continuous", "base", "wheel"), "h": ("fixed", "wheel", "cap")}
    assert static_links(tree) == {"world", "base", "antenna"}
    assert static_links(tree, ["w"]) == {"world", "base", "antenna", "wheel", "cap"}
    assert static_links(tree, ["j1", "w"]) == {"world", "base", "antenna", "wheel", "cap", "l1", "tool"}
