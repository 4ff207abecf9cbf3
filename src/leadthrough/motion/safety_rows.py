"""Whole-arm obstacle constraints for the motion QP, linear in the joint accelerations u.

Paper Sec. 3.4, requirement (19), for every point r_s of every link segment and every point
r_o of every obstacle, with the link's capsule radius rho added to the clearance
(``Delta' = Delta + rho``: distances count from the capsule surface). The rows use
``Delta = clearance + margin``, the margin (default ``dt * 1 m/s``) absorbing what a
first-order condition misses within one step (see :func:`default_margin`)::

    T_s v_s . (r_o - r_s) / |r_o - r_s|  <=  max(0, |r_o - r_s| - Delta')              (19)
    r_s = r_a + s (r_b - r_a),   v_s = v_a + s (v_b - v_a),   s in [0, 1]             (20)

The QP variable is u, the joint accelerations of the step: ``qd_{k+1} = qd_k + dt u`` (28).
Every row constrains the velocity the robot will have over the next step, so a row
``c . qd_{k+1} <= rhs`` is handed over as ``A u <= b`` with ``A = dt c``, ``b = rhs - c . qd_k``.

Two formulations (derivations, guarantees and measurements: ``docs/obstacle-constraints.md``):

``"vertex"`` (the paper's, eqs. 21-25 rederived): a sound sufficient condition for (19) over
all points of the segment and of the convex obstacle. Multiply (19) by ``|r_o - r_s| > 0`` and
bound the right side from below with ``|r_o - r_s| >= d``, d the segment–obstacle distance
(GJK): it suffices that ``T_s v_s . (r_o - r_s) <= d max(0, d - Delta')`` for all s, r_o. The
left side is a quadratic in s whose Bernstein coefficients on [0, 1] bound it; for a rigid link
``v_b - v_a = w x (r_b - r_a)`` is orthogonal to ``r_b - r_a``, so the s^2 coefficient vanishes
and the middle Bernstein coefficient is the mean of the end ones: the left side is affine in s
and affine in r_o, hence maximal at an end point and a vertex V. Two rows per vertex per pair::

    T_s (V - r_a) . v_a  <=  d max(0, d - Delta')          (end a, s = 0)
    T_s (V - r_b) . v_b  <=  d max(0, d - Delta')          (end b, s = 1)

Each row is divided by ``max(d, Delta') > 0`` (same feasible set) so that its right side
becomes ``max(0, d - Delta')`` [m], the damper's, and rows are scaled alike for the solver.

``"damper"``: a velocity damper on coal's witness points, one row per link–obstacle pair
(plus one at each segment end whose height above the obstacle's supporting plane is within
the activation distance, see :meth:`SafetyConstraints._damper`), with n the unit normal from the link witness towards
the obstacle and ``J_p`` the Jacobian of the witness's segment point ``a + s (b - a)``::

    T_s n . (J_p + dt J̇_p) qd_{k+1}  <=  max(0, d_surface - Delta)

(the capsule-surface witness moves like the segment point along n: their velocities differ by
``w x (rho n)``, orthogonal to n). The ``dt J̇_p`` term makes the row the approach rate of the
next step, ``n . J_p(q_{k+1}) qd_{k+1}`` to first order, as (26b)'s ``J + dt Jdot`` does for
the twist: a point sliding at the clearance keeps its speed, and ``qd_{k+1} = 0`` still
satisfies the row (see :meth:`SafetyConstraints._point_rows`).

With the links' convex geometry (``geometry="convex"``, the default of the controller) the
damper is the only formulation (the vertex form needs a segment per link): the witness point
``p`` on the body moves with ``v_p = v_o + omega x p`` (``v_o = J_v qd``, ``omega = J_w qd``,
``J_v``, ``J_w`` the world-frame joint Jacobian columns of the joints that move the body,
Pinocchio's ``data.J``), so with ``n`` the unit normal (``n . (omega x p) = (p x n) . omega``)
the row is::

    T_s (n . J_v + (p x n) . J_w + dt n . J̇_p) qd_{k+1}  <=  max(0, d - Delta)

the same first-order rate of the distance (Danskin: for separated convex sets the distance
vector is unique even where the witness points are not, e.g. a face parallel to a face).

Only pairs whose distance is within ``activation_distance`` produce rows, written into buffers
preallocated for the largest possible number of rows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import pinocchio as pin

from .. import _checks
from ..errors import ConfigError
from .config import ACTIVATION_SPEED, OBSTACLE_FORMULATIONS, default_margin
from .distances import LINK_GEOMETRIES, SUPPORT_POINTS, DistanceQuery, PairDistances
from .obstacles import Obstacle, check_obstacles

__all__ = ["ACTIVATION_SPEED", "DEFAULT_FORMULATION", "FORMULATIONS", "LINK_GEOMETRIES", "SafetyConstraints",
           "SafetyRows", "default_activation_distance", "default_margin"]

FORMULATIONS = OBSTACLE_FORMULATIONS
SUPPORT_BAND = 0.005  # [m] at least: near vertices of convex bodies (see SafetyConstraints._damper_convex)
# [m/s] a convex body's near-vertex rows switch on where they allow every point speed up to this
# (T_s SUPPORT_SPEED from clearance + margin, see SafetyConstraints._damper_convex)
SUPPORT_SPEED = 0.4
# share of the excess of a convex body's row's approach rate over its room it may keep for one
# more cycle, within the room to the clearance itself (a vertex that just took over as the
# witness, a row just switched on; see SafetyConstraints._point_rows)
TAKEOVER_HOLD = 0.8
# [m] the part of that excess removed within the cycle as before (no hold): a row's ordinary
# excess (the damper's first-order drift, a sample's jitter) stays a one-cycle correction
TAKEOVER_FREE = 1e-4
DEFAULT_FORMULATION = "damper"

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def default_activation_distance(clearance: float, braking_time: float, dt: float,
                                margin: float | None = None) -> float:
    """[m] ``clearance + margin + braking_time * ACTIVATION_SPEED`` (with the default margin:
    ``clearance + (braking_time + dt) * ACTIVATION_SPEED``).

    A pair farther than ``clearance + margin + T_s v`` satisfies (19) (with the clearance
    ``clearance + margin``) — and both formulations' rows — for every link point speed up to v:
    its right side exceeds ``T_s v`` while the left side is at most ``T_s |v_s|``. With
    v = 1 m/s (well above lead-through TCP speed limits, 0.25 m/s in the examples) no pair
    that could bind is left out.
    """
    if margin is None:
        margin = default_margin(dt)
    return clearance + margin + braking_time * ACTIVATION_SPEED


@dataclass(eq=False)
class SafetyRows:
    """The obstacle rows of one cycle, ``A u <= b`` with u the joint accelerations [rad/s^2].

    ``A`` (count, n) and ``b`` (count,) and the per-row arrays are views of the first
    ``count`` rows of buffers preallocated by :class:`SafetyConstraints`: valid until the
    next :meth:`SafetyConstraints.update`, copy them to keep them. Units: every row reads in
    metres (``A`` [m s^2/rad] times u [rad/s^2], ``b`` [m]): both formulations are scaled so
    that the right side at ``qd_{k+1} = 0`` is ``max(0, distance - clearance - margin)``.

    Attributes:
        formulation: ``"vertex"`` or ``"damper"``.
        count: number of rows.
        A: (count, n) row coefficients, ``dt * c``.
        b: (count,) right sides, ``rhs - c . qd_k``.
        link: (count,) body index of each row: into ``model.capsules`` (capsules) or
            ``model.convex_bodies`` (convex); ``SafetyConstraints.query.body_link`` names it.
        obstacle: (count,) obstacle index of each row.
        vertex: (count,) obstacle vertex index ("vertex"), -1 ("damper").
        end: (count,) segment end of the row, 0 = a (s = 0), 1 = b (s = 1) ("vertex"; "damper"
            with capsules: the row at that end, :meth:`SafetyConstraints._damper`), -1 (a
            damper row at the witness or a convex body's point).
        distance: [m] (count,) signed capsule-surface distance of each row's pair.
        pair_distance: [m] (k, m) distance of every pair computed this cycle (+inf: beyond the
            pre-filter; see :class:`PairDistances`, also available as ``distances``).
        min_distance: [m] smallest computed distance (+inf if none computed).
        ok: False if q or qd were not finite: then no rows were built and the caller must
            brake (the control loop does not raise).
        distances: the cycle's :class:`PairDistances` (witness points, normals, ...).
        room: [m] (count,) each row's right side at rest, ``max(0, distance - clearance -
            margin)`` (a convex body's vertex row: from the vertex's height above the
            obstacle's supporting plane). 0: the row allows no approach at all.
        depth: [m] (count,) how far each row's point is inside ``clearance + margin``,
            ``max(0, clearance + margin - distance)`` (0 while it keeps them).
    """

    formulation: str
    count: int
    A: np.ndarray
    b: np.ndarray
    link: np.ndarray
    obstacle: np.ndarray
    vertex: np.ndarray
    end: np.ndarray
    distance: np.ndarray
    pair_distance: np.ndarray
    min_distance: float
    ok: bool
    distances: PairDistances
    room: np.ndarray | None = None
    depth: np.ndarray | None = None


class SafetyConstraints:
    """Builds the obstacle rows of the motion QP (26f) every cycle.

    Args:
        model: the :class:`~leadthrough.robot.RobotModel` (capsules, Pinocchio model).
        obstacles: :class:`~leadthrough.motion.obstacles.Obstacle` objects.
        clearance: [m] Delta, >= 0, counted from each capsule's surface.
        braking_time: [s] T_s in (19), > 0.
        dt: [s] control period (the step of eq. 28), > 0.
        formulation: ``"damper"`` (default) or ``"vertex"``.
        activation_distance: [m] pairs farther than this (capsule surface to obstacle) give no
            rows; > clearance + margin; default :func:`default_activation_distance`.
        margin: [m] >= 0, added to the clearance in the rows to absorb the O(dt) shortfall of
            the first-order conditions within a step; default :func:`default_margin`
            (``dt * 1 m/s``).
        geometry: ``"capsules"`` (default here) or ``"convex"`` (the links' convex collision
            geometry; damper rows only), see :mod:`leadthrough.motion.distances`.

    :meth:`update` ``(q [rad], qd [rad/s]) -> SafetyRows``.
    """

    def __init__(self, model, obstacles: Sequence[Obstacle], clearance: float,
                 braking_time: float, dt: float, formulation: str = DEFAULT_FORMULATION,
                 activation_distance: float | None = None, margin: float | None = None,
                 geometry: str = "capsules"):
        if not hasattr(model, "capsules") or not hasattr(model, "pin_model"):
            raise ConfigError("model", model, "must be a RobotModel")
        self.clearance = _checks.non_negative("clearance", clearance)
        self.braking_time = _checks.positive("braking_time", braking_time)
        self.dt = _checks.positive("dt", dt)
        self.formulation = _checks.choice("formulation", formulation, FORMULATIONS)
        self.geometry = _checks.choice("geometry", geometry, LINK_GEOMETRIES)
        if self.geometry == "convex" and self.formulation == "vertex":
            raise ConfigError("formulation", formulation, "needs capsules (a segment per link): with the "
                              "convex link geometry use \"damper\"")
        self.margin = (default_margin(self.dt) if margin is None
                       else _checks.non_negative("margin", margin))
        self._clear = self.clearance + self.margin  # what the rows keep
        # convex bodies: vertices this close to the obstacle's supporting plane get rows too,
        # for pairs closer than _support_below [m] (see _damper_convex; the native rows take
        # the same bound)
        self.support_band = max(SUPPORT_BAND, self.margin)
        self._support_below = self._clear + self.braking_time * SUPPORT_SPEED
        if activation_distance is None:
            activation_distance = default_activation_distance(self.clearance, self.braking_time,
                                                              self.dt, self.margin)
        act = _checks.real("activation_distance", activation_distance) if not (
            isinstance(activation_distance, float) and math.isinf(activation_distance)) else math.inf
        if not act > self._clear:
            raise ConfigError("activation_distance", activation_distance,
                              f"must be > clearance + margin ({self._clear:g} m)")
        self.activation_distance = act
        self.obstacles = check_obstacles(obstacles)
        self.model = model
        self.n = model.n
        self.query = DistanceQuery(model, self.obstacles, activation_distance=act,
                                   witnesses=self.formulation == "damper", geometry=self.geometry)
        k, m = self.query.k, self.query.m
        self.k, self.m = k, m
        self._pm = model.pin_model
        self._data = model.new_data()
        self._config = np.zeros(model.nq_pinocchio)
        self._frames = tuple(model.capsule_frame_ids)
        self._frame_refs = None  # references into data.oMf, made on first use
        self._radius = self.query.radius
        self._vertices = [np.ascontiguousarray(o.vertices, dtype=float) for o in self.obstacles]
        if self.formulation == "vertex":
            self.max_rows = k * sum(2 * len(v) for v in self._vertices)
        elif self.geometry == "convex":  # the witness, up to SUPPORT_POINTS near vertices and the leading one per pair
            self.max_rows = k * m * (2 + SUPPORT_POINTS)
        else:  # the witness and the segment's two ends per pair
            self.max_rows = k * m * 3
        n = self.n
        self._A = np.zeros((self.max_rows, n))
        self._b = np.zeros(self.max_rows)
        self._link = np.zeros(self.max_rows, dtype=int)
        self._obstacle = np.zeros(self.max_rows, dtype=int)
        self._vertex = np.full(self.max_rows, -1, dtype=int)
        self._end = np.full(self.max_rows, -1, dtype=int)
        self._distance = np.zeros(self.max_rows)
        self._room = np.zeros(self.max_rows)
        self._depth = np.zeros(self.max_rows)
        self._own_jac = np.zeros((k, 2, 3, n))
        self._own_seg = np.zeros((k, 2, 3))
        self._jac, self._seg = self._own_jac, self._own_seg
        self._kin = None
        # convex bodies: each body's joint support (which joints move it), (k, n)
        self._support = np.zeros((k, n))
        pm = model.pin_model
        for i, joint in enumerate(self.query.body_joint.tolist()):
            for j in pm.supports[joint][1:]:
                self._support[i, pm.joints[j].idx_v] = 1.0
        rows_max = k * m * (2 + SUPPORT_POINTS)
        self._points = np.zeros((rows_max, 3))   # convex rows: the point, its normal, its height
        self._normals = np.zeros((rows_max, 3))
        self._heights = np.zeros(rows_max)
        self._own = np.zeros(rows_max)        # each row's ceiling height: its held room's bound
        self._held = np.zeros(rows_max)
        self._row_body = np.zeros(rows_max, dtype=int)
        self._nw = np.zeros((rows_max, 3))      # p x n per row
        self._cw = np.zeros((rows_max, n))      # scratch for (p x n) . J_w
        self._qm = np.zeros((rows_max, n))      # qd restricted to the joints moving each row's body
        self._twist = np.zeros((rows_max, 6))
        self._cdot = np.zeros((rows_max, n))
        self._supp = np.zeros((rows_max, n))
        self._rad = np.zeros(rows_max)
        self._vp = np.zeros((rows_max, 3))
        self._wv = np.zeros((rows_max, 3))
        self._lead_qd = np.zeros(n)        # _leading_vertex: qd on the body's joints, its twist
        self._lead_twist = np.zeros(6)
        self._lead_nw = np.zeros(3)           # n x omega
        self._lead_direction = np.zeros(3)
        if self.formulation == "vertex":
            # row labels of one pair's block, tiled for up to k pairs: sliced, never rebuilt
            self._vertex_index = [np.tile(np.arange(len(v)), 2 * k) for v in self._vertices]
            self._end_index = [np.tile(np.repeat(np.arange(2), len(v)), k) for v in self._vertices]
        self.rows = SafetyRows(self.formulation, 0, self._A[:0], self._b[:0], self._link[:0],
                               self._obstacle[:0], self._vertex[:0], self._end[:0],
                               self._distance[:0], self.query.out.distance, math.inf, True,
                               self.query.out, self._room[:0], self._depth[:0])

    # -- cycle ----------------------------------------------------------------------------------
    def update(self, q: np.ndarray, qd: np.ndarray, kinematics=None) -> SafetyRows:
        """Rows ``A u <= b`` for configuration ``q`` [rad] and current velocity ``qd_k`` [rad/s].

        ``kinematics``: a :class:`~leadthrough.motion.kinematics.ReferenceKinematics` already
        updated at this ``q`` (the controller's): its Pinocchio data, capsule end points and
        their Jacobians are used instead of computing them again."""
        rows = self.rows
        q = np.asarray(q, dtype=float)
        qd = np.asarray(qd, dtype=float)
        if not math.isfinite(float(q @ q) + float(qd @ qd)):
            self._set_count(0)
            rows.ok = False
            rows.min_distance = math.nan
            return rows
        rows.ok = True
        if kinematics is not None:
            self._kin = kinematics
            data = kinematics.data
            dist = self.query.compute_from_kinematics(data)
        else:
            self._kin = None
            pm, data = self._pm, self._data
            config = self.model.configuration(q, self._config)
            if self.formulation == "damper":  # the rows need J̇ too (data.dJ)
                pin.computeJointJacobiansTimeVariation(pm, data, config, qd)
            else:
                pin.computeJointJacobians(pm, data, config)
            pin.updateFramePlacements(pm, data)
            dist = self.query.compute_from_kinematics(data)
        rows.min_distance = dist.min_distance if dist.count else math.inf
        if dist.count == 0:
            return self._set_count(0)
        sel = np.flatnonzero(dist.distance.reshape(-1) <= self.activation_distance)
        if sel.size == 0:
            return self._set_count(0)
        links, obst = np.divmod(sel, self.m)
        if self.geometry == "convex":
            return self._set_count(self._damper_convex(dist, sel, links, obst, qd, data))
        if self.formulation == "damper":
            return self._set_count(self._damper(dist, sel, links, obst, qd, data))
        self._fill_links(sorted(set(links.tolist())))
        return self._set_count(self._vertex_rows(dist, sel, links, obst, qd))

    # -- internals ------------------------------------------------------------------------------
    def _set_count(self, count: int) -> SafetyRows:
        return rows_of(self, count)

    def _fill_links(self, links: list[int]) -> None:
        """End points and end-point Jacobians (base-aligned, linear part) of these capsules."""
        if self._kin is not None:  # already computed for every capsule by the kinematics
            self._jac = self._kin.segment_jacobians
            self._seg = self._kin.segments
            return
        self._jac, self._seg = self._own_jac, self._own_seg
        pm, data = self._pm, self._data
        if self._frame_refs is None:  # proxies into data.oMf and numpy views of their translations
            refs = [(data.oMf[fa], data.oMf[fb]) for fa, fb in self._frames]
            self._frame_refs = (refs, [(ma.translation, mb.translation) for ma, mb in refs])
        jac, seg = self._jac, self._seg
        for i in links:
            fa, fb = self._frames[i]
            jac[i, 0] = pin.getFrameJacobian(pm, data, fa, _LWA)[:3]
            jac[i, 1] = pin.getFrameJacobian(pm, data, fb, _LWA)[:3]
            if self.formulation == "vertex":
                ta, tb = self._frame_refs[1][i]
                seg[i, 0] = ta
                seg[i, 1] = tb

    def _damper(self, dist: PairDistances, sel, links, obst, qd, data) -> int:
        """Capsule damper rows: one per near pair, at the witness's segment point
        ``a + s (b - a) = link_point - radius n`` (its velocity along n is the surface
        witness's: they differ by ``omega x (radius n)``); and one at each segment end that is
        not the witness (s != 0 for a, s != 1 for b), along the same n, from the end's height
        above the obstacle's supporting plane at the witness, ``h = d + n . (p_w - e)`` (a
        lower bound of that end's capsule-surface distance, as a convex body's vertex rows),
        if ``h`` is within the activation distance: like a pair's own row, an end's row
        appears where it allows every point speed up to ``ACTIVATION_SPEED``. (Ends added
        only for pairs within 1 cm of the clearance appeared already violated,
        their end approaching at 7.8 cm/s where the damper allowed 5: seed 10107 ur10.)

        A segment parallel to a face or an edge (the xarm7's link 6 along a box edge, the
        Panda's link 7 flat above a box: campaign seeds 10726, 10137) has its witness at one
        end; as the segment tilts the witness slides or jumps to the other end within a
        cycle, whose approach no row had bounded: the row's right side fell by 1.2 mm
        (10726) and 7.6 mm (10137) in one cycle, the motion QP was infeasible and the relaxed
        one took the tool off its axis."""
        P = sel.size
        points, normals, heights = self._points[:P], self._normals[:P], self._heights[:P]
        np.take(dist.normal.reshape(-1, 3), sel, axis=0, out=normals)
        np.take(dist.link_point.reshape(-1, 3), sel, axis=0, out=points)
        radius = self._rad[:P]
        np.take(self._radius, links, out=radius)
        offset = self._vp[:P]  # scratch (refilled by _point_rows)
        np.multiply(normals, radius[:, None], out=offset)
        points -= offset
        np.take(dist.distance.reshape(-1), sel, out=heights)
        self._row_body[:P] = links
        self._obstacle[:P] = obst
        self._distance[:P] = heights
        self._end[:P] = -1
        row = P
        query = self.query
        s_flat = dist.s.reshape(-1)
        for r in range(P):
            i = int(links[r])
            s = float(s_flat[sel[r]])
            centre = query._placements[i].translation
            axis = query._placements[i].rotation[:, 2]
            half = query._half_length[i]
            d = float(heights[r])
            for e, sign, witness_end in ((0, -1.0, s == 0.0), (1, 1.0, s == 1.0)):
                if witness_end:
                    continue
                end = self._points[row]
                np.multiply(axis, sign * half, out=end)
                end += centre  # a = c - half z (s = 0), b = c + half z (s = 1)
                h = d + float(normals[r] @ (points[r] - end))
                if h <= self.activation_distance:
                    self._normals[row] = normals[r]
                    self._heights[row] = h
                    self._row_body[row] = i
                    self._obstacle[row] = obst[r]
                    self._distance[row] = d
                    self._end[row] = e
                    row += 1
        self._own[:row] = self._heights[:row]
        self._point_rows(row, qd, data)
        return row

    def _damper_convex(self, dist: PairDistances, sel, links, obst, qd, data) -> int:
        """Damper rows for convex bodies: one at each pair's witness and, for pairs within
        ``braking_time * SUPPORT_SPEED`` of the clearance (+ margin), one at each vertex that
        could take over as the witness (within ``support_band`` of the obstacle's supporting
        plane, :meth:`DistanceQuery.support_points`), all from the joint Jacobians, every
        row with the room of its own point's height ``h`` (the vertex's distance to the
        obstacle is at least h: no row is tighter than its point needs).

        A single witness row lets a flat face pivot about the witness, and the next cycle's
        witness (the face's other corner) then has approached: the rows flip from corner to
        corner, and in closed loop the distance ratchets below the clearance or the QP turns
        infeasible. The vertex rows bound every near corner's approach to the plane.

        Switched on ``T_s SUPPORT_SPEED`` (8 cm at T_s = 0.2 s) from the clearance, where
        they allow every point speed up to ``SUPPORT_SPEED``, not 1 cm: rows switched on
        there appeared violated (campaign seeds 10734 xarm7, 10977 and 10593 panda).

        A curved hull (the Panda's link 3, the xArm7's link 4) has vertices between the
        witness and the kept extremes below the chords, bounded by no row: the witness jumped
        to one and its row's right side fell by 2.4-2.6 mm in one cycle (10761 panda, 10422
        xarm7). :meth:`_point_rows` lets a row that approaches faster than its room allows
        keep ``TAKEOVER_HOLD`` of the excess beyond ``TAKEOVER_FREE`` (0.1 mm) for a cycle,
        within its room to the clearance itself (``_own = h + margin``: the margin absorbs
        it), so its rate comes down within a few cycles instead of in one. (Held from the
        first um, the excess of a witness row after five dropped samples, with the TCP held
        still, took three relaxed cycles to come down instead of one: seed 10036 ur3.) Rooms lowered towards the witness's instead (off-axis
        7: ``d + 0.7 (h - d)``) gave the rows with almost no room that the axis speed cap
        holds as equalities (< 2 mm) on the Panda's elbow in Exp. 3 (link 4 against the box):
        several of them on one body left the one redundant degree of freedom no motion, the
        cap fell to 0 and the goal pull stopped 9-10 cm short."""
        query = self.query
        points, normals, heights, body = self._points, self._normals, self._heights, self._row_body
        P = sel.size
        np.take(dist.link_point.reshape(-1, 3), sel, axis=0, out=points[:P])
        np.take(dist.normal.reshape(-1, 3), sel, axis=0, out=normals[:P])
        np.take(dist.distance.reshape(-1), sel, out=heights[:P])
        body[:P] = links
        self._obstacle[:P] = obst
        self._distance[:P] = heights[:P]
        row = P
        # pairs about to bind: their near vertices too, each with its own height
        for r in np.flatnonzero(heights[:P] < self._support_below).tolist():
            pair = int(sel[r])
            count = query.support_points(pair, self.support_band, points[row:], heights[row:])
            count += self._leading_vertex(pair, r, row + count, qd, data)
            if count:
                end = row + count
                normals[row:end] = normals[r]
                body[row:end] = body[r]
                self._obstacle[row:end] = self._obstacle[r]
                self._distance[row:end] = self._distance[r]
                row = end
        # every row's held room is bounded by its room to the clearance itself (the margin)
        np.add(heights[:row], self.margin, out=self._own[:row])
        self._point_rows(row, qd, data)
        return row

    def _leading_vertex(self, pair: int, r: int, row: int, qd: np.ndarray, data) -> int:
        """The row of pair ``pair`` (witness row ``r``) at its body's *leading vertex*, written
        at ``row``: of the vertices outside the support band, the one whose own damper row has
        the least slack at the current velocity, if that slack is within the band and below
        the witness's own (else the witness's row is the tighter: a body that only translates,
        or is at rest, never has one); returns 1 (a row) or 0.

        A vertex's slack ``h - clear - T_s n . v_p`` (``clear`` = clearance + margin, ``v_p =
        v_o + omega x p``) is affine in its position: ``n . p_obstacle - clear - T_s n . v_o
        - p . (n + T_s n x omega)``, least at the vertex farthest along ``g = n + T_s n x
        omega`` (:meth:`DistanceQuery.leading_point`). A body that turns brings a vertex far
        from the plane towards it faster than the witness approaches: PR2's upper arm,
        rolling at 1.5 rad/s as (27) moved the elbow aside from a box (campaign seed 74 of
        the user arms), brought a vertex 2 cm off the plane at 0.24 m/s, its own damper
        violated by up to 2 cm while it had no row; it entered the 5 mm band with its row
        at -12.8 mm, a deceleration no joint could give in one cycle, and (26) fell back for
        3 cycles (64 off-axis cycles). Switched on as its slack falls below the witness's,
        which the rows keep >= 0 (the slacks change by well under 1 mm per cycle), the row
        starts satisfied and is an ordinary damper row."""
        i = int(self._row_body[r])
        qm, twist = self._lead_qd, self._lead_twist
        np.multiply(self._support[i], qd, out=qm)
        np.dot(data.J, qm, out=twist)                      # (v_o, omega) of the body
        n = self._normals[r]
        nw, g = self._lead_nw, self._lead_direction
        _cross(n[None], twist[None, 3:], nw[None])         # n x omega
        np.multiply(nw, self.braking_time, out=g)
        g += n
        point = self._points[row:row + 1]
        height = self._heights[row:row + 1]
        if self.query.leading_point(pair, g, self.support_band, point, height) < 0:
            return 0
        nx, ny, nz = n.tolist()
        vx, vy, vz = twist[:3].tolist()
        nwx, nwy, nwz = nw.tolist()
        along = nx * vx + ny * vy + nz * vz
        px, py, pz = point[0].tolist()
        ox, oy, oz = self._points[r].tolist()  # the witness (height d)
        # slacks h - clear - T_s n . v_p, n . v_p = n . v_o + p . (n x omega)
        ts = self.braking_time
        slack = float(height[0]) - self._clear - ts * (along + px * nwx + py * nwy + pz * nwz)
        witness = float(self._heights[r]) - self._clear - ts * (along + ox * nwx + oy * nwy + oz * nwz)
        return 1 if slack <= self.support_band and slack < witness else 0

    def _point_rows(self, P: int, qd: np.ndarray, data) -> None:
        """Damper rows at the first P points (``_points``, base frame, fixed to the bodies
        ``_row_body``) along their normals (``_normals``), with right sides from their heights
        (``_heights``): ``A = dt T_s (c + dt ċ)``, ``b = room - T_s (c + dt ċ) qd_k``.

        ``c = n . J_p`` (``n . v_p = n . v_o + (p x n) . omega``) and ``ċ = n . J̇_p``, so that
        ``(c + dt ċ) qd_{k+1}`` is the approach rate at the next step (``J(q_{k+1}) qd_{k+1}``
        to first order, as (26b)'s ``J + dt Jdot``): a motion that keeps a point sliding at
        the clearance (``n . v_p = 0`` all along) stays feasible at speed, and stopping
        (``qd_{k+1} = 0``) still satisfies every row."""
        point, normal = self._points[:P], self._normals[:P]
        J, dJ = data.J, data.dJ  # (6, n) world-frame joint columns (velocity at the origin, omega), d/dt
        support = self._supp[:P]
        np.take(self._support, self._row_body[:P], axis=0, out=support)
        pn = self._nw[:P]
        _cross(point, normal, pn)                          # p x n
        c = self._A[:P]
        np.dot(normal, J[:3], out=c)                       # n . J_v
        cw = self._cw[:P]
        np.dot(pn, J[3:], out=cw)
        c += cw                                            # + (p x n) . J_w
        # ċ = n . J̇_v + (p x n) . J̇_w + (v_p x n) . J_w   (d/dt of J_v - [p]x J_w, p moving)
        qm = self._qm[:P]
        np.multiply(support, qd, out=qm)
        twist = self._twist[:P]
        np.dot(qm, J.T, out=twist)                         # (v_o, omega) of each row's body
        vp = self._vp[:P]
        _cross(twist[:, 3:], point, vp)
        vp += twist[:, :3]                                 # v_p = v_o + omega x p
        cdot = self._cdot[:P]
        np.dot(normal, dJ[:3], out=cdot)
        np.dot(pn, dJ[3:], out=cw)
        cdot += cw
        vn = self._wv[:P]
        _cross(vp, normal, vn)
        np.dot(vn, J[3:], out=cw)
        cdot += cw
        cdot *= self.dt
        c += cdot
        c *= support
        c *= self.braking_time
        rhs, depth = self._room[:P], self._depth[:P]
        np.subtract(self._clear, self._heights[:P], out=depth)
        np.negative(depth, out=rhs)
        np.maximum(rhs, 0.0, out=rhs)
        np.maximum(depth, 0.0, out=depth)
        cq = self._b[:P]
        np.dot(c, qd, out=cq)
        # a convex body's row whose point approaches faster than its room allows (a vertex
        # that just took over as the witness, a row just switched on) keeps TAKEOVER_HOLD of
        # the excess for a cycle, within its room to the clearance itself (_own = h + margin):
        # room = min(max(0, h - clearance), room + TAKEOVER_HOLD max(0, T_s c qd - room - TAKEOVER_FREE));
        # the capsules' rows have _own = h (unchanged)
        held = self._held[:P]
        np.subtract(cq, rhs, out=held)
        held -= TAKEOVER_FREE
        np.maximum(held, 0.0, out=held)
        held *= TAKEOVER_HOLD
        held += rhs
        own = self._own[:P]
        np.subtract(own, self._clear, out=own)
        np.maximum(own, 0.0, out=own)
        np.minimum(held, own, out=rhs)
        np.subtract(rhs, cq, out=self._b[:P])
        c *= self.dt
        self._link[:P] = self._row_body[:P]


    def _vertex_rows(self, dist: PairDistances, sel, links, obst, qd) -> int:
        d_all = dist.distance.reshape(-1)[sel]
        row = 0
        n = self.n
        for j in sorted(set(obst.tolist())):
            mask = obst == j
            lj = links[mask]
            dj = d_all[mask]
            V = self._vertices[j]
            p = len(V)
            P = lj.size
            end = row + 2 * P * p
            J = self._jac[lj]                                       # (P, 2, 3, n): J_a, J_b
            R = self._seg[lj]                                       # (P, 2, 3):    r_a, r_b
            block = self._A[row:end]
            view = block.reshape(P, 2, p, n)
            np.matmul(V, J, out=view)                               # V . J_e
            view -= np.matmul(R[:, :, None, :], J)                  # - r_e . J_e
            rho = self._radius[lj]
            dseg = np.maximum(dj + rho, 0.0)                        # segment-obstacle distance
            clear = self._clear + rho                               # Delta'
            view *= (self.braking_time / np.maximum(dseg, clear))[:, None, None, None]
            rhs = np.maximum(dseg - clear, 0.0)
            self._room[row:end] = np.repeat(rhs, 2 * p)
            self._depth[row:end] = np.repeat(np.maximum(clear - dseg, 0.0), 2 * p)
            np.subtract(self._room[row:end], block @ qd, out=self._b[row:end])
            block *= self.dt
            self._link[row:end] = np.repeat(lj, 2 * p)
            self._obstacle[row:end] = j
            self._vertex[row:end] = self._vertex_index[j][:end - row]
            self._end[row:end] = self._end_index[j][:end - row]
            self._distance[row:end] = np.repeat(dj, 2 * p)
            row = end
        return row


def _cross(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Row-wise a x b (P, 3) into ``out`` (np.cross allocates)."""
    ax, ay, az = a[:, 0], a[:, 1], a[:, 2]
    bx, by, bz = b[:, 0], b[:, 1], b[:, 2]
    out[:, 0] = ay * bz - az * by
    out[:, 1] = az * bx - ax * bz
    out[:, 2] = ax * by - ay * bx
    return out


def rows_of(owner, count: int, rows: SafetyRows | None = None) -> SafetyRows:
    """``owner.rows`` (or ``rows``) made the first ``count`` rows of ``owner``'s buffers (``_A``,
    ``_b``, ...): SafetyConstraints and its native twin share the layout."""
    rows = owner.rows if rows is None else rows
    rows.count = count
    rows.A = owner._A[:count]
    rows.b = owner._b[:count]
    rows.link = owner._link[:count]
    rows.obstacle = owner._obstacle[:count]
    rows.vertex = owner._vertex[:count]
    rows.end = owner._end[:count]
    rows.distance = owner._distance[:count]
    rows.room = owner._room[:count]
    rows.depth = owner._depth[:count]
    return rows
