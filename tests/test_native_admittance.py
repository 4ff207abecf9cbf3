"""The native admittance filters (src/native/admittance.cpp) against the Python blocks
(guidance/admittance.py, eqs. 10-13, 30, 31), their specification: the same random sequences
of starts, pushes (non-finite ones included), anti-windup overwrites (non-finite ones too) and
saturated pushes into both, every output within 1e-12; no allocation in the native cycle.

Tolerance: the 1-DOF filter runs the same floating-point operations in the same order (equal
to the last bit in practice); the orientations go through a 3 x 3 product (numpy/BLAS against
Eigen), which may sum in another order: rounding level, ~1e-16 per step."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import leadthrough._native as native
from leadthrough.errors import ConfigError
from leadthrough.guidance.admittance import PlainAdmittance6D, RotationAdmittance, TranslationAdmittance
from leadthrough.guidance.native import (NativeAdmittanceFilter, NativePlainAdmittance6D,
                                         NativeRotationAdmittance, NativeTranslationAdmittance)
from leadthrough.guidance.admittance import AdmittanceFilter

TOL = 1e-12
MANY = settings(max_examples=300, deadline=None)

pushes = st.one_of(st.floats(-200.0, 200.0), st.sampled_from([np.nan, np.inf, -np.inf, 1e6, -1e6, 0.0]))
gains = st.tuples(st.floats(1.0, 200.0), st.floats(1e-4, 0.02), st.floats(0.01, 0.99))  # D, dt, dt D / M
vectors = st.lists(st.floats(-2.0, 2.0), min_size=3, max_size=3).map(np.array)
odd = st.sampled_from([np.nan, np.inf, 1e300])


def _close(a, b):
    np.testing.assert_allclose(np.asarray(a, dtype=float), np.asarray(b, dtype=float), rtol=TOL, atol=TOL)


@MANY
@given(gains, st.lists(st.tuples(pushes, st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.booleans()), max_size=60))
def test_filter_matches(g, steps):
    damping, dt, ratio = g
    mass = dt * damping / ratio
    py, nat = AdmittanceFilter(mass, damping, dt), NativeAdmittanceFilter(mass, damping, dt)
    for mu, s, sd, over in steps:
        if over:
            py.overwrite(s, np.nan if s > 0.9 else sd)   # a non-finite overwrite is ignored
            nat.overwrite(s, np.nan if s > 0.9 else sd)
        _close(nat.update(mu), py.update(mu))
        _close((nat.sigma, nat.sigma_dot, nat.sigma_ddot), (py.sigma, py.sigma_dot, py.sigma_ddot))
    py.reset(0.3)
    nat.reset(0.3)
    assert (nat.sigma, nat.sigma_dot, nat.sigma_ddot) == (py.sigma, py.sigma_dot, py.sigma_ddot) == (0.3, 0.0, 0.0)


@MANY
@given(gains, vectors, st.lists(st.tuples(pushes, st.integers(0, 2), st.integers(0, 9), vectors, vectors),
                                min_size=1, max_size=60))
def test_translation_matches(g, p0, steps):
    damping, dt, ratio = g
    mass = dt * damping / ratio
    py, nat = TranslationAdmittance(mass, damping, dt=dt), NativeTranslationAdmittance(mass, damping, dt=dt)
    for obj in (py, nat):
        obj.start(p0, 0)
    for mu, axis, action, p, v in steps:
        if action == 0:                           # a new axis, at rest where the command is
            py.start(p0 + p, axis)
            nat.start(p0 + p, axis)
        elif action <= 3:                         # anti-windup (30), (31); saturated commands too
            p_cmd = py.p_ref + 0.01 * p
            v_cmd = py.v_ref * (0.5 if action == 2 else 1.0) + 0.1 * v
            if action == 3:
                v_cmd[py.axis] = np.nan
            py.overwrite_from_position(p_cmd, v_cmd)
            nat.overwrite_from_position(p_cmd, v_cmd)
        _close(nat.update(mu), py.update(mu))
        _close(nat.v_ref, py.v_ref)
        assert nat.axis == py.axis
        _close((nat.sigma, nat.sigma_dot, nat.sigma_ddot), (py.sigma, py.sigma_dot, py.sigma_ddot))


@MANY
@given(gains, vectors, st.lists(st.tuples(pushes, st.integers(0, 2), st.integers(0, 9), vectors, vectors),
                                min_size=1, max_size=60))
def test_rotation_matches(g, w0, steps):
    damping, dt, ratio = g
    inertia = dt * damping / ratio
    py, nat = RotationAdmittance(inertia, damping, dt=dt), NativeRotationAdmittance(inertia, damping, dt=dt)
    R0 = pin.exp3(w0)
    for obj in (py, nat):
        obj.start(R0, 1)
    for mu, axis, action, w, v in steps:
        if action == 0:
            R0 = pin.exp3(w) @ R0
            py.start(R0, axis)
            nat.start(R0, axis)
        elif action <= 2:                         # anti-windup from a commanded orientation
            R_cmd = pin.exp3(0.01 * w) @ py.R_ref
            omega = py.omega_ref * 0.5 + 0.1 * v
            py.overwrite_from_orientation(R_cmd, omega)
            nat.overwrite_from_orientation(R_cmd, omega)
        elif action == 3:                         # the controller's braking overwrite
            theta = py.theta + 0.01 * w[0]
            py.overwrite(theta, v[0] if v[1] < 1.5 else np.inf)
            nat.overwrite(theta, v[0] if v[1] < 1.5 else np.inf)
        _close(nat.update(mu), py.update(mu))
        _close(nat.omega_ref, py.omega_ref)
        _close((nat.theta, nat.theta_dot, nat.theta_ddot), (py.theta, py.theta_dot, py.theta_ddot))


wrenches = st.one_of(st.lists(st.floats(-50.0, 50.0), min_size=6, max_size=6).map(np.array),
                     st.tuples(st.integers(0, 5), odd).map(lambda c: np.where(np.arange(6) == c[0], c[1], 1.0)))


@MANY
@given(gains, vectors, st.lists(st.tuples(wrenches, st.integers(0, 9), vectors, vectors), min_size=1, max_size=60))
def test_plain_6d_matches(g, w0, steps):
    damping, dt, ratio = g
    mass, inertia = dt * damping / ratio, dt * 0.05 * damping / ratio
    args = (mass, damping, inertia, 0.05 * damping)
    py, nat = PlainAdmittance6D(*args, dt=dt), NativePlainAdmittance6D(*args, dt=dt)
    for obj in (py, nat):
        obj.start(w0, pin.exp3(w0))
    for wrench, action, a, b in steps:
        if action == 0:
            py.start(a, pin.exp3(b))
            nat.start(a, pin.exp3(b))
        elif action <= 2:                         # anti-windup: a saturated (halved) twist
            cmd = (py.p_ref + 0.01 * a, pin.exp3(0.01 * b) @ py.R_ref, 0.5 * py.twist_ref)
            py.overwrite(*cmd)
            nat.overwrite(*cmd)
        for x, y in zip(nat.update(wrench), py.update(wrench)):
            _close(x, y)
        _close(nat.accel, py.accel)


def test_the_same_errors_and_interfaces():
    for make in (lambda: TranslationAdmittance(1.0, 300.0, dt=0.004), lambda: NativeTranslationAdmittance(1.0, 300.0, dt=0.004)):
        with pytest.raises(ConfigError) as err:
            make()
        assert err.value.field == "admittance.mass"
    messages = []
    for cls in (RotationAdmittance, NativeRotationAdmittance):
        with pytest.raises(ConfigError) as err:
            cls(0.001, 2.0, dt=0.004)
        messages.append(str(err.value))
        a = cls(dt=0.004)
        with pytest.raises(RuntimeError, match="before start"):
            a.update(1.0)
        if cls is NativeRotationAdmittance:   # (the Python block fails on the missing axis)
            with pytest.raises(RuntimeError, match="before start"):
                a.overwrite_from_orientation(np.eye(3), np.zeros(3))
            a.overwrite(0.5, 0.0)             # the filter only: nothing published yet
            assert a.theta == 0.5 and np.array_equal(a.R_ref, np.eye(3))
        with pytest.raises(ValueError, match="must be 0, 1 or 2"):
            a.start(np.eye(3), 3)
        a.start(np.eye(3), 2)
        with pytest.raises(ValueError):
            a.R_ref[0, 0] = 2.0   # read-only views
    assert messages[0] == messages[1]
    with pytest.raises(RuntimeError, match="before start"):
        NativeTranslationAdmittance(dt=0.004).overwrite_from_position(np.zeros(3), np.zeros(3))


def test_native_admittance_cycles_allocate_nothing():
    rng = np.random.default_rng(3)
    t, r, p = NativeTranslationAdmittance(dt=0.004), NativeRotationAdmittance(dt=0.004), NativePlainAdmittance6D(dt=0.004)
    t.start(np.zeros(3), 0)
    r.start(np.eye(3), 2)
    p.start(np.zeros(3), np.eye(3))
    native.reset_allocations_counted()
    for _ in range(2000):
        t.update(rng.normal(0.0, 10.0))
        t.overwrite_from_position(t.p_ref, t.v_ref)
        r.update(rng.normal(0.0, 1.0))
        r.overwrite_from_orientation(r.R_ref, r.omega_ref)
        r.overwrite(r.theta, r.theta_dot)
        p.update(rng.normal(0.0, 10.0, 6))
        p.overwrite(p.p_ref, p.R_ref, p.twist_ref)
        t.filter.update(1.0)
    assert native.allocations_counted() == 0
    assert abs(t.sigma) > 0.0 and abs(r.theta) > 0.0
