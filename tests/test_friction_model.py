"""Friction model F(qd) = Fv qd + Fs sat(qd / eps) and its TOML round trip."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from leadthrough.errors import ConfigError
from leadthrough.robot import FrictionParameters
from leadthrough.io.friction_file import load_friction, save_friction

finite = st.floats(-10.0, 10.0, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(qd=finite, fv=st.floats(0, 5), fs=st.floats(0, 5))
def test_torque_is_viscous_plus_saturated_static(qd, fv, fs):
    f = FrictionParameters([fv], [fs])
    tau = f.torque(np.array([qd]))[0]
    static = fs * qd / 0.01 if abs(qd) <= 0.01 else fs * np.sign(qd)
    assert tau == pytest.approx(fv * qd + static, abs=1e-12)


def test_regressor_reproduces_the_torque():
    rng = np.random.default_rng(0)
    f = FrictionParameters(rng.uniform(0, 1, 4), rng.uniform(0, 1, 4))
    qd = rng.normal(0, 0.05, (20, 4))
    reg = f.regressor(qd)
    theta = np.stack([f.viscous, f.static], axis=-1)
    assert np.allclose(np.einsum("tij,ij->ti", reg, theta), np.array([f.torque(v) for v in qd]))


def test_toml_round_trip(tmp_path):
    f = FrictionParameters([0.1, 0.2], [0.3, 0.4], velocity_eps=0.02)
    save_friction(f, tmp_path / "friction.toml", joint_names=("a", "b"), robot="x")
    g = load_friction(tmp_path / "friction.toml", n=2)
    assert np.array_equal(g.viscous, f.viscous) and np.array_equal(g.static, f.static)
    assert g.velocity_eps == 0.02


def test_negative_coefficients_are_rejected():
    with pytest.raises(ConfigError, match=r"friction.static = \[0.1, -0.2\]: every entry must be >= 0"):
        FrictionParameters([0.1, 0.2], [0.1, -0.2])


# -- per-joint transition velocity (identified eps) -------------------------------------------
@settings(max_examples=200, deadline=None)
@given(qd=st.lists(finite, min_size=3, max_size=3), eps=st.lists(st.floats(1e-4, 5.0), min_size=3, max_size=3),
       fv=st.floats(0, 5), fs=st.floats(0, 5))
def test_per_joint_eps_gives_each_joint_its_own_saturated_static_term(qd, eps, fv, fs):
    f = FrictionParameters([fv] * 3, [fs] * 3, velocity_eps=eps)
    tau = f.torque(np.array(qd))
    for i in range(3):
        static = fs * qd[i] / eps[i] if abs(qd[i]) <= eps[i] else fs * np.sign(qd[i])
        assert tau[i] == pytest.approx(fv * qd[i] + static, rel=1e-12, abs=1e-12)
    assert np.array_equal(f.eps_per_joint, eps)


def test_per_joint_eps_values():
    f = FrictionParameters([0.5, 0.0], [1.0, 2.0], velocity_eps=[0.1, 1.0])
    assert f.torque(np.array([0.05, 0.5])) == pytest.approx([0.5 * 0.05 + 0.5, 1.0])
    assert f.torque(np.array([-0.2, -2.0])) == pytest.approx([-0.1 - 1.0, -2.0])
    assert FrictionParameters([0.1], [0.2]).eps_per_joint.tolist() == [0.01]


def test_per_joint_eps_round_trips_through_toml(tmp_path):
    f = FrictionParameters([0.1, 0.2], [0.3, 0.4], velocity_eps=[0.005, 1.07])
    save_friction(f, tmp_path / "friction.toml", joint_names=("a", "b"), robot="x")
    g = load_friction(tmp_path / "friction.toml", n=2)
    assert np.array_equal(g.velocity_eps, [0.005, 1.07])
    assert g.torque(np.array([0.5, 0.5])) == pytest.approx(f.torque(np.array([0.5, 0.5])))


@pytest.mark.parametrize("eps, message", [
    ([0.01, 0.0], r"friction.velocity_eps = \[0.01, 0.0\]: every entry must be > 0"),
    ([0.01], r"friction.velocity_eps = \[0.01\]: must have 2 entries, has 1"),
])
def test_bad_per_joint_eps_is_rejected_naming_the_field(eps, message):
    with pytest.raises(ConfigError, match=message):
        FrictionParameters([0.1, 0.2], [0.1, 0.2], velocity_eps=eps)


def test_a_file_eps_beyond_ten_rad_per_s_is_rejected(tmp_path):
    path = tmp_path / "friction.toml"
    path.write_text('format = "leadthrough-friction"\nversion = 1\nviscous = [0.1, 0.1]\n'
                    'static = [0.1, 0.1]\nvelocity_eps = [0.01, 20.0]\n')
    with pytest.raises(ConfigError, match=r"friction.toml.velocity_eps = \[0.01, 20.0\]: every entry must be in"):
        load_friction(path, n=2)
