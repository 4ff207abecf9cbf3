"""The obstacle rows of the native core: :class:`NativeSafetyConstraints` has the interface of
:class:`~leadthrough.motion.safety_rows.SafetyConstraints` (which stays the specification;
``tests/test_native_safety_rows.py`` holds them together) and builds the rows (19) -> (26f)
in C++ (``src/native/safety_rows.cpp``, ``src/native/distances.cpp``) with coal's C++ API and
Pinocchio's kinematics at (q, qd) computed natively on a :class:`NativeRobot`.

The arguments are validated, and the derived settings (margin, activation distance, row
budget, the capsules' placements) taken, by building the Python SafetyConstraints once at
set-up; the link and obstacle shapes are rebuilt in C++ from its coal shapes' numbers. The
arrays of :attr:`rows` are views of the C++ buffers, updated in place.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from ..robot.native import NativeRobot, load_native
from .obstacles import Obstacle
from .safety_rows import DEFAULT_FORMULATION, SafetyConstraints, SafetyRows, rows_of

__all__ = ["NativePairDistances", "NativeSafetyConstraints", "coal_shape_numbers"]

_NO_POINTS = np.zeros((0, 3))
_NO_TRIANGLES = np.zeros((0, 3), dtype=np.int64)


def coal_shape_numbers(shape) -> tuple[str, np.ndarray, np.ndarray, np.ndarray]:
    """(kind, sizes [m], points [m] (p, 3), triangles (t, 3)) that rebuild a coal shape in C++:
    box (full edges), sphere (radius), capsule / cylinder / cone (radius, length), convex
    (vertices and outward triangles)."""
    import coal

    if isinstance(shape, coal.Box):
        return "box", 2.0 * np.array(shape.halfSide, dtype=float), _NO_POINTS, _NO_TRIANGLES
    if isinstance(shape, coal.Sphere):
        return "sphere", np.array([shape.radius], dtype=float), _NO_POINTS, _NO_TRIANGLES
    for kind, cls in (("capsule", coal.Capsule), ("cylinder", coal.Cylinder), ("cone", coal.Cone)):
        if isinstance(shape, cls):
            return kind, np.array([shape.radius, 2.0 * shape.halfLength], dtype=float), _NO_POINTS, _NO_TRIANGLES
    if isinstance(shape, coal.Convex):
        points = np.ascontiguousarray(np.asarray(shape.points(), dtype=float).reshape(-1, 3))
        triangles = np.array([[int(t[0]), int(t[1]), int(t[2])] for t in
                              (shape.polygons(i) for i in range(shape.num_polygons))], dtype=np.int64)
        return "convex", np.zeros(0), points, triangles.reshape(-1, 3)
    raise TypeError(f"no native form of coal shape {type(shape).__name__}")


class NativePairDistances:
    """The per-pair results of the native query (views, (k, m) and (k, m, 3)), as
    :class:`~leadthrough.motion.distances.PairDistances`."""

    def __init__(self, core):
        self._core = core
        self.distance = core.view("pair_distance")
        self.link_point = core.view("link_point")
        self.normal = core.view("normal")
        self.s = core.view("s")
        self.computed = core.view("computed")

    @property
    def count(self) -> int:
        return self._core.pair_count

    @property
    def min_distance(self) -> float:
        """[m] the smallest computed distance (+inf if no pair was computed)."""
        return float(self.distance.min()) if self.distance.size else math.inf


class NativeSafetyConstraints:
    """Same arguments, attributes and :meth:`update` as SafetyConstraints (``robot``: a
    :class:`NativeRobot` with the capsules' end frames, built when not given)."""

    def __init__(self, model, obstacles: Sequence[Obstacle], clearance: float,
                 braking_time: float, dt: float, formulation: str = DEFAULT_FORMULATION,
                 activation_distance: float | None = None, margin: float | None = None,
                 geometry: str = "capsules", robot: NativeRobot | None = None):
        spec = SafetyConstraints(model, obstacles, clearance, braking_time, dt, formulation,
                                 activation_distance, margin, geometry)
        for name in ("clearance", "braking_time", "dt", "formulation", "geometry", "margin",
                     "activation_distance", "obstacles", "model", "n", "k", "m", "max_rows",
                     "support_band"):
            setattr(self, name, getattr(spec, name))
        query = spec.query
        capsules = self.geometry == "capsules"
        frames = tuple(f for pair in model.capsule_frame_ids for f in pair) if capsules else ()
        if robot is None or not all(f in robot.frame_ids for f in frames):
            robot = NativeRobot(model, frames=frames)
        self.robot = robot
        self._core = core = load_native().SafetyConstraints(
            robot.core, self.formulation == "damper", capsules, spec.clearance, spec.braking_time, spec.dt,
            spec.margin, spec.activation_distance, _gjk_tolerance(query), spec.support_band,
            spec._support_below)
        objects = query.geometry_model.geometryObjects
        for i in range(query.k):
            obj = objects[i]
            kind, sizes, points, triangles = coal_shape_numbers(obj.geometry)
            if capsules:
                fa, fb = model.capsule_frame_ids[i]
                ends = (robot.frame_ids[fa], robot.frame_ids[fb])
                vertices = _NO_POINTS
            else:
                ends = (-1, -1)
                body_vertices = query.bodies[i].vertices
                vertices = _NO_POINTS if body_vertices is None else np.ascontiguousarray(body_vertices, dtype=float)
            core.add_body(kind, sizes, points, triangles, int(obj.parentJoint), obj.placement.homogeneous,
                          float(query.radius[i]), float(query.length[i]), float(query._link_bound[i]),
                          vertices, *ends)
        for obstacle in self.obstacles:
            kind, sizes, points, triangles = coal_shape_numbers(obstacle.geometry)
            tf = obstacle.transform
            transform = np.eye(4)
            transform[:3, :3] = np.array(tf.getRotation())
            transform[:3, 3] = np.array(tf.getTranslation())
            center, rotation, half = obstacle.bounding_box
            core.add_obstacle(kind, sizes, points, triangles, transform, np.array(center), np.array(rotation),
                              np.array(half), np.array(obstacle.center),
                              np.ascontiguousarray(obstacle.vertices, dtype=float))
        core.finish(self.max_rows)
        self._A = core.view("A")
        self._b = core.view("b")
        self._link = core.view("link")
        self._obstacle = core.view("obstacle")
        self._vertex = core.view("vertex")
        self._end = core.view("end")
        self._distance = core.view("distance")
        self._room = core.view("room")
        self._depth = core.view("depth")
        self.distances = NativePairDistances(core)
        self._rows = SafetyRows(self.formulation, 0, self._A[:0], self._b[:0], self._link[:0],
                               self._obstacle[:0], self._vertex[:0], self._end[:0],
                               self._distance[:0], self.distances.distance, math.inf, True,
                               self.distances, self._room[:0], self._depth[:0])

    def update(self, q: np.ndarray, qd: np.ndarray, kinematics=None) -> SafetyRows:
        """Rows ``A u <= b`` for ``q`` [rad] and ``qd_k`` [rad/s]. ``kinematics`` is accepted
        for the interface and not read: the core computes its kinematics at (q, qd) itself."""
        self._core.update(np.ascontiguousarray(q, dtype=float), np.ascontiguousarray(qd, dtype=float))
        return self.rows

    @property
    def rows(self) -> SafetyRows:
        """The rows of the last update (made here, or inside the one-call stage)."""
        core = self._core
        rows = self._rows
        rows.ok = core.ok
        rows.min_distance = core.min_distance
        return rows_of(self, core.count, rows)


def _gjk_tolerance(query) -> float:
    return float(query.geometry_data.distanceRequests[0].gjk_tolerance) if query.k * query.m else 1e-9
