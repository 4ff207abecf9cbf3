"""The motion stage in one native call (``src/native/stage.cpp``, ``motion/native_stage.py``)
against the Python MotionStage, its specification, and the native glue path (the same C++
blocks called one by one from ``motion/stage.py``):

* lockstep over many cycles on every bundled arm, a tilted box under the tool that the arm is
  driven into (its rows active): the same statuses, u, q_ref and qd_ref within 1e-9 of the
  Python stage, and bit for bit the glue path's;
* an obstacle-blocked start (moving fast at a box): RELAXED and BRAKING cycles alike;
* non-finite references: rows_ok False, the same fallback;
* the target as the stage's own buffer (NativeTaskTarget) or any TaskTarget; ``solve`` alone;
* no heap allocation inside the native call (the allocation counter, which can fail).
"""

from __future__ import annotations

import numpy as np
import pytest

import leadthrough._native as native
from leadthrough.guidance import TranslationAdmittance
from leadthrough.io.robot_files import bundled_robot_names, load_robot
from leadthrough.motion import MotionConfig, MotionStage, MotionStatus, SafetyConfig, TaskTarget
from leadthrough.motion.native_stage import NativeMotionResult, NativeTaskTarget
from leadthrough.motion.obstacles import BoxObstacle
from leadthrough.motion.task import AxisTask

DT = 0.004
TOL = 1e-9
KINDS = ("python", "glue", "single")
# [rad] roll-pitch-yaw of the boxes: no box face parallel to a link face (test_native_qp.py)
GENERIC_TILT = (0.03, -0.02, 0.05)
_models: dict[str, object] = {}


def robot(name: str):
    if name not in _models:
        _models[name] = load_robot(name)
    return _models[name]


class Loop:
    """Admittance -> axis task -> one MotionStage of ``kind``: "python" (the specification),
    "glue" (native blocks called from Python) or "single" (one native call)."""

    def __init__(self, model, kind: str, obstacles=(), *, q0=None, qd0=None, rest_gain=0.5, axis=2,
                 acceleration_limits=None, own_target=True, formulation="damper"):
        config = MotionConfig(v_max=0.25, w_max=np.pi, task_acceleration=2.5, task_angular_acceleration=12.0,
                              joint_margin=0.01, rest_gain=rest_gain)
        self.stage = stage = MotionStage(
            model, DT, config, SafetyConfig(clearance=0.05, obstacle_rows=formulation), tuple(obstacles),
            velocity_limits=model.qd_max, acceleration_limits=acceleration_limits,
            backend="python" if kind == "python" else "native", single_call=kind == "single")
        q0 = np.array(model.home if q0 is None else q0, dtype=float)
        stage.set_rest_posture(q0, rest_gain)
        stage.reset(q0, qd0)
        self.kin = stage.kin
        self.target = stage.task_target() if own_target else TaskTarget()
        self.task = AxisTask()
        self.task.start(self.kin.position, self.kin.rotation, axis, False)
        self.adm = TranslationAdmittance(dt=DT)
        self.adm.start(self.kin.position, axis)

    def step(self, push: float):
        kin, f = self.kin, self.adm.filter
        sigma, sigma_dot = f.sigma, f.sigma_dot
        self.adm.update(push)
        self.task.fill(kin, self.target, sigma, sigma_dot, f.sigma, f.sigma_dot)
        result = self.stage.step(self.target)
        self.adm.overwrite_from_position(kin.position, kin.twist[:3])
        return result


def trio(model, obstacles=(), **kwargs):
    return [Loop(model, kind, obstacles, **kwargs) for kind in KINDS]


def assert_cycle_agrees(loops, results, degenerate_redundancy=False):
    """``degenerate_redundancy``: (27) may be solved in one back end and called infeasible in
    the other, with the same u (below): after a relaxed u0 on its joint bounds, J u = J u0
    leaves (27) a single point, where DAQP's infeasibility test decides on rounding."""
    py, glue, single = results
    for r in (glue, single):
        assert r.status is py.status and r.rows_ok == py.rows_ok
        assert r.redundancy_ok == py.redundancy_ok or (degenerate_redundancy and py.status is MotionStatus.RELAXED)
        np.testing.assert_allclose(r.u, py.u, atol=TOL, rtol=0.0)
        assert r.task_acceleration == pytest.approx(py.task_acceleration, abs=TOL)
        assert r.slack == pytest.approx(py.slack, abs=TOL)
        assert r.min_distance == pytest.approx(py.min_distance, abs=TOL, nan_ok=True)
    refs = [lp.stage.references for lp in loops]
    for ref in refs[1:]:
        np.testing.assert_allclose(ref.q, refs[0].q, atol=TOL, rtol=0.0)
        np.testing.assert_allclose(ref.qd, refs[0].qd, atol=TOL, rtol=0.0)
    # the single call is the glue path's C++, in the same order: the same numbers
    np.testing.assert_array_equal(single.u, glue.u)
    np.testing.assert_array_equal(refs[2].q, refs[1].q)
    np.testing.assert_array_equal(refs[2].qd, refs[1].qd)
    assert single.status is glue.status and single.slack == glue.slack
    np.testing.assert_array_equal(loops[2].kin.J, loops[1].kin.J)


def run(loops, pushes, degenerate_redundancy=False):
    statuses = []
    for push in pushes:
        results = [lp.step(push) for lp in loops]
        assert_cycle_agrees(loops, results, degenerate_redundancy)
        statuses.append(results[0].status)
    return statuses


def table_under_the_tool(model, drop=0.2):
    tcp = model.tcp_pose(np.asarray(model.home, dtype=float)).position
    return BoxObstacle(center=tcp + [0.0, 0.0, -drop - 0.05], size=[0.4, 0.4, 0.1], rotation=GENERIC_TILT)


def downwards(model, q0, speed=0.25):
    """[rad/s] joint speeds that move the TCP down at ``speed`` [m/s]."""
    kin = MotionStage(model, DT, backend="python").kin
    kin.update(q0, np.zeros(model.n))
    return np.linalg.pinv(kin.J) @ np.array([0.0, 0.0, -speed, 0.0, 0.0, 0.0])


def blocked_start(model) -> dict:
    """Loop arguments: 0.4 m/s down at the start, 5 rad/s^2 per joint to stop with."""
    q0 = np.asarray(model.home, dtype=float)
    return {"qd0": downwards(model, q0, 0.4), "acceleration_limits": np.full(model.n, 5.0)}


@pytest.mark.parametrize("name", bundled_robot_names())
def test_lockstep_down_onto_a_table_agrees(name):
    """Pushed down onto a tilted table under the tool (rows active), then released."""
    model = robot(name)
    loops = trio(model, [table_under_the_tool(model)])
    run(loops, [-30.0] * 350 + [0.0] * 50)
    assert isinstance(loops[2].stage.result, NativeMotionResult)
    assert isinstance(loops[2].target, NativeTaskTarget)
    assert loops[2].stage.safety.rows.count > 0  # the rows were active at the end (rows read after the call)
    np.testing.assert_array_equal(loops[2].stage.safety.rows.A, loops[1].stage.safety.rows.A)


@pytest.mark.parametrize("name", ["panda", "ur5", "xarm7"])
def test_lockstep_with_three_boxes_and_a_plain_task_target(name):
    """Three boxes round the arm, the vertex rows, a plain TaskTarget (passed as its arrays)."""
    model = robot(name)
    tcp = model.tcp_pose(np.asarray(model.home, dtype=float)).position
    boxes = [table_under_the_tool(model, 0.15),
             BoxObstacle(center=tcp + [0.0, 0.3, 0.0], size=[0.2, 0.1, 0.3], rotation=GENERIC_TILT),
             BoxObstacle(center=tcp + [0.3, 0.0, 0.1], size=[0.1, 0.3, 0.3], rotation=GENERIC_TILT)]
    loops = trio(model, boxes, own_target=False, formulation="vertex", axis=1)
    run(loops, [20.0] * 300 + [-20.0] * 100)


@pytest.mark.parametrize("name", ["panda", "ur5", "kinova"])
def test_a_blocked_start_relaxes_and_brakes_alike(name):
    """Moving down at 0.4 m/s towards a table 2 cm inside the rows' activation, with 5 rad/s^2
    to stop with: the motion QP is infeasible (RELAXED), then the rows too (BRAKING)."""
    model = robot(name)
    q0 = np.asarray(model.home, dtype=float)
    loops = trio(model, [table_under_the_tool(model, drop=0.07)], **blocked_start(model))
    statuses = run(loops, [0.0] * 60, degenerate_redundancy=True)
    assert MotionStatus.RELAXED in statuses and MotionStatus.BRAKING in statuses


def test_non_finite_references_have_no_rows_and_brake_alike():
    model = robot("panda")
    loops = trio(model, [table_under_the_tool(model)])
    run(loops, [-30.0] * 20)
    for lp in loops:
        qd = lp.stage.references.qd.copy()
        qd[3] = np.nan
        lp.stage.references.reset(lp.stage.references.q.copy(), qd)
    results = [lp.step(-30.0) for lp in loops]
    assert not any(r.rows_ok for r in results)
    assert all(r.status is results[0].status for r in results)
    assert np.isnan(results[0].min_distance) and np.isnan(results[2].min_distance)
    for r in results[1:]:
        np.testing.assert_allclose(r.u, results[0].u, atol=TOL, rtol=0.0)  # nan where it is nan


@pytest.mark.parametrize("bounds, with_rows, expected", [
    ((-1e-3, 1e-3), False, MotionStatus.RELAXED), ((-1e-3, 1e-3), True, MotionStatus.RELAXED),
    ((1.0, -1.0), False, MotionStatus.BRAKING), ((1.0, -1.0), True, MotionStatus.BRAKING)])
def test_solve_alone_agrees(bounds, with_rows, expected):
    """MotionStage.solve at given bounds, with or without the rows (the fallbacks), in one call.
    (At u ~ 0 the rows hold: the axis speed cap keeps the tool below ROW_SHARE of the table
    row's binding speed on its way down (AxisSpeedCap._row_holds), so the relaxed QP, rows
    included, solves; it was BRAKING.)"""
    model = robot("panda")
    loops = trio(model, [table_under_the_tool(model)])
    run(loops, [-30.0] * 200)
    lo, hi = np.full(model.n, bounds[0]), np.full(model.n, bounds[1])
    results = []
    for lp in loops:
        st = lp.stage
        rows = st.safety.update(st.references.q, st.references.qd)
        lp.target.error[3:] = 0.2  # a large orientation error to correct now
        args = (rows.A, rows.b, -1, rows.room, rows.depth) if with_rows else (None, None)
        results.append(st.solve(lo, hi, lp.target, *args))
    assert [r.status for r in results] == [expected] * 3
    for r in results[1:]:
        np.testing.assert_allclose(r.u, results[0].u, atol=TOL, rtol=0.0)
        assert r.slack == pytest.approx(results[0].slack, abs=TOL)


def test_the_native_target_is_the_buffer_the_call_reads():
    model = robot("panda")
    stage = MotionStage(model, DT, backend="native")
    target = stage.task_target()
    assert isinstance(target, NativeTaskTarget) and stage.task_target() is target
    target.rotational, target.sigma, target.sigma_dot_ref = True, 0.25, -1.5
    assert target.rotational is True and target.sigma == 0.25 and target.sigma_dot_ref == -1.5
    target.gamma[4] = 1.0
    assert target.has_axis
    with pytest.raises(AttributeError, match=r"gamma\[:\] = "):
        target.gamma = np.zeros(6)  # a new array would not be the buffer the call reads
    target.gamma += 0.0  # in place: the same array assigned back
    np.testing.assert_array_equal(native_view(stage, "gamma"), [0, 0, 0, 0, 1, 0])
    assert isinstance(MotionStage(model, DT, backend="native", single_call=False).task_target(), TaskTarget)
    assert not isinstance(MotionStage(model, DT, backend="python").task_target(), NativeTaskTarget)
    with pytest.raises(ValueError, match="qp"):
        native.MotionStage(stage.kin._core, None, stage.bounds._core, stage.cap._core,
                           native.MotionQP(3, DT, 1, 1, 1, 1, 1, 1, 1, 1, 0), stage.relaxed._core,
                           stage.braking._core, stage.redundancy._core, stage.references._core, 2.5, 12.0)


def native_view(stage, name):
    return stage._native._core.view(name)


def test_the_native_call_allocates_nothing():
    model = robot("panda")
    for kwargs in ({}, blocked_start(model)):
        drop = 0.07 if kwargs else 0.2
        loop = Loop(model, "single", [table_under_the_tool(model, drop)], **kwargs)
        loop.step(-30.0)  # first call outside the count
        native.reset_allocations_counted()
        statuses = {loop.step(-30.0).status for _ in range(200)}
        assert native.allocations_counted() == 0, statuses
    assert {MotionStatus.RELAXED, MotionStatus.BRAKING} <= statuses  # the fallbacks were counted too
    # the counter does see allocations
    native._allocate_while_counting(2)
    assert native.allocations_counted() >= 4
