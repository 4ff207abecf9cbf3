"""Joint limits as acceleration bounds (eq. 26c): any admissible input keeps every limit."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from leadthrough.motion.joint_bounds import JointAccelerationBounds
from leadthrough.motion.references import ReferenceIntegrator

Q_MIN, Q_MAX = np.array([-1.0, -2.0, -np.inf]), np.array([1.0, 0.5, np.inf])
QD_MAX, QDD_MAX = np.array([2.0, 1.0, 3.0]), np.array([10.0, 5.0, 20.0])
MARGIN = 0.01


COPIES = 16  # independent 3-joint copies per example, stacked into one 3 x COPIES-joint bound
POLICIES = ("random", "extreme", "push_up", "push_down")


def _stacked(x: np.ndarray) -> np.ndarray:
    return np.tile(x, COPIES)


@settings(max_examples=40, deadline=None)
@given(dt=st.sampled_from([0.001, 0.004]), seed=st.integers(0, 2**32 - 1),
       starts=st.lists(st.floats(-0.9, 0.9), min_size=COPIES, max_size=COPIES),
       policies=st.lists(st.sampled_from(POLICIES), min_size=COPIES, max_size=COPIES))
def test_every_admissible_input_keeps_the_limits(dt, seed, starts, policies):
    """640 scenarios per run: each copy is its own start and input policy; the bounds are
    per joint, so stacking copies changes nothing for any of them."""
    rng = np.random.default_rng(seed)
    n = 3 * COPIES
    q_min, q_max = _stacked(Q_MIN), _stacked(Q_MAX)
    qd_max, qdd_max = _stacked(QD_MAX), _stacked(QDD_MAX)
    bounds = JointAccelerationBounds(q_min, q_max, qd_max, qdd_max, dt, position_margin=MARGIN)
    ref = ReferenceIntegrator(n, dt)
    start = np.asarray(starts)
    ref.reset(np.column_stack([start, start * 0.5 - 0.7, np.zeros(COPIES)]).ravel())
    policy = np.repeat(np.asarray(policies), 3)
    for _ in range(int(1.5 / dt)):
        lo, hi = bounds.update(ref.q, ref.qd)
        assert np.all(lo <= hi + 1e-12)
        assert np.all(lo >= -qdd_max - 1e-12) and np.all(hi <= qdd_max + 1e-12)
        u = np.select([policy == "random", policy == "extreme", policy == "push_up"],
                      [rng.uniform(lo, hi), np.where(rng.uniform(size=n) < 0.5, lo, hi), hi], lo)
        ref.step(u)
        assert np.all(ref.q <= q_max - MARGIN + 1e-9) and np.all(ref.q >= q_min + MARGIN - 1e-9)
        assert np.all(np.abs(ref.qd) <= qd_max + 1e-9)


def test_pushing_into_a_limit_stops_at_it():
    dt = 0.004
    bounds = JointAccelerationBounds(Q_MIN, Q_MAX, QD_MAX, QDD_MAX, dt, position_margin=MARGIN)
    ref = ReferenceIntegrator(3, dt)
    ref.reset(np.zeros(3))
    for _ in range(2000):
        lo, hi = bounds.update(ref.q, ref.qd)
        ref.step(hi)
    # joints with position limits end at rest just inside them
    assert np.allclose(ref.q[:2], Q_MAX[:2] - MARGIN, atol=2e-3)
    assert np.all(np.abs(ref.qd[:2]) < 0.05)
    assert ref.qd[2] == 3.0  # the continuous joint runs at its velocity limit


def test_state_outside_the_viable_set_brakes_as_hard_as_allowed():
    bounds = JointAccelerationBounds(Q_MIN, Q_MAX, QD_MAX, QDD_MAX, 0.004)
    lo, hi = bounds.update(np.array([0.98, 0.0, 0.0]), np.array([2.0, 0.0, 0.0]))
    assert hi[0] == -QDD_MAX[0] and lo[0] == -QDD_MAX[0]


def test_reference_update_is_eqs_28_29():
    ref = ReferenceIntegrator(2, 0.01)
    ref.reset(np.array([1.0, 2.0]), np.array([0.5, -0.5]))
    ref.step(np.array([10.0, 20.0]))
    assert np.allclose(ref.qd, [0.5 + 0.1, -0.5 + 0.2])
    assert np.allclose(ref.q, [1.0 + 0.005 + 0.0005, 2.0 - 0.005 + 0.001])


@pytest.mark.parametrize("side", ["upper", "lower"])
def test_a_start_on_the_limit_may_stay_there_and_only_move_away(side):
    """A joint that starts on its limit (inside the margin band) is not thrown back: holding
    (u = 0) is allowed, moving further out is not, and once it has moved inwards the bound
    closes behind it (down to the inner limit, never open again)."""
    q_min, q_max, margin, dt = np.array([-1.0]), np.array([1.0]), 0.05, 0.004
    bounds = JointAccelerationBounds(q_min, q_max, [2.0], [10.0], dt, position_margin=margin)
    q = q_max.copy() if side == "upper" else q_min.copy()
    sign = 1.0 if side == "upper" else -1.0
    bounds.reset(q)
    lo, hi = bounds.update(q, np.zeros(1))
    assert lo[0] <= 0.0 <= hi[0]
    assert (hi[0] if side == "upper" else -lo[0]) == pytest.approx(0.0, abs=1e-9)  # no further out
    q_in = q - sign * 0.02  # moved inwards, still in the band
    lo, hi = bounds.update(q_in, np.zeros(1))
    assert (bounds.q_hi[0] if side == "upper" else bounds.q_lo[0]) == pytest.approx(q_in[0])
    lo, hi = bounds.update(q, np.zeros(1))  # back at the limit: now outside, it must brake inwards
    assert (hi[0] if side == "upper" else -lo[0]) <= 0.0
    far = np.zeros(1)
    bounds.update(far, np.zeros(1))
    assert bounds.q_hi[0] == pytest.approx(q_max[0] - margin) and bounds.q_lo[0] == pytest.approx(q_min[0] + margin)


@pytest.mark.parametrize("robot_name, joint, side", [("panda", 3, "upper"), ("panda", 5, "lower"), ("ur5", 2, "upper")])
def test_a_session_started_on_a_joint_limit_does_not_jump(robot_name, joint, side, request):
    """q0 exactly on a limit, nobody pushing: the tool stays put (it jumped 2 mm at 61 mm/s
    when the bounds threw the joint back inside its margin)."""
    from leadthrough.scenario.runner import run_scenario
    from leadthrough.scenario.schema import scenario_from_dict

    model = request.getfixturevalue(robot_name)
    q0 = np.array(model.home)
    q0[joint] = model.q_max[joint] if side == "upper" else model.q_min[joint]
    scenario = scenario_from_dict({"name": "limit", "duration": 1.0, "robot": {"model": robot_name, "q0": q0.tolist()},
                                   "controller": {"friction": "nominal"}})
    m = run_scenario(scenario, model=model).metrics
    assert m["status"] == "ok" and m["qp_failures"] == 0
    assert m["tcp_displacement_max"]["position"] < 5e-5  # [m]
    assert m["tcp_speed_max"] < 1e-3  # [m/s]
