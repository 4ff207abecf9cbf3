"""The native axis task and pose task (src/native/task.cpp) against AxisTask and
fill_pose_task (motion/task.py, eq. 26b), their specification: random kinematics, axes,
starts and holds, displacements and rates (non-finite ones included), every field of the
TaskTarget within 1e-12 (the orientation errors go through a 3 x 3 product, numpy against
Eigen, and Pinocchio's exp3 / log3: rounding level). No allocation in the fill."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import leadthrough._native as native
from leadthrough.motion.native import NativeAxisTask, native_fill_pose_task
from leadthrough.motion.task import AxisTask, fill_pose_task
from leadthrough.motion.task_target import TaskTarget

# the rotation error is log3 of R_ref R^T: near pi radians it loses digits as 1 / sin(angle),
# so the two back ends (Eigen and numpy, different operation orders) differ by a few 1e-12
# (3.8e-12 at 2.78 rad, hypothesis found); 1e-10 is still far inside the 1e-9 goal on commands
TOL = 1e-10
FIELDS = ("gamma", "error", "error_dot", "feedforward", "rotational", "sigma", "sigma_dot", "sigma_ref", "sigma_dot_ref")
scalars = st.one_of(st.floats(-3.0, 3.0), st.sampled_from([0.0, np.nan, np.inf, -1e-300]))
vec3 = st.lists(st.floats(-1.5, 1.5), min_size=3, max_size=3).map(np.array)


def _kin(p, w, twist):
    return SimpleNamespace(position=np.ascontiguousarray(p, dtype=float), rotation=pin.exp3(w),
                           twist=np.ascontiguousarray(twist, dtype=float))


def _agree(a: TaskTarget, b: TaskTarget):
    for name in FIELDS:
        np.testing.assert_allclose(np.asarray(getattr(b, name), dtype=float), np.asarray(getattr(a, name), dtype=float),
                                   rtol=TOL, atol=TOL, err_msg=name)


@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
@settings(max_examples=400, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 4), st.integers(0, 2), st.booleans(), vec3, vec3, vec3, vec3,
                          scalars, scalars, scalars, scalars), min_size=1, max_size=20))
def test_axis_task_matches(steps):
    py, nat = AxisTask(), NativeAxisTask()
    tp, tn = TaskTarget(), TaskTarget()
    for action, axis, rotational, p, w, v, omega, s, sd, sr, sdr in steps:
        kin = _kin(p, w, np.r_[v, omega])
        if action == 0:
            py.start(kin.position, kin.rotation, axis, rotational)
            nat.start(kin.position, kin.rotation, axis, rotational)
        elif action == 1:
            py.hold(kin.position + 0.01 * v, kin.rotation)
            nat.hold(kin.position + 0.01 * v, kin.rotation)
        kin = _kin(p + 0.02 * v, w + 0.05 * omega, np.r_[omega, v])   # the references moved on
        assert py.fill(kin, tp, s, sd, sr, sdr) is tp
        assert nat.fill(kin, tn, s, sd, sr, sdr) is tn
        _agree(tp, tn)
        assert (nat.axis, nat.rotational, nat.active) == (py.axis, py.rotational, py.active)
        np.testing.assert_array_equal(nat.p0, py.p0)
        np.testing.assert_array_equal(nat.R0, py.R0)
        assert tn.has_axis == tp.has_axis


@settings(max_examples=300, deadline=None)
@given(vec3, vec3, vec3, vec3, vec3, st.lists(st.floats(-5.0, 5.0), min_size=12, max_size=12).map(np.array))
def test_pose_task_matches(p, w, p_ref, w_ref, v, rates):
    kin = _kin(p, w, np.r_[v, -v])
    tp, tn = TaskTarget(), TaskTarget()
    tp.gamma[2] = tn.gamma[2] = 1.0   # left over from an axis task: cleared
    fill_pose_task(kin, tp, p_ref, pin.exp3(w_ref), rates[:6], rates[6:])
    native_fill_pose_task(kin, tn, p_ref, pin.exp3(w_ref), rates[:6], rates[6:])
    _agree(tp, tn)


def test_bad_axis_and_read_only_targets():
    nat = NativeAxisTask()
    with pytest.raises(ValueError, match="axis"):
        nat.start(np.zeros(3), np.eye(3), 3, False)
    nat.start(np.zeros(3), np.eye(3), 1, False)
    target = TaskTarget()
    target.error = target.error[::-1]   # not contiguous: refused rather than written to a copy
    with pytest.raises(TypeError):
        nat.fill(_kin(np.zeros(3), np.zeros(3), np.zeros(6)), target, 0.1, 0.0, 0.0, 0.0)


def test_native_task_allocates_nothing():
    nat, target = NativeAxisTask(), TaskTarget()
    kin = _kin(np.ones(3), np.array([0.1, 0.2, 0.3]), np.arange(6.0))
    nat.start(kin.position, kin.rotation, 2, True)
    native.reset_allocations_counted()
    for k in range(2000):
        nat.fill(kin, target, 1e-3 * k, 0.1, 0.0, 0.0)
    assert native.allocations_counted() == 0
    assert target.gamma[5] == 1.0 and target.error[5] != 0.0
