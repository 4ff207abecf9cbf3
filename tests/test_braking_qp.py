"""Braking to rest within the joints' acceleration bounds (motion/braking_qp.py)."""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from leadthrough.motion.braking_qp import brake_joints, brake_reference

DT = 0.004  # [s]


@settings(max_examples=300, deadline=None)
@given(qd=st.lists(st.floats(-3.0, 3.0), min_size=1, max_size=9),
       u_max=st.floats(5.0, 50.0))  # [rad/s^2] (at most 150 periods to rest)
def test_brake_reference_comes_to_rest_within_the_bounds_without_overshooting(qd, u_max):
    """Every joint slows at most u_max [rad/s^2], never reverses, and the reference is at rest
    (qd_ref exactly 0, True returned) within ceil(max |qd| / (u_max dt)) + 1 periods; q_ref
    follows eqs. (28), (29) period by period."""
    qd_ref = np.array(qd)
    n = qd_ref.size
    q_ref = np.zeros(n)
    u = np.zeros(n)
    lo, hi = np.full(n, -u_max), np.full(n, u_max)
    sign = np.sign(qd_ref)
    bound = math.ceil(np.abs(qd_ref).max() / (u_max * DT)) + 1
    for k in range(bound + 1):
        q_before, qd_before = q_ref.copy(), qd_ref.copy()
        done = brake_reference(q_ref, qd_ref, u, DT, lo, hi)
        assert np.all(np.abs(u) <= u_max)
        assert np.all(qd_ref * sign >= -1e-15)  # no joint reverses
        np.testing.assert_allclose(q_ref, q_before + DT * qd_before + 0.5 * DT * DT * u, rtol=1e-14, atol=1e-15)
        if not done:
            np.testing.assert_allclose(qd_ref, qd_before + DT * u, rtol=1e-14, atol=1e-15)
        if done:
            assert np.all(qd_ref == 0.0)
            break
    assert done and k <= bound, (k, bound)


def test_brake_joints_stops_in_one_period_when_the_bounds_allow():
    out = np.zeros(2)
    brake_joints(np.array([0.01, -0.02]), DT, np.full(2, -10.0), np.full(2, 10.0), out)
    np.testing.assert_allclose(out, [-2.5, 5.0])
