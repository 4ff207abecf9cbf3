"""Known convex obstacles in the robot's base frame (paper Sec. 3.4, Fig. 5).

Three kinds, all fixed in the base frame and validated at construction:

* :class:`BoxObstacle` — a box given by its centre [m], full edge lengths [m] and an optional
  rotation (a 3x3 matrix or roll-pitch-yaw angles [rad], URDF convention
  ``R = Rz(yaw) Ry(pitch) Rx(roll)``); axis-aligned by default.
* :class:`ConvexObstacle` — the convex hull of a list of points [m]. Only the hull's extreme
  points are kept as :attr:`~Obstacle.vertices`. At least four affinely independent points are
  required: a flat (zero-thickness) set is rejected — give a plate a thickness, e.g. as a thin
  box. (coal's ``Convex.convexHull`` needs qhull, which the coal wheel is built without, so the
  hull is computed with ``scipy.spatial.ConvexHull`` and handed to ``coal.Convex``.)
* :class:`PointObstacle` — a single point [m] (the paper's "point obstacle", Fig. 4); its coal
  geometry is a sphere of radius 0.

Every obstacle exposes ``vertices`` (box: its 8 corners; point: itself; hull: its extreme
points) — the points at which the vertex formulation of the safety constraints is enforced —
a coal collision ``geometry`` with its base-frame ``transform``, and an oriented bounding box
(``bounding_box``) for the cheap distance pre-filter.

Scenario files describe them as ``[[obstacles]]`` tables; the scenario layer parses those
once into these objects (:mod:`leadthrough.scenario.obstacle_tables`); every block takes
only the objects.
"""

from __future__ import annotations

from typing import Any, Mapping

import coal
import numpy as np

from .. import _checks
from ..errors import ConfigError
from ..robot.convex import box_convex, coal_convex

__all__ = ["BoxObstacle", "ConvexObstacle", "Obstacle", "PointObstacle", "check_obstacles"]

_ROTATION_TOL = 1e-6
_FLAT_TOL = 1e-9  # relative: smallest / largest singular value of the centred points


class Obstacle:
    """Base class: a convex set fixed in the base frame.

    Attributes:
        kind: ``"box"``, ``"hull"`` or ``"point"``.
        vertices: [m] (p, 3) read-only — the extreme points of the set, base frame.
        center: [m] (3,) centre of the axis-aligned box around ``vertices``.
        bounding_box: (center [m] (3,), rotation (3, 3), half_size [m] (3,)) of an oriented box
            containing the set (a box: itself; a hull: its principal-axes box; a point: itself).
        geometry: the coal collision geometry (in its own frame).
        transform: the coal ``Transform3s`` placing ``geometry`` in the base frame.
    """

    kind: str = ""

    def __init__(self, vertices: np.ndarray, geometry, transform):
        self._vertices = _checks.frozen_array(vertices)
        center = 0.5 * (self._vertices.min(axis=0) + self._vertices.max(axis=0))
        self._center = _checks.frozen_array(center)
        self._geometry = geometry
        self._transform = transform
        self._bounding_box = _principal_box(self._vertices)

    @property
    def vertices(self) -> np.ndarray:
        return self._vertices

    @property
    def center(self) -> np.ndarray:
        return self._center

    @property
    def bounding_box(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self._bounding_box

    @property
    def geometry(self):
        return self._geometry

    @property
    def transform(self):
        return self._transform

    def to_dict(self) -> dict[str, Any]:  # pragma: no cover - overridden
        raise NotImplementedError


class BoxObstacle(Obstacle):
    """A box: ``center`` [m] (3,), ``size`` [m] (3,) full edge lengths (> 0), ``rotation``
    None (axis-aligned), a 3x3 rotation matrix, or roll-pitch-yaw [rad] (3,) with
    ``R = Rz(yaw) Ry(pitch) Rx(roll)``. The box's own axes are the columns of ``R``.
    """

    kind = "box"

    def __init__(self, center, size, rotation=None, *, field: str = "box"):
        center = _checks.vector(f"{field}.center", center, 3)
        size = _checks.vector(f"{field}.size", size, 3, positive_only=True)
        rot = _rotation(f"{field}.rotation", rotation)
        half = 0.5 * size
        signs = np.array([[sx, sy, sz] for sx in (-1.0, 1.0) for sy in (-1.0, 1.0)
                          for sz in (-1.0, 1.0)])
        corners = center + (signs * half) @ rot.T
        self._arguments = (center, size, None if rotation is None else np.array(rotation, dtype=float))
        geometry, _, self._coal_containers = box_convex(half)  # not a coal.Box: see box_convex
        transform = coal.Transform3s(rot, center)
        super().__init__(corners, geometry, transform)
        self._bounding_box = (_checks.frozen_array(center), _checks.frozen_array(rot),
                              _checks.frozen_array(half))
        self.size = _checks.frozen_array(size)
        self.rotation = _checks.frozen_array(rot)
        self.box_center = _checks.frozen_array(center)

    def to_dict(self) -> dict[str, Any]:
        box: dict[str, Any] = {"center": self.box_center.tolist(), "size": self.size.tolist()}
        if not np.allclose(self.rotation, np.eye(3)):
            box["rotation"] = self.rotation.tolist()
        return {"box": box}

    def __reduce__(self):  # rebuilt from its data: coal's containers do not pickle
        return (BoxObstacle, self._arguments)

    def __repr__(self) -> str:
        rot = "" if np.allclose(self.rotation, np.eye(3)) else ", rotated"
        return f"BoxObstacle(center={self.box_center.tolist()}, size={self.size.tolist()}{rot})"


class ConvexObstacle(Obstacle):
    """The convex hull of ``vertices`` [m] (p, 3), p >= 4 and not all in one plane.

    ``vertices`` afterwards holds only the hull's extreme points (interior points and points
    in the middle of faces or edges are dropped).
    """

    kind = "hull"

    def __init__(self, vertices, *, field: str = "vertices"):
        points = _points(field, vertices)
        self._arguments = (points.copy(),)
        geometry, extreme, keep = coal_convex(points, _hull(field, vertices, points))
        super().__init__(extreme, geometry, coal.Transform3s())
        self._coal_containers = keep  # keep the coal containers alive with the geometry

    def to_dict(self) -> dict[str, Any]:
        return {"vertices": self.vertices.tolist()}

    def __reduce__(self):  # rebuilt from its data: coal's containers do not pickle
        return (ConvexObstacle, self._arguments)

    def __repr__(self) -> str:
        return f"ConvexObstacle({len(self.vertices)} vertices)"


class PointObstacle(Obstacle):
    """A point obstacle at ``point`` [m] (3,)."""

    kind = "point"

    def __init__(self, point, *, field: str = "point"):
        point = _checks.vector(field, point, 3)
        geometry = coal.Sphere(0.0)
        transform = coal.Transform3s(np.eye(3), point)
        super().__init__(point[None, :], geometry, transform)
        self.point = _checks.frozen_array(point)

    def to_dict(self) -> dict[str, Any]:
        return {"point": self.point.tolist()}

    def __repr__(self) -> str:
        return f"PointObstacle({self.point.tolist()})"


def check_obstacles(obstacles, field: str = "obstacles") -> tuple[Obstacle, ...]:
    """``obstacles`` as a tuple of :class:`Obstacle` objects, or an error naming the first
    entry that is not one (scenario tables are parsed by the scenario layer)."""
    if isinstance(obstacles, (Mapping, str)):
        raise ConfigError(field, obstacles, "must be a list of Obstacle objects")
    out = tuple(obstacles)
    for j, o in enumerate(out):
        if not isinstance(o, Obstacle):
            raise ConfigError(f"{field}[{j}]", o, "must be an Obstacle (BoxObstacle, ConvexObstacle or "
                              "PointObstacle); read scenario tables with "
                              "leadthrough.scenario.obstacle_tables.obstacles_from_tables")
    return out


# -- helpers ----------------------------------------------------------------------------------
def _principal_box(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An oriented box containing ``vertices``: principal axes of the points (identity for
    fewer than 2 points), extents from the projections."""
    rot = np.eye(3)
    if len(vertices) > 1:
        centred = vertices - vertices.mean(axis=0)
        _, _, vt = np.linalg.svd(centred, full_matrices=True)
        rot = vt.T
        if np.linalg.det(rot) < 0.0:
            rot[:, 2] = -rot[:, 2]
    local = vertices @ rot
    lo, hi = local.min(axis=0), local.max(axis=0)
    center = rot @ (0.5 * (lo + hi))
    half = 0.5 * (hi - lo)
    return (_checks.frozen_array(center), _checks.frozen_array(rot), _checks.frozen_array(half))


def _rotation(field: str, value) -> np.ndarray:
    if value is None:
        return np.eye(3)
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(field, value, "must be roll-pitch-yaw [rad] (3 numbers) or a 3x3 rotation matrix") from None
    if arr.shape == (3,):
        if not np.all(np.isfinite(arr)):
            raise ConfigError(field, value, "must be finite")
        import pinocchio as pin

        return np.array(pin.rpy.rpyToMatrix(float(arr[0]), float(arr[1]), float(arr[2])))
    if arr.shape == (3, 3):
        if not np.all(np.isfinite(arr)):
            raise ConfigError(field, value, "must be finite")
        if (np.max(np.abs(arr.T @ arr - np.eye(3))) > _ROTATION_TOL
                or np.linalg.det(arr) < 0.0):
            raise ConfigError(field, value, "must be a rotation matrix (orthonormal, det = +1)")
        # re-orthonormalise the few-ulp errors of a hand-typed matrix
        u, _, vt = np.linalg.svd(arr)
        return u @ vt
    raise ConfigError(field, value, "must be roll-pitch-yaw [rad] (3 numbers) or a 3x3 rotation matrix")


def _points(field: str, value) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(field, value, "must be a list of [x, y, z] points") from None
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ConfigError(field, value, "must be a list of [x, y, z] points")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(field, value, "must be finite")
    if len(arr) < 4:
        raise ConfigError(field, value, f"must have at least 4 points (has {len(arr)}) that are "
                          "not all in one plane")
    return arr


def _hull(field: str, value, points: np.ndarray):
    from scipy.spatial import ConvexHull, QhullError

    centred = points - points.mean(axis=0)
    sv = np.linalg.svd(centred, compute_uv=False)
    if sv[0] <= 0.0 or sv[2] <= _FLAT_TOL * sv[0]:
        raise ConfigError(field, value, "the points are all in one plane (or on a line): a convex "
                          "obstacle needs a volume; give a flat one a thickness, e.g. as a thin box")
    try:
        return ConvexHull(points)
    except QhullError as exc:  # pragma: no cover - the flatness check catches the usual cases
        raise ConfigError(field, value, f"no convex hull: {str(exc).splitlines()[0]}") from None
