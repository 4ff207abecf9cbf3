"""The MuJoCo plant: dynamics agree with the Pinocchio model, the servo holds, pushes are felt."""

from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from leadthrough.errors import ConfigError
from leadthrough.io.robot_files import bundled_robot_names, load_robot
from leadthrough.sim import Plant, PlantConfig

from conftest import USER_ARMS, random_configurations


@pytest.fixture(scope="module")
def plants(panda, ur5, my_arm):
    return {m.name: Plant(m, PlantConfig()) for m in (panda, ur5, my_arm)}


@pytest.mark.parametrize("name", ["panda", "ur5", "my_arm"])
def test_model_inverse_dynamics_matches_mj_inverse(plants, name):
    plant = plants[name]
    model = plant.model
    rng = np.random.default_rng(0)
    for q in random_configurations(model, 30):
        # stay off the joint limits: MuJoCo would add limit constraint forces
        q = np.clip(q, model.q_min + 0.05, model.q_max - 0.05)
        qd, qdd = rng.normal(0.0, 1.0, (2, model.n))
        tau_model = model.inverse_dynamics(q, qd, qdd, friction=False)
        tau_mujoco = plant.true_dynamics(q, qd, qdd)
        assert np.linalg.norm(tau_model - tau_mujoco) <= 1e-6 * np.linalg.norm(tau_mujoco)


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_holding_servo_keeps_the_tcp_within_a_tenth_of_a_millimetre(panda, ur5, name):
    model = {"panda": panda, "ur5": ur5}[name]
    plant = Plant(model, PlantConfig(viscous=0.5, static=0.5))
    p0, _ = plant.tcp_pose()
    worst = 0.0
    for k in range(5000):  # 5 s at 1 kHz
        plant.step()
        if k % 50 == 0:
            worst = max(worst, np.linalg.norm(plant.tcp_pose()[0] - p0))
    worst = max(worst, np.linalg.norm(plant.tcp_pose()[0] - p0))
    assert plant.time == pytest.approx(5.0)
    assert worst < 1e-4


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_push_at_the_tcp_is_j_transpose_wrench(plants, name):
    plant = plants[name]
    model = plant.model
    plant.reset(model.home)
    wrench = np.array([20.0, -5.0, 3.0, 0.5, -0.2, 0.1])
    plant.set_wrench(wrench[:3], wrench[3:])
    sample = plant.step()
    J = model.tcp_jacobian(model.home)
    assert np.allclose(sample.tau_ext_true, J.T @ wrench, atol=1e-9)
    assert np.array_equal(sample.wrench, wrench)


def test_servo_torque_balances_a_steady_push(panda):
    plant = Plant(panda, PlantConfig())
    force = np.array([20.0, 0.0, 0.0])
    plant.set_wrench(force, np.zeros(3))
    for _ in range(1000):
        sample = plant.step()
    expected = panda.gravity(sample.q) - panda.tcp_jacobian(sample.q).T @ np.r_[force, 0, 0, 0]
    assert np.allclose(sample.tau, expected, atol=0.05)


ARMS_WITH_USER_FILES = [*bundled_robot_names(), *USER_ARMS]


@pytest.mark.parametrize("arm", ARMS_WITH_USER_FILES)
def test_ground_truth_twist_is_j_qd_and_the_tcp_s_own_motion(arm):
    """The truth twist is the TCP frame's, on every arm, also where the TCP link's centre of
    mass lies elsewhere (z1's gripper 48 mm, PR2's tool frame 0.18 m): J qd, and its linear
    part the finite difference of the TCP position."""
    model = load_robot(arm)
    plant = Plant(model, PlantConfig())
    rng = np.random.default_rng(3)
    plant.reset(model.home, qd0=0.3 * rng.standard_normal(model.n))
    for _ in range(7):
        sample = plant.step()
    twist, position = plant.tcp_twist(), plant.tcp_pose()[0]
    assert np.allclose(twist, model.tcp_jacobian(sample.q_true) @ sample.qd_true, atol=1e-12)
    assert np.allclose(position, model.tcp_pose(sample.q_true).position, atol=1e-12)
    h = 1e-7
    moved = model.tcp_pose(sample.q_true + h * sample.qd_true).position
    np.testing.assert_allclose(twist[:3], (moved - position) / h, atol=1e-6)


def test_truth_perturbation_is_seeded_and_bounded(panda):
    a = Plant(panda, PlantConfig(inertia_error=0.05, seed=3))
    b = Plant(panda, PlantConfig(inertia_error=0.05, seed=3))
    c = Plant(panda, PlantConfig(inertia_error=0.05, seed=4))
    nominal = Plant(panda, PlantConfig())
    assert np.array_equal(a.mj_model.body_mass, b.mj_model.body_mass)
    assert not np.array_equal(a.mj_model.body_mass, c.mj_model.body_mass)
    moving = nominal.mj_model.body_mass > 0
    ratio = a.mj_model.body_mass[moving] / nominal.mj_model.body_mass[moving]
    assert np.all(np.abs(ratio - 1) <= 0.05) and np.any(np.abs(ratio - 1) > 0.01)
    assert np.allclose(a.mj_model.dof_armature[:7], panda.armature)


def test_noise_has_the_configured_spread(panda):
    plant = Plant(panda, PlantConfig(torque_noise=0.05, encoder_noise=1e-5, seed=2))
    tau = np.array([plant.step().tau.copy() for _ in range(3000)])
    q = np.array([plant.step().q.copy() for _ in range(3000)])
    assert np.std(tau - tau.mean(axis=0), axis=0) == pytest.approx(np.full(7, 0.05), rel=0.1)
    assert np.std(q - q.mean(axis=0), axis=0) == pytest.approx(np.full(7, 1e-5), rel=0.1)


def test_driving_into_an_obstacle_is_counted_as_contact(panda):
    tcp = panda.tcp_pose(panda.home).position
    box = SimpleNamespace(kind="box", center=tcp + [0.1, 0.0, 0.0], size=[0.05, 0.3, 0.3])
    plant = Plant(panda, PlantConfig(), [box])
    assert plant.min_obstacle_distance() > 0.01
    J = panda.tcp_jacobian(panda.home)
    qd = np.linalg.pinv(J) @ np.array([0.1, 0, 0, 0, 0, 0])  # TCP at 0.1 m/s towards +x
    contacts = 0
    q = panda.home.copy()
    for _ in range(1500):
        q = q + qd * plant.dt
        plant.set_reference(q, qd)
        contacts += plant.step().contacts > 0
    assert contacts > 0
    assert plant.min_obstacle_distance() <= 0.0


def test_obstacle_distance_matches_geometry(panda):
    # a point obstacle straight above the TCP: distance to the hand is at most TCP distance
    tcp = panda.tcp_pose(panda.home).position
    point = SimpleNamespace(kind="point", point=tcp + [0.0, 0.0, -0.3])
    plant = Plant(panda, PlantConfig(), [point])
    d = plant.min_obstacle_distance()
    assert 0.0 < d <= 0.3 + 1e-9


def test_config_errors_name_the_field():
    with pytest.raises(ConfigError, match=r"plant.rate_hz = 10: must be in \[50, 20000\]"):
        PlantConfig(rate_hz=10)
    with pytest.raises(ConfigError, match=r"plant.servo_bandwidth_hz = 100: must be <= rate_hz / 10 = 25 for a stable discrete servo"):
        PlantConfig(rate_hz=250, servo_bandwidth_hz=100)


def test_the_default_servo_bandwidth_fits_the_plant_rate():
    """60 Hz by default; a plant too slow for it gets rate_hz / 10 instead of an error."""
    assert PlantConfig().servo_bandwidth == 60.0
    assert PlantConfig(rate_hz=500).servo_bandwidth == 50.0
    assert PlantConfig(rate_hz=500, servo_bandwidth_hz=20.0).servo_bandwidth == 20.0
    # the default follows the rate through dataclasses.replace (it is not stored)
    assert replace(PlantConfig(rate_hz=500), rate_hz=1000.0).servo_bandwidth == 60.0
    assert replace(PlantConfig(rate_hz=1000), rate_hz=300.0).servo_bandwidth == 30.0
    with pytest.raises(ConfigError, match=r"plant.servo_bandwidth_hz = 60: must be <= rate_hz / 10 = 50"):
        PlantConfig(rate_hz=500, servo_bandwidth_hz=60)
