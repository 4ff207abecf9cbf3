"""The motion stage: motion QP (26), redundancy QP (27) and its fallbacks on a purely
kinematic loop (q_ref integrated exactly by (28), (29), no dynamics)."""

import numpy as np
import pinocchio as pin
import pytest

from leadthrough.guidance import RotationAdmittance, TranslationAdmittance
from leadthrough.motion import MotionConfig, MotionStage, MotionStatus, SafetyConfig, TaskTarget
from leadthrough.motion.braking_qp import BrakingQP
from leadthrough.motion.motion_qp import MotionQP
from leadthrough.motion.obstacles import BoxObstacle
from leadthrough.motion.stage import MOTION_ROW_DEPTH, MOTION_ROW_TOLERANCE
from leadthrough.motion.task import AxisTask

DT = 0.004
V_MAX, W_MAX = 0.25, np.pi


class KinematicLoop:
    """The controller's motion stage alone: admittance -> task -> stage (QPs, references)."""

    def __init__(self, model, q0, *, v_max=V_MAX, w_max=W_MAX, obstacles=(), formulation="damper",
                 clearance=0.05, rest_gain=0.0, geometry=None, backend="python"):
        self.model = model
        config = MotionConfig(v_max=v_max, w_max=w_max, task_acceleration=2.5, task_angular_acceleration=12.0,
                              joint_margin=0.01, rest_gain=rest_gain)
        self.stage = MotionStage(model, DT, config, SafetyConfig(clearance=clearance, obstacle_rows=formulation,
                                                             link_geometry=geometry),
                                 tuple(obstacles), velocity_limits=model.qd_max, backend=backend)
        self.stage.set_rest_posture(q0, rest_gain)
        self.stage.reset(q0)
        self.kin, self.ref = self.stage.kin, self.stage.references
        self.task = AxisTask()
        self.target = TaskTarget()
        self.statuses = []
        self.min_distance = np.inf

    def start(self, axis: int, rotational: bool):
        kin = self.kin
        self.rotational = rotational
        self.task.start(kin.position, kin.rotation, axis, rotational)
        if rotational:
            self.adm = RotationAdmittance(dt=DT)
            self.adm.start(kin.rotation, axis)
        else:
            self.adm = TranslationAdmittance(dt=DT)
            self.adm.start(kin.position, axis)

    def step(self, push: float):
        kin, f = self.kin, self.adm.filter
        sigma, sigma_dot = f.sigma, f.sigma_dot
        self.adm.update(push)
        self.task.fill(kin, self.target, sigma, sigma_dot, f.sigma, f.sigma_dot)
        result = self.stage.step(self.target)
        self.statuses.append(result.status)
        if self.stage.safety is not None:
            self.min_distance = min(self.min_distance, result.min_distance)
        if self.rotational:
            self.adm.overwrite_from_orientation(kin.rotation, kin.twist[3:])
        else:
            self.adm.overwrite_from_position(kin.position, kin.twist[:3])
        if self.stage.safety is not None:
            self.min_distance = min(self.min_distance,
                                    self.stage.safety.update(self.ref.q, self.ref.qd).min_distance)
        return result


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_translation_stays_on_its_axis(panda, axis):
    loop = KinematicLoop(panda, panda.home)
    loop.start(axis, rotational=False)
    p0, R0 = loop.kin.position.copy(), loop.kin.rotation.copy()
    e = np.eye(3)[axis]
    sign = -1.0 if axis == 0 else 1.0  # stay inside the Panda's comfortable workspace
    worst_off = worst_rot = 0.0
    while abs((loop.kin.position - p0) @ e) < 0.2:
        loop.step(sign * 15.0)
        d = loop.kin.position - p0
        worst_off = max(worst_off, np.linalg.norm(d - (d @ e) * e))
        worst_rot = max(worst_rot, np.linalg.norm(pin.log3(loop.kin.rotation @ R0.T)))
        assert len(loop.statuses) < 2000
    assert worst_off <= 1e-6
    assert worst_rot <= 1e-6
    assert all(s == MotionStatus.OPTIMAL for s in loop.statuses)


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_rotation_stays_about_its_axis(panda, axis):
    loop = KinematicLoop(panda, panda.home)
    loop.start(axis, rotational=True)
    p0, R0 = loop.kin.position.copy(), loop.kin.rotation.copy()
    e = np.eye(3)[axis]
    worst_off = worst_tilt = 0.0
    angle = 0.0
    while abs(angle) < 0.5:
        loop.step(1.0)
        rv = pin.log3(loop.kin.rotation @ R0.T)
        angle = rv @ e
        worst_tilt = max(worst_tilt, np.linalg.norm(rv - angle * e))
        worst_off = max(worst_off, np.linalg.norm(loop.kin.position - p0))
        assert len(loop.statuses) < 2000
    assert worst_off <= 1e-6
    assert worst_tilt <= 1e-6


@pytest.mark.parametrize("rotational", [False, True])
def test_speed_never_exceeds_the_limit_when_asked_for_ten_times_more(panda, rotational):
    w_max = 1.0  # [rad/s] what the wrist can do with the speed cap's share of its joint limits
    loop = KinematicLoop(panda, panda.home, w_max=w_max)
    loop.start(1, rotational)
    # the admittance's steady speed is push / D: ask for 10x the limit
    push = 10.0 * (w_max * 2.0 if rotational else V_MAX * 60.0)
    peak = 0.0
    for _ in range(250):
        loop.step(push)
        twist = loop.kin.twist
        peak = max(peak, np.linalg.norm(twist[3:] if rotational else twist[:3]))
        assert np.linalg.norm(twist[:3]) <= V_MAX * (1 + 1e-9)
        assert np.linalg.norm(twist[3:]) <= w_max * (1 + 1e-9)
    assert peak >= 0.99 * (w_max if rotational else V_MAX)


@pytest.mark.parametrize("axis, push", [(0, 40.0), (2, -40.0), (1, 40.0)])
def test_joints_stay_inside_their_limits_when_driven_into_them(panda, axis, push):
    loop = KinematicLoop(panda, panda.home)
    loop.start(axis, rotational=False)
    for _ in range(1500):  # 6 s of pushing towards the edge of the workspace
        loop.step(push)
        q, qd = loop.ref.q, loop.ref.qd
        assert np.all(q >= panda.q_min) and np.all(q <= panda.q_max)
        assert np.all(np.abs(qd) <= panda.qd_max * (1 + 1e-12))
    assert np.linalg.norm(loop.kin.twist) < 0.05  # it came to (near) rest at the edge


def test_redundancy_qp_is_the_minimum_norm_solution_without_active_constraints(panda):
    loop = KinematicLoop(panda, panda.home)
    loop.start(1, rotational=False)
    rng = np.random.default_rng(0)
    for k in range(60):
        qd = loop.ref.qd.copy()
        result = loop.step(10.0 + rng.uniform(-2, 2))
        J = loop.stage.qp.J_next
        Ju = J @ result.u
        # min |qd + dt u| s.t. J u = J u0  ->  u = -qd/dt + J^+ (J u0 + J qd / dt)
        analytic = -qd / DT + np.linalg.pinv(J) @ (Ju + J @ qd / DT)
        if k > 2:
            assert np.allclose(result.u, analytic, atol=1e-8 * max(1.0, np.abs(analytic).max()))


@pytest.mark.parametrize("formulation", ["damper", "vertex"])
def test_driving_the_tcp_into_a_box_keeps_the_clearance(panda, formulation):
    tcp = panda.tcp_pose(panda.home).position
    box = BoxObstacle(center=tcp + [0.0, 0.0, -0.25], size=[0.4, 0.4, 0.1])  # a table under the tool
    loop = KinematicLoop(panda, panda.home, obstacles=[box], formulation=formulation)
    loop.start(2, rotational=False)
    for _ in range(1000):
        loop.step(-30.0)
    assert loop.min_distance >= 0.05
    assert loop.min_distance < 0.06  # it did come down to the clearance
    assert np.linalg.norm(loop.kin.twist) < 1e-3


@pytest.mark.parametrize("formulation, geometry, y", [("damper", "capsules", -0.21), ("vertex", "capsules", -0.21),
                                                      ("damper", "convex", -0.18)])
def test_redundancy_moves_the_elbow_away_while_the_tcp_keeps_its_axis(panda, formulation, geometry, y):
    # a box beside the elbow's path as the TCP moves along +x (reaching out); the link's own
    # geometry is ~3 cm inside its capsule, so the box stands closer for it
    box = BoxObstacle(center=[0.22, y, 0.64], size=[0.2, 0.1, 0.3])
    loop = KinematicLoop(panda, panda.home, obstacles=[box], formulation=formulation, geometry=geometry)
    free = KinematicLoop(panda, panda.home)
    for lp in (loop, free):
        lp.start(0, rotational=False)
    p0 = loop.kin.position.copy()
    for _ in range(300):  # 0.1 m/s: the elbow's swing round the box stays within the joint limits
        loop.step(6.0)
        free.step(6.0)
    elbow = loop.kin.segments[3].mean(axis=0)
    elbow_free = free.kin.segments[3].mean(axis=0)
    assert loop.min_distance >= 0.05
    assert elbow[1] - elbow_free[1] > 0.01  # pushed away from the box (+y)
    d = loop.kin.position - p0
    assert abs(d[0]) > 0.06  # the TCP travelled...
    assert all(s == MotionStatus.OPTIMAL for s in loop.statuses)
    assert np.linalg.norm(d[1:]) <= 1e-5  # ...on its axis


def test_infeasible_equality_returns_a_relaxed_or_braking_solution(panda):
    loop = KinematicLoop(panda, panda.home)
    loop.start(0, rotational=False)
    for _ in range(30):
        loop.step(15.0)
    # acceleration bounds that forbid any change: the CLIK equality cannot hold
    lo = hi = np.zeros(panda.n)
    loop.target.error[3:] = 0.2  # a large orientation error to correct now
    result = loop.stage.solve(lo - 1e-3, hi + 1e-3, loop.target, None, None)
    assert result.status in (MotionStatus.RELAXED, MotionStatus.BRAKING)
    assert np.all(np.abs(result.u) <= 1e-3 + 1e-12)
    # no solution at all (crossed bounds): braking within the bounds, never an exception
    result = loop.stage.solve(np.full(panda.n, 1.0), np.full(panda.n, -1.0), loop.target, None, None)
    assert result.status is MotionStatus.BRAKING
    assert np.all(np.isfinite(result.u))


def test_braking_keeps_rows_it_can_and_softens_those_it_cannot():
    n, dt = 3, 0.004
    brake = BrakingQP(n, dt, max_obstacle_rows=2, backend="daqp")
    qd = np.array([0.01, -0.02, 0.0])
    lo, hi = np.full(n, -10.0), np.full(n, 10.0)
    out = np.zeros(n)
    # a feasible row: u0 + u1 <= -4 -> min |u + qd/dt|^2 under it, exactly the projection
    A, b = np.array([[1.0, 1.0, 0.0]]), np.array([-4.0])
    brake.solve(qd, lo, hi, A, b, out)
    target = -qd / dt
    excess = A[0] @ target - b[0]
    expected = target - excess * A[0] / (A[0] @ A[0]) if excess > 0 else target
    assert np.allclose(out, expected, atol=1e-7)
    # rows no bounded u can keep (u0 <= -100 and u1 <= -100): softened, u stays inside the bounds
    # and goes as far towards the rows as the bounds allow
    A, b = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]), np.array([-100.0, -100.0])
    brake.solve(qd, lo, hi, A, b, out)
    assert np.all(out >= lo - 1e-9) and np.all(out <= hi + 1e-9)
    assert np.allclose(out[:2], -10.0, atol=1e-6) and abs(out[2] - target[2]) < 1e-6


@pytest.mark.parametrize("geometry", ["convex", "capsules"])
def test_a_blocked_axis_stops_along_itself_and_a_push_along_the_face_slides(panda, geometry):
    """Issue 14 (scenarios/box_table.toml without the plant): +x into a box stops the tool on
    its axis at the clearance; -z along the box's face slides it down to the table on its axis;
    the motion QP is optimal in every cycle (no relaxed or braking cycle)."""
    box = BoxObstacle(center=[0.72, 0.0, 0.35], size=[0.2, 0.6, 0.7])
    table = BoxObstacle(center=[0.7, 0.0, -0.05], size=[0.8, 1.2, 0.1])
    loop = KinematicLoop(panda, panda.home, obstacles=[box, table], clearance=0.04, geometry=geometry,
                         rest_gain=0.5)
    loop.start(0, rotational=False)
    p0, r0 = loop.kin.position.copy(), loop.kin.rotation.copy()
    for _ in range(500):  # 2 s of a 16 N push
        loop.step(16.0)
    stop = loop.kin.position.copy()
    assert stop[0] - p0[0] > 0.02  # it went to the box ...
    assert np.linalg.norm(loop.kin.twist) < 5e-3  # ... and stopped there (capsules: still creeping in)
    assert 0.04 <= loop.min_distance <= 0.045
    assert np.linalg.norm((stop - p0)[1:]) <= 1e-5  # on its axis
    for _ in range(100):
        loop.step(0.0)
    loop.start(2, rotational=False)
    p1 = loop.kin.position.copy()
    for _ in range(750):  # 3 s down along the face
        loop.step(-16.0)
    d = loop.kin.position - p1
    assert d[2] < -0.3  # slid down the face
    assert np.linalg.norm(d[:2]) <= 1e-5
    assert loop.min_distance >= 0.04
    angle = np.degrees(np.arccos(np.clip((np.trace(loop.kin.rotation @ r0.T) - 1) / 2, -1, 1)))
    assert angle <= 0.01
    relaxed = sum(s != MotionStatus.OPTIMAL for s in loop.statuses)
    if geometry == "convex":
        assert relaxed == 0
    else:
        # known short of the goal with capsules (docs/obstacle-constraints.md section 11, "What
        # it is not"): the forearm capsule locks the arm near joints 1 and 3 aligned, and when
        # the cap's held motion lets go, that motion cannot stop in one step
        assert relaxed <= 15


@pytest.mark.parametrize("backend", ["python", "native"])
@pytest.mark.parametrize("short", [2e-6, 8e-6])
def test_a_row_the_equalities_fix_may_use_the_motion_row_tolerance(panda, backend, short):
    """Moving along x, a row whose value (26b) fixes (its normal along y, orthogonal to the
    axis) and whose limit falls ``short`` [m] below that value, as a first-order prediction
    error leaves it: with its point at the band's edge (depth 0) (26) is solved within
    MOTION_ROW_TOLERANCE, the tool on its axis; MOTION_ROW_DEPTH deep, with no tolerance left,
    it is not (the relaxed QP)."""
    far = BoxObstacle(center=[5.0, 5.0, 5.0], size=[0.1, 0.1, 0.1])  # capacity for rows, none near
    loop = KinematicLoop(panda, panda.home, backend=backend, obstacles=(far,))
    loop.start(0, rotational=False)
    for _ in range(30):
        loop.step(15.0)
    kin, f, stage = loop.kin, loop.adm.filter, loop.stage
    loop.task.fill(kin, loop.target, f.sigma, f.sigma_dot, f.sigma, f.sigma_dot)
    lo, hi = stage.bounds.update(loop.ref.q, loop.ref.qd)
    probe = MotionQP(panda.n, DT, stage.config)  # (26b)'s J_next and right side, as the stage builds them
    probe.build(kin, loop.ref.qd, lo, hi, loop.target, None, None, np.inf)
    lateral = np.zeros(6)
    lateral[1] = 1.0
    scale = 1e-3  # [m s^2/rad] a row's dt T_s scale
    A = (scale * lateral @ probe.J_next)[None, :]
    fixed = scale * float(lateral @ probe.rhs)  # [m] the row's value wherever (26b) holds
    b = np.array([fixed - short])
    for depth, solved in ((0.0, True), (MOTION_ROW_DEPTH, False)):
        result = stage.solve(lo, hi, loop.target, A, b, -1, None, np.array([depth]))
        assert (result.status is MotionStatus.OPTIMAL) is solved, (depth, result.status)
        if solved:
            u, a = result.u, result.task_acceleration
            assert float(A[0] @ u) <= b[0] + MOTION_ROW_TOLERANCE + 1e-12
            assert np.abs(probe.J_next @ u - loop.target.gamma * a - probe.rhs)[1:].max() <= 1e-8
