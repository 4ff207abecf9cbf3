"""The links' convex collision geometry: what the obstacle distances use by default.

Each collision geometry of a moving link in the URDF becomes one :class:`ConvexBody`:

* a mesh becomes the convex hull of its vertices (a ``coal.Convex``) — the geometry MuJoCo's
  contacts use too, since MuJoCo collides a mesh geom through its convex hull;
* a primitive (sphere, cylinder, capsule, cone) stays the coal primitive it is; a box becomes
  the ``coal.Convex`` of its corners (:func:`box_convex`: coal's box support is not stateless).

The hull is computed with ``scipy.spatial.ConvexHull`` (the coal wheel is built without qhull,
so ``BVHModel.buildConvexHull`` is not available) and its vertices are re-centred on the
middle of their bounding box, so that the body's frame origin is the centre of a small
bounding sphere (the distance pre-filter's). Several geometries of one link (the Panda's
finger pads) stay separate bodies: the hull of their union would be larger than the link.

Bodies are attached to the link's parent joint (``placement`` is in the joint frame, as for a
Pinocchio ``GeometryObject``); links welded to a link by locked joints count as that link.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ConvexBody", "base_bodies", "box_convex", "coal_convex", "convex_bodies"]


@dataclass(frozen=True, eq=False)
class ConvexBody:
    """One convex piece of a link's collision geometry.

    Attributes:
        link: the URDF link it belongs to (a locked child counts as its parent link).
        name: the URDF geometry's name (Pinocchio's ``GeometryObject`` name).
        joint: Pinocchio index of the joint that moves it (``placement`` is in its frame).
        frame: Pinocchio index of the link's body frame.
        placement: 4x4 pose of the shape's frame in the joint frame.
        shape: the coal shape (``coal.Convex`` for meshes, else the URDF's primitive).
        radius: [m] a sphere about the shape frame's origin containing the shape.
        vertices: [m] (p, 3) extreme points in the shape frame (None for curved primitives).
    """

    link: str
    name: str
    joint: int
    frame: int
    placement: np.ndarray
    shape: object
    radius: float
    vertices: np.ndarray | None
    keep: tuple = ()  # coal containers the shape refers to


def convex_bodies(pin_model, geometry_model, owner_link) -> tuple[ConvexBody, ...]:
    """The moving links' convex bodies, in the order of ``geometry_model``.

    ``owner_link(name) -> link`` maps a link welded by a locked joint to the link it is welded
    to; the fixed base's geometry is skipped (no constraint can move it)."""
    return _bodies(pin_model, geometry_model, owner_link, base=False)


def base_bodies(pin_model, geometry_model, owner_link) -> tuple[ConvexBody, ...]:
    """The fixed base's convex bodies (joint 0: ``placement`` is in the world frame)."""
    return _bodies(pin_model, geometry_model, owner_link, base=True)


def _bodies(pin_model, geometry_model, owner_link, base: bool) -> tuple[ConvexBody, ...]:
    import coal
    import pinocchio as pin

    bodies = []
    for obj in geometry_model.geometryObjects:
        if (obj.parentJoint == 0) != base:
            continue
        frame = pin_model.frames[obj.parentFrame]
        name = frame.name if frame.type == pin.FrameType.BODY else pin_model.frames[frame.parentFrame].name
        link = owner_link(name)
        link_frame = pin_model.getFrameId(link, pin.FrameType.BODY)
        shape, offset, radius, vertices, keep = _convex_shape(coal, obj.geometry, obj.name)
        placement = obj.placement.homogeneous.copy()
        placement[:3, 3] += placement[:3, :3] @ offset
        bodies.append(ConvexBody(link, obj.name, int(obj.parentJoint), int(link_frame), placement, shape,
                                 float(radius), vertices, keep))
    return tuple(bodies)


def _convex_shape(coal, geometry, name: str):
    """(shape, offset of its new origin in the old frame, bounding radius, vertices, keep)."""
    if isinstance(geometry, coal.Box):
        half = np.array(geometry.halfSide, dtype=float)
        shape, corners, keep = box_convex(half)
        return shape, np.zeros(3), float(np.linalg.norm(half)), corners, keep
    if isinstance(geometry, coal.Sphere):
        return coal.Sphere(geometry.radius), np.zeros(3), float(geometry.radius), None, ()
    if isinstance(geometry, (coal.Capsule, coal.Cylinder, coal.Cone)):
        r, h = float(geometry.radius), float(geometry.halfLength)
        copy = type(geometry)(r, 2.0 * h)
        return copy, np.zeros(3), float(np.hypot(r, h)), None, ()
    if hasattr(geometry, "vertices"):
        points = np.asarray(geometry.vertices(), dtype=float).reshape(-1, 3)
    elif hasattr(geometry, "points"):
        points = np.asarray(geometry.points(), dtype=float).reshape(-1, 3)
    else:
        raise TypeError(f"collision geometry {name!r} of type {type(geometry).__name__}: no convex form")
    shape, offset, radius, extreme, keep = convex_hull_shape(points, name)
    return shape, offset, radius, extreme, keep


def box_convex(half: np.ndarray):
    """A box of half sides ``half`` [m] (3,) about its centre as a ``coal.Convex`` of its 8
    corners. Returns (shape, corners (8, 3), the coal containers to keep alive with the shape).

    Not a ``coal.Box``: coal 3.0's box support function keeps a function-local static set by
    the first call in the process (``static const inflate = (dir.array() == 0).any() ? 1 + 1e-10
    : 1``, src/narrowphase/support_functions.cpp), so every later box distance (1e-11 m apart)
    depended on which query the process happened to run first, and a controller's run on what
    ran before it. The hull of the corners is the same solid with a stateless support."""
    from scipy.spatial import ConvexHull

    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
    corners = signs * np.asarray(half, dtype=float)
    shape, extreme, keep = coal_convex(corners, ConvexHull(corners))
    return shape, extreme, keep


def convex_hull_shape(points: np.ndarray, name: str = "points"):
    """A ``coal.Convex`` hull of ``points`` [m] (p, 3) re-centred on their bounding box's middle.

    Returns (shape, centre [m] (3,) in the points' frame, bounding radius [m], extreme points
    (q, 3) relative to the centre, the coal containers to keep alive with the shape)."""
    import coal
    from scipy.spatial import ConvexHull

    points = np.asarray(points, dtype=float).reshape(-1, 3)
    centre = 0.5 * (points.min(axis=0) + points.max(axis=0))
    local = points - centre
    hull = ConvexHull(local)
    if max_vertex_degree(hull.simplices) > COAL_MAX_NEIGHBORS:
        # qhull triangulates a flat face with many points on its rim as a fan from one vertex
        # (Centauro's wheel: 566 neighbours); coal stores a vertex's neighbour count in a byte.
        # A joggled hull has simplicial facets only (its triangles join the same points; the
        # coordinates given to coal are the points' own): 38 there.
        hull = ConvexHull(local, qhull_options="QJ")
        if max_vertex_degree(hull.simplices) > COAL_MAX_NEIGHBORS:
            raise ValueError(f"collision geometry {name!r}: its convex hull has a vertex with more than "
                             f"{COAL_MAX_NEIGHBORS} neighbours, more than coal takes")
    shape, extreme, keep = coal_convex(local, hull)
    radius = float(np.max(np.linalg.norm(extreme, axis=1)))
    return shape, centre, radius, extreme, keep


COAL_MAX_NEIGHBORS = 255  # coal::Convex keeps a vertex's neighbour count in an unsigned char


def max_vertex_degree(simplices: np.ndarray) -> int:
    """The most edges any vertex of the triangles ``simplices`` (t, 3) has."""
    tri = np.asarray(simplices, dtype=np.int64)
    edges = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    edges = np.unique(np.sort(edges, axis=1), axis=0)
    return int(np.bincount(edges.ravel()).max()) if len(edges) else 0


def coal_convex(points: np.ndarray, hull):
    """The ``coal.Convex`` of a scipy ``ConvexHull`` of ``points`` [m] (p, 3), its faces
    oriented outwards. Returns (shape, the hull's extreme points (q, 3), the coal containers
    to keep alive with the shape)."""
    import coal

    index = np.asarray(hull.vertices, dtype=int)
    extreme = points[index]
    remap = -np.ones(len(points), dtype=int)
    remap[index] = np.arange(len(index))
    verts = coal.StdVec_Vec3s()
    for p in extreme:
        verts.append(np.array(p, dtype=float))
    tris = coal.StdVec_Triangle()
    inner = extreme.mean(axis=0)
    for simplex in hull.simplices:
        i, j, k = (int(remap[v]) for v in simplex)
        a, b, c = extreme[i], extreme[j], extreme[k]
        if np.dot(np.cross(b - a, c - a), a - inner) < 0.0:  # outward orientation
            j, k = k, j
        tris.append(coal.Triangle(i, j, k))
    return coal.Convex(verts, tris), extreme, (verts, tris)
