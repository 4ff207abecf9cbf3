"""Link–obstacle distances with coal (GJK/EPA), for the safety constraints (paper Sec. 3.4).

The links are one of two geometries (``geometry``):

* ``"convex"`` (the controller's default): the links' convex collision geometry,
  :attr:`leadthrough.robot.RobotModel.convex_bodies` — coal hulls of the URDF collision meshes
  and the URDF's primitives, the same geometry the MuJoCo plant's contacts use. One *body*
  per URDF collision geometry (a link may have several);
* ``"capsules"``: one capsule per link (segment a-b plus a radius,
  :class:`leadthrough.robot.Capsule`), enclosing its collision geometry (conservative).

Each obstacle is convex (:mod:`leadthrough.motion.obstacles`). For every body–obstacle pair
:class:`DistanceQuery` returns, from coal:

* ``distance`` [m]: the signed distance between the body's *surface* and the obstacle
  (negative: penetration depth, from coal's EPA);
* ``link_point`` [m]: the witness point on the body (base frame), and
  ``obstacle_point = link_point + distance * normal`` the one on the obstacle;
* ``normal``: the unit normal from the link towards the obstacle (moving the link along
  ``-normal`` increases the distance, in penetration too);
* ``s`` in [0, 1] (capsules only): the segment parameter of the link witness; its segment
  point is ``a + s (b - a) = link_point - radius * normal``.

Everything is built once: a private Pinocchio ``GeometryModel`` holds one coal shape per body
(attached to the link's joint) and one geometry per obstacle (attached to the base), with one
collision pair per body–obstacle pair; ``GeometryData`` keeps coal's distance functors,
requests and results. A cycle updates the placements (one Pinocchio call from the kinematics,
or, for capsules, from given segment end points) and calls coal only for the pairs that pass a
cheap pre-filter: a pair is computed when ``dist(c_body, B_obst) - R_body <= activation_distance``,
with ``(c_body, R_body)`` a sphere containing the body (a capsule: centre of the segment, half
length plus radius; a convex body: the origin of its shape frame, which is the middle of its
bounding box, and the farthest vertex) and ``B_obst`` an oriented box containing the obstacle
(a box obstacle: itself). This lower-bounds the true distance and is much tighter than
sphere–sphere for long or flat obstacles (a table, a wall), for the same handful of
vectorised operations. For convex bodies a second bound must pass too: the separation of the
body's box (about its shape frame, containing its vertices) and the obstacle's box along their
six face axes (:meth:`DistanceQuery._box_separation`), which drops the long hulls' pairs that
the sphere lets through beyond the activation distance (~7 % of the coal calls of
bench/cycle.py's session). Both bounds are lower bounds, so a pair within the activation
distance is always computed: the rows do not change, only pairs farther than it are skipped.

Coal's own normal and witness points are used as returned; only a degenerate normal
(zero or non-finite, which coal does not return for the shapes used here) is replaced by the
direction from the body to the obstacle's centre.
"""

from __future__ import annotations

import math
from typing import Sequence

import coal
import numpy as np
import pinocchio as pin

from .. import _checks
from ..errors import ConfigError
from .obstacles import Obstacle, check_obstacles

from .config import LINK_GEOMETRIES

__all__ = ["DistanceQuery", "LINK_GEOMETRIES", "PairDistances", "SUPPORT_POINTS", "capsule_rotations"]

SUPPORT_POINTS = 4  # at most this many near vertices of a convex body per pair (support_points)
# [m] coal's GJK/EPA tolerance per link geometry. GJK stops once its duality gap is below the
# tolerance, and where the distance is flat along the witness (a vertex against an edge: it
# grows as s^2 / (2 d) along the edge) that leaves the witness uncertain by sqrt(2 d tol):
# 20 um at d = 0.24 m with 1e-9, and the row's normal by 1e-5, so the two back ends' rows,
# started from different cached guesses, differed by 4e-9 (the Panda's link 1 above the
# table of tests/test_native_qp.py's lockstep, cycle 91); with 1e-12 they agree to 1e-17
GJK_TOLERANCE = {"convex": 1e-12, "capsules": 1e-9}
# [m] scores along a diagonal this close to the largest are a tie: the first vertex (lowest
# index) is taken, so that the two back ends' roundings (1e-16 m) pick the same one
SUPPORT_TIE = 1e-9
# the plane's tangent basis follows the body: its first vector is the body's longest axis (of
# its vertices' box, ties to the lower axis) projected onto the plane, or its second longest
# where the longest's projection has a squared length below this (within 30 deg of the normal)
SUPPORT_AXIS_MIN = 0.25
# the directions in the supporting plane along which support_points picks the extreme near
# vertices (the corners of a rectangular contact patch, the ends of an edge)
_TANGENT_DIRECTIONS = np.array([[1.0, 1.0], [-1.0, -1.0], [1.0, -1.0], [-1.0, 1.0]]).T.copy()


class PairDistances:
    """Preallocated per-pair results of a :class:`DistanceQuery`, shape (k links, m obstacles).

    Overwritten by every call. Pairs skipped by the pre-filter have ``computed`` False,
    ``distance`` = +inf and stale witness data; ``lower_bound`` bounds the distance of every
    separated pair from below.

    Attributes:
        distance: [m] (k, m) signed capsule-surface–obstacle distance (+inf: not computed).
        lower_bound: [m] (k, m) pre-filter lower bound on ``distance`` (see the property).
        link_point: [m] (k, m, 3) witness point on the capsule surface, base frame.
        normal: (k, m, 3) unit normal from the link witness towards the obstacle.
        s: (k, m) segment parameter of the link witness, in [0, 1].
        computed: (k, m) bool — coal was called for this pair in the last call (the pair
            passed the pre-filter). ``link_point``, ``normal`` and ``s`` are filled for the
            computed pairs with ``distance <= activation_distance`` (all of them by default).
        pairs: (k*m, 2) int — the computed (link, obstacle) pairs are ``pairs[:count]``.
        count: number of computed pairs.
    """

    def __init__(self, k: int, m: int):
        self.distance = np.full((k, m), np.inf)
        self._sq = np.zeros((k, m))
        self._link_bound = np.zeros(k)
        self.link_point = np.zeros((k, m, 3))
        self.normal = np.zeros((k, m, 3))
        self.s = np.zeros((k, m))
        self.computed = np.zeros((k, m), dtype=bool)
        self.pairs = np.zeros((k * m, 2), dtype=int)
        self.count = 0

    @property
    def lower_bound(self) -> np.ndarray:
        """[m] (k, m) pre-filter bound: distance >= lower_bound for every separated pair
        (distance from the link's bounding-sphere centre to the obstacle's bounding box, minus
        the sphere's radius). Computed on access."""
        return np.sqrt(self._sq) - self._link_bound[:, None]

    @property
    def obstacle_point(self) -> np.ndarray:
        """[m] (k, m, 3) witness points on the obstacles (NaN for pairs not computed)."""
        d = np.where(self.computed, self.distance, np.nan)
        return self.link_point + d[..., None] * self.normal

    @property
    def min_distance(self) -> float:
        """[m] the smallest computed distance (+inf if no pair was computed)."""
        return float(self.distance.min()) if self.distance.size else math.inf


class DistanceQuery:
    """Distances between a robot's links (capsules or convex bodies) and convex obstacles.

    Args:
        model: the :class:`~leadthrough.robot.RobotModel` (its ``capsules`` or
            ``convex_bodies`` and its Pinocchio model).
        obstacles: convex obstacles in the base frame.
        activation_distance: [m] pairs whose pre-filter lower bound exceeds it are not
            computed (default +inf: every pair is computed).
        gjk_tolerance: coal's GJK and EPA tolerance [m]; default :data:`GJK_TOLERANCE` for
            the geometry (convex bodies: 1e-12, see there; capsules: 1e-9).
        witnesses: False: distances only (``link_point``, ``normal``, ``s`` are not filled).
        geometry: ``"capsules"`` (default here) or ``"convex"`` (see the module). The
            controller's default is ``"convex"`` (:attr:`leadthrough.motion.SafetyConfig.geometry`):
            every query measuring the controller's own links is given that geometry (the
            safety rows, the replay's path check and statistics, the start-pose check); the
            "capsules" default here is for the callers that want the capsules themselves
            (the formulation benches, tests of the capsule rows).

    ``k`` is the number of bodies (capsules: one per link), ``body_link[i]`` the link of body
    ``i`` and ``body_joint[i]`` the Pinocchio joint that moves it.

    Three entry points fill the same :class:`PairDistances`:
    :meth:`compute` from capsule segment end points (k, 2, 3) (capsules only),
    :meth:`compute_from_kinematics` from a Pinocchio ``Data`` whose joint placements are up to
    date (the control loop: no Python work per link), and :meth:`compute_at` from joint
    coordinates (either geometry; checks and statistics, not the cycle).
    """

    def __init__(self, model, obstacles: Sequence[Obstacle], activation_distance: float = math.inf,
                 gjk_tolerance: float | None = None, witnesses: bool = True, geometry: str = "capsules"):
        if not hasattr(model, "capsules") or not hasattr(model, "pin_model"):
            raise ConfigError("model", model, "must be a RobotModel")
        obstacles = check_obstacles(obstacles)
        self.activation_distance = _activation(activation_distance)
        self.witnesses = _checks.boolean("witnesses", witnesses)
        self.geometry = _checks.choice("geometry", geometry, LINK_GEOMETRIES)
        tol = _checks.positive("gjk_tolerance", GJK_TOLERANCE[self.geometry] if gjk_tolerance is None
                               else gjk_tolerance)
        self.model = model
        self.obstacles = obstacles
        pm = model.pin_model
        if self.geometry == "capsules":
            self.capsules = tuple(model.capsules)
            self.bodies = ()
            self.body_link = tuple(c.link for c in self.capsules)
            self.body_joint = np.array([pm.frames[pm.getFrameId(c.link, pin.FrameType.BODY)].parentJoint
                                        for c in self.capsules], dtype=int)
            self.radius = np.array([c.radius for c in self.capsules], dtype=float)
            self.length = np.array([c.length for c in self.capsules], dtype=float)
            self._link_bound = 0.5 * self.length + self.radius
        else:
            self.capsules = ()
            self.bodies = tuple(model.convex_bodies)
            self.body_link = tuple(b.link for b in self.bodies)
            self.body_joint = np.array([b.joint for b in self.bodies], dtype=int)
            self.radius = np.zeros(len(self.bodies))
            self.length = np.zeros(len(self.bodies))
            self._link_bound = np.array([b.radius for b in self.bodies], dtype=float)
        k, m = len(self.body_link), len(obstacles)
        self.k, self.m = k, m
        self._half_length = (0.5 * self.length).tolist()
        self._inv_length = [1.0 / L if L > 1e-12 else 0.0 for L in self.length.tolist()]
        boxes = [o.bounding_box for o in obstacles]
        self._box_center = np.array([bx[0] for bx in boxes], dtype=float).reshape(m, 3)
        self._box_rotation = np.array([bx[1] for bx in boxes], dtype=float).reshape(m, 3, 3)
        self._box_half = np.array([bx[2] for bx in boxes], dtype=float).reshape(m, 3)
        self._build_geometry(tol)
        # convex bodies' vertices in their shape frames and a buffer for them in the base frame
        self._body_vertices = [None if b.vertices is None else np.ascontiguousarray(b.vertices, dtype=float)
                               for b in self.bodies]
        self._world_vertices = [None if v is None else np.zeros_like(v) for v in self._body_vertices]
        self._heights = [None if v is None else np.zeros(len(v)) for v in self._body_vertices]
        self._scores = [None if v is None else np.zeros(len(v)) for v in self._body_vertices]
        self._tangent = np.zeros((3, 2))
        # support_points' tangent basis: each body's longest and second longest axis (ties: the lower)
        self._tangent_axes = [(0, 1) if v is None else tuple(
            sorted(range(3), key=lambda c, e=np.abs(v).max(axis=0): (-e[c], c))[:2]) for v in self._body_vertices]
        self.out = PairDistances(k, m)
        self._dist_flat = self.out.distance.reshape(-1)
        self._link_point_flat = self.out.link_point.reshape(-1, 3)
        self._normal_flat = self.out.normal.reshape(-1, 3)
        self._s_flat = self.out.s.reshape(-1)
        self._centers = np.zeros((k, 3))
        self._diff = np.zeros((k, m, 3))
        self._local = np.zeros((k, m, 3))
        # the second bound's boxes (convex bodies): half extents of the vertices' box about the
        # shape frame's origin (the middle of their bounding box), the cube about the bounding
        # sphere for a body without vertices (never tighter than the sphere)
        self._half_extents = np.array([np.abs(v).max(axis=0) if v is not None else np.full(3, r)
                                       for v, r in zip(self._body_vertices, self._link_bound)],
                                      dtype=float).reshape(-1, 3) if self.bodies else None
        self._set_threshold()
        self._box_candidates = np.zeros((k, m), dtype=bool)
        # the obstacles' box axes side by side (3, 3m), column (j, k): B_jk; and o_j . B_jk (m, 3)
        self._box_axes = np.ascontiguousarray(self._box_rotation.transpose(1, 0, 2).reshape(3, 3 * m))
        self._box_center_along = np.einsum("jr,jrk->jk", self._box_center, self._box_rotation).reshape(1, 3 * m)
        self._box_half_flat = self._box_half.reshape(1, 3 * m)
        if self._half_extents is not None:
            self._half_flat = self._half_extents.reshape(3 * k, 1)
        self._sum_rows = np.kron(np.eye(k), np.ones((1, 3)))       # (k, 3k): sums rows (i, l) over l
        self._sum_columns = np.kron(np.eye(m), np.ones((3, 1)))    # (3m, m): sums columns (j, k) over k
        self._own_rows = np.arange(3 * k)
        self._own_body = np.repeat(np.arange(k), 3)                # row (i, l) -> body i
        self._rotations = np.zeros((k, 3, 3))
        self.out._sq = np.zeros((k, m))
        self.out._link_bound = self._link_bound
        self._data = None  # compute_at's Pinocchio data (convex), made on first use

    # -- set-up ---------------------------------------------------------------------------------
    def _set_threshold(self) -> None:
        # pair computed  <=>  dist(c_link, box_obst)^2 <= (act + R_link)^2   (no sqrt in the loop)
        self._threshold_sq = ((self.activation_distance + self._link_bound) ** 2)[:, None]
        # the box bound is at most dist(c_body, box_obstacle) - min(half extents) (a ball of that
        # radius about the centre is inside the body's box): only pairs above this can be
        # skipped by it (distances.cpp evaluates it only for them)
        half = self._half_extents
        self._box_threshold_sq = None if half is None else \
            ((self.activation_distance + half.min(axis=1)) ** 2)[:, None]

    def set_activation_distance(self, value: float) -> None:
        """Change the pre-filter's activation distance [m] (set-up time, not the hot path)."""
        self.activation_distance = _activation(value)
        self._set_threshold()

    def _build_geometry(self, tolerance: float) -> None:
        model = self.model.pin_model
        gm = pin.GeometryModel()
        self._shapes = []
        for i, body in enumerate(self.bodies):
            self._shapes.append(body.shape)
            gm.addGeometryObject(pin.GeometryObject(f"body_{i}_{body.name}", body.joint, body.frame,
                                                    pin.SE3(body.placement), body.shape))
        for i, capsule in enumerate(self.capsules):
            fid = model.getFrameId(capsule.link, pin.FrameType.BODY)
            frame = model.frames[fid]
            rot = capsule_rotations(np.asarray(capsule.a)[None], np.asarray(capsule.b)[None])[0]
            local = pin.SE3(rot, 0.5 * (np.asarray(capsule.a) + np.asarray(capsule.b)))
            shape = coal.Capsule(float(capsule.radius), float(capsule.length))
            self._shapes.append(shape)
            gm.addGeometryObject(pin.GeometryObject(f"capsule_{i}_{capsule.link}", frame.parentJoint,
                                                    fid, frame.placement * local, shape))
        for j, obstacle in enumerate(self.obstacles):
            tf = obstacle.transform
            placement = pin.SE3(np.array(tf.getRotation()), np.array(tf.getTranslation()))
            gm.addGeometryObject(pin.GeometryObject(f"obstacle_{j}", 0, 0, placement, obstacle.geometry))
        k, m = self.k, self.m
        for i in range(k):
            for j in range(m):
                gm.addCollisionPair(pin.CollisionPair(i, k + j))  # pair index i * m + j
        gd = pin.GeometryData(gm)
        for j in range(m):  # fixed in the base: placed once (updateGeometryPlacements keeps them)
            gd.oMg[k + j] = gm.geometryObjects[k + j].placement
        for request in gd.distanceRequests:
            request.gjk_tolerance = tolerance
            request.epa_tolerance = tolerance
            request.enable_signed_distance = True
        self.geometry_model, self.geometry_data = gm, gd
        # references into GeometryData's vectors (never resized): no lookups in the loop.
        # ``translation`` and ``normal`` are numpy views of the C++ memory (eigenpy), valid as
        # long as ``gd`` lives; reading them costs no call into the bindings.
        self._placements = [gd.oMg[i] for i in range(k)]
        self._center_views = [placement.translation for placement in self._placements]
        self._rotation_views = [placement.rotation for placement in self._placements]
        self._results = [gd.distanceResults[p] for p in range(k * m)]
        self._normal_views = [result.normal for result in self._results]

    # -- cycle ----------------------------------------------------------------------------------
    def compute(self, segments: np.ndarray) -> PairDistances:
        """Distances for capsule segments [m] (k, 2, 3) in the base frame (same capsules, same
        order and lengths as the model's). Returns the preallocated :class:`PairDistances`."""
        if self.geometry != "capsules":
            raise ConfigError("geometry", self.geometry, "compute(segments) needs capsules; use "
                              "compute_from_kinematics")
        if self.k:
            a = segments[:, 0]
            b = segments[:, 1]
            rot = capsule_rotations(a, b)
            mid = 0.5 * (a + b)
            for i, placement in enumerate(self._placements):
                placement.rotation = rot[i]
                placement.translation = mid[i]
        return self._evaluate()

    def compute_from_kinematics(self, data) -> PairDistances:
        """Distances at the configuration whose forward kinematics ``data`` holds
        (``data.oMi`` up to date, e.g. after ``pin.computeJointJacobians``)."""
        pin.updateGeometryPlacements(self.model.pin_model, data, self.geometry_model, self.geometry_data)
        return self._evaluate()

    def compute_at(self, q: np.ndarray) -> PairDistances:
        """Distances at joint coordinates ``q`` [rad] in either geometry (capsules: from the
        model's segment end points; convex: forward kinematics in the query's own Pinocchio
        data, made on first use). For checks and statistics, not the cycle."""
        if self.geometry == "capsules":
            return self.compute(self.model.capsule_segments(q))
        if self._data is None:
            self._data = self.model.new_data()
        pin.forwardKinematics(self.model.pin_model, self._data, self.model.configuration(np.asarray(q, dtype=float)))
        return self.compute_from_kinematics(self._data)

    def _evaluate(self) -> PairDistances:
        out = self.out
        m = self.m
        dist = self._dist_flat
        dist.fill(math.inf)
        if self.k == 0 or m == 0:
            out.count = 0
            return out
        centers = self._centers
        placements = self._placements
        for i, view in enumerate(self._center_views):
            centers[i] = view
        # pre-filter: link bounding sphere vs the obstacle's bounding box
        k = self.k
        diff = self._diff
        np.subtract(centers[:, None, :], self._box_center[None, :, :], out=diff)
        local = self._local
        np.matmul(diff.reshape(k, m, 1, 3), self._box_rotation, out=local.reshape(k, m, 1, 3))
        np.abs(local, out=local)
        local -= self._box_half
        np.maximum(local, 0.0, out=local)
        sq = out._sq
        np.matmul(local.reshape(k, m, 1, 3), local.reshape(k, m, 3, 1), out=sq.reshape(k, m, 1, 1))
        active = np.less_equal(sq, self._threshold_sq, out=out.computed)
        if self._half_extents is not None and self.activation_distance < math.inf:
            candidates = np.greater(sq, self._box_threshold_sq, out=self._box_candidates)
            candidates &= active
            if candidates.any():
                active &= ~(candidates & (self._box_separation(centers) > self.activation_distance))
        flat = np.flatnonzero(active).tolist()
        out.count = len(flat)
        if not flat:
            return out
        gm, gd = self.geometry_model, self.geometry_data
        results, normals = self._results, self._normal_views
        link_point, normal, s_flat = self._link_point_flat, self._normal_flat, self._s_flat
        pairs = out.pairs
        act = self.activation_distance if self.witnesses else -math.inf
        capsules = self.geometry == "capsules"
        last = -1
        for row, f in enumerate(flat):
            i = f // m
            pairs[row, 0] = i
            pairs[row, 1] = f - i * m
            pin.computeDistance(gm, gd, f)
            res = results[f]
            d = res.min_distance
            dist[f] = d
            if not d <= act:  # too far for a row (or distances only): no witness data needed
                continue
            p1 = res.getNearestPoint1()
            n = normals[f]
            nx, ny, nz = n.tolist()
            nn = nx * nx + ny * ny + nz * nz
            if abs(nn - 1.0) > 1e-9:
                n = self._repair_normal(n, nn, i, f - i * m)
            link_point[f] = p1
            normal[f] = n
            if not capsules:
                continue
            if i != last:  # capsule centre and axis, once per link
                last = i
                cx, cy, cz = centers[i].tolist()
                zx, zy, zz = placements[i].rotation[:, 2].tolist()
                half, inv_len = self._half_length[i], self._inv_length[i]
            px, py, pz = p1.tolist()
            t = ((px - cx) * zx + (py - cy) * zy + (pz - cz) * zz + half) * inv_len
            s_flat[f] = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
        return out

    def _box_separation(self, centers: np.ndarray) -> np.ndarray:
        """[m] (k, m) a lower bound on every body–obstacle distance: the separation of the
        body's box and the obstacle's bounding box along their six face axes (separating axes,
        Gottschalk, Lin and Manocha 1996, "OBBTree", Sec. 4). Along a unit axis ``L`` the boxes
        are at least ``|L . o - L . c| - sum_l a_l |L . A_l| - sum_k b_k |L . B_k|`` apart
        (``c``, ``o`` the body's and the obstacle box's centres, ``A_l``, ``B_k`` their axes,
        ``a``, ``b`` their half extents [m]); the largest over the obstacle's and the body's
        axes (as distances.cpp: box_separation). Four 2-D products for all pairs at once."""
        k, m = self.k, self.m
        rot = self._rotations
        for i, view in enumerate(self._rotation_views):
            rot[i] = view
        axes = rot.transpose(0, 2, 1).reshape(3 * k, 3)  # row (i, l): the body axis A_il
        cross = np.abs(axes @ self._box_axes)           # (3k, 3m): |A_il . B_jk|
        # the obstacles' axes: |o_j . B_jk - c_i . B_jk| - b_jk - sum_l a_il |A_il . B_jk|
        obstacle_axes = self._box_center_along - centers @ self._box_axes  # (k, 3m)
        np.abs(obstacle_axes, out=obstacle_axes)
        obstacle_axes -= self._box_half_flat
        obstacle_axes -= self._sum_rows @ (cross * self._half_flat)        # sums over l
        # the bodies' axes: |o_j . A_il - c_i . A_il| - a_il - sum_k b_jk |A_il . B_jk|
        body_axes = axes @ self._box_center.T                             # (3k, m)
        body_axes -= (axes @ centers.T)[self._own_rows, self._own_body][:, None]
        np.abs(body_axes, out=body_axes)
        body_axes -= self._half_flat
        body_axes -= (cross * self._box_half_flat) @ self._sum_columns      # sums over k
        return np.maximum(obstacle_axes.reshape(k, m, 3).max(axis=2), body_axes.reshape(k, 3, m).max(axis=1))

    def support_points(self, pair: int, band: float, points: np.ndarray, heights: np.ndarray) -> int:
        """The vertices of a convex body that could take over as the witness: those within
        ``band`` [m] of the obstacle's supporting plane at the last computed witness.

        ``pair`` = link * m + obstacle (computed, with witness data). The plane passes through
        the obstacle's witness with the normal ``n``; every point of the obstacle is on its far
        side, so a vertex's height above it, ``h = n . (p_obstacle - v)``, bounds the vertex's
        distance to the obstacle from below (``h >= distance`` for every vertex). With more
        than :data:`SUPPORT_POINTS` vertices in the band, the extreme ones along the two
        diagonals of a tangent basis that follows the body (its longest axis projected onto
        the plane, :data:`SUPPORT_AXIS_MIN`) are kept: they span the contact patch, the
        corners of a link's face along the link. Scores within :data:`SUPPORT_TIE` of a
        diagonal's largest are a tie, won by the lowest vertex index. (A basis from the
        normal alone, Duff et al. 2017, switches branch at n_z = 0, where a wall's or a box
        side's normal lies within rounding: the two back ends picked different vertices; and
        its diagonals turn with the normal, not with the patch: on the Panda's elbow against
        the box of Exp. 3 its extremes, moved by a branch switch, stopped the goal pull.)
        Writes the points [m] (base frame), in vertex order, into ``points`` and their
        heights [m] into ``heights``; returns how many (0 for capsules and curved
        primitives). The caller excludes none: a vertex that is the witness itself comes
        back too."""
        i = pair // self.m
        local = self._body_vertices[i] if self.bodies else None
        if local is None:
            return 0
        placement = self._placements[i]
        world = self._world_vertices[i]
        np.matmul(local, placement.rotation.T, out=world)
        world += placement.translation
        n = self._normal_flat[pair]
        d = self._dist_flat[pair]
        h = self._heights[i]
        np.dot(world, n, out=h)
        h *= -1.0
        h += float(n @ self._link_point_flat[pair]) + d  # n . p_obstacle - n . v
        near = np.flatnonzero(h <= d + band)
        if near.size > SUPPORT_POINTS:
            t = self._tangent  # two unit vectors spanning the plane, the first along the body
            rotation = placement.rotation
            nx, ny, nz = n.tolist()
            for axis in self._tangent_axes[i]:
                ax, ay, az = rotation[0, axis], rotation[1, axis], rotation[2, axis]
                along = ax * nx + ay * ny + az * nz
                ux, uy, uz = ax - along * nx, ay - along * ny, az - along * nz
                norm_sq = ux * ux + uy * uy + uz * uz
                if norm_sq >= SUPPORT_AXIS_MIN:
                    break
            scale = 1.0 / math.sqrt(norm_sq)
            ux, uy, uz = ux * scale, uy * scale, uz * scale
            t[0, 0], t[1, 0], t[2, 0] = ux, uy, uz
            t[0, 1], t[1, 1], t[2, 1] = ny * uz - nz * uy, nz * ux - nx * uz, nx * uy - ny * ux  # n x u
            scores = (world[near] @ t) @ _TANGENT_DIRECTIONS  # (count, 4)
            best = scores.max(axis=0)
            # per diagonal the first vertex within SUPPORT_TIE of the largest score
            extreme = np.argmax(scores >= best - SUPPORT_TIE, axis=0).tolist()
            near = near[sorted(set(extreme))]
        count = near.size
        points[:count] = world[near]
        heights[:count] = h[near]
        return count

    def leading_point(self, pair: int, direction: np.ndarray, band: float, points: np.ndarray,
                      heights: np.ndarray) -> int:
        """Of a convex body's vertices farther than ``band`` [m] from the obstacle's supporting
        plane (those :meth:`support_points` leaves out), the one farthest along ``direction``
        (a 3-vector, base frame). Reads the vertices and heights of the last
        :meth:`support_points` call for ``pair``, which must come first. Scores within
        :data:`SUPPORT_TIE` of the largest are a tie, won by the lowest vertex index (as in
        :meth:`support_points`). Writes the vertex [m] (base frame) into ``points[0]`` and
        its height above the plane [m] into ``heights[0]``; returns its index, or -1 (no
        such vertex; capsules and curved primitives have none)."""
        i = pair // self.m
        if not self.bodies or self._body_vertices[i] is None:
            return -1
        world, scores, h = self._world_vertices[i], self._scores[i], self._heights[i]
        np.dot(world, direction, out=scores)
        scores[h <= self._dist_flat[pair] + band] = -math.inf
        best = float(scores.max())
        if best == -math.inf:
            return -1
        v = int(np.argmax(scores >= best - SUPPORT_TIE))
        points[0] = world[v]
        heights[0] = h[v]
        return v

    def _repair_normal(self, n: np.ndarray, nn: float, i: int, j: int) -> np.ndarray:
        if math.isfinite(nn) and nn > 0.25:
            return n / math.sqrt(nn)
        placement = self._placements[i]
        c = np.array(placement.translation)
        z = np.array(placement.rotation[:, 2])
        half = self._half_length[i]
        o = self.obstacles[j].center
        t = float(np.clip((o - c) @ z, -half, half))
        d = o - (c + t * z)
        nd = float(d @ d)
        return d / math.sqrt(nd) if nd > 1e-24 else np.array([0.0, 0.0, 1.0])


def capsule_rotations(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotations (k, 3, 3) whose z column is the unit direction of each segment a -> b.

    coal's capsule lies along its local z axis; a zero-length segment gets z = base z.
    The other two columns follow Duff et al. (2017), "Building an orthonormal basis, revisited"
    (exactly orthonormal, continuous except where z changes sign).
    """
    axis = np.asarray(b, dtype=float) - np.asarray(a, dtype=float)
    norm = np.linalg.norm(axis, axis=1)
    small = norm < 1e-12
    axis[small] = (0.0, 0.0, 1.0)
    norm[small] = 1.0
    axis /= norm[:, None]
    x, y, z = axis[:, 0], axis[:, 1], axis[:, 2]
    sign = np.where(z >= 0.0, 1.0, -1.0)
    aa = -1.0 / (sign + z)
    bb = x * y * aa
    rot = np.empty((len(axis), 3, 3))
    rot[:, 0, 0] = 1.0 + sign * x * x * aa
    rot[:, 1, 0] = sign * bb
    rot[:, 2, 0] = -sign * x
    rot[:, 0, 1] = bb
    rot[:, 1, 1] = sign + y * y * aa
    rot[:, 2, 1] = -y
    rot[:, :, 2] = axis
    return rot


def _activation(value) -> float:
    if isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool) \
            and math.isinf(value) and value > 0:
        return math.inf
    return _checks.non_negative("activation_distance", value)
