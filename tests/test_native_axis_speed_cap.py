"""The native axis speed cap (src/native/axis_speed_cap.cpp) against AxisSpeedCap
(motion/axis_speed_cap.py), its specification: the TCP Jacobians of every robot at random and
near-singular poses, random axes, directions and decelerations, sequences that move along the
axis (the curvature term) or stand, joints at and past their limits, obstacle rows near and
far (rows that block the axis, rows that can be held), non-finite Jacobians; the same cap
within 1e-9 relative. No allocation in the update.

Tolerance: the cap goes through (J J^T + 1e-10 I)^-1 Gamma, solved by LAPACK's dposv in the
Python block and Eigen's LLT here. Both are backward stable; their solutions differ by
rounding amplified by the condition number kappa of J J^T + 1e-10 I (up to ~1e10 at a
singularity). The caps are compared relative to the cap at 1e-9 + 1e-14 kappa (1e-9 away
from singularities), and absolutely at 1e-12. An arm with fewer than six joints (my_arm, 3)
is singular everywhere: Gamma's part outside the range of J is amplified 1e10 by the solve
and removed again by J^T, which leaves ~1e-6 of rounding in w in either back end; the
curvature term divides the change of w over one step (~1e-3) by the step, so its cap is
rounding noise at ~1e-3 relative in the Python block itself, and at a joint limit the sign
of a w_i that is zero but for that rounding picks the limit the joint heads for (cap 0 or
not). For that arm the cap is compared without the curvature history (reset before every
update) and inside the joint limits."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import leadthrough._native as native
from leadthrough.io.robot_files import load_robot
from leadthrough.motion.axis_speed_cap import ROW_ROOM, AxisSpeedCap
from leadthrough.motion.kinematics import ReferenceKinematics
from leadthrough.motion.native import NativeAxisSpeedCap
from leadthrough.motion.task_target import TaskTarget

from conftest import random_configurations

RTOL, ATOL = 1e-9, 1e-12


def _rtol(J):
    """1e-9, plus rounding amplified by the condition number of the solve (see above)."""
    JJt = J @ J.T + 1e-10 * np.eye(6)
    kappa = np.linalg.cond(JJt) if np.all(np.isfinite(JJt)) else 1.0
    return RTOL + 1e-14 * kappa


def _pair(model, dt=0.004, margin=0.01):
    args = (model.q_min + margin, model.q_max - margin, model.qd_max, model.qdd_max, dt)
    return AxisSpeedCap(*args), NativeAxisSpeedCap(*args)


def _task(axis, sigma, sigma_dot, sigma_dot_ref):
    t = TaskTarget()
    t.gamma[axis] = 1.0
    t.rotational = axis >= 3
    t.sigma, t.sigma_dot, t.sigma_dot_ref = sigma, sigma_dot, sigma_dot_ref
    return t


def _rows(rng, n, w_like, count, blocking):
    """count obstacle rows; some with almost no room, some pointing along w (they bind)."""
    A = rng.normal(0.0, 1.0, (count, n))
    if blocking and count:
        A[: count // 2 + 1] += 3.0 * w_like / (np.linalg.norm(w_like) + 1e-12)
    room = np.where(rng.random(count) < 0.6, rng.uniform(0.0, ROW_ROOM, count), rng.uniform(0.0, 0.05, count))
    return np.ascontiguousarray(A), room


# deceleration 0 with a continuous joint (my_arm's first): inf room * 0 = NaN caps in both
@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
@pytest.mark.parametrize("robot", ["panda", "ur5", "my_arm"])
def test_cap_matches_on_random_sequences(robot, request):
    model = request.getfixturevalue(robot)
    history = model.n >= 6   # see the module docstring
    py, nat = _pair(model)
    kin = ReferenceKinematics(model)
    rng = np.random.default_rng(7)
    held = blocked = curved = 0
    qs = random_configurations(model, 60, seed=3)
    qs[:5] = 0.0                                   # stretched: singular for some axes
    for k, q0 in enumerate(qs):
        axis = int(rng.integers(6))
        sigma, sd = 0.0, rng.normal(0.0, 0.1)
        if k % 10 == 0:
            py.reset()
            nat.reset()
        q = q0.copy()
        for step in range(12):
            if step == 6 and k % 3 == 0 and history:           # a joint at / past its limit
                j = int(rng.integers(model.n))
                q[j] = model.q_max[j] if np.isfinite(model.q_max[j]) else q[j]
            kin.update(q, np.zeros(model.n))
            move = 0.0 if step % 5 == 4 else 0.004 * sd   # standing cycles too
            sigma += move
            task = _task(axis, sigma, sd, [0.0, sd, -sd][step % 3])
            decel = float(rng.choice([0.0, 0.5, 2.0]))
            rows = (None, None)
            if not history:
                py.reset()
                nat.reset()
            if k % 2:
                rows = _rows(rng, model.n, kin.J[axis], int(rng.integers(0, 9)), blocking=k % 4 == 1)
            a = py.update(kin.J, q, task, decel, *rows)
            b = nat.update(kin.J, q, task, decel, *rows)
            assert b == pytest.approx(a, rel=_rtol(kin.J), abs=ATOL, nan_ok=True), (k, step)
            held += py._has_held
            blocked += rows[0] is not None and a < 1e3 and not py._has_held
            curved += py._has_last_w and abs(move) > 1e-7
            q = q + 0.01 * rng.normal(0.0, 1.0, model.n)
    assert held and blocked and (curved or not history)   # every branch was taken


@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), axis=st.integers(0, 5), scale=st.sampled_from([1e-6, 1e-3, 1.0]),
       special=st.sampled_from([None, np.nan, np.inf]), decel=st.floats(0.0, 5.0))
def test_cap_matches_on_arbitrary_jacobians(panda, seed, axis, scale, special, decel):
    """Random (possibly rank-deficient, tiny or non-finite) Jacobians and rows."""
    rng = np.random.default_rng(seed)
    n = panda.n
    py, nat = _pair(panda)
    J = rng.normal(0.0, 1.0, (6, n)) * scale
    if seed % 3 == 0:
        J[:, : n - 3] = 0.0                         # rank 3: (J J^T) regularised only
    if special is not None:
        J[rng.integers(6), rng.integers(n)] = special
    q = rng.uniform(panda.q_min - 0.1, panda.q_max + 0.1)
    for step in range(4):
        task = _task(axis, 0.01 * step, 0.2, 0.0 if step % 2 else -0.3)
        rows = _rows(rng, n, J[axis], 6, blocking=bool(step % 2))
        a = py.update(J, q, task, decel, *rows)
        b = nat.update(J, q, task, decel, *rows)
        assert b == pytest.approx(a, rel=_rtol(J), abs=ATOL, nan_ok=True)


@pytest.mark.parametrize("robot", ["panda", "kinova", "xarm7"])
def test_cap_matches_with_rows_the_axis_motion_alone_sets(robot):
    """Rows in the row space of J (c = v^T J: a point whose approach the tool's own motion
    sets, as a wrist sliding along a face) leave a redundant arm's null space out of the held
    motion's normal matrix J^T J + C^T C, which is then singular but for ROW_DAMPING. With
    1e-8 its condition number was ~6e8 and the two back ends' caps parted by up to 1.4e-6
    (xArm7; campaign runs 1516, 1541 and 1547 by up to 0.4 rad/s^2 in u); with 1e-5 by up to
    2.5e-9. Tolerance 1e-8: the curvature term differentiates the held motion over one step,
    which amplifies its rounding (~1e-16 cond) about tenfold."""
    model = load_robot(robot)
    py, nat = _pair(model)
    kin = ReferenceKinematics(model)
    rng = np.random.default_rng(11)
    held = 0
    for q0 in random_configurations(model, 12, seed=5):
        axis = int(rng.integers(3))
        v = rng.normal(0.0, 1.0, (3, 6))
        v[:, axis] = 0.02                       # the axis approaches them slowly: they can be held
        py.reset()
        nat.reset()
        q, sigma = q0.copy(), 0.0
        for step in range(10):
            kin.update(q, np.zeros(model.n))
            A = np.ascontiguousarray(v @ kin.J)
            room = np.full(3, 0.2 * ROW_ROOM)
            sigma += 0.004 * 0.15
            task = _task(axis, sigma, 0.15, 0.15)
            a = py.update(kin.J, q, task, 1.0, A, room)
            b = nat.update(kin.J, q, task, 1.0, A, room)
            assert b == pytest.approx(a, rel=1e-8, abs=ATOL), (step, a, b)
            held += py._has_held
            q = q + 0.004 * 0.15 * py._w
    assert held > 100


def test_native_cap_allocates_nothing(panda):
    _, nat = _pair(panda)
    kin = ReferenceKinematics(panda)
    rng = np.random.default_rng(8)
    qs = random_configurations(panda, 40, seed=9)
    J = [kin.update(q, np.zeros(panda.n)) or kin.J.copy() for q in qs]
    rows = [_rows(rng, panda.n, j[0], 8, blocking=True) for j in J]
    task = _task(0, 0.0, 0.1, 0.1)
    native.reset_allocations_counted()
    caps = []
    for k in range(2000):
        task.sigma = 1e-3 * k
        caps.append(nat.update(J[k % 40], qs[k % 40], task, 1.0, *(rows[k % 40] if k % 2 else (None, None))))
    assert native.allocations_counted() == 0
    assert max(caps) > 0.0
