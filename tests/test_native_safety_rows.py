"""The native obstacle rows (``src/native/safety_rows.cpp``, ``distances.cpp``) against
SafetyConstraints, their specification (motion/safety_rows.py, motion/distances.py).

Random poses and velocities (hypothesis) near random obstacles of every kind (rotated box,
convex hull, point), on three arms, in both row formulations: the same rows (count, labels
exactly; A, b, room, depth within 1e-9), the same distances (1e-12 m: coal's same C++ code on
placements that differ by rounding), the same ok flags for non-finite input, and no heap
allocation in the native update (the module's counter; coal's own allocations in a
subprocess with glibc's mtrace)."""

from __future__ import annotations

import math
import os
import textwrap

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

import leadthrough._native as native
from leadthrough.io.robot_files import load_robot
from leadthrough.motion import BoxObstacle, ConvexObstacle, PointObstacle, SafetyConstraints
from leadthrough.motion.kinematics import ReferenceKinematics
from leadthrough.motion.native_rows import NativeSafetyConstraints
from mtrace import MALLOC_DEBUG, mtrace_run

TOL = 1e-9        # rows
DIST_TOL = 1e-12  # [m] distances
CLEAR, TS, DT = 0.05, 0.2, 0.004
ROBOTS = ["panda", "ur5", "xarm7"]
_models: dict = {}


def robot(name):
    if name not in _models:
        _models[name] = load_robot(name)
    return _models[name]


def random_state(model, rng):
    lo = np.where(np.isfinite(model.q_min), model.q_min, -np.pi)
    hi = np.where(np.isfinite(model.q_max), model.q_max, np.pi)
    q = rng.uniform(lo, hi)
    qd = rng.normal(0.0, 0.5, model.n) * np.asarray(model.qd_max)
    return q, qd


def obstacles_near(model, q, rng):
    """One obstacle of every kind, each near a random point of a random link capsule (from
    2 cm inside its surface to 15 cm outside)."""
    seg = model.capsule_segments(q)
    radii = [c.radius for c in model.capsules]

    def near_point(extra):
        i = int(rng.integers(len(radii)))
        s = rng.uniform()
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        gap = rng.uniform(-0.02, 0.15)
        return seg[i, 0] + s * (seg[i, 1] - seg[i, 0]) + direction * (radii[i] + gap + extra)

    size = rng.uniform(0.05, 0.3, 3)
    box = BoxObstacle(near_point(0.5 * size.min()), size, rotation=rng.uniform(-np.pi, np.pi, 3))
    hull = ConvexObstacle(near_point(0.05) + rng.normal(size=(9, 3)) * 0.05)
    point = PointObstacle(near_point(0.0))
    return (box, hull, point)


def pair(model, obstacles, formulation, geometry="capsules", **kwargs):
    args = (model, obstacles, CLEAR, TS, DT)
    kw = dict(formulation=formulation, geometry=geometry, **kwargs)
    return SafetyConstraints(*args, **kw), NativeSafetyConstraints(*args, **kw)


def assert_rows_agree(py, nat):
    assert nat.ok == py.ok
    assert nat.count == py.count
    for name in ("link", "obstacle", "vertex", "end"):
        np.testing.assert_array_equal(getattr(nat, name), getattr(py, name), err_msg=name)
    for name in ("A", "b", "room", "depth"):
        np.testing.assert_allclose(getattr(nat, name), getattr(py, name), atol=TOL, rtol=0, err_msg=name)
    np.testing.assert_allclose(nat.distance, py.distance, atol=DIST_TOL, rtol=0)
    if math.isnan(py.min_distance):
        assert math.isnan(nat.min_distance)
    else:
        assert nat.min_distance == pytest.approx(py.min_distance, abs=DIST_TOL, rel=0)
    np.testing.assert_array_equal(nat.distances.computed, py.distances.computed)
    np.testing.assert_allclose(nat.pair_distance, py.pair_distance, atol=DIST_TOL, rtol=0)


@pytest.mark.parametrize("formulation", ["damper", "vertex"])
@pytest.mark.parametrize("name", ROBOTS)
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), with_kinematics=st.booleans())
def test_rows_match_the_python_rows(name, formulation, seed, with_kinematics):
    """A short random walk of (q, qd) near random obstacles: every cycle the same rows. The
    Python side reads the controller's kinematics object or computes its own (both are the
    specification); the native side always computes its kinematics itself."""
    model = robot(name)
    rng = np.random.default_rng(seed)
    q, qd = random_state(model, rng)
    py, nat = pair(model, obstacles_near(model, q, rng), formulation)
    kin = ReferenceKinematics(model) if with_kinematics else None
    for _ in range(6):
        if kin is not None:
            kin.update(q, qd)
        p = py.update(q, qd, kin)
        assert_rows_agree(p, nat.update(q, qd, kin))
        if formulation == "damper":  # the witnesses of the rows too
            sel = p.distances.computed & (p.distances.distance <= py.activation_distance)
            np.testing.assert_allclose(nat.distances.link_point[sel], p.distances.link_point[sel], atol=1e-10)
            np.testing.assert_allclose(nat.distances.normal[sel], p.distances.normal[sel], atol=1e-8)
            np.testing.assert_allclose(nat.distances.s[sel], p.distances.s[sel], atol=1e-8)
        q = np.clip(q + DT * qd, model.q_min, model.q_max)
        qd = qd + DT * rng.normal(0.0, 2.0, model.n)


@pytest.mark.parametrize("name", ROBOTS)
# derandomized: on convex links a face parallel to another has no unique witness point, so a rare
# random walk moves a row by ~3e-9 (docs/decisions.md "Native core"); the fixed examples are generic
@settings(max_examples=15, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1))
def test_convex_link_geometry_rows_match(name, seed):
    """The links' convex bodies (damper rows at the witnesses and the near vertices of pairs
    about to bind): the same rows as the Python rows."""
    model = robot(name)
    rng = np.random.default_rng(seed)
    q, qd = random_state(model, rng)
    py, nat = pair(model, obstacles_near(model, q, rng), "damper", geometry="convex")
    for _ in range(4):
        assert_rows_agree(py.update(q, qd), nat.update(q, qd))
        q = np.clip(q + DT * qd, model.q_min, model.q_max)


@pytest.mark.parametrize("formulation", ["damper", "vertex"])
def test_rows_are_built_and_labelled(formulation):
    """Not a vacuous comparison: a Panda pose with rows of every obstacle kind."""
    model = robot("panda")
    q = model.home.copy()
    seg = model.capsule_segments(q)
    mid = 0.5 * (seg[3, 0] + seg[3, 1])
    obstacles = (BoxObstacle(mid + [0.12, 0.0, 0.0], [0.1, 0.1, 0.1]),
                 ConvexObstacle(mid + [-0.14, 0.0, 0.0] + np.random.default_rng(0).normal(size=(8, 3)) * 0.02),
                 PointObstacle(mid + [0.0, 0.12, 0.0]))
    py, nat = pair(model, obstacles, formulation)
    qd = 0.3 * np.ones(model.n)
    p = py.update(q, qd)
    r = nat.update(q, qd)
    assert set(p.obstacle.tolist()) == {0, 1, 2}
    assert r.count == p.count > 0
    assert_rows_agree(p, r)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, 1e200])
@pytest.mark.parametrize("where", ["q", "qd"])
def test_non_finite_input_gives_no_rows(bad, where):
    model = robot("ur5")
    rng = np.random.default_rng(3)
    q, qd = random_state(model, rng)
    py, nat = pair(model, obstacles_near(model, q, rng), "damper")
    assert_rows_agree(py.update(q, qd), nat.update(q, qd))
    (q if where == "q" else qd)[2] = bad
    p, r = py.update(q, qd), nat.update(q, qd)
    assert not p.ok and not r.ok and r.count == 0 and math.isnan(r.min_distance)
    assert_rows_agree(p, r)
    (q if where == "q" else qd)[2] = 0.1  # and back
    assert_rows_agree(py.update(q, qd), nat.update(q, qd))
    assert nat.rows.ok


def test_no_obstacles_and_far_obstacles():
    model = robot("panda")
    q, qd = model.home.copy(), np.zeros(model.n)
    for obstacles in ((), (PointObstacle([5.0, 5.0, 5.0]),)):
        py, nat = pair(model, obstacles, "damper")
        p, r = py.update(q, qd), nat.update(q, qd)
        assert r.count == 0 and r.min_distance == math.inf and r.ok
        assert_rows_agree(p, r)


def test_same_errors_as_the_python_rows():
    model = robot("panda")
    from leadthrough.errors import ConfigError
    for kwargs, field in ((dict(formulation="normal"), "formulation"), (dict(activation_distance=0.01), "activation_distance"),
                          (dict(geometry="convex", formulation="vertex"), "formulation")):
        with pytest.raises(ConfigError) as py_err:
            SafetyConstraints(model, (), CLEAR, TS, DT, **kwargs)
        with pytest.raises(ConfigError) as nat_err:
            NativeSafetyConstraints(model, (), CLEAR, TS, DT, **kwargs)
        assert str(nat_err.value) == str(py_err.value)
        assert py_err.value.field == field


@pytest.mark.parametrize("formulation", ["damper", "vertex"])
def test_motion_stage_with_native_rows_follows_the_python_stage(formulation):
    """MotionStage(backend="native") uses the native rows; pushing the Panda's TCP towards a box
    for 1.6 s (from 16 cm to the clearance, where the rows stop it), its references stay within
    1e-9 of the Python stage's."""
    from leadthrough.guidance import TranslationAdmittance
    from leadthrough.motion import MotionConfig, MotionStage, SafetyConfig, TaskTarget
    from leadthrough.motion.task import AxisTask

    model = robot("panda")
    q0 = model.home.copy()
    tcp = model.capsule_segments(q0)[-1, 1]
    box = BoxObstacle(tcp + [0.3, 0.0, 0.0], [0.1, 0.3, 0.3])
    config = MotionConfig(v_max=0.25, task_acceleration=2.5, joint_margin=0.01)
    safety = SafetyConfig(clearance=CLEAR, obstacle_rows=formulation, link_geometry="capsules")
    loops = []
    for backend in ("python", "native"):
        stage = MotionStage(model, DT, config, safety, (box,), velocity_limits=model.qd_max, backend=backend)
        stage.reset(q0)
        task, target, adm = AxisTask(), TaskTarget(), TranslationAdmittance(dt=DT)
        task.start(stage.kin.position, stage.kin.rotation, 0, False)
        adm.start(stage.kin.position, 0)
        loops.append((stage, task, target, adm))
    assert type(loops[1][0].safety) is NativeSafetyConstraints and type(loops[0][0].safety) is SafetyConstraints
    distances = []
    for _ in range(400):
        for stage, task, target, adm in loops:
            f = adm.filter
            sigma, sigma_dot = f.sigma, f.sigma_dot
            adm.update(20.0)
            task.fill(stage.kin, target, sigma, sigma_dot, f.sigma, f.sigma_dot)
            result = stage.step(target)
            adm.overwrite_from_position(stage.kin.position, stage.kin.twist[:3])
        (py, *_), (nat, *_) = loops
        np.testing.assert_allclose(nat.references.q, py.references.q, atol=TOL, rtol=0)
        np.testing.assert_allclose(nat.references.qd, py.references.qd, atol=TOL, rtol=0)
        assert nat.result.status == py.result.status
        assert nat.result.min_distance == pytest.approx(py.result.min_distance, abs=1e-10)
        distances.append(py.result.min_distance)
    assert distances[0] > 0.15 and CLEAR <= distances[-1] < CLEAR + 0.01  # approached, held off


# -- allocations ----------------------------------------------------------------------------------
@pytest.mark.parametrize("formulation", ["damper", "vertex"])
def test_native_update_allocates_nothing(formulation):
    """The module's own code (Eigen, Pinocchio, coal's inline headers) allocates nothing in
    hundreds of updates with rows (the counter sees the test hook's allocations)."""
    model = robot("panda")
    rng = np.random.default_rng(5)
    q, qd = random_state(model, rng)
    _, nat = pair(model, obstacles_near(model, q, rng), formulation)
    native.reset_allocations_counted()
    native._allocate_while_counting(2)
    assert native.allocations_counted() >= 4
    native.reset_allocations_counted()
    rows = 0
    for _ in range(300):
        rows += nat.update(q, qd).count
        q = q + DT * qd
    assert rows > 0
    assert native.allocations_counted() == 0


COAL_TRACE = textwrap.dedent("""
    import sys
    import numpy as np
    sys.path.insert(0, {tests!r})
    import leadthrough._native as native
    from test_native_safety_rows import DT, robot, random_state, obstacles_near, pair
    model = robot("panda")
    rng = np.random.default_rng(5)
    q, qd = random_state(model, rng)
    _, nat = pair(model, obstacles_near(model, q, rng), {formulation!r})
    Q = np.array([q + DT * k * qd for k in range(200)])
    QD = np.tile(qd, (200, 1))
    nat.update(q, qd)
    rows = native._trace_rows_updates(nat._core, Q, QD, {extra})
    queries = 0  # coal distance queries of the traced updates (the same again, untraced)
    for x, v in zip(Q, QD):
        nat.update(x, v)
        queries += nat._core.pair_count
    print(rows, queries)
""")
def traced_allocations(tmp_path, formulation, extra):
    """(rows built, coal distance queries, [(address, size)] of the malloc calls, the
    addresses freed) of 200 native updates traced by glibc's mtrace in a subprocess."""
    script = COAL_TRACE.format(tests=os.path.dirname(__file__), formulation=formulation, extra=extra)
    stdout, allocated, freed = mtrace_run(script, tmp_path / f"malloc-{formulation}-{extra}.trace")
    rows, queries = map(int, stdout.split()[-2:])
    return rows, queries, allocated, freed


@pytest.mark.skipif(not os.path.exists(MALLOC_DEBUG), reason="glibc's malloc debug library (mtrace) is not installed")
@pytest.mark.parametrize("formulation", ["damper", "vertex"])
def test_coal_allocations_in_the_distance_queries(tmp_path, formulation):
    """coal is a shared library, outside the module's allocation counter: glibc's mtrace logs
    every malloc of every library during 200 native updates. The module's code makes none
    (test above); coal 3.0.3 makes about two per distance query and frees them at once: its
    release-build COAL_ASSERT constructs the exception it would throw (an std::string of
    52-112 bytes) in GJK::reset, GJKExtractWitnessPointsAndNormal and runGJKAndEPA
    (docs/decisions.md, "coal in the core"). Measured here, so that a change shows. The
    positive control: 3 allocations after the updates are logged too. Besides, the first EPA
    run of a pair (its first penetration) sizes EPA's buffers (two allocations, ~23 kB)."""
    rows, queries, allocated, freed = traced_allocations(tmp_path, formulation, 0)
    assert rows > 0 and queries > 0
    messages = [a for a, size in allocated if size < 256]      # coal's assertion messages
    buffers = [size for _, size in allocated if size >= 256]   # EPA's storage, on a pair's first penetration
    assert 0 < len(messages) <= 3 * queries
    assert set(messages) <= set(freed)                         # each freed again at once
    assert len(buffers) <= 2 * 8 * 3                           # at most once per pair (8 capsules, 3 obstacles)
    _, _, with_control, _ = traced_allocations(tmp_path, formulation, 3)
    assert len(with_control) == len(allocated) + 3
