"""The convex bodies' second pre-filter bound (distances.py: DistanceQuery._box_separation,
distances.cpp: box_separation): a lower bound on every body-obstacle distance, so no pair within
the activation distance is skipped, while it does skip pairs the bounding sphere lets through;
the native query skips exactly the same pairs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from leadthrough.motion import BoxObstacle, DistanceQuery
from leadthrough.motion.native_rows import NativeSafetyConstraints
from leadthrough.motion.safety_rows import SafetyConstraints

# the boxes of bench/cycle.py (beside the forearm, beside the hand, a table), one rotated
BOXES = (((0.25, -0.26, 0.62), (0.20, 0.10, 0.30)), ((0.50, 0.30, 0.45), (0.15, 0.10, 0.30)),
         ((0.50, 0.00, 0.14), (0.40, 0.50, 0.08)))


def _obstacles():
    out = [BoxObstacle(c, s) for c, s in BOXES]
    rot = np.array([[math.cos(0.6), -math.sin(0.6), 0.0], [math.sin(0.6), math.cos(0.6), 0.0], [0.0, 0.0, 1.0]])
    out.append(BoxObstacle((-0.35, 0.25, 0.40), (0.30, 0.05, 0.40), rotation=rot))
    return out


def _configurations(model, count, seed=0):
    rng = np.random.default_rng(seed)
    lo, hi = np.asarray(model.q_min, dtype=float), np.asarray(model.q_max, dtype=float)
    home = np.asarray(model.home, dtype=float)
    return [np.clip(home + rng.normal(0.0, 0.5, model.n), lo, hi) for _ in range(count)]


def test_box_separation_bounds_every_distance_and_skips_only_far_pairs(panda):
    act = 0.25
    obstacles = _obstacles()
    filtered = DistanceQuery(panda, obstacles, activation_distance=act, geometry="convex")
    every = DistanceQuery(panda, obstacles, geometry="convex")  # act = inf: no pre-filter
    skipped_by_box = 0
    for q in _configurations(panda, 60):
        full = every.compute_at(q)
        d = full.distance.copy()
        out = filtered.compute_at(q)
        sep = filtered._box_separation(filtered._centers).copy()  # at this q's placements
        assert np.all(sep <= d + 1e-12), float(np.max(sep - d))  # a lower bound, penetration too
        # separated boxes: at most dist(c_body, box_obstacle) - min(half extents), the reason
        # the bound is evaluated only above (activation + min half extent)^2
        apart = sep > 0.0
        reach = np.sqrt(out._sq) - filtered._half_extents.min(axis=1)[:, None]
        assert np.all(sep[apart] <= reach[apart] + 1e-12)
        within = d <= act
        assert np.all(out.computed[within])  # every pair within the activation distance
        # the same pairs from coal (warm-started from other histories: within its tolerance)
        np.testing.assert_allclose(out.distance[within], d[within], rtol=0.0, atol=1e-9)
        sphere = np.sqrt(out._sq) - out._link_bound[:, None] <= act
        skipped_by_box += int((sphere & ~out.computed).sum())
        assert not np.any(out.computed & ~sphere)  # the box bound only removes pairs
    assert skipped_by_box > 0  # it is not vacuous


def test_native_query_skips_the_same_pairs(panda):
    obstacles = _obstacles()
    py = SafetyConstraints(panda, obstacles, 0.05, 0.2, 0.004, geometry="convex")
    nat = NativeSafetyConstraints(panda, obstacles, 0.05, 0.2, 0.004, geometry="convex")
    qd = np.zeros(panda.n)
    for q in _configurations(panda, 40, seed=1):
        py.update(q, qd)
        nat.update(q, qd)
        np.testing.assert_array_equal(np.asarray(nat.distances.computed, dtype=bool), py.query.out.computed)
        np.testing.assert_allclose(nat.distances.distance, py.query.out.distance, rtol=0.0, atol=1e-12)


@pytest.mark.parametrize("geometry", ["capsules"])
def test_capsules_keep_the_sphere_filter_alone(panda, geometry):
    query = DistanceQuery(panda, _obstacles(), activation_distance=0.25, geometry=geometry)
    assert query._half_extents is None
    for q in _configurations(panda, 10, seed=2):
        out = query.compute_at(q)
        np.testing.assert_array_equal(out.computed, np.sqrt(out._sq) - out._link_bound[:, None] <= 0.25)
