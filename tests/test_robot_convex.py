"""Convex link geometry (robot/convex.py): hulls coal can take, whatever the mesh."""

from __future__ import annotations

import coal
import numpy as np
import pytest
from scipy.spatial import ConvexHull

from leadthrough.robot.convex import COAL_MAX_NEIGHBORS, convex_hull_shape, max_vertex_degree

RIM = 600          # points on each rim of the prism below
RADIUS = 0.1       # [m]
HALF_HEIGHT = 0.05  # [m]


def _wheel() -> np.ndarray:
    """A 600-sided prism, like a wheel's mesh: its flat faces have all their points on the rim."""
    angle = np.linspace(0.0, 2.0 * np.pi, RIM, endpoint=False)
    ring = np.column_stack([RADIUS * np.cos(angle), RADIUS * np.sin(angle)])
    return np.vstack([np.column_stack([ring, np.full(RIM, z)]) for z in (-HALF_HEIGHT, HALF_HEIGHT)])


def _distance(shape, point: np.ndarray) -> float:
    probe = coal.Sphere(1e-12)
    request = coal.DistanceRequest()
    request.gjk_tolerance = 1e-9  # the controller's (motion/distances.py)
    return coal.distance(shape, coal.Transform3s(), probe, coal.Transform3s(np.eye(3), point),
                         request, coal.DistanceResult())


def test_max_vertex_degree_counts_each_vertex_edges():
    tetrahedron = ConvexHull(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float))
    assert max_vertex_degree(tetrahedron.simplices) == 3
    assert max_vertex_degree(np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 1]])) == 4


def test_a_flat_face_with_many_rim_points_gives_a_hull_coal_takes_and_the_same_distances():
    points = _wheel()
    assert max_vertex_degree(ConvexHull(points).simplices) > COAL_MAX_NEIGHBORS  # qhull's fan
    shape, centre, radius, extreme, keep = convex_hull_shape(points, "wheel")
    np.testing.assert_allclose(centre, 0.0, atol=1e-15)
    assert radius == pytest.approx(np.hypot(RADIUS, HALF_HEIGHT), abs=1e-12)
    assert len(extreme) >= 2 * RIM  # every rim point is on the hull
    rng = np.random.default_rng(4)
    for _ in range(50):  # above and below the flat faces: the distance to their plane
        r, a, gap = RADIUS * 0.9 * np.sqrt(rng.uniform()), rng.uniform(0, 2 * np.pi), rng.uniform(0.001, 0.2)
        side = rng.choice([-1.0, 1.0])
        point = np.array([r * np.cos(a), r * np.sin(a), side * (HALF_HEIGHT + gap)])
        assert _distance(shape, point) == pytest.approx(gap, abs=1e-9)
    for k in rng.integers(0, RIM, 50):  # straight out of a rim point
        a, gap = 2 * np.pi * k / RIM, rng.uniform(0.001, 0.2)
        point = np.array([(RADIUS + gap) * np.cos(a), (RADIUS + gap) * np.sin(a), rng.uniform(-0.04, 0.04)])
        assert _distance(shape, point) == pytest.approx(gap, abs=1e-9)
    del keep
