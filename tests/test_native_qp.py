"""The QPs of the native core (DAQP's C code, src/native/qp.cpp and motion_qp.cpp ... ) against
the Python ones, their specification.

* the DAQP backend: random feasible, infeasible, semidefinite and equality-constrained QPs
  (hypothesis), cold and warm-started, and the QPs a scenario records, through
  ``daqp.solve`` (Python package) and DAQP's C code called from C++: the same status and
  iteration count, x and the multipliers within 1e-9 (docs/decisions.md, "QP solver of the
  core": same DAQP version and settings; the C files are compiled by another GCC than the
  wheel's, which leaves differences of ~1e-14);
* the four motion-stage QPs: built from the same inputs the native QP data equals the Python
  one, and the stage's result (status, u, the fallbacks) agrees, in lockstep over obstacle runs
  and on infeasible problems (relaxed, braking, softened braking);
* the recorder receives the same problems with either back end;
* no heap allocation inside the native builds and solves.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import leadthrough._native as native
from leadthrough.errors import ConfigError
from leadthrough.io.qp_recording import QPRecorder, load_recorded
from leadthrough.motion import MotionStatus
from leadthrough.motion.braking_qp import BrakingQP
from leadthrough.motion.native_qp import NativeBrakingQP, NativeMotionQP, NativeRedundancyQP, NativeRelaxedMotionQP
from leadthrough.motion.redundancy_qp import RedundancyQP
from leadthrough.motion.obstacles import BoxObstacle
from leadthrough.qp import QP, QPStatus, make_backend
from leadthrough.qp.native import NativeDaqpBackend, NativeQP, solution
from test_motion_stage import DT, KinematicLoop

X_TOL = 1e-9


# -- the DAQP backend --------------------------------------------------------------------------
def random_qp(seed: int, n: int, m: int, kind: str) -> QP:
    """A QP of ``kind``: "pd" (H positive definite), "semidefinite" (rank n - 1), "equality"
    (two equality rows), "infeasible" (two rows that contradict each other)."""
    rng = np.random.default_rng(seed)
    M = rng.normal(size=(n, n))
    H = M @ M.T + 1e-2 * np.eye(n)
    if kind == "semidefinite":
        v = rng.normal(size=(n, n - 1))
        H = v @ v.T
    A = rng.normal(size=(m, n))
    x0 = rng.uniform(-1.0, 1.0, size=n)
    lower = A @ x0 - rng.uniform(0.0, 1.0, size=m)
    upper = A @ x0 + rng.uniform(0.0, 1.0, size=m)
    if kind == "equality" and m >= 2:
        lower[:2] = upper[:2] = A[:2] @ x0
    if kind == "infeasible" and m >= 2:
        A[1] = A[0]
        lower[0], upper[0] = 1.0, 2.0
        lower[1], upper[1] = -2.0, -1.0
    return QP.from_arrays(H, rng.normal(size=n) * 3.0, A, lower, upper, np.full(n, -2.0), np.full(n, 2.0))


def assert_same_solution(nat, py):
    assert nat.status is py.status
    if py.ok:
        np.testing.assert_allclose(nat.x, py.x, atol=X_TOL, rtol=0.0)
        np.testing.assert_allclose(nat.dual, py.dual, atol=X_TOL, rtol=X_TOL)
        assert nat.objective == pytest.approx(py.objective, abs=X_TOL, rel=X_TOL)
        assert nat.violation <= 1e-9  # verified, as the Python backend's answer


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 9), m=st.integers(0, 30),
       kind=st.sampled_from(["pd", "semidefinite", "equality", "infeasible"]))
def test_random_qps_agree_cold_and_warm(seed, n, m, kind):
    py, nat = make_backend("daqp"), NativeDaqpBackend()
    qp = random_qp(seed, n, m, kind)
    a, b = py.solve(qp), nat.solve(qp)
    assert_same_solution(b, a)
    if kind == "infeasible" and m >= 2:
        assert a.status is QPStatus.INFEASIBLE
    # the next problem of a stream: g and the limits moved a little, warm-started from each one's answer
    rng = np.random.default_rng(seed + 1)
    qp.g += rng.normal(size=n) * 0.1
    qp.upper += rng.uniform(0.0, 0.05, size=m)
    assert_same_solution(nat.solve(qp, b), py.solve(qp, a))



def test_the_kept_workspace_follows_every_change_of_h():
    """One native backend (its DAQP workspace kept, R^-1 kept while H is bitwise the same)
    along a stream whose H stays, moves by one ulp, turns semidefinite (DAQP regularises it),
    comes back, and whose data turn nan: every answer is that of a fresh daqp.solve."""
    py, nat = make_backend("daqp"), NativeDaqpBackend()
    n, m = 6, 9
    base = random_qp(11, n, m, "pd")
    H0 = base.H.copy()
    semidefinite = random_qp(12, n, m, "semidefinite").H
    one_ulp = H0.copy()
    one_ulp[2, 3] = one_ulp[3, 2] = np.nextafter(H0[2, 3], np.inf)
    other = random_qp(13, n, m, "pd").H
    rng = np.random.default_rng(5)
    a = b = None
    for step, H in enumerate([H0, H0, one_ulp, H0, semidefinite, semidefinite, H0, other, H0, "nan", H0, H0]):
        qp = random_qp(11, n, m, "pd")
        qp.g += rng.normal(size=n) * 0.2 * step
        if isinstance(H, str):
            qp.g[0] = np.nan
        else:
            qp.H[:] = H
        warm_a, warm_b = (a, b) if a is not None and a.ok and b.ok else (None, None)
        a, b = py.solve(qp, warm_a), nat.solve(qp, warm_b)
        assert_same_solution(b, a)
        cold_a, cold_b = py.solve(qp), NativeDaqpBackend().solve(qp)  # a fresh workspace
        assert_same_solution(cold_b, cold_a)
        if a.ok:  # the same problem again: R^-1 kept, against a fresh workspace (~1e-16 apart)
            assert_same_solution(nat.solve(qp, b), NativeDaqpBackend().solve(qp, b))
    assert a.ok

def test_the_kept_workspace_follows_a_changing_row_count():
    """One C++ DaqpBackend sized for 12 rows, as the stage keeps it, along a stream whose row
    count changes (9, 3, none, 12 ...), whose H stays or changes and which turns infeasible and
    back: every attempt equals one on a fresh workspace sized for exactly that QP, warm-started
    alike, and the cold ones equal daqp.solve."""
    n, max_rows = 6, 12
    ref, py = NativeDaqpBackend(), make_backend("daqp")
    kept, out = native.DaqpBackend(n, max_rows), native.QPSolution(n, max_rows)
    kept.verify, kept.feasibility_tol = ref._verify, ref._feasibility_tol
    H0, H1 = random_qp(21, n, 1, "pd").H, random_qp(22, n, 1, "pd").H
    stream = [(9, H0, "pd"), (9, H0, "pd"), (3, H0, "pd"), (0, H0, "pd"), (12, H0, "pd"), (12, H1, "pd"),
              (5, H1, "infeasible"), (5, H1, "pd"), (9, H0, "pd"), (0, H1, "pd"), (9, H1, "pd"), (9, H1, "pd")]
    previous = None
    for step, (m, H, kind) in enumerate(stream):
        qp = random_qp(100 + step, n, m, kind)
        qp.H[:] = H
        warm = previous.dual if previous is not None and previous.ok and len(previous.dual) == n + m else None
        kept.attempt(qp._H, qp._g, qp._A, qp._bu, qp._bl, warm, out)
        fresh, fresh_out = native.DaqpBackend(n, m), native.QPSolution(n, m)
        fresh.verify, fresh.feasibility_tol = ref._verify, ref._feasibility_tol
        fresh.attempt(qp._H, qp._g, qp._A, qp._bu, qp._bl, warm, fresh_out)
        a, b = solution(out), solution(fresh_out)
        assert len(a.dual) == n + m and a.status is b.status, (step, a.status, b.status)
        assert a.iterations == b.iterations, step
        assert_same_solution(a, b)
        if warm is None:
            assert_same_solution(a, py.solve(qp))
        assert (kind == "infeasible") is (not a.ok), (step, a.status)
        previous = a
    with pytest.raises(ValueError, match="the QP is larger than the backend's arena"):
        qp = random_qp(7, n, max_rows + 1, "pd")
        kept.attempt(qp._H, qp._g, qp._A, qp._bu, qp._bl, None, native.QPSolution(n, max_rows + 1))


def test_nan_data_and_crossed_bounds_give_the_same_status():
    py, nat = make_backend("daqp"), NativeDaqpBackend()
    qp = random_qp(3, 4, 5, "pd")
    qp.x_lower[1], qp.x_upper[1] = 1.0, -1.0
    assert_same_solution(nat.solve(qp), py.solve(qp))
    assert py.solve(qp).status is not QPStatus.OPTIMAL
    qp = random_qp(4, 4, 5, "pd")
    qp.g[2] = np.nan
    a, b = py.solve(qp), nat.solve(qp)
    assert a.status is b.status is QPStatus.NUMERICAL_ERROR


def test_only_the_compiled_settings_are_accepted():
    with pytest.raises(ConfigError, match=r"qp\.daqp\.primal_tol.*must be 1e-10 in the native core"):
        NativeDaqpBackend(primal_tol=1e-6)
    assert NativeDaqpBackend(feasibility_tol=1e-8).settings["feasibility_tol"] == 1e-8


@pytest.fixture(scope="module")
def recorded(tmp_path_factory, panda):
    """The QPs of 1.5 s of Exp. 3 (the arm driven towards the box) with the Python back end."""
    from dataclasses import replace
    from pathlib import Path

    from leadthrough.scenario import load_scenario, run_scenario

    scenario = load_scenario(Path(__file__).parents[1] / "scenarios" / "exp3.toml")
    scenario = replace(scenario, controller=replace(scenario.controller, backend="python"))  # not the default
    path = tmp_path_factory.mktemp("qp") / "exp3.npz"
    recorder = QPRecorder(path)
    run_scenario(replace(scenario, duration=1.5), recorder=recorder, model=panda)
    recorder.save()
    return load_recorded(path)


def test_recorded_qps_agree(recorded):
    """Every recorded QP through both backends, warm-started along its stream as the stage does."""
    py, nat = make_backend("daqp"), NativeDaqpBackend()
    warm: dict[str, tuple] = {}
    tags = set()
    for problem in recorded:
        tags.add(problem.tag)
        wp, wn = warm.get(problem.tag, (None, None)) if problem.tag in ("motion", "redundancy") else (None, None)
        a, b = py.solve(problem.qp, wp), nat.solve(problem.qp, wn)
        assert_same_solution(b, a)
        assert a.status is problem.status  # the recording's own solve, repeated
        warm[problem.tag] = (a if a.ok else None, b if b.ok else None)
    assert {"motion", "redundancy"} <= tags and len(recorded) > 700


def test_native_qp_is_a_view_of_the_cpp_storage():
    qp = NativeQP(3, 4)
    qp.set_rows(2)
    assert qp.core.m == 2 and qp.A.shape == (2, 3) and qp.bounds_and_rows_lower.shape == (5,)
    qp.H[:] = np.eye(3)
    qp.upper[:] = 1.0
    assert np.array_equal(qp.core.view_H(), np.eye(3)) and np.all(qp.core.view_bu()[3:5] == 1.0)
    assert np.all(np.isneginf(qp.x_lower)) and np.all(qp.A == 0.0)
    with pytest.raises(ConfigError, match=r"QP\.m"):
        qp.set_rows(5)


# -- the motion stage's QPs --------------------------------------------------------------------
def assert_same_qp(nat: QP, py: QP, tol=1e-12):
    assert (nat.n, nat.m) == (py.n, py.m)
    for name in ("H", "g", "A", "bounds_and_rows_lower", "bounds_and_rows_upper"):
        np.testing.assert_allclose(getattr(nat, name), getattr(py, name), atol=tol, rtol=tol, err_msg=name)


# [rad] roll-pitch-yaw of the lockstep boxes: a box face exactly parallel to a link face or
# capsule of the axis-aligned home pose has no unique witness point, and rounding (1e-16 in
# the kinematics) moves it along the face (the row's A by ~1e-5 on convex links, ~1e-8 on
# capsules, at cycle 24 of the first case): a generic pose has one
GENERIC_TILT = (0.03, -0.02, 0.05)


def lockstep(panda, pushes, axis, **kwargs):
    """A Python and a native KinematicLoop driven alike; checks every cycle's QPs and result."""
    loops = [KinematicLoop(panda, panda.home, backend=b, **kwargs) for b in ("python", "native")]
    assert isinstance(loops[1].stage.qp, NativeMotionQP)
    for lp in loops:
        lp.start(axis, rotational=False)
    statuses = []
    for push in pushes:
        py, nat = (lp.step(push) for lp in loops)
        assert nat.status == py.status and nat.redundancy_ok == py.redundancy_ok
        assert_same_qp(loops[1].stage.qp.qp, loops[0].stage.qp.qp, tol=1e-9)
        np.testing.assert_allclose(nat.u, py.u, atol=X_TOL / DT, rtol=0.0)
        assert nat.task_acceleration == pytest.approx(py.task_acceleration, abs=X_TOL / DT)
        np.testing.assert_allclose(loops[1].ref.q, loops[0].ref.q, atol=X_TOL, rtol=0.0)
        statuses.append(py.status)
    return loops, statuses


def test_lockstep_through_a_box_agrees(panda):
    """Down into a table under the tool (its rows become active), then up and along."""
    tcp = panda.tcp_pose(panda.home).position
    box = BoxObstacle(center=tcp + [0.0, 0.0, -0.25], size=[0.4, 0.4, 0.1], rotation=GENERIC_TILT)
    loops, _ = lockstep(panda, [-30.0] * 500 + [0.0] * 50, 2, obstacles=[box], rest_gain=0.5)
    assert loops[0].min_distance < 0.06


def test_lockstep_beside_the_elbow_agrees(panda):
    box = BoxObstacle(center=[0.22, -0.21, 0.64], size=[0.2, 0.1, 0.3], rotation=GENERIC_TILT)
    lockstep(panda, [6.0] * 300, 0, obstacles=[box], formulation="vertex", geometry="capsules")


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), scale=st.floats(-0.5, 1.5))
def test_the_pull_to_the_rest_posture_is_scaled_alike(seed, scale):
    """(27)'s pull K_rest (q_rest - q) times the controller's pull share, clipped into [0, 1]."""
    rng = np.random.default_rng(seed)
    n = 7
    J = rng.normal(size=(6, n))
    q, qd, q_rest = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)
    u0 = rng.uniform(-1, 1, n)
    lo, hi = u0 - rng.uniform(0.1, 5, n), u0 + rng.uniform(0.1, 5, n)
    qps = [RedundancyQP(n, DT, 0, "daqp"), NativeRedundancyQP(n, DT, 0)]
    for rq in qps:
        rq.set_rest_posture(q_rest, 5.0)
        rq.set_pull_scale(scale)
    assert qps[1].pull_scale == qps[0].pull_scale == min(max(scale, 0.0), 1.0)
    py, nat = (rq.solve(J, q, qd, u0, lo, hi, None, None) for rq in qps)
    assert nat.status == py.status == QPStatus.OPTIMAL
    np.testing.assert_allclose(nat.x, py.x, atol=X_TOL / DT, rtol=0.0)
    np.testing.assert_allclose(qps[1].qp.g, qps[0].qp.g, atol=1e-12, rtol=0.0)


def stage_pair(panda):
    loops = [KinematicLoop(panda, panda.home, backend=b) for b in ("python", "native")]
    for lp in loops:
        lp.start(0, rotational=False)
        for _ in range(30):
            lp.step(15.0)
        lp.target.error[3:] = 0.2  # a large orientation error to correct now
    return loops


@pytest.mark.parametrize("bounds, expected", [((-1e-3, 1e-3), MotionStatus.RELAXED),
                                              ((1.0, -1.0), MotionStatus.BRAKING)])
def test_the_fallbacks_agree(panda, bounds, expected):
    loops = stage_pair(panda)
    lo, hi = np.full(panda.n, bounds[0]), np.full(panda.n, bounds[1])
    py, nat = (lp.stage.solve(lo, hi, lp.target, None, None) for lp in loops)
    assert py.status is nat.status is expected
    np.testing.assert_allclose(nat.u, py.u, atol=X_TOL / DT, rtol=0.0)
    assert nat.slack == pytest.approx(py.slack, abs=X_TOL)
    assert_same_qp(loops[1].stage.relaxed.qp, loops[0].stage.relaxed.qp)


def test_relaxed_qp_takes_a_python_strict_qp(panda):
    """The native relaxed QP solves a strict QP that is not native storage (copied in)."""
    loops = stage_pair(panda)
    stage = loops[0].stage
    lo, hi = np.full(panda.n, -1e-3), np.full(panda.n, 1e-3)
    strict = stage.qp.build(stage.kin, stage.references.qd, lo, hi, loops[0].target, None, None, np.inf)
    relaxed = NativeRelaxedMotionQP(panda.n, strict.max_rows)
    a, b = stage.relaxed.solve(strict), relaxed.solve(strict)
    assert_same_solution(b, a)
    assert a.ok and relaxed.slack(b) == pytest.approx(stage.relaxed.slack(a), abs=X_TOL)


@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), m=st.integers(0, 4), reach=st.floats(1.0, 300.0))
def test_braking_agrees_with_hard_and_softened_rows(seed, m, reach):
    """Rows a bounded u can keep (hard solve) or not (softened), from random data."""
    rng = np.random.default_rng(seed)
    n = 3
    qd = rng.normal(size=n) * 0.05
    lo, hi = np.full(n, -10.0), np.full(n, 10.0)
    A = rng.normal(size=(m, n))
    b = -rng.uniform(0.0, reach, size=m)
    outs = []
    for cls in (BrakingQP, NativeBrakingQP):
        out = np.zeros(n)
        cls(n, DT, max_obstacle_rows=4, backend="daqp").solve(qd, lo, hi, A if m else None, b if m else None, out)
        outs.append(out)
    np.testing.assert_allclose(outs[1], outs[0], atol=X_TOL, rtol=0.0)


def test_the_recorder_gets_the_same_problems(panda, tmp_path):
    recs = []
    for backend in ("python", "native"):
        rec = QPRecorder(tmp_path / f"{backend}.npz")
        loop = KinematicLoop(panda, panda.home, backend=backend)
        loop.stage = type(loop.stage)(panda, DT, loop.stage.config, loop.stage.safety_config,
                                      velocity_limits=panda.qd_max, recorder=rec, backend=backend)
        loop.stage.reset(panda.home)
        loop.kin, loop.ref = loop.stage.kin, loop.stage.references
        loop.start(0, rotational=False)
        for _ in range(20):
            loop.step(15.0)
        loop.target.error[3:] = 0.2
        for bounds in ((-1e-3, 1e-3), (1.0, -1.0)):
            loop.stage.solve(np.full(panda.n, bounds[0]), np.full(panda.n, bounds[1]), loop.target, None, None)
        rec.save()
        recs.append(load_recorded(rec.path))
    py, nat = recs
    assert [p.tag for p in nat] == [p.tag for p in py]
    assert {"motion", "redundancy", "relaxed", "relaxed_tracking", "brake"} <= {p.tag for p in py}
    for a, b in zip(py, nat):
        assert_same_qp(b.qp, a.qp, tol=1e-9)
        assert b.status is a.status and b.cycle == a.cycle
        if a.status is QPStatus.OPTIMAL:
            np.testing.assert_allclose(b.x, a.x, atol=X_TOL / DT, rtol=0.0)


def test_native_builds_and_solves_allocate_nothing(panda):
    tcp = panda.tcp_pose(panda.home).position
    box = BoxObstacle(center=tcp + [0.0, 0.0, -0.25], size=[0.4, 0.4, 0.1])
    loop = KinematicLoop(panda, panda.home, obstacles=[box], backend="native", rest_gain=0.5)
    loop.start(2, rotational=False)
    loop.step(-30.0)  # first calls (lazy set-up outside the cycle, if any)
    native.reset_allocations_counted()
    for _ in range(300):
        loop.step(-30.0)
    loop.target.error[3:] = 0.2
    stage = loop.stage
    rows = stage.safety.update(stage.references.q, stage.references.qd, stage.kin)
    assert rows.A.shape[0] > 0
    statuses = []
    for obstacle_rows in ((None, None), (rows.A, rows.b), (rows.A, rows.b - 1e3)):
        for bounds in ((-1e-3, 1e-3), (1.0, -1.0)):  # relaxed and braking (with rows: hard, then softened)
            result = stage.solve(np.full(panda.n, bounds[0]), np.full(panda.n, bounds[1]), loop.target,
                                 *obstacle_rows)
            statuses.append(result.status)
    assert native.allocations_counted() == 0
    assert MotionStatus.RELAXED in statuses and MotionStatus.BRAKING in statuses
    assert stage.braking._core.attempts == 2  # the softened braking QP ran (the largest problem)
    # the counter does see allocations (the DAQP arena's fallback is the C library's malloc)
    native._allocate_while_counting(2)
    assert native.allocations_counted() >= 4
