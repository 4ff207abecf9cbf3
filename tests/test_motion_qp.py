"""The motion QP (26) on its own (motion/motion_qp.py): the axis speed cap released when the
deceleration it asks for is beyond the joints (docs/decisions.md, "The axis speed cap
released")."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog

from leadthrough.apps.campaign.draw import model_for
from leadthrough.motion import MotionConfig, TaskTarget
from leadthrough.motion.kinematics import ReferenceKinematics
from leadthrough.motion.motion_qp import CAP_DECELERATION_SHARE, MotionQP
from leadthrough.motion.native_qp import NativeMotionQP

DT = 0.004  # [s]


def fastest_deceleration(qp) -> float:
    """[m/s^2] the largest a that (26)'s rows and bounds allow without the cap (an LP)."""
    n, m = qp.n, qp.m
    A, lo, hi = qp.A[:m], qp.lower[:m], qp.upper[:m]
    eq = lo == hi
    ub = ~eq & np.isfinite(hi)
    lb = ~eq & np.isfinite(lo)
    c = np.zeros(n)
    c[-1] = -1.0
    res = linprog(c, A_ub=np.vstack([A[ub], -A[lb]]), b_ub=np.r_[hi[ub], -lo[lb]], A_eq=A[eq], b_eq=hi[eq],
                  bounds=list(zip(qp.x_lower[:n - 1], qp.x_upper[:n - 1])) + [(None, None)], method="highs")
    assert res.status == 0, res.message
    return float(res.x[-1])


@pytest.mark.parametrize("backend", [MotionQP, NativeMotionQP], ids=["python", "native"])
@pytest.mark.parametrize("robot", ["panda", "ur5", "kinova"])
def test_a_cap_the_joints_cannot_follow_is_released_and_the_tool_keeps_its_axis(robot, backend):
    """Moving along -x at 0.1 m/s with the cap at 0: the cap asks for CAP_DECELERATION_SHARE of
    the task deceleration (1.25 m/s^2), joint accelerations of at most 0.2 rad/s^2 give less.
    (26) with the cap is infeasible; released, the QP is solved with (26b) exact (the tool on
    its axis) and a at the fastest deceleration the joints allow (an LP's), the tracking cost
    (which wants a = 0 here) outweighed."""
    model = model_for(robot)
    config = MotionConfig()
    rng = np.random.default_rng(sum(map(ord, robot)))
    for _ in range(5):
        kin = ReferenceKinematics(model)
        kin.update(np.asarray(model.home) + rng.uniform(-0.2, 0.2, model.n), np.zeros(model.n))
        qp_block = backend(model.n, DT, config)
        gamma = np.zeros(6)
        gamma[0] = 1.0
        task = TaskTarget(gamma=gamma, sigma_dot=-0.1, sigma_dot_ref=-0.1)
        limit = np.full(model.n, 0.2)  # [rad/s^2]
        qp = qp_block.build(kin, np.zeros(model.n), -limit, limit, task, None, None, 0.0)
        assert qp.x_lower[-1] == pytest.approx(CAP_DECELERATION_SHARE * config.task_acceleration)
        sol = qp_block.solve()
        assert sol.ok, sol.status
        u, a = sol.x[:-1], sol.x[-1]
        assert np.abs(qp_block.J_next @ u - gamma * a - qp_block.rhs).max() <= 1e-9  # (26b): on the axis
        assert np.all(np.abs(u) <= limit + 1e-9)
        best = fastest_deceleration(qp_block.qp)
        assert 0.0 < best < CAP_DECELERATION_SHARE * config.task_acceleration
        assert a == pytest.approx(best, rel=1e-6, abs=1e-9)
