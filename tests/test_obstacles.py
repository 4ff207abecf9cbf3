"""Obstacles and coal distances against independent references (paper Sec. 3.4)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import minimize_scalar
from scipy.spatial import ConvexHull

from leadthrough.errors import ConfigError
from leadthrough.motion import BoxObstacle, ConvexObstacle, DistanceQuery, PointObstacle, capsule_rotations
from leadthrough.scenario.obstacle_tables import obstacle_from_table, obstacles_from_tables
from leadthrough.robot import RobotModel
from leadthrough.io.robot_files import load_robot


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


# -- independent references (tests only) ----------------------------------------------------
def point_box_distance(p, box: BoxObstacle) -> float:
    """Euclidean distance from p to a (rotated) box, >= 0; analytic (clamp in the box frame)."""
    local = (np.asarray(p) - box.center) @ box.rotation
    half = 0.5 * box.size
    return float(np.linalg.norm(local - np.clip(local, -half, half)))


def point_box_signed(p, box: BoxObstacle) -> float:
    local = (np.asarray(p) - box.center) @ box.rotation
    q = np.abs(local) - 0.5 * box.size
    outside = np.linalg.norm(np.maximum(q, 0.0))
    return float(outside + min(q.max(), 0.0))


def point_segment_distance(p, a, b) -> float:
    e = b - a
    ee = float(e @ e)
    s = 0.0 if ee == 0 else float(np.clip((p - a) @ e / ee, 0.0, 1.0))
    return float(np.linalg.norm(p - (a + s * e)))


def segment_box_reference(a, b, box: BoxObstacle) -> float:
    """min over s of the point-box distance: dense sampling, then a bounded 1-D refinement
    (the function is convex in s)."""
    s = np.linspace(0.0, 1.0, 2001)
    values = [point_box_distance(a + t * (b - a), box) for t in s]
    k = int(np.argmin(values))
    lo, hi = s[max(k - 1, 0)], s[min(k + 1, len(s) - 1)]
    res = minimize_scalar(lambda t: point_box_distance(a + t * (b - a), box), bounds=(lo, hi),
                          method="bounded", options={"xatol": 1e-13})
    return min(float(res.fun), min(values))


def place_capsules(model, rng, center_box, spread=0.4):
    """Segments of the model's capsules (right lengths) at random poses around a point."""
    segs = np.zeros((len(model.capsules), 2, 3))
    for i, c in enumerate(model.capsules):
        mid = center_box + rng.uniform(-spread, spread, 3)
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        segs[i, 0] = mid - 0.5 * c.length * u
        segs[i, 1] = mid + 0.5 * c.length * u
    return segs


# -- obstacles ------------------------------------------------------------------------------
def test_box_vertices_and_bounds():
    box = BoxObstacle([0.4, 0.1, 0.3], [0.2, 0.4, 0.6], rotation=[0.3, -0.2, 1.1])
    assert box.vertices.shape == (8, 3)
    local = (box.vertices - box.center) @ box.rotation
    np.testing.assert_allclose(np.abs(local), np.tile([0.1, 0.2, 0.3], (8, 1)), atol=1e-12)
    np.testing.assert_allclose(box.rotation, pin.rpy.rpyToMatrix(0.3, -0.2, 1.1), atol=1e-12)
    c, R, half = box.bounding_box
    assert np.all(np.abs((box.vertices - c) @ R) <= half + 1e-12)  # the pre-filter's box holds the set
    assert not box.vertices.flags.writeable


def test_rotation_matrix_and_rpy_agree():
    rpy = [0.1, 0.7, -0.4]
    a = BoxObstacle([0, 0, 0], [1, 2, 3], rotation=rpy)
    b = BoxObstacle([0, 0, 0], [1, 2, 3], rotation=pin.rpy.rpyToMatrix(*rpy).tolist())
    np.testing.assert_allclose(a.vertices, b.vertices, atol=1e-12)


def test_hull_keeps_only_extreme_points():
    rng = np.random.default_rng(3)
    cube = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=float)
    interior = rng.uniform(0.1, 0.9, (20, 3))
    face_mid = np.array([[0.5, 0.5, 0.0], [0.5, 0.0, 0.5], [1.0, 0.5, 0.5]])
    hull = ConvexObstacle(np.vstack([interior, cube, face_mid]))
    assert len(hull.vertices) == 8
    assert {tuple(v) for v in hull.vertices} == {tuple(v) for v in cube}
    assert hull.geometry.num_points == 8


def test_point_obstacle():
    p = PointObstacle([0.6, 0.0, 0.4])
    np.testing.assert_array_equal(p.vertices, [[0.6, 0.0, 0.4]])
    c, _, half = p.bounding_box
    np.testing.assert_allclose(c, [0.6, 0.0, 0.4], atol=1e-12)
    np.testing.assert_allclose(half, 0.0, atol=1e-12)


@pytest.mark.parametrize("data, message", [
    ([{"point": [0, 0, 1]}, {"point": [0, 0, 2]},
      {"box": {"center": [0.4, 0.0, 0.3], "size": [0.1, -0.1, 0.6]}}],
     "obstacles[2].box.size = [0.1, -0.1, 0.6]: every entry must be > 0"),
    ([{"box": {"center": [0.4, 0.0], "size": [0.1, 0.1, 0.6]}}],
     "obstacles[0].box.center = [0.4, 0.0]: must have 3 entries, has 2"),
    ([{"box": {"size": [0.1, 0.1, 0.6]}}], "obstacles[0].box.center = None: is required"),
    ([{"box": {"center": [0, 0, 0], "size": [1, 1, 1], "colour": "red"}}],
     "obstacles[0].box.colour = 'red': unknown key; allowed: center, size, rotation"),
    ([{"point": [0, 0, 1]}, {"sphere": [0, 0, 1]}],
     "obstacles[1].sphere = [0, 0, 1]: unknown key; allowed: box, vertices, point"),
    ([{"point": [0, 0]}], "obstacles[0].point = [0, 0]: must have 3 entries, has 2"),
    ([{"point": [0, 0, float("nan")]}], "obstacles[0].point = [0, 0, nan]: must be finite"),
    ([{"box": {"center": [0, 0, 0], "size": [1, 1, 1], "rotation": [[1, 0, 0], [0, 1, 0], [0, 0, 2]]}}],
     "obstacles[0].box.rotation = [[1, 0, 0], [0, 1, 0], [0, 0, 2]]: must be a rotation matrix "
     "(orthonormal, det = +1)"),
    ([{"box": {"center": [0, 0, 0], "size": [1, 1, 1], "rotation": [0.1, 0.2]}}],
     "obstacles[0].box.rotation = [0.1, 0.2]: must be roll-pitch-yaw [rad] (3 numbers) or a 3x3 "
     "rotation matrix"),
    ([{"vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0]]}],
     "obstacles[0].vertices = [[0, 0, 0], [1, 0, 0], [0, 1, 0]]: must have at least 4 points (has 3) "
     "that are not all in one plane"),
])
def test_validation_messages_name_the_key(data, message):
    with pytest.raises(ConfigError) as info:
        obstacles_from_tables(data)
    assert str(info.value) == message


def test_flat_hull_rejected():
    with pytest.raises(ConfigError, match=r"^obstacles\[1\]\.vertices = .*all in one plane"):
        obstacles_from_tables([{"point": [0, 0, 0]},
                             {"vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [0.5, 0.5, 0]]}])


def test_exactly_one_kind():
    with pytest.raises(ConfigError, match=r"^obstacles\[0\] = .*exactly one of the keys"):
        obstacles_from_tables([{"point": [0, 0, 0], "vertices": [[0, 0, 0]] * 4}])
    with pytest.raises(ConfigError, match=r"^obstacles\[0\] = \{\}: must have exactly one"):
        obstacles_from_tables([{}])


def test_from_dict_round_trip():
    tables = [{"box": {"center": [0.45, 0.25, 0.3], "size": [0.1, 0.1, 0.6]}},
              {"vertices": [[0.3, -0.3, 0.0], [0.4, -0.3, 0.0], [0.35, -0.2, 0.0], [0.35, -0.25, 0.2]]},
              {"point": [0.6, 0.0, 0.4]},
              {"box": {"center": [0, 0, 1], "size": [1, 2, 3], "rotation": [0.0, 0.0, 0.5]}}]
    obstacles = obstacles_from_tables(tables)
    assert [o.kind for o in obstacles] == ["box", "hull", "point", "box"]
    again = [obstacle_from_table(o.to_dict()) for o in obstacles]
    for a, b in zip(obstacles, again):
        np.testing.assert_allclose(np.sort(a.vertices, axis=0), np.sort(b.vertices, axis=0), atol=1e-12)


# -- distances ------------------------------------------------------------------------------
def test_capsule_rotations_orthonormal_z_along_segment():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(50, 3))
    b = a + rng.normal(size=(50, 3))
    b[0] = a[0]  # zero length
    b[1] = a[1] + [0, 0, -1e-3]  # pointing straight down
    rot = capsule_rotations(a, b)
    for i in range(50):
        np.testing.assert_allclose(rot[i].T @ rot[i], np.eye(3), atol=1e-12)
        assert np.linalg.det(rot[i]) == pytest.approx(1.0)
        if i:
            u = (b[i] - a[i]) / np.linalg.norm(b[i] - a[i])
            np.testing.assert_allclose(rot[i][:, 2], u, atol=1e-12)


def test_segment_box_distance_matches_reference(panda):
    rng = np.random.default_rng(11)
    boxes = [BoxObstacle([0.5, 0.0, 0.4], [0.2, 0.3, 0.4]),
             BoxObstacle([0.2, 0.3, 0.6], [0.1, 0.5, 0.2], rotation=[0.4, -0.3, 0.9])]
    query = DistanceQuery(panda, boxes)
    checked = 0
    for _ in range(6):
        segs = place_capsules(panda, rng, np.array([0.4, 0.1, 0.5]), spread=0.6)
        out = query.compute(segs)
        for i, capsule in enumerate(panda.capsules):
            for j, box in enumerate(boxes):
                a, b = segs[i]
                ref = segment_box_reference(a, b, box) - capsule.radius
                if ref <= 1e-3:
                    continue  # penetration: checked separately
                assert out.distance[i, j] == pytest.approx(ref, abs=1e-6)
                # witness on the capsule surface and on the box surface
                p1 = out.link_point[i, j]
                p2 = out.obstacle_point[i, j]
                assert point_segment_distance(p1, a, b) == pytest.approx(capsule.radius, abs=1e-6)
                assert point_box_signed(p2, box) == pytest.approx(0.0, abs=1e-6)
                assert np.linalg.norm(p2 - p1) == pytest.approx(out.distance[i, j], abs=1e-6)
                n = out.normal[i, j]
                assert np.linalg.norm(n) == pytest.approx(1.0, abs=1e-9)
                np.testing.assert_allclose(p2 - p1, out.distance[i, j] * n, atol=1e-6)
                # s: the witness's segment point
                c = a + out.s[i, j] * (b - a)
                np.testing.assert_allclose(p1 - capsule.radius * n, c, atol=1e-6)
                checked += 1
    assert checked > 40


def test_point_capsule_distance_analytic(panda):
    rng = np.random.default_rng(5)
    points = [PointObstacle(rng.uniform(-0.5, 0.5, 3) + [0.3, 0, 0.5]) for _ in range(4)]
    query = DistanceQuery(panda, points)
    for _ in range(5):
        segs = place_capsules(panda, rng, np.array([0.3, 0.0, 0.5]))
        out = query.compute(segs)
        for i, capsule in enumerate(panda.capsules):
            for j, p in enumerate(points):
                ref = point_segment_distance(p.point, *segs[i]) - capsule.radius
                assert out.distance[i, j] == pytest.approx(ref, abs=1e-9)  # signed, inside too
                if ref > 0:
                    np.testing.assert_allclose(out.obstacle_point[i, j], p.point, atol=1e-9)


def test_hull_of_box_corners_equals_box(panda):
    rng = np.random.default_rng(2)
    box = BoxObstacle([0.45, -0.1, 0.35], [0.25, 0.15, 0.3], rotation=[0.2, 0.5, -0.7])
    hull = ConvexObstacle(box.vertices)
    query = DistanceQuery(panda, [box, hull])
    for _ in range(5):
        out = query.compute(place_capsules(panda, rng, box.center, spread=0.5))
        np.testing.assert_allclose(out.distance[:, 0], out.distance[:, 1], atol=1e-7)


def test_hull_witness_on_hull_surface(panda):
    rng = np.random.default_rng(8)
    pts = rng.normal(size=(12, 3)) * 0.1 + [0.4, 0.2, 0.4]
    hull = ConvexObstacle(pts)
    eq = ConvexHull(hull.vertices).equations  # facets: a.x + b <= 0 inside
    query = DistanceQuery(panda, [hull])
    samples = rng.dirichlet(np.full(len(hull.vertices), 0.2), 4000) @ hull.vertices
    checked = 0
    for _ in range(5):
        segs = place_capsules(panda, rng, np.array([0.4, 0.2, 0.4]), spread=0.5)
        out = query.compute(segs)
        for i, capsule in enumerate(panda.capsules):
            if out.distance[i, 0] <= 1e-3:
                continue
            p2 = out.obstacle_point[i, 0]
            assert np.max(eq[:, :3] @ p2 + eq[:, 3]) == pytest.approx(0.0, abs=1e-6)
            # no sampled hull point is closer to the capsule than the reported distance
            a, b = segs[i]
            closest = min(point_segment_distance(x, a, b) for x in np.vstack([samples, hull.vertices]))
            assert closest - capsule.radius >= out.distance[i, 0] - 1e-9
            checked += 1
    assert checked > 10


def test_penetration_is_signed(panda):
    box = BoxObstacle([0.0, 0.0, 0.0], [0.4, 0.4, 0.4])
    query = DistanceQuery(panda, [box])
    segs = np.zeros((len(panda.capsules), 2, 3))
    for i, c in enumerate(panda.capsules):
        # capsule axis along y, its centre 0.25 above the origin: bottom surface at 0.25 - r
        mid = np.array([0.0, 0.0, 0.25 + 3.0 * i])  # only capsule 0 is near the box
        segs[i, 0] = mid - [0, 0.5 * c.length, 0]
        segs[i, 1] = mid + [0, 0.5 * c.length, 0]
    out = query.compute(segs)
    r0 = panda.capsules[0].radius
    assert out.distance[0, 0] == pytest.approx(0.25 - r0 - 0.2, abs=1e-7)
    assert out.distance[0, 0] < 0
    np.testing.assert_allclose(out.normal[0, 0], [0, 0, -1], atol=1e-7)


def test_prefilter_skips_only_far_pairs(panda):
    rng = np.random.default_rng(4)
    obstacles = [BoxObstacle([0.5, 0.0, 0.4], [0.6, 0.05, 0.8]),  # a wall: sphere bounds are poor
                 ConvexObstacle(rng.normal(size=(10, 3)) * 0.1 + [0.0, 0.5, 0.5]),
                 PointObstacle([0.3, -0.4, 0.2])]
    act = 0.15
    full = DistanceQuery(panda, obstacles)
    filt = DistanceQuery(panda, obstacles, activation_distance=act)
    for _ in range(20):
        q = rng.uniform(panda.q_min, panda.q_max)
        segs = panda.capsule_segments(q)
        ref = full.compute(segs).distance.copy()
        out = filt.compute(segs)
        skipped = ~out.computed
        assert np.all(ref[skipped] > act)                       # never skips a near pair
        assert np.all(out.lower_bound[ref > 0] <= ref[ref > 0] + 1e-12)
        np.testing.assert_allclose(out.distance[~skipped], ref[~skipped], atol=1e-12)
        assert np.all(np.isinf(out.distance[skipped]))
        assert out.count == int(np.sum(out.computed))


def test_kinematics_path_matches_segment_path(panda):
    rng = np.random.default_rng(9)
    obstacles = [BoxObstacle([0.5, 0.2, 0.3], [0.1, 0.1, 0.6]), PointObstacle([0.3, -0.3, 0.5])]
    a = DistanceQuery(panda, obstacles)
    b = DistanceQuery(panda, obstacles)
    data = panda.new_data()
    for _ in range(10):
        q = rng.uniform(panda.q_min, panda.q_max)
        pin.computeJointJacobians(panda.pin_model, data, q)
        ka = a.compute_from_kinematics(data)
        kb = b.compute(panda.capsule_segments(q))
        np.testing.assert_allclose(ka.distance, kb.distance, atol=1e-12)
        np.testing.assert_allclose(ka.s, kb.s, atol=1e-9)
        np.testing.assert_allclose(ka.normal, kb.normal, atol=1e-9)


# -- the links' convex geometry against MuJoCo's (issue 14) --------------------------------------
@pytest.mark.parametrize("robot", ["panda", "ur5"])
def test_convex_distances_equal_mujocos_on_random_poses(robot, request):
    """The controller's convex link geometry is the plant's: on random poses, coal's distance
    from every moving link to each obstacle equals MuJoCo's mj_geomDistance over the robot's
    moving geoms (MuJoCo collides a mesh through its convex hull), to GJK's tolerance. The
    capsules stay a conservative bound."""
    import mujoco

    from leadthrough.sim.plant import Plant

    model = request.getfixturevalue(robot)
    obstacles = [BoxObstacle([0.45, 0.2, 0.4], [0.1, 0.2, 0.3], rotation=[0.2, 0.1, 0.3]),
                 BoxObstacle([0.6, 0.0, -0.05], [0.8, 1.2, 0.1]),
                 ConvexObstacle([[0.3, -0.4, 0.5], [0.4, -0.4, 0.5], [0.35, -0.3, 0.5], [0.35, -0.35, 0.7]]),
                 PointObstacle([0.2, 0.3, 0.6])]
    plant = Plant(model, obstacles=obstacles)
    m, d = plant.mj_model, plant.mj_data
    moving = [int(g) for g in plant._robot_geoms if m.body_weldid[m.geom_bodyid[g]] != 0]
    convex = DistanceQuery(model, obstacles, geometry="convex")
    capsules = DistanceQuery(model, obstacles, geometry="capsules")
    data = model.new_data()
    fromto = np.zeros(6)
    rng = np.random.default_rng(0)
    worst, compared, separated = 0.0, 0, 0
    for _ in range(60):
        q = rng.uniform(model.q_min, model.q_max)
        plant.reset(q)
        mujoco.mj_forward(m, d)
        pin.framesForwardKinematics(model.pin_model, data, model.configuration(q))
        ours = convex.compute_from_kinematics(data).distance.min(axis=0)
        bound = capsules.compute_from_kinematics(data).distance.min(axis=0)
        for j, geom in enumerate(plant._obstacle_geoms):
            theirs = min(mujoco.mj_geomDistance(m, d, g, int(geom), 10.0, fromto) for g in moving)
            theirs += plant._obstacle_offset[j]
            if theirs < 0.0:
                continue  # penetration: MuJoCo's and coal's depths are different measures
            worst = max(worst, abs(ours[j] - theirs))
            compared += 1
            separated += theirs > 0.0
            assert bound[j] <= ours[j] + 1e-9
    assert compared >= 200 and separated >= 200
    assert worst <= 1e-6


def test_obstacles_pickle_to_equal_obstacles():
    """A scenario's obstacles cross to the pendant's loop process (multiprocessing pickles
    them): each comes back with the same vertices, bounding box and distances."""
    import pickle

    from leadthrough.io.robot_files import load_robot

    obstacles = [BoxObstacle([0.5, 0.1, 0.3], [0.2, 0.1, 0.3], rotation=[0.1, 0.2, 0.3]),
                 ConvexObstacle(np.random.default_rng(0).normal(size=(12, 3)) * 0.1 + [0.4, -0.3, 0.5]),
                 PointObstacle([0.3, 0.3, 0.8])]
    again = pickle.loads(pickle.dumps(obstacles))
    panda = load_robot("panda")
    segments = panda.capsule_segments(panda.home)
    for a, b in zip(obstacles, again):
        assert type(a) is type(b) and np.array_equal(a.vertices, b.vertices)
        assert all(np.array_equal(x, y) for x, y in zip(a.bounding_box, b.bounding_box))
    d_a = DistanceQuery(panda, obstacles).compute(segments).distance.copy()
    d_b = DistanceQuery(panda, again).compute(segments).distance
    assert np.array_equal(d_a, d_b) and np.isfinite(d_a).all()
