"""Safety rows A u <= b of the obstacle constraints (paper Sec. 3.4, eqs. 19-20, 28)."""

from __future__ import annotations

import numpy as np
import pytest

from leadthrough.errors import ConfigError
from leadthrough.motion import (ACTIVATION_SPEED, BoxObstacle, ConvexObstacle, DistanceQuery,
                                PointObstacle, SafetyConstraints, default_activation_distance)
from leadthrough.robot import RobotModel
from leadthrough.io.robot_files import load_robot

CLEAR, TS, DT = 0.05, 0.2, 0.004


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


@pytest.fixture(scope="module")
def obstacles():
    rng = np.random.default_rng(1)
    return (BoxObstacle([0.5, 0.25, 0.35], [0.12, 0.1, 0.5], rotation=[0.2, -0.1, 0.6]),
            ConvexObstacle(rng.normal(size=(9, 3)) * 0.06 + [0.45, -0.3, 0.45]),
            PointObstacle([0.3, 0.0, 0.85]))


def near_configurations(model, obstacles, count, seed, max_distance=0.25, min_distance=-0.02):
    """Random configurations around home with some link near an obstacle."""
    rng = np.random.default_rng(seed)
    query = DistanceQuery(model, obstacles)
    out = []
    while len(out) < count:
        q = np.clip(model.home + rng.normal(0.0, 0.6, model.n), model.q_min, model.q_max)
        d = query.compute(model.capsule_segments(q)).distance.min()
        if min_distance < d < max_distance:
            out.append(q)
    return out


def requirement_19_excess(model, q, qd, obstacles, clearance, braking_time, s_values, points):
    """max over links, obstacle points and s of LHS - RHS of (19) (<= 0: satisfied).

    Independent of the implementation: velocities from the model's end-point Jacobians,
    r_s and v_s from eq. (20), the capsule radius added to the clearance.
    """
    seg = model.capsule_segments(q)
    jac = model.capsule_endpoint_jacobians(q)
    worst = -np.inf
    for i, capsule in enumerate(model.capsules):
        va, vb = jac[i, 0] @ qd, jac[i, 1] @ qd
        rs = seg[i, 0] + s_values[:, None] * (seg[i, 1] - seg[i, 0])          # (S, 3)
        vs = va + s_values[:, None] * (vb - va)
        for pts in points:
            delta = pts[None, :, :] - rs[:, None, :]                             # (S, P, 3)
            ell = np.linalg.norm(delta, axis=2)
            ok = ell > 1e-9
            lhs = braking_time * np.einsum("si,spi->sp", vs, delta) / np.where(ok, ell, 1.0)
            rhs = np.maximum(0.0, ell - clearance - capsule.radius)
            worst = max(worst, float(np.max(np.where(ok, lhs - rhs, -np.inf))))
    return worst


# -- construction ---------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs, message", [
    (dict(clearance=-0.01), "clearance = -0.01: must be >= 0"),
    (dict(braking_time=0.0), "braking_time = 0.0: must be > 0"),
    (dict(dt=-0.001), "dt = -0.001: must be > 0"),
    (dict(formulation="vertices"), "formulation = 'vertices': must be one of 'damper' or 'vertex'"),
    (dict(activation_distance=0.054), "activation_distance = 0.054: must be > clearance + margin (0.054 m)"),
    (dict(margin=-0.001), "margin = -0.001: must be >= 0"),
])
def test_validation(panda, obstacles, kwargs, message):
    args = dict(clearance=CLEAR, braking_time=TS, dt=DT)
    args.update(kwargs)
    with pytest.raises(ConfigError) as info:
        SafetyConstraints(panda, obstacles, **args)
    assert str(info.value) == message


def test_only_typed_obstacles_are_accepted(panda):
    with pytest.raises(ConfigError) as info:
        SafetyConstraints(panda, [PointObstacle([0.5, 0, 0.5]), {"point": [0.5, 0, 0.5]}], CLEAR, TS, DT)
    assert str(info.value).startswith("obstacles[1] = {'point': [0.5, 0, 0.5]}: must be an Obstacle")


def test_defaults(panda, obstacles):
    sc = SafetyConstraints(panda, obstacles, CLEAR, TS, DT)
    assert sc.formulation == "damper"
    assert sc.margin == pytest.approx(DT * ACTIVATION_SPEED)
    assert sc.activation_distance == pytest.approx(CLEAR + (TS + DT) * ACTIVATION_SPEED)
    assert default_activation_distance(CLEAR, TS, DT) == sc.activation_distance


# -- Jacobians (finite differences) ----------------------------------------------------------
def test_endpoint_and_witness_jacobians_fd(panda, obstacles):
    """The private-Data end-point Jacobians (the vertex rows') and J_p = (1 - s) J_a + s J_b
    along the segment (the damper rows use the witness point's own, from the joint Jacobians:
    test_damper_rows_are_next_step_rates_of_body_points)."""
    sc = SafetyConstraints(panda, obstacles, CLEAR, TS, DT, formulation="vertex", activation_distance=np.inf)
    rng = np.random.default_rng(4)
    h = 1e-6
    for q in near_configurations(panda, obstacles, 8, seed=3):
        sc.update(q, np.zeros(panda.n))
        jac = sc._jac  # filled for every capsule with a row (all of them here)
        dist = sc.query.out
        fd = np.zeros_like(jac)
        for k in range(panda.n):
            e = np.zeros(panda.n)
            e[k] = h
            fd[..., k] = (panda.capsule_segments(q + e) - panda.capsule_segments(q - e)) / (2 * h)
        np.testing.assert_allclose(jac, fd, atol=1e-7)
        for i in range(len(panda.capsules)):
            s = dist.s[i, rng.integers(len(obstacles))]
            jp = (1 - s) * jac[i, 0] + s * jac[i, 1]
            fdp = np.zeros((3, panda.n))
            for k in range(panda.n):
                e = np.zeros(panda.n)
                e[k] = h
                sp, sm = panda.capsule_segments(q + e)[i], panda.capsule_segments(q - e)[i]
                fdp[:, k] = ((sp[0] + s * (sp[1] - sp[0])) - (sm[0] + s * (sm[1] - sm[0]))) / (2 * h)
            np.testing.assert_allclose(jp, fdp, atol=1e-7)


def test_damper_rate_matches_fd_of_coal_distance(panda, obstacles):
    """-(row velocity coefficients . qd) / T_s = d/dt of the coal distance (all obstacle kinds)."""
    sc = SafetyConstraints(panda, obstacles, CLEAR, TS, DT, formulation="damper",
                           activation_distance=np.inf)
    ref = DistanceQuery(panda, obstacles)
    rng = np.random.default_rng(7)
    h = 1e-5
    checked = {0: 0, 1: 0, 2: 0}
    for q in near_configurations(panda, obstacles, 60, seed=5):
        qd = rng.normal(0.0, 1.0, panda.n)
        rows = sc.update(q, np.zeros(panda.n))    # at rest the rows' dt ċ term vanishes: A = dt c
        coeff = rows.A / DT                       # c, with A = dt c
        predicted = -(coeff @ qd) / TS            # d/dt d = -n^T J_p qd
        d_plus = ref.compute(panda.capsule_segments(q + h * qd)).distance.copy()
        d_minus = ref.compute(panda.capsule_segments(q - h * qd)).distance.copy()
        fd = (d_plus - d_minus) / (2 * h)
        for r in np.flatnonzero(rows.end[:rows.count] < 0):  # the witness rows (the ends': below)
            i, j = rows.link[r], rows.obstacle[r]
            assert predicted[r] == pytest.approx(fd[i, j], rel=1e-5, abs=1e-8), (i, j, rows.distance[r])
            checked[int(j)] += 1
    assert min(checked.values()) >= 50 * len(panda.capsules) // 2


def test_damper_end_rows_bound_each_segment_end(panda, obstacles):
    """Capsule damper rows at the segment ends that are not the witness (campaign seeds 10726
    xarm7, 10137 panda: a segment parallel to a face or an edge moved its witness to the other
    end within a cycle): one per such end whose height above the obstacle's supporting plane
    at the witness, h = d + n . (p_w - e), is within the activation distance; the row is the
    damper at that end (its rate is -T_s d/dt of h with the plane fixed), and its room is at
    most the room of the end's own capsule-surface distance (h is a lower bound)."""
    act = 0.15
    sc = SafetyConstraints(panda, obstacles, CLEAR, TS, DT, formulation="damper", activation_distance=act)
    rng = np.random.default_rng(11)
    h = 1e-6
    ends = 0
    for q in near_configurations(panda, obstacles, 60, seed=5):
        qd = rng.normal(0.0, 1.0, panda.n)
        rows = sc.update(q, np.zeros(panda.n))
        dist = rows.distances
        seg = panda.capsule_segments(q)
        seg_plus, seg_minus = panda.capsule_segments(q + h * qd), panda.capsule_segments(q - h * qd)
        expected = 0
        for i, j in zip(*np.nonzero(dist.distance <= act)):
            n, s, d = dist.normal[i, j], dist.s[i, j], dist.distance[i, j]
            p_w = seg[i, 0] + s * (seg[i, 1] - seg[i, 0])
            for e in (0, 1):
                height = d + n @ (p_w - seg[i, e])
                want = s != float(e) and height <= act
                got = np.flatnonzero((rows.link == i) & (rows.obstacle == j) & (rows.end == e))
                assert got.size == int(want), (i, j, e, s, height)
                if not want:
                    continue
                expected += 1
                r = int(got[0])
                rate = -(n @ (seg_plus[i, e] - seg_minus[i, e])) / (2 * h)  # d/dt h, plane fixed
                assert -(rows.A[r] / DT) @ qd / TS == pytest.approx(rate, rel=1e-5, abs=1e-8)
                assert rows.room[r] == pytest.approx(max(0.0, height - CLEAR - sc.margin), abs=1e-12)
                # the plane supports the obstacle (every vertex beyond it): h bounds the end's
                # capsule-surface distance from below
                p_obstacle = dist.link_point[i, j] + d * n
                assert float(np.min((obstacles[j].vertices - p_obstacle) @ n)) >= -1e-6
        assert expected == int(np.count_nonzero(rows.end[:rows.count] >= 0))
        ends += expected
    assert ends >= 50


def test_vertex_rows_are_the_end_point_terms_fd(panda, obstacles):
    """Each vertex row's c . qd equals T_s (V - r_e) . v_e / max(d_seg, clearance + radius)
    with FD end-point velocities; b = rhs - c . qd_k."""
    sc = SafetyConstraints(panda, obstacles, CLEAR, TS, DT, formulation="vertex",
                           activation_distance=np.inf)
    ref = DistanceQuery(panda, obstacles)
    rng = np.random.default_rng(2)
    h = 1e-6
    for q in near_configurations(panda, obstacles, 5, seed=9):
        qd = rng.normal(0.0, 1.0, panda.n)
        rows = sc.update(q, qd)
        seg = panda.capsule_segments(q)
        vel = (panda.capsule_segments(q + h * qd) - panda.capsule_segments(q - h * qd)) / (2 * h)
        dist = ref.compute(seg).distance
        assert rows.count == len(panda.capsules) * sum(2 * len(o.vertices) for o in obstacles)
        c = rows.A / DT
        for r in range(rows.count):
            i, j, v, e = rows.link[r], rows.obstacle[r], rows.vertex[r], rows.end[r]
            V = obstacles[j].vertices[v]
            term = (V - seg[i, e]) @ vel[i, e]
            rho = panda.capsules[i].radius
            dseg = max(dist[i, j] + rho, 0.0)
            clear = CLEAR + sc.margin + rho
            expected = TS * term / max(dseg, clear)
            assert c[r] @ qd == pytest.approx(expected, rel=1e-6, abs=1e-9)
            rhs = max(0.0, dseg - clear)
            assert rows.b[r] == pytest.approx(rhs - c[r] @ qd, abs=1e-12)


def test_rigid_link_quadratic_term_vanishes(panda):
    """(v_b - v_a) . (r_b - r_a) = 0 for a rigid link: the left side of (19) times |r_o - r_s|
    is affine in s, which is why the end-point rows suffice (the middle Bernstein term is
    their mean)."""
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rng.uniform(panda.q_min, panda.q_max)
        seg = panda.capsule_segments(q)
        jac = panda.capsule_endpoint_jacobians(q)
        for i in range(len(panda.capsules)):
            e = seg[i, 1] - seg[i, 0]
            coeff = e @ (jac[i, 1] - jac[i, 0])     # (n,): zero for every joint velocity
            assert np.max(np.abs(coeff)) <= 1e-12


# -- soundness of the vertex formulation ----------------------------------------------------
def test_vertex_rows_imply_requirement_19(panda, obstacles):
    """No false acceptance: every qd_{k+1} = qd_k + dt u with A u <= b satisfies (19) at dense
    link points and obstacle points, checked on the boundary of the rows' feasible set."""
    sc = SafetyConstraints(panda, obstacles, CLEAR, TS, DT, formulation="vertex",
                           activation_distance=np.inf)
    rng = np.random.default_rng(12)
    s_values = np.concatenate([np.linspace(0.0, 1.0, 41), rng.random(10)])
    points = []
    for o in obstacles:
        mix = rng.dirichlet(np.full(len(o.vertices), 0.3), 150) @ o.vertices
        points.append(np.vstack([o.vertices, mix]))
    cases, binding, worst = 0, 0, -np.inf
    configs = near_configurations(panda, obstacles, 100, seed=21, min_distance=-0.05)
    for q in configs:
        qd_k = rng.normal(0.0, 0.3, panda.n)
        rows = sc.update(q, qd_k)
        A, b = rows.A.copy(), rows.b.copy()
        c = A / DT
        rhs = b + c @ qd_k
        for _ in range(5):
            w = rng.normal(size=panda.n)
            w *= rng.uniform(0.2, 3.0) / np.linalg.norm(w)
            rate = c @ w
            limits = np.where(rate > 1e-12, rhs / np.where(rate > 1e-12, rate, 1.0), np.inf)
            t_star = min(1.0, float(limits.min()))
            binding += t_star < 1.0
            qd_next = t_star * w
            u = (qd_next - qd_k) / DT
            assert np.all(A @ u <= b + 1e-9)
            worst = max(worst, requirement_19_excess(panda, q, qd_next, obstacles, CLEAR + sc.margin,
                                                     TS, s_values, points))
            cases += 1
    assert cases >= 500
    assert binding >= cases // 4  # the rows were active, not vacuous
    assert worst <= 1e-9


def test_far_pairs_satisfy_19_at_activation_speed(panda, obstacles):
    """Pairs beyond the default activation distance get no rows; for link point speeds up to
    ACTIVATION_SPEED they satisfy (19) anyway."""
    sc = SafetyConstraints(panda, obstacles, CLEAR, TS, DT, formulation="vertex")
    ref = DistanceQuery(panda, obstacles)
    rng = np.random.default_rng(3)
    s_values = np.linspace(0.0, 1.0, 21)
    for q in near_configurations(panda, obstacles, 20, seed=30, max_distance=0.4):
        jac = panda.capsule_endpoint_jacobians(q)
        qd = rng.normal(size=panda.n)
        speed = max(np.linalg.norm(jac[i, e] @ qd) for i in range(len(panda.capsules)) for e in (0, 1))
        qd *= ACTIVATION_SPEED / speed  # fastest end point (hence fastest point) at 1 m/s
        rows = sc.update(q, qd)
        dist = ref.compute(panda.capsule_segments(q)).distance
        far = [(i, j) for i in range(len(panda.capsules)) for j in range(len(obstacles))
               if dist[i, j] > sc.activation_distance]
        for i, j in far:
            assert not np.any((rows.link == i) & (rows.obstacle == j))
            sub = _single_link(panda, i, CLEAR + sc.margin)
            pts = np.vstack([obstacles[j].vertices,
                             rng.dirichlet(np.ones(len(obstacles[j].vertices)), 100) @ obstacles[j].vertices])
            assert sub(q, qd, pts, s_values) <= 1e-12


def _single_link(model, i, clearance):
    def excess(q, qd, pts, s_values):
        seg = model.capsule_segments(q)[i]
        jac = model.capsule_endpoint_jacobians(q)[i]
        va, vb = jac[0] @ qd, jac[1] @ qd
        worst = -np.inf
        for s in s_values:
            rs = seg[0] + s * (seg[1] - seg[0])
            vs = va + s * (vb - va)
            delta = pts - rs
            ell = np.linalg.norm(delta, axis=1)
            lhs = TS * (delta @ vs) / ell
            rhs = np.maximum(0.0, ell - clearance - model.capsules[i].radius)
            worst = max(worst, float(np.max(lhs - rhs)))
        return worst
    return excess


# -- activation and buffers -------------------------------------------------------------------
@pytest.mark.parametrize("formulation", ["damper", "vertex"])
def test_rows_exactly_for_pairs_within_activation(panda, obstacles, formulation):
    act = 0.12
    sc = SafetyConstraints(panda, obstacles, CLEAR, TS, DT, formulation=formulation,
                           activation_distance=act)
    ref = DistanceQuery(panda, obstacles)
    rng = np.random.default_rng(6)
    A_buffer, b_buffer = sc._A, sc._b
    seen_rows = 0
    for q in near_configurations(panda, obstacles, 30, seed=40, max_distance=0.3):
        rows = sc.update(q, rng.normal(size=panda.n))
        dist = ref.compute(panda.capsule_segments(q)).distance
        assert np.all(rows.distance <= act)
        for i in range(len(panda.capsules)):
            for j, o in enumerate(obstacles):
                pair = (rows.link == i) & (rows.obstacle == j)
                if formulation == "damper":  # the witness's row (its ends': test_damper_end_rows_bound_...)
                    pair &= rows.end < 0
                n_rows = int(np.sum(pair))
                expected = (1 if formulation == "damper" else 2 * len(o.vertices)) if dist[i, j] <= act else 0
                assert n_rows == expected
        # rows live in the preallocated buffers, which never grow
        assert sc._A is A_buffer and sc._b is b_buffer
        assert A_buffer.shape == (sc.max_rows, panda.n)
        assert rows.count <= sc.max_rows
        assert rows.A.base is A_buffer and rows.b.base is b_buffer
        assert rows.A.shape == (rows.count, panda.n) and rows.b.shape == (rows.count,)
        seen_rows += rows.count
    assert seen_rows > 0
    expected_max = len(panda.capsules) * (3 * len(obstacles) if formulation == "damper"  # witness + 2 ends
                                          else sum(2 * len(o.vertices) for o in obstacles))
    assert sc.max_rows == expected_max


@pytest.mark.parametrize("formulation, geometry", [("damper", "capsules"), ("vertex", "capsules"),
                                                   ("damper", "convex")])
def test_stopping_is_always_feasible(panda, obstacles, formulation, geometry):
    """u = -qd_k / dt (qd_{k+1} = 0) satisfies every row, also in penetration."""
    sc = SafetyConstraints(panda, obstacles, CLEAR, TS, DT, formulation=formulation,
                           activation_distance=np.inf, geometry=geometry)
    rng = np.random.default_rng(8)
    for q in near_configurations(panda, obstacles, 20, seed=50, min_distance=-0.1, max_distance=0.1):
        qd = rng.normal(size=panda.n)
        rows = sc.update(q, qd)
        assert rows.ok and rows.count > 0
        assert np.all(rows.A @ (-qd / DT) <= rows.b + 1e-12)
        assert np.all(np.isfinite(rows.A)) and np.all(np.isfinite(rows.b))


def test_non_finite_input_gives_no_rows_and_not_ok(panda, obstacles):
    sc = SafetyConstraints(panda, obstacles, CLEAR, TS, DT)
    q = panda.home.copy()
    q[2] = np.nan
    rows = sc.update(q, np.zeros(panda.n))
    assert not rows.ok and rows.count == 0
    rows = sc.update(panda.home, np.zeros(panda.n))
    assert rows.ok


def test_ur5_zero_length_capsule(obstacles):
    ur5 = load_robot("ur5")
    assert any(c.length < 1e-9 for c in ur5.capsules)
    rng = np.random.default_rng(0)
    for formulation in ("damper", "vertex"):
        sc = SafetyConstraints(ur5, obstacles, CLEAR, TS, DT, formulation=formulation,
                               activation_distance=np.inf)
        for _ in range(10):
            q = ur5.home + rng.normal(0, 0.5, ur5.n)
            rows = sc.update(q, rng.normal(size=ur5.n))
            assert rows.count > 0 and np.all(np.isfinite(rows.A)) and np.all(np.isfinite(rows.b))


# -- a kinematic closed loop ------------------------------------------------------------------
@pytest.mark.parametrize("formulation", ["damper", "vertex"])
def test_kinematic_loop_keeps_the_clearance(panda, formulation):
    """Drive the TCP down onto a shelf and sweep joint 1 into a pillar through a tiny QP
    (min |qd_{k+1} - qd_des|^2 s.t. the rows and |qd| <= qd_max); every distance, measured by an
    independent query on the integrated configuration, stays above the clearance."""
    quadprog = pytest.importorskip("quadprog")
    boxes = [BoxObstacle([0.5, 0.3, 0.3], [0.1, 0.1, 0.6]), BoxObstacle([0.55, -0.25, 0.25], [0.2, 0.2, 0.1])]
    sc = SafetyConstraints(panda, boxes, CLEAR, TS, DT, formulation=formulation)
    ref = DistanceQuery(panda, boxes)
    n = panda.n
    target = np.array([0.55, -0.25, 0.2])

    def tcp_drive(q):
        e = target - panda.tcp_pose(q).position
        v = 0.5 * e / max(np.linalg.norm(e), 1e-9)
        J = panda.tcp_jacobian(q)
        return J.T @ np.linalg.solve(J @ J.T + 1e-2 * np.eye(6), np.concatenate([v, np.zeros(3)]))

    def sweep(q):
        qd = np.zeros(n)
        qd[0] = 1.5
        return qd

    for drive in (tcp_drive, sweep):
        q, qd = panda.home.copy(), np.zeros(n)
        closest = np.inf
        for _ in range(400):
            rows = sc.update(q, qd)
            G = DT * DT * np.eye(n)
            a = DT * (drive(q) - qd)
            C = np.vstack([-rows.A, -DT * np.eye(n), DT * np.eye(n)]).T
            b = np.concatenate([-rows.b, -(panda.qd_max - qd), -(panda.qd_max + qd)])
            u = quadprog.solve_qp(G, a, C, b, 0)[0]
            qd = qd + DT * u
            q = q + DT * qd
            closest = min(closest, ref.compute(panda.capsule_segments(q)).distance.min())
        assert CLEAR <= closest < 0.1  # reached the obstacle, did not cross the clearance


def test_no_obstacles_no_rows(panda):
    sc = SafetyConstraints(panda, [], CLEAR, TS, DT)
    rows = sc.update(panda.home, np.zeros(panda.n))
    assert sc.max_rows == 0 and rows.count == 0 and rows.ok and rows.A.shape == (0, panda.n)


# -- the links' convex geometry (issue 14) -------------------------------------------------------
def _convex_distances(model, query, q):
    import pinocchio as pin

    data = model.new_data()
    pin.forwardKinematics(model.pin_model, data, model.configuration(q))
    return query.compute_from_kinematics(data).distance.copy()


def _witness_rows(rows):
    """Index of each pair's first row (its witness row; support-point rows follow it)."""
    seen, out = set(), []
    for r in range(rows.count):
        key = (int(rows.link[r]), int(rows.obstacle[r]))
        if key not in seen:
            seen.add(key)
            out.append(r)
    return out


def test_convex_witness_rate_matches_fd_of_coal_distance(panda, obstacles):
    """Convex bodies: -(c . qd) / T_s of each pair's witness row = d/dt of coal's distance
    between the body (a hull of its collision mesh, or a box) and the obstacle."""
    sc = SafetyConstraints(panda, obstacles, CLEAR, TS, DT, activation_distance=np.inf, geometry="convex")
    ref = DistanceQuery(panda, obstacles, geometry="convex")
    rng = np.random.default_rng(11)
    h = 1e-6
    checked = 0
    for q in near_configurations(panda, obstacles, 40, seed=13):
        qd = rng.normal(0.0, 1.0, panda.n)
        rows = sc.update(q, np.zeros(panda.n))  # at rest the rows' dt ċ term vanishes
        predicted = -(rows.A / DT @ qd) / TS
        fd = (_convex_distances(panda, ref, q + h * qd) - _convex_distances(panda, ref, q - h * qd)) / (2 * h)
        for r in _witness_rows(rows):
            i, j = rows.link[r], rows.obstacle[r]
            if rows.distance[r] < 1e-3:
                continue  # touching or penetrating: EPA's depth, not GJK's distance
            assert predicted[r] == pytest.approx(fd[i, j], rel=1e-4, abs=1e-6), (sc.query.body_link[i], j)
            checked += 1
    assert checked >= 40 * len(panda.convex_bodies)


@pytest.mark.parametrize("geometry", ["convex", "capsules"])
def test_damper_rows_are_next_step_rates_of_body_points(panda, obstacles, geometry):
    """Each damper row is T_s n . v(k+1) at its point (a convex body's witness or near vertex,
    a capsule witness's segment point; a point fixed to the body): A qd / dt = T_s n . (v +
    dt a) and b = room - A qd / dt, with v and a the point's velocity and its acceleration at
    qdd = 0, both against finite differences of the point's motion."""
    import pinocchio as pin

    sc = SafetyConstraints(panda, obstacles, CLEAR, TS, DT, activation_distance=np.inf, geometry=geometry)
    pm, data = panda.pin_model, panda.new_data()
    rng = np.random.default_rng(3)
    h = 1e-5  # (1e-6: the second difference's rounding, ~1e-16 / h^2, reached 1e-6 at a segment end)
    support_rows = 0

    def point_in_world(q, joint, local):
        pin.forwardKinematics(pm, data, panda.configuration(q))
        return data.oMi[joint].act(local)

    for q in near_configurations(panda, obstacles, 12, seed=21, max_distance=0.08):
        qd = rng.normal(0.0, 1.0, panda.n)
        rows = sc.update(q, qd)
        pin.forwardKinematics(pm, data, panda.configuration(q))
        base = {r: None for r in range(rows.count)}
        points = sc._points[:rows.count].copy()
        normals = sc._normals[:rows.count].copy()
        for r in base:
            joint = int(sc.query.body_joint[rows.link[r]])
            local = data.oMi[joint].actInv(points[r])
            # velocity and acceleration of the body point along q(t) = q + t qd
            pos = [point_in_world(q + k * h * qd, joint, local) for k in (-1, 0, 1)]
            v = (pos[2] - pos[0]) / (2 * h)
            a = (pos[2] - 2 * pos[1] + pos[0]) / h ** 2
            n = normals[r]
            c = rows.A[r] / DT / TS
            assert c @ qd == pytest.approx(n @ v + DT * (n @ a), rel=1e-4, abs=1e-6)
            expected_b = rows.room[r] - TS * (n @ v + DT * (n @ a))
            assert rows.b[r] == pytest.approx(expected_b, rel=1e-4, abs=1e-6)
            support_rows += r not in _witness_rows(rows)
            pin.forwardKinematics(pm, data, panda.configuration(q))
    assert support_rows > 0 or geometry == "capsules"


def test_convex_support_points_bound_the_vertices_distance(panda, obstacles):
    """A near vertex's height above the obstacle's supporting plane is a lower bound on its
    distance to the obstacle, and the witness's own height is the pair's distance."""
    import coal

    sc = SafetyConstraints(panda, obstacles, CLEAR, TS, DT, activation_distance=np.inf, geometry="convex")
    for q in near_configurations(panda, obstacles, 10, seed=4, max_distance=0.1, min_distance=0.002):
        rows = sc.update(q, np.zeros(panda.n))
        witness = set(_witness_rows(rows))
        heights = sc._heights[:rows.count]
        for r in range(rows.count):
            if r in witness:
                assert heights[r] == pytest.approx(rows.distance[r])
                continue
            obstacle = obstacles[rows.obstacle[r]]
            point = coal.Sphere(0.0)
            req, res = coal.DistanceRequest(), coal.DistanceResult()
            d = coal.distance(point, coal.Transform3s(np.eye(3), sc._points[r]), obstacle.geometry,
                              obstacle.transform, req, res)
            assert heights[r] <= d + 1e-9
            assert heights[r] <= rows.distance[r] + sc.support_band + 1e-12


def test_a_turning_body_s_leading_vertex_has_its_row(panda, obstacles):
    """Against finite differences of the body's vertices: a pair about to bind has a row at the
    vertex outside the support band whose own damper has the least slack ``h - clearance -
    margin - T_s n . v`` exactly when that slack is within the band and below the witness's
    (user-arm campaign seed 74: a rolling upper arm's far vertex had no row until its row was
    already 12.8 mm violated); every other non-witness row is a near vertex."""
    import pinocchio as pin

    sc = SafetyConstraints(panda, obstacles, CLEAR, TS, DT, activation_distance=np.inf, geometry="convex")
    pm, data = panda.pin_model, panda.new_data()
    rng = np.random.default_rng(7)
    h = 1e-6
    clear = sc.clearance + sc.margin
    bodies = panda.convex_bodies

    def vertices(q, i):
        pin.forwardKinematics(pm, data, panda.configuration(q))
        body = bodies[i]
        placement = data.oMi[body.joint] * pin.SE3(body.placement)
        return np.asarray(body.vertices) @ placement.rotation.T + placement.translation

    def witness_point(q, i, point, q_at):
        pin.forwardKinematics(pm, data, panda.configuration(q_at))
        local = data.oMi[bodies[i].joint].actInv(point)
        pin.forwardKinematics(pm, data, panda.configuration(q))
        return data.oMi[bodies[i].joint].act(local)

    leading = expected_total = 0
    for q in near_configurations(panda, obstacles, 40, seed=8, max_distance=0.12):
        qd = rng.normal(0.0, 1.5, panda.n)
        rows = sc.update(q, qd)
        points = sc._points[:rows.count].copy()
        normals = sc._normals[:rows.count].copy()
        heights = sc._heights[:rows.count].copy()
        witnesses = _witness_rows(rows)
        for w in witnesses:
            i, j, d = int(rows.link[w]), int(rows.obstacle[w]), float(rows.distance[w])
            mine = [r for r in range(rows.count) if r not in witnesses and rows.link[r] == i and rows.obstacle[r] == j]
            if bodies[i].vertices is None or not d < sc._support_below:
                assert not mine
                continue
            n = normals[w]
            plane = float(n @ points[w]) + d  # n . p_obstacle
            world = vertices(q, i)
            rate = (vertices(q + h * qd, i) - vertices(q - h * qd, i)) @ n / (2 * h)
            height = plane - world @ n
            slack = height - clear - TS * rate
            wp = points[w]
            wrate = float(n @ (witness_point(q + h * qd, i, wp, q) - witness_point(q - h * qd, i, wp, q))) / (2 * h)
            witness_slack = d - clear - TS * wrate
            outside = height > d + sc.support_band
            best = int(np.argmin(np.where(outside, slack, np.inf))) if outside.any() else -1
            expected = best >= 0 and slack[best] <= sc.support_band and slack[best] < witness_slack
            far = [r for r in mine if heights[r] > d + sc.support_band + 1e-12]
            if best >= 0 and min(abs(slack[best] - sc.support_band), abs(slack[best] - witness_slack)) < 1e-6:
                continue  # within the finite differences' error of a switch
            assert len(far) == int(expected)
            if expected:
                np.testing.assert_allclose(points[far[0]], world[best], atol=1e-9)
                assert heights[far[0]] == pytest.approx(height[best], abs=1e-9)
                leading += 1
            expected_total += 1
    assert leading >= 3 and expected_total > leading


def test_vertex_rows_need_capsules(panda, obstacles):
    with pytest.raises(ConfigError, match="capsules"):
        SafetyConstraints(panda, obstacles, CLEAR, TS, DT, formulation="vertex", geometry="convex")
    from leadthrough.motion import SafetyConfig

    assert SafetyConfig(obstacle_rows="vertex").geometry == "capsules"
    assert SafetyConfig().geometry == "convex"  # the default (docs/decisions.md)
    assert SafetyConfig(link_geometry="capsules").geometry == "capsules"
    assert SafetyConfig(link_geometry="convex").geometry == "convex"
    with pytest.raises(ConfigError, match=r'^safety.obstacle_rows = \'vertex\': "vertex" needs link_geometry = '
                       r'"capsules" \(a segment per link\)$'):
        SafetyConfig(obstacle_rows="vertex", link_geometry="convex")


@pytest.mark.parametrize("backend", ["python", "native"])
def test_the_stage_builds_the_configs_geometry(panda, obstacles, backend):
    """The stage's rows get the config's geometry: convex by default, capsules for vertex rows
    (with link_geometry unset: no error) and when asked for."""
    from leadthrough.motion import MotionStage, SafetyConfig

    for safety, geometry, formulation in [(SafetyConfig(), "convex", "damper"),
                                          (SafetyConfig(obstacle_rows="vertex"), "capsules", "vertex"),
                                          (SafetyConfig(link_geometry="capsules"), "capsules", "damper")]:
        stage = MotionStage(panda, DT, safety=safety, obstacles=obstacles, backend=backend)
        assert (stage.safety.geometry, stage.safety.formulation) == (geometry, formulation)
        bodies = len(panda.convex_bodies) if geometry == "convex" else len(panda.capsules)
        assert stage.safety.k == bodies
