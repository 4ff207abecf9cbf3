"""The native joint bounds (src/native/joint_bounds.cpp) against JointAccelerationBounds
(motion/joint_bounds.py, eq. 26c), their specification: random limits (continuous joints
included), starts inside the margin band and outside the limits, states outside the viable
set, non-finite states, closed loops at the bounds; every output within 1e-12 relative (the
same operations in the same order: equal to the last bit in practice). No allocation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import leadthrough._native as native
from leadthrough.motion.joint_bounds import JointAccelerationBounds
from leadthrough.motion.native import NativeJointAccelerationBounds, NativeReferenceIntegrator
from leadthrough.motion.references import ReferenceIntegrator

TOL = 1e-12
FIELDS = ("lower", "upper", "q_lo", "q_hi", "q_min_inner", "q_max_inner", "qd_max", "qdd_max")


def _agree(py, nat):
    for name in FIELDS:
        np.testing.assert_allclose(getattr(nat, name), getattr(py, name), rtol=TOL, atol=TOL, err_msg=name)


def _pair(n, rng, dt, margin):
    q_min = rng.uniform(-3.0, -0.1, n)
    q_max = rng.uniform(0.1, 3.0, n)
    continuous = rng.random(n) < 0.25
    q_min[continuous], q_max[continuous] = -np.inf, np.inf
    qd_max, qdd_max = rng.uniform(0.2, 3.0, n), rng.uniform(1.0, 30.0, n)
    args = (q_min, q_max, qd_max, qdd_max, dt)
    return (JointAccelerationBounds(*args, position_margin=margin),
            NativeJointAccelerationBounds(*args, position_margin=margin), q_min, q_max, qd_max)


@settings(max_examples=300, deadline=None)
@given(n=st.integers(1, 9), seed=st.integers(0, 2**32 - 1), dt=st.sampled_from([0.001, 0.004, 0.01]),
       margin=st.sampled_from([0.0, 0.01, 0.05]), policy=st.sampled_from(["random", "lower", "upper"]))
def test_bounds_match_on_closed_loops(n, seed, dt, margin, policy):
    """From a start anywhere (inside the band, on or past a limit), following the bounds."""
    rng = np.random.default_rng(seed)
    py, nat, q_min, q_max, qd_max = _pair(n, rng, dt, margin)
    lo_start = np.where(np.isfinite(q_min), q_min - 0.02, -4.0)
    hi_start = np.where(np.isfinite(q_max), q_max + 0.02, 4.0)
    refs = ReferenceIntegrator(n, dt)
    refs.reset(rng.uniform(lo_start, hi_start), rng.uniform(-1.5, 1.5, n) * qd_max)
    py.reset(refs.q)
    nat.reset(refs.q)
    _agree(py, nat)
    for _ in range(80):
        lo, hi = py.update(refs.q, refs.qd)
        nlo, nhi = nat.update(refs.q, refs.qd)
        assert nlo is nat.lower and nhi is nat.upper
        _agree(py, nat)
        u = {"random": rng.uniform(lo, hi), "lower": lo, "upper": hi}[policy]
        refs.step(u)


@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
@settings(max_examples=500, deadline=None)
@given(n=st.integers(1, 7), seed=st.integers(0, 2**32 - 1), dt=st.sampled_from([0.001, 0.004]),
       special=st.sampled_from([np.nan, np.inf, -np.inf, 1e300, 0.0]), where=st.integers(0, 3))
def test_bounds_match_at_arbitrary_and_non_finite_states(n, seed, dt, special, where):
    rng = np.random.default_rng(seed)
    py, nat, *_ = _pair(n, rng, dt, 0.01)
    for k in range(6):
        q, qd = rng.normal(0.0, 3.0, n), rng.normal(0.0, 5.0, n)
        if k == 3:
            (q if where % 2 else qd)[rng.integers(n)] = special
        if where == 3 and k == 4:
            py.reset(q)
            nat.reset(q)
        py.update(q, qd)
        nat.update(q, qd)
        _agree(py, nat)


def test_references_match():
    rng = np.random.default_rng(4)
    for n, dt in ((7, 0.004), (6, 0.001), (1, 0.01)):
        py, nat = ReferenceIntegrator(n, dt), NativeReferenceIntegrator(n, dt)
        for k in range(3000):
            if k % 500 == 0:
                q0, qd0 = rng.normal(size=n), (None if k % 1000 else rng.normal(size=n))
                py.reset(q0, qd0)
                nat.reset(q0, qd0)
            u = rng.normal(0.0, 10.0, n)
            if k == 1777:
                u[0] = np.nan
            py.step(u)
            nat.step(u)
            for name in ("q", "qd", "u"):
                np.testing.assert_allclose(getattr(nat, name), getattr(py, name), rtol=TOL, atol=TOL)
        nat.step(nat.u)   # u may alias the integrator's own buffer
        py.step(py.u)
        np.testing.assert_allclose(nat.q, py.q, rtol=TOL, atol=TOL)
        assert nat.dt == py.dt


def test_native_bounds_and_references_allocate_nothing():
    rng = np.random.default_rng(5)
    py, nat, *_ = _pair(7, rng, 0.004, 0.01)
    refs = NativeReferenceIntegrator(7, 0.004)
    refs.reset(np.zeros(7))
    nat.reset(refs.q)
    native.reset_allocations_counted()
    for _ in range(3000):
        lo, hi = nat.update(refs.q, refs.qd)
        refs.step(hi)
    assert native.allocations_counted() == 0
    assert np.abs(refs.q).max() > 0.0
