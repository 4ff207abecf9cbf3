"""The native reference kinematics (src/native/kinematics.cpp) against ReferenceKinematics
(motion/kinematics.py), its specification, on every robot: the TCP pose, J, Jdot, Jdot qd,
the twist, the capsule end points and their Jacobians within 1e-12 (the same Pinocchio
algorithms, compiled in the core instead of the wheel: rounding-level differences); the
native J, Jdot and capsule Jacobians against finite differences of the native forward
kinematics; the Pinocchio data the obstacle rows read; no allocation in the update."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import leadthrough._native as native
from leadthrough.motion.kinematics import ReferenceKinematics
from leadthrough.motion.native import NativeReferenceKinematics

from conftest import random_configurations

TOL = 1e-12
OUTPUTS = ("position", "rotation", "J", "Jdot", "jdot_qd", "twist", "segments", "segment_jacobians")


@pytest.fixture(scope="module", params=["panda", "ur5", "my_arm"])
def robot(request):
    return request.getfixturevalue(request.param)


@pytest.fixture(scope="module")
def pair(robot):
    return ReferenceKinematics(robot), NativeReferenceKinematics(robot)


def _agree(py, nat, tol=TOL):
    for name in OUTPUTS:
        a, b = getattr(py, name), getattr(nat, name)
        assert b.shape == a.shape, name
        np.testing.assert_allclose(b, a, rtol=tol, atol=tol, err_msg=name)


def test_outputs_match_at_random_states(robot, pair):
    py, nat = pair
    rng = np.random.default_rng(0)
    for q in random_configurations(robot, 200):
        qd = rng.normal(0.0, 1.5, robot.n)
        py.update(q, qd)
        nat.update(q, qd)
        _agree(py, nat)


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), scale=st.sampled_from([0.0, 1e-8, 1.0, 10.0]),
       far=st.booleans())
def test_outputs_match_hypothesis(panda, seed, scale, far):
    """Zero, tiny and fast velocities; poses far outside the limits (the references never go
    there, the kinematics do not care)."""
    py, nat = ReferenceKinematics(panda), NativeReferenceKinematics(panda)
    rng = np.random.default_rng(seed)
    q = rng.normal(0.0, 10.0 if far else 1.0, panda.n)
    qd = scale * rng.normal(0.0, 1.0, panda.n)
    py.update(q, qd)
    nat.update(q, qd)
    _agree(py, nat, tol=1e-11 if far else TOL)


def test_non_finite_states_give_non_finite_outputs_and_recover(panda):
    py, nat = ReferenceKinematics(panda), NativeReferenceKinematics(panda)
    q = np.array(panda.home, dtype=float)
    for bad in (np.nan, np.inf):
        q_bad = q.copy()
        q_bad[2] = bad
        py.update(q_bad, np.zeros(panda.n))
        nat.update(q_bad, np.zeros(panda.n))
        assert not np.all(np.isfinite(nat.position)) and not np.all(np.isfinite(py.position))
        py.update(q, np.ones(panda.n))
        nat.update(q, np.ones(panda.n))
        _agree(py, nat)


def _fk(nat, q):
    nat.update(q, np.zeros(q.size))
    return nat.position.copy(), nat.rotation.copy(), nat.segments.copy(), nat.J.copy()


def test_native_jacobians_match_finite_differences_of_the_native_kinematics(robot):
    nat = NativeReferenceKinematics(robot)
    rng = np.random.default_rng(1)
    h = 1e-6
    for q in random_configurations(robot, 30, seed=1):
        qd = rng.normal(0.0, 1.0, robot.n)
        nat.update(q, qd)
        J, Jdot, seg_J = nat.J.copy(), nat.Jdot.copy(), nat.segment_jacobians.copy()
        jdot_qd, twist = nat.jdot_qd.copy(), nat.twist.copy()
        np.testing.assert_allclose(twist, J @ qd, atol=1e-12)
        np.testing.assert_allclose(jdot_qd, Jdot @ qd, atol=1e-12)
        for i, e in enumerate(np.eye(robot.n)):
            p1, R1, s1, _ = _fk(nat, q + h * e)
            p0, R0, s0, _ = _fk(nat, q - h * e)
            np.testing.assert_allclose(J[:3, i], (p1 - p0) / (2 * h), atol=1e-7)
            np.testing.assert_allclose(J[3:, i], pin.log3(R1 @ R0.T) / (2 * h), atol=1e-7)
            np.testing.assert_allclose(seg_J[..., i], (s1 - s0) / (2 * h), atol=1e-7)
        # Jdot = d/dt J(q + t qd)
        J1 = _fk(nat, q + h * qd)[3]
        J0 = _fk(nat, q - h * qd)[3]
        np.testing.assert_allclose(Jdot, (J1 - J0) / (2 * h), atol=1e-7)


def test_the_data_the_obstacle_rows_read_is_the_python_blocks(panda):
    py, nat = ReferenceKinematics(panda), NativeReferenceKinematics(panda)
    rng = np.random.default_rng(2)
    for q in random_configurations(panda, 20, seed=3):
        qd = rng.normal(0.0, 1.0, panda.n)
        py.update(q, qd)
        nat.update(q, qd)
        q[:] = 0.0   # the caller's arrays may change after the update
        for j in range(1, panda.pin_model.njoints):
            np.testing.assert_array_equal(nat.data.oMi[j].homogeneous, py.data.oMi[j].homogeneous)
        np.testing.assert_array_equal(nat.data.J, py.data.J)
        np.testing.assert_array_equal(nat.data.dJ, py.data.dJ)
        np.testing.assert_array_equal(nat.data.oMf[panda.tcp_frame_id].homogeneous,
                                      py.data.oMf[panda.tcp_frame_id].homogeneous)


def test_without_capsules(panda):
    py, nat = ReferenceKinematics(panda, capsules=False), NativeReferenceKinematics(panda, capsules=False)
    q = np.array(panda.home, dtype=float)
    py.update(q, np.ones(panda.n))
    nat.update(q, np.ones(panda.n))
    _agree(py, nat)
    assert nat.segments.shape == (0, 2, 3)


def test_native_kinematics_allocate_nothing(robot):
    nat = NativeReferenceKinematics(robot)
    rng = np.random.default_rng(4)
    qs = random_configurations(robot, 50, seed=4)
    native.reset_allocations_counted()
    for k in range(2000):
        nat.update(qs[k % 50], rng.normal(0.0, 1.0, robot.n))
    assert native.allocations_counted() == 0
    assert np.all(np.isfinite(nat.J))
