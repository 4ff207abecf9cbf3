"""The effort-limit rows of (26) and (27) (motion/torque_rows.py, src/native/torque_rows.cpp).

Campaign seed 10274 (TALOS arm, no obstacles) braked out of Translate Y with its shoulder
(arm_left_2, 22.3 N m) asked for 23.6 N m (12.5 gravity, 8.2 the push, 2.8 the 2 rad/s^2
braking of the reference): the joint lagged 4.4 mrad, and Translate Z, started from the
commanded pose, had the true tool 0.99 mm off its axis over 34 cycles. With the rows the
reference brakes as the joint can, and the run has none.
"""

from __future__ import annotations

import numpy as np
import pytest

from leadthrough.apps.campaign.draw import default_robots, model_for, random_scenario, robot_for
from leadthrough.estimation.observer import resolve_friction
from leadthrough.motion.motion_qp import TASK_ROWS
from leadthrough.motion.stage import MotionStage, MotionStatus
from leadthrough.motion.torque_rows import EFFORT_MARGIN, NativeTorqueRows, TorqueRows
from leadthrough.scenario.runner import run_scenario
from leadthrough.scenario.schema import scenario_from_dict

BACKENDS = ("python", "native")


@pytest.mark.parametrize("backend", BACKENDS)
def test_campaign_seed_10274_keeps_the_tool_on_its_axis(backend):
    seed = 10274
    robot = robot_for(seed, default_robots())
    assert robot == "talos_arm"
    data = random_scenario(seed, robot)
    data.setdefault("controller", {})["backend"] = backend
    metrics = run_scenario(scenario_from_dict(data), model=model_for(robot)).metrics
    assert metrics["status"] == "ok"
    assert metrics["off_axis_cycles"] == 0  # 34 without the rows (both back ends)
    assert metrics["qp_failures"] == 0


def _rows(kind, model, residual):
    friction = resolve_friction(model, "nominal")
    return (TorqueRows if kind == "python" else NativeTorqueRows)(model, friction, residual)


@pytest.mark.parametrize("robot", ["talos_arm", "panda"])
def test_rows_are_finite_hold_the_current_velocity_and_agree_between_back_ends(robot):
    model = model_for(robot)
    n = model.n
    rng = np.random.default_rng(3)
    residual = np.zeros(n)
    py, nat = _rows("python", model, residual), _rows("native", model, residual)
    lo_q = np.where(np.isfinite(model.q_min), model.q_min, -np.pi)
    hi_q = np.where(np.isfinite(model.q_max), model.q_max, np.pi)
    for _ in range(50):
        q = rng.uniform(lo_q, hi_q)
        qd = rng.uniform(-1.0, 1.0, n) * np.asarray(model.qd_max)
        residual[:] = rng.uniform(-1.5, 1.5, n) * np.asarray(model.tau_max)  # pushes that may overpower
        u_lower = -rng.uniform(0.0, 5.0, n)
        u_upper = u_lower + rng.uniform(0.0, 10.0, n)
        assert py.update(q, qd, u_lower, u_upper) and nat.update(q, qd, u_lower, u_upper)
        for rows in (py, nat):
            assert np.isfinite(rows.A).all() and np.isfinite(rows.lower).all() and np.isfinite(rows.upper).all()
            # u_hold = clip(0, bounds) always keeps the rows: they never empty the joint bounds
            hold = rows.A @ np.clip(0.0, u_lower, u_upper)
            assert (rows.lower <= hold + 1e-12).all() and (hold <= rows.upper + 1e-12).all()
            # where the push does not overpower, the band is the effort limit less the margin
            tau_hi = (1.0 - EFFORT_MARGIN) * np.asarray(model.tau_max)
            width = rows.upper - rows.lower
            assert (width >= 2.0 * tau_hi - 1e-9).all()
        np.testing.assert_allclose(nat.A, py.A, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(nat.lower, py.lower, rtol=1e-11, atol=1e-10)
        np.testing.assert_allclose(nat.upper, py.upper, rtol=1e-11, atol=1e-10)
    assert not py.update(np.full(n, np.nan), qd, u_lower, u_upper)
    assert not nat.update(np.full(n, np.nan), qd, u_lower, u_upper)


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_commanded_torque_stays_within_the_limits_and_an_overpowering_push_is_no_fallback(backend):
    model = model_for("talos_arm")
    n = model.n
    stage = MotionStage(model, 0.004, backend=backend, single_call=False)
    residual = np.zeros(n)
    stage.use_effort_limits(model, resolve_friction(model, "nominal"), residual)
    q0 = np.array([0.9856, -0.42407, -1.51565, -0.22179, 0.67126, 0.44813])
    stage.reset(q0)
    rows = stage.torque_rows
    target = stage.task_target()
    # a hold with a CLIK error: (26b) fixes u; with a push the shoulder cannot hold (c beyond
    # its limit) the rows allow only (B u)_0 on the side that gives way, and one of the two
    # errors conflicts with it: (26) is then solved again without the rows, never relaxed
    lo, hi = stage.bounds.update(stage.references.q, stage.references.qd)
    dropped = []
    for sign in (1.0, -1.0):
        for push in (-2.0, 2.0):
            target.error[:] = 0.0
            target.error[2] = sign * 1e-4  # [m]
            residual[:] = 0.0
            residual[0] = push * model.tau_max[0]
            result = stage.solve(lo, hi, target, None, None)
            assert result.status == MotionStatus.OPTIMAL
            dropped.append(not rows.held)
    assert any(dropped) and not all(dropped)
    # with no push the same request is within the limits and the rows hold
    residual[:] = 0.0
    result = stage.solve(lo, hi, target, None, None)
    assert result.status == MotionStatus.OPTIMAL and rows.held
    assert stage.qp.qp.m == TASK_ROWS + n
    tau_hi = (1.0 - EFFORT_MARGIN) * np.asarray(model.tau_max)
    need = rows.A @ result.u
    assert (need <= rows.upper + 1e-7).all() and (need >= rows.lower - 1e-7).all()
    c = tau_hi - rows.upper  # the rows' c = C qd + G + F - r, where not widened
    assert (np.abs(need + c) <= tau_hi + 1e-6).all()


def test_both_back_ends_solve_the_same_with_the_rows_held_and_dropped():
    model = model_for("talos_arm")
    q0 = np.array([0.9856, -0.42407, -1.51565, -0.22179, 0.67126, 0.44813])
    answers = {}
    for backend in BACKENDS:
        stage = MotionStage(model, 0.004, backend=backend, single_call=False)
        residual = np.zeros(model.n)
        stage.use_effort_limits(model, resolve_friction(model, "nominal"), residual)
        stage.reset(q0)
        target = stage.task_target()
        lo, hi = stage.bounds.update(stage.references.q, stage.references.qd)
        out = []
        for sign, push in ((1.0, -2.0), (1.0, 2.0), (-1.0, -2.0), (-1.0, 2.0), (1.0, 0.0)):
            target.error[:] = 0.0
            target.error[2] = sign * 1e-4
            residual[:] = 0.0
            residual[0] = push * model.tau_max[0]
            result = stage.solve(lo, hi, target, None, None)
            out.append((int(result.status), bool(stage.torque_rows.held), result.u.copy()))
        answers[backend] = out
    for (s_py, h_py, u_py), (s_nat, h_nat, u_nat) in zip(answers["python"], answers["native"]):
        assert (s_py, h_py) == (s_nat, h_nat)
        np.testing.assert_allclose(u_nat, u_py, rtol=1e-7, atol=1e-9)
