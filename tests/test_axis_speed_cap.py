"""AxisSpeedCap's rows with room (``_row_holds``): the null space's hold of a row must keep the
joints' velocity share on both sides (``|h_j sd + room k_j| <= share_j``), not only on the side
that bounds sd from above; a row that no axis speed can hold that way caps the axis at
ROW_SHARE of its binding speed along w (docs/decisions.md, "the rows with room")."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from leadthrough.motion.axis_speed_cap import AXIS_SPEED_SHARE, ROW_HOLDABLE, ROW_ROOM, ROW_SHARE, AxisSpeedCap
from leadthrough.motion.task_target import TaskTarget

DT = 0.004  # [s]


def _cap_class(backend):
    if backend == "native":
        from leadthrough.motion.native import NativeAxisSpeedCap
        return NativeAxisSpeedCap
    return AxisSpeedCap


@pytest.mark.parametrize("backend", ["python", "native"])
def test_a_row_no_axis_speed_can_hold_caps_the_axis_at_its_share_of_the_binding_speed(backend):
    """Three joints, the axis moving joints 1 and 2 alike (J x = q1 + q2: w = (0.5, 0.5, 0),
    the joints' velocity share 2.5 rad/s: w's cap 5 m/s). The row c = (e, e, c3) (A = dt c,
    room 0.01 m) binds along w at sd_i = room / (c w) = 5.2 m/s, above w's cap. The null space
    holds it with joint 3 alone, qd_3 = (room - (c w) sd) / c3, which is 2.6 rad/s at sd = 5 and
    within the share only for sd >= 5.008: no axis speed within joints 1 and 2's share (sd <= 5)
    holds the row. The upper ends alone (speed 5, its joint cap 2.5 / (2.6 / 5) = 4.81) took
    4.81 m/s as a hold, with joint 3's share exceeded below it; the cap is ROW_SHARE sd_i."""
    cls = _cap_class(backend)
    room, sd_i = 0.01, 5.2
    e = room / sd_i  # c w = (e + e) / 2
    c3 = room * (1.0 - 5.0 / sd_i) / 2.6  # |qd_3| = 2.6 rad/s at sd = 5
    # (a long T_s: the share itself, not the braking curve below it, test_the_axis_can_brake...)
    cap = cls([-1e3] * 3, [1e3] * 3, [5.0] * 3, [50.0] * 3, DT, braking_time=100.0)
    J = np.zeros((6, 3))
    J[0, :2] = 1.0
    task = TaskTarget(gamma=np.array([1.0, 0, 0, 0, 0, 0]), sigma_dot=0.1, sigma_dot_ref=0.1)
    A = np.ascontiguousarray(DT * np.array([[e, e, c3]]))
    assert cap.update(J, np.zeros(3), task, 1.25, A, np.array([room])) == pytest.approx(ROW_SHARE * sd_i, rel=1e-8)
    # the same row with joint 3 twice as able (c3 doubled: 1.3 rad/s at sd = 5): held up to w's cap
    cap.reset()
    A[0, 2] *= 2.0
    assert cap.update(J, np.zeros(3), task, 1.25, A, np.array([room])) == pytest.approx(AXIS_SPEED_SHARE * 5.0 / 0.5,
                                                                                       rel=1e-8)


@pytest.mark.parametrize("backend", ["python", "native"])
def test_a_near_row_is_held_once_the_axis_speed_makes_it_bind(backend):
    """Campaign seed 40240 (TIAGo arm): a row whose room fell below ROW_ROOM while it still
    bound along w above the axis's speed was held as c w = 0 at once; the held motion left
    out the wrist joint that the motion QP was still turning towards its limit (2.4 -> 0.36
    rad per m of axis), the cap rose from 0.14 to 0.21 m/s, and (26c) later demanded the
    wrist's full braking: 10 relaxed cycles, the tool 0.57 mm off its axis. Three joints, w =
    (0.5, 0.5, 0), the row c = (e, e, c3) with room 1 mm binding along w at room / (c w) =
    0.1 m/s: below that speed the row is not held (the cap is its binding speed along w);
    above it the null space holds it with joint 3 (w_3 = -e / c3 = -0.25), and the cap is the
    held motion's, the velocity share 2.5 rad/s over |w_1| = 0.5."""
    cls = _cap_class(backend)
    room, e, c3 = 0.001, 0.01, 0.04
    J = np.zeros((6, 3))
    J[0, :2] = 1.0
    A = np.ascontiguousarray(DT * np.array([[e, e, c3]]))
    caps = []
    for speed in (0.05, 0.15):
        cap = cls([-1e3] * 3, [1e3] * 3, [5.0] * 3, [50.0] * 3, DT)
        task = TaskTarget(gamma=np.array([1.0, 0, 0, 0, 0, 0]), sigma_dot=speed, sigma_dot_ref=speed)
        caps.append(cap.update(J, np.zeros(3), task, 1.25, A, np.array([room])))
    assert caps[0] == pytest.approx(room / e, rel=1e-9)  # (J J^T + 1e-10 I)^-1: w to 5e-11
    assert caps[1] == pytest.approx(AXIS_SPEED_SHARE * 5.0 / 0.5, rel=1e-6)


@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), room=st.floats(ROW_ROOM, 0.05), along=st.floats(0.0, 1.0),
       spread=st.sampled_from([1e-3, 1e-2, 0.1, 1.0]), direction=st.sampled_from([-1.0, 1.0]))
def test_a_row_held_by_the_null_space_keeps_the_velocity_share_on_both_sides(seed, room, along, spread, direction):
    """Any 7-joint Jacobian and one row with room: _row_holds either gives ROW_SHARE of the
    row's binding speed along w, or a speed at which the hold ``qd = h sd + room k`` keeps
    every joint within its velocity share, both signs."""
    rng = np.random.default_rng(seed)
    n = 7
    J = rng.normal(0.0, 1.0, (6, n))
    qd_max = rng.uniform(0.5, 3.0, n)
    cap = AxisSpeedCap([-1e3] * n, [1e3] * n, qd_max, [20.0] * n, DT, braking_time=1e6)  # the share itself
    task = TaskTarget(gamma=np.eye(6)[int(rng.integers(6))], sigma_dot=0.1 * direction,
                      sigma_dot_ref=0.1 * direction)
    q = np.zeros(n)
    cap.update(J, q, task, 1.25)  # J J^T and w of the cycle
    w = cap._w.copy()
    # a row along w (it binds) plus a part in the null space of J, small or large
    null = np.linalg.svd(J)[2][-1]
    c = along * w / np.linalg.norm(w) * direction + spread * null + 0.1 * rng.normal(0.0, 1.0, n)
    a = DT * c
    approach = float(a @ w) * direction
    assume(approach > 1e-6 * np.linalg.norm(a) * np.linalg.norm(w))
    result = cap._row_holds(J, w, q, direction, 1.25, a[None, :], np.array([room]), math.inf)
    share_bound = ROW_SHARE * room * DT / approach
    if result == pytest.approx(share_bound, rel=1e-12):
        return
    assert result > share_bound
    # the hold at that speed, from its definition (N = I - J^+ J, k = N c^T / (c N c^T); J^+ as
    # the cap regularises it, J^T (J J^T + 1e-10 I)^-1)
    Nc = c - J.T @ np.linalg.solve(J @ J.T + 1e-10 * np.eye(6), J @ c)
    assert float(c @ Nc) > ROW_HOLDABLE * float(c @ c)
    k = Nc / float(c @ Nc)
    h = w * direction - float(c @ w) * direction * k
    qd = h * result + room * k
    rounding = 1e-9 * (np.abs(h) * result + room * np.abs(k))  # the two terms cancel in a held joint
    assert np.all(np.abs(qd) <= AXIS_SPEED_SHARE * qd_max + rounding), (qd, AXIS_SPEED_SHARE * qd_max)


def _braking_cap(cls, braking_time, room):
    """Three joints, w = (0.5, 0.5, 0), a row the null space cannot touch (c = (0.1, 0.1, 0):
    c w = 0.1, sd_i = room / 0.1); the axis brakes at a = min(0.8 * 1.25, 25 / 0.5) = 1 m/s^2."""
    cap = cls([-1e3] * 3, [1e3] * 3, [5.0] * 3, [50.0] * 3, DT, braking_time=braking_time)
    J = np.zeros((6, 3))
    J[0, :2] = 1.0
    task = TaskTarget(gamma=np.array([1.0, 0, 0, 0, 0, 0]), sigma_dot=0.1, sigma_dot_ref=0.1)
    A = np.ascontiguousarray(DT * np.array([[0.1, 0.1, 0.0]]))
    return cap.update(J, np.zeros(3), task, 1.25, A, np.array([room]))


@pytest.mark.parametrize("backend", ["python", "native"])
def test_the_axis_can_brake_as_fast_as_a_row_with_room_shrinks(backend):
    """Campaign seed 10074 (TALOS arm): the share ROW_SHARE sd_i of a row the null space cannot
    help falls at ROW_SHARE sd / T_s as the row's room shrinks (the room falls at (c w / T_s)
    sd); the shoulder let the axis brake at 0.6 m/s^2 while that share fell at 0.94 m/s^2, and
    the QP ran relaxed for 67 cycles. Above v* = a T_s / ROW_SHARE the cap is the braking curve
    v^2 + 2 a dt v = v*^2 + 2 a T_s (sd_i - v* / ROW_SHARE). An axis that follows the cap and
    brakes at most at a keeps below it and below the row's damper all the way in."""
    cls = _cap_class(backend)
    tb, a, cw = 0.2, 1.0, 0.1
    v_star = a * tb / ROW_SHARE
    room = 0.05  # sd_i = 0.5 m/s, the share 0.45 > v* = 0.222
    reach = v_star ** 2 + 2.0 * a * tb * (room / cw - v_star / ROW_SHARE)
    assert _braking_cap(cls, tb, room) == pytest.approx(math.sqrt((a * DT) ** 2 + reach) - a * DT, rel=1e-8)
    assert _braking_cap(cls, tb, 0.01) == pytest.approx(ROW_SHARE * 0.01 / cw, rel=1e-8)  # below v*: the share
    # closed loop down to ROW_ROOM (below it the row is one the motion must keep, _constrained_motion):
    # the axis at the cap, braking at most at a, the room falling at (c w / T_s) sd
    sd, steps = _braking_cap(cls, tb, room), 0
    while room > ROW_ROOM:
        room -= cw / tb * sd * DT
        target = _braking_cap(cls, tb, room)
        assert target >= sd - a * DT * (1.0 + 1e-9)  # reachable within the deceleration
        sd = min(sd, target)
        assert sd <= room / cw                        # the damper holds
        steps += 1
    assert steps > 100 and sd < 0.02
