"""The motion QP (26) of a 6-joint arm with an obstacle row the axis barely moves (issue 14,
the campaign's QP fallbacks; docs/decisions.md, "DAQP's singularity tolerance").

The six equalities (26b) fix u for every task acceleration a, so a row is independent of them
only through a's column: its pivot in DAQP's working set is ~1e-12 when the axis moves the
row's point almost parallel to the obstacle (a forearm sliding along a box at the clearance).
At DAQP's default sing_tol (3.7e-11) such feasible problems were reported INFEASIBLE and the
relaxed QP took the tool off its axis: campaign seeds 10820 ur3 49 relaxed cycles, 10381 ur5
86, 10411 ur10 79, 10525 ur5 35. Both back ends now solve them.
"""

from __future__ import annotations

import numpy as np
import pytest

from leadthrough.apps.campaign.draw import default_robots, model_for, random_scenario, robot_for
from leadthrough.motion.kinematics import ReferenceKinematics
from leadthrough.motion.motion_qp import REGULARIZATION
from leadthrough.qp import QP, QPStatus, make_backend
from leadthrough.qp.native import NativeDaqpBackend
from leadthrough.scenario.runner import run_scenario
from leadthrough.scenario.schema import scenario_from_dict

DT = 0.004  # [s]
A_MAX = 2.5  # [m/s^2] the task acceleration bound


def sliding_row_qp(model, rng, parallel: float) -> tuple[QP, float]:
    """(26)'s layout for the arm ``model`` at a random pose near home: x = (u, a), the six
    equalities J u - gamma a = rhs, the joints' acceleration bounds, |a| <= A_MAX, and one
    obstacle row (26f) whose approach per unit a is ``parallel`` times its norm's share (the
    axis moves its point almost along the obstacle); the row allows a <= a_star. Returns the
    QP and a_star [m/s^2]."""
    n = model.n
    kin = ReferenceKinematics(model)
    q = np.array(model.home) + rng.uniform(-0.3, 0.3, n)
    kin.update(q, np.zeros(n))
    J = kin.J
    gamma = np.zeros(6)
    gamma[rng.integers(3)] = 1.0
    rhs = 0.02 * rng.standard_normal(6)
    rhs -= gamma * (gamma @ rhs)  # P (Kd edot + Kp e): nothing along the axis
    v = rng.standard_normal(6)
    v -= gamma * (gamma @ v)
    v /= np.linalg.norm(v)
    lam = v + parallel * gamma  # the row is lam^T (J u) scaled: lam^T (gamma a + rhs)
    c = lam @ J
    scale = 2.75e-4 / np.linalg.norm(c)  # [m s^2/rad] dt T_s n . J_p, as the rows are scaled
    a_star = float(rng.uniform(-1.0, -0.2))
    b = scale * (lam @ rhs + parallel * a_star)
    H = np.zeros((n + 1, n + 1))
    H[:n, :n] = 2.0 * REGULARIZATION * np.eye(n)
    H[n, n] = 2.0  # Qv (26a): pulls a towards its reference, above a_star
    g = np.zeros(n + 1)
    g[n] = -0.5
    A = np.zeros((7, n + 1))
    A[:6, :n] = J
    A[:6, n] = -gamma
    A[6, :n] = scale * c
    lower = np.r_[rhs, -np.inf]
    upper = np.r_[rhs, b]
    qdd = np.asarray(model.qdd_max, dtype=float)
    return QP.from_arrays(H, g, A, lower, upper, np.r_[-qdd, -A_MAX], np.r_[qdd, A_MAX]), a_star


SIX_JOINTS = ("ur3", "ur5", "ur10")


@pytest.mark.parametrize("backend", ["python", "native"])
@pytest.mark.parametrize("robot", SIX_JOINTS)
def test_a_row_the_axis_barely_moves_is_solved_at_its_bound(robot, backend):
    """Feasible by construction (a = a_star meets every limit): OPTIMAL, the row active at
    a_star, as quadprog finds it; at DAQP's old default such problems were INFEASIBLE."""
    model = model_for(robot)
    daqp = make_backend("daqp") if backend == "python" else NativeDaqpBackend()
    rng = np.random.default_rng(sum(map(ord, robot)))
    old = make_backend("daqp", sing_tol=3.7e-11)  # DAQP's default
    quadprog = make_backend("quadprog")  # an exact active set on this strictly convex H
    reported_infeasible = 0
    for parallel in (1e-3, 3e-3, 1e-2) * 4:  # four random poses each
        qp, a_star = sliding_row_qp(model, rng, parallel)
        sol = daqp.solve(qp)
        assert sol.status is QPStatus.OPTIMAL, parallel
        assert sol.violation <= 1e-9
        assert sol.x[-1] == pytest.approx(a_star, abs=1e-6)
        assert quadprog.solve(qp).x[-1] == pytest.approx(a_star, abs=1e-6)
        reported_infeasible += old.solve(qp).status is QPStatus.INFEASIBLE
    assert reported_infeasible > 0  # the case the tolerance is for


# campaign seeds (seed 10000 campaign, robots: every bundled arm, seed % 8) whose fallbacks
# were DAQP's false infeasibility: (relaxed cycles before, after)
SLIDING_SEEDS = {10411: ("ur10", 79, 0), 10525: ("ur5", 35, 0), 10820: ("ur3", 49, 1)}


@pytest.mark.parametrize("seed", sorted(SLIDING_SEEDS), ids=lambda s: f"{s}-{SLIDING_SEEDS[s][0]}")
def test_guiding_along_a_box_at_the_clearance_needs_no_fallback(seed):
    robot, _before, after = SLIDING_SEEDS[seed]
    assert robot_for(seed, default_robots()) == robot
    metrics = run_scenario(scenario_from_dict(random_scenario(seed, robot)), model=model_for(robot)).metrics
    assert metrics["status"] == "ok"
    assert metrics["qp_failures"] <= after
    assert metrics["off_axis_cycles"] == 0
    assert metrics["collisions"] == 0 and metrics["joint_limit_violations"] == 0
