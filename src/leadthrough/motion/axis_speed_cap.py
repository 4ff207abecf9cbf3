"""The fastest speed along the task axis the joints can follow (a decision of ours, see
docs/decisions.md, "An axis speed cap near singularities and joint limits")."""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg.lapack import dposv as _dposv

from .task_target import TaskTarget

AXIS_SPEED_SHARE = 0.5  # of each joint's velocity / braking room the axis motion may use
ROW_ROOM = 0.002  # [m] obstacle rows with less room than this shape the axis's joint motion
ROW_DAMPING = 1e-8  # regularisation of the constrained joint motion (see update)
ROW_CONFLICT = 0.1  # relative residual above which the rows block the axis motion
ROW_HOLDABLE = 1e-6  # |N a^T|^2 / |a|^2 below which the null space cannot hold a row
ROW_SHARE = 0.9  # of a row's binding speed along the joint motion that the axis may use
BRAKING_SHARE = 0.8  # of the deceleration the cap may ask that its joints' stopping speeds assume


class AxisSpeedCap:
    """For the minimum-norm joint motion w = J^+ Gamma per unit of axis speed (qd = w sd):

    - velocity: |w_i| sd <= share qd_max_i, and <= the speed from which joint i still stops
      before the limit it is heading for, v_i with v_i^2 / (2 a_i) + dt v_i = room_i -
      dt^2 qdd_max_i (the discrete references' braking distance, one step of travel before
      the cap acts, and twice the worst-case step of the joint bounds (26c)), with
      a_i = |w_i| a the deceleration the joint gets when the axis brakes as hard as the cap
      may ask and every joint can follow, a = min(deceleration, min_j share qdd_max_j / |w_j|);
    - acceleration: following the axis at constant speed takes qdd = (dw/ds) sd^2, so
      sd <= sqrt(share qdd_max_i / |dw_i/ds|), dw/ds from the last two cycles.

    Near a singularity for the axis direction w and dw/ds grow without bound, so the cap falls
    to zero early enough for the TCP to slow down on its axis, instead of needing joint
    accelerations no joint has (which leaves only the relaxed QP: the tool would leave its
    axis). Moving away, the cap opens again.

    Near obstacles (``rows_A``, ``rows_room``: the cycle's obstacle rows ``A u <= b`` and their
    room at rest [m]) the joint motion is not J^+ Gamma: the rows with almost no room
    (< ``ROW_ROOM``) that J^+ Gamma would violate (it moves their points towards the obstacle)
    must hold as equalities, ``c_i w = 0``. A link sliding with a face at the clearance locks a
    degree of freedom this way (the Panda's wrist against a wall fixes joint 7), and what is
    left of the arm may be close to a singularity of its own (joints 1 and 3 aligned), where
    following the axis takes joint speeds far above J^+ Gamma's: the null space "whirls" until
    the joints reach their limits. So w is the smallest joint motion with J w = Gamma and those
    rows kept, ``w = argmin |[J; C] w - [Gamma; 0]|^2 + eps |w|^2``. A row is kept once the
    axis's current speed reaches its binding speed along J^+ Gamma (room dt / (A w), 0 for a row
    with no room): below it the motion QP leaves the row slack and moves the joints as before,
    and holding it already took out of w a wrist joint the QP was still turning towards its
    limit (campaign seed 40240, TIAGo arm). If the rows and the axis
    cannot both hold (the obstacle blocks the axis), the cap is the speed at which those rows'
    dampers would stop the axis motion itself (room / (c_i w) per row), so that the axis slows
    down along itself before the rows bind.

    The rows with room (>= ``ROW_ROOM``) that w would make bind below that cap are looked at
    one by one (:meth:`_row_holds`): the axis may go as fast as the null space can hold the row
    at its damper's speed within the joints' velocity share (the elbow moved aside), and at
    least ``ROW_SHARE`` of the row's binding speed along w (the axis slows along itself before
    a row that the null space cannot help binds, with room for its approach per unit speed to
    jump within a cycle). w itself ignored the redundancy: a cap at the rows' binding speed
    along w stopped motions the null space handles, and no cap let the null space hold a row
    at full axis speed until the row tightened within a cycle (campaign seeds 10614 xarm7,
    10957 ur5, 10217 panda).

    Args:
        q_min, q_max [rad]: the position limits the joints must stop before (+-inf: none).
        qd_max [rad/s], qdd_max [rad/s^2]: the joints' velocity and acceleration limits.
        dt [s]: the control period (the obstacle rows act on qd_{k+1} = qd_k + dt u).
        braking_time [s]: T_s of the obstacle rows (19) (``SafetyConfig.braking_time``): a
            row's room falls at (its approach per unit speed / T_s) times the axis speed.
    """

    def __init__(self, q_min, q_max, qd_max, qdd_max, dt: float = 0.004, braking_time: float = 0.2):
        self.dt = float(dt)
        self.braking_time = float(braking_time)
        self.q_min = np.asarray(q_min, dtype=float)
        self.q_max = np.asarray(q_max, dtype=float)
        qd_max = np.asarray(qd_max, dtype=float)
        qdd_max = np.asarray(qdd_max, dtype=float)
        n = qd_max.size
        self._qd_share = AXIS_SPEED_SHARE * qd_max
        self._qdd_share = AXIS_SPEED_SHARE * qdd_max
        self._step_margin = self.dt * self.dt * qdd_max  # [rad] twice (26c)'s worst-case step (_joint_cap)
        self._JJt = np.zeros((6, 6))
        self._w = np.zeros(n)
        self._last_w = np.zeros(n)
        self._dw = np.zeros(n)
        self._absw = np.zeros(n)
        self._cap = np.zeros(n)
        self._room = np.zeros(n)
        self._decel = np.zeros(n)
        self._cap_tmp = np.zeros(n)
        self._last_sigma = 0.0
        self._has_last_w = False
        self._normal = np.zeros((n, n))
        self._rhs = np.zeros(n)
        self._rows = np.zeros((0, n))
        self._eye_eps = ROW_DAMPING * np.eye(n)
        self._w_held = np.zeros(n)
        self._k_row = np.zeros(n)
        self._h_row = np.zeros(n)
        self._absh_row = np.zeros(n)
        self._side_row = np.zeros(n)
        self._end_row = np.zeros(n)
        self._ja_row = np.zeros(6)
        self._has_held = False

    def reset(self) -> None:
        """Forget the history (dw/ds) of the last axis."""
        self._has_last_w = False

    def update(self, J: np.ndarray, q: np.ndarray, task: TaskTarget, deceleration: float,
               rows_A: np.ndarray | None = None, rows_room: np.ndarray | None = None) -> float:
        """The cap [m/s or rad/s] for the TCP Jacobian J (6, n) at the joint positions q [rad];
        ``deceleration`` [m/s^2 or rad/s^2]: the most the cap may ask the axis to brake;
        ``rows_A`` (m, n), ``rows_room`` (m,) [m]: the obstacle rows of the cycle (or None)."""
        JJt = self._JJt
        np.dot(J, J.T, out=JJt)
        JJt.flat[::7] += 1e-10
        _, x, info = _dposv(JJt, task.gamma)  # (J J^T)^-1 Gamma, J J^T symmetric positive
        if info != 0:
            return 0.0
        w = self._w
        np.dot(J.T, x, out=w)
        direction = task.sigma_dot_ref if task.sigma_dot_ref != 0.0 else task.sigma_dot
        limit = self._joint_cap(w, q, direction, deceleration)
        if rows_A is not None and rows_A.shape[0]:
            # near obstacles: either w at the speed the blocking rows' dampers allow, or the
            # motion that keeps those rows at its own joint cap, whichever is faster
            row_cap = self._constrained_motion(J, task.gamma, w, rows_A, rows_room,
                                               -1.0 if direction < 0.0 else 1.0, abs(task.sigma_dot))
            if row_cap < limit:
                held = self._w_held
                held_cap = self._joint_cap(held, q, direction, deceleration) if self._has_held else 0.0
                if held_cap > row_cap:
                    w[:] = held
                    limit = held_cap
                else:
                    limit = row_cap
            limit = min(limit, self._row_holds(J, w, q, direction, deceleration, rows_A, rows_room, limit))
        ds = task.sigma - self._last_sigma
        moved = abs(ds) > 1e-7
        if self._has_last_w and moved:
            curvature = self._dw
            np.subtract(w, self._last_w, out=curvature)
            np.abs(curvature, out=curvature)
            curvature /= abs(ds)
            curvature += 1e-300
            np.divide(self._qdd_share, curvature, out=curvature)
            limit = min(limit, math.sqrt(float(curvature.min())))
        if moved or not self._has_last_w:
            self._last_w[:] = w
            self._last_sigma = task.sigma
            self._has_last_w = True
        return limit

    def _joint_cap(self, w: np.ndarray, q: np.ndarray, direction: float, deceleration: float) -> float:
        """The axis speed at which the joint motion w per unit axis speed stays within the
        velocity share and the braking room of every joint."""
        absw = self._absw
        np.abs(w, out=absw)
        absw += 1e-300  # a joint the axis does not move has no limit
        cap = self._cap
        np.copyto(cap, self._qd_share)
        if direction != 0.0:
            # room to the limit each joint is heading for, and the speed that still stops there
            room = self._room
            heading_up = (w > 0.0) == (direction > 0.0)
            np.subtract(self.q_max, q, out=room)
            np.copyto(room, q - self.q_min, where=~heading_up)
            np.maximum(room, 0.0, out=room)
            # the axis brakes at most as hard as the cap may ask and as every joint's share of
            # its acceleration limit allows (|w_j| a <= share qdd_max_j); each joint then slows
            # at |w_i| times that. A joint's own limit alone (min(|w_i| a, share qdd_max_i))
            # assumed the axis could brake at ``deceleration`` when another joint could not
            # follow: near its limit the wrist needed the axis to stop faster than the shoulder
            # can (TALOS arm, joint 1 at 2 rad/s^2), the motion QP became infeasible and the
            # relaxed one took the tool 2.2 mm off its axis (campaign seed 1074).
            # The stop is planned at BRAKING_SHARE of ``deceleration``, the most the motion QP
            # lets the cap ask: an axis that meets the curve while it falls faster than its
            # own deceleration (|w_i| grows along the axis, and the discrete curve falls at
            # a qd_i / (v_i + a_i dt), faster when the joint is above it) stayed above it at
            # full ``deceleration`` and fell behind ever more, until (26c) demanded full
            # braking of the joint: the relaxed QP took the tool off its axis (z1 joint 4,
            # campaign seeds 10463, 10839). The share left lets the axis catch up.
            decel = self._decel
            np.divide(self._qdd_share, absw, out=decel)
            axis = min(deceleration * BRAKING_SHARE, float(decel.min()))
            np.multiply(absw, axis, out=decel)
            # v^2 + 2 a_i dt v = 2 a_i (room - dt^2 qdd_max): the continuous sqrt(2 a_i room)
            # ignored the step the joint still travels at v and the worst-case step
            # dt^2/2 qdd_max that the bounds (26c) keep free, both of which dominate the last
            # millimetre of room: the axis followed the cap to where (26c) demanded full
            # braking of a joint (Panda joint 4, z1 joint 4: campaign seeds 1017, 1023), (26b)
            # could no longer hold and the relaxed QP took the tool 0.2 mm off its axis. Twice
            # that step: a joint the cap stops at room dt^2/2 qdd_max is frozen by (26c) (no
            # braking room left), and the CLIK, which must move it by nanometres to hold the
            # pose, needed the relaxed QP every cycle (TALOS arm wrist, seed 1074: 37 cycles)
            room -= self._step_margin
            np.maximum(room, 0.0, out=room)
            room *= decel
            room *= 2.0
            decel *= self.dt  # a_i dt [rad/s]
            np.multiply(decel, decel, out=self._cap_tmp)
            room += self._cap_tmp
            np.sqrt(room, out=room)
            room -= decel
            np.minimum(cap, room, out=cap)  # (continuous joints: inf room, no effect)
        cap /= absw
        return float(cap.min())

    def _row_holds(self, J, w, q, direction: float, deceleration: float, rows_A, rows_room,
                   limit: float) -> float:
        """The cap that the rows with room (>= ``ROW_ROOM``) set, each on its own. Row i,
        ``c w sd <= room`` (c = A_i / dt), binds along w at ``sd_i = room / (c w)``; faster, the
        null space must take the rest, ``qd = w sd - (c w sd - room) k`` with ``k = N c^T /
        (c N c^T)``, ``N = I - J^+ J`` (the smallest change that keeps J qd and holds the row
        at its damper's speed): ``qd = h sd + room k``, h = w - (c w) k. The row's cap is the
        fastest sd at which that motion stays within the joints' velocity share
        (``|h_j sd + room k_j| <= share_j``) and its joint cap, and at least ``ROW_SHARE`` of
        sd_i (the axis itself slows before the row binds when the null space cannot help:
        a witness point jumping raised a row's c w by 16 % in one cycle, campaign seed 10957
        ur5). Only rows whose ``ROW_SHARE sd_i`` is below ``limit`` are looked at.

        That share falls with the row's room: the row is T_s times the point's approach
        (``c = T_s n . J_p``), so the room falls at ``(c w / T_s) sd``, sd_i at ``sd / T_s`` and
        the share at ``ROW_SHARE sd / T_s`` [m/s^2], faster than the axis can brake once
        ``ROW_SHARE sd > a T_s`` (a: the deceleration the cap
        plans its joints' stops with, :meth:`_joint_cap`). Above ``v* = a T_s / ROW_SHARE``
        the bound is the braking curve that meets it there: ``v^2 + 2 a dt v = v*^2 + 2 a T_s
        (sd_i - v* / ROW_SHARE)`` (constant deceleration a over the axis travel T_s sd_i the
        room allows, one step of travel before the cap acts). The TALOS arm's shoulder (2
        rad/s^2, 3.4 rad per m of axis) let the axis brake at 0.6 m/s^2 while the share of a
        row 4.4 cm away fell at 0.94 m/s^2: 67 relaxed cycles (campaign seed 10074).

        The share holds on both sides: joint j allows ``sd`` in ``[(-share_j - s_j room k_j) /
        |h_j|, (share_j - s_j room k_j) / |h_j|]`` (s_j = +-1, the sign of h_j; +0 counts as
        positive, so a joint with h_j = 0 allows every sd or none). The hold's speed is the
        smallest upper end, capped by its joint cap; a row whose hold at that speed is below
        some joint's lower end (the null space's room k_j itself exceeds the share against h_j:
        no sd holds the row) is not held, and its cap stays ``ROW_SHARE sd_i``."""
        cap = math.inf
        sign = -1.0 if direction < 0.0 else 1.0
        w_norm = math.sqrt(float(w @ w))
        # the deceleration the axis plans with (as in _joint_cap), and the speed up to which
        # it can follow a falling share
        absw = self._absw
        np.abs(w, out=absw)
        absw += 1e-300
        np.divide(self._qdd_share, absw, out=self._decel)
        brake = min(deceleration * BRAKING_SHARE, float(self._decel.min()))
        tb = self.braking_time
        v_star = brake * tb / ROW_SHARE
        adt = brake * self.dt
        k = self._k_row
        h = self._h_row
        absh = self._absh_row
        side = self._side_row
        ja = self._ja_row
        end = self._end_row
        for i in range(rows_A.shape[0]):
            room = float(rows_room[i])
            if not room >= ROW_ROOM:
                continue
            a = rows_A[i]
            approach = float(a @ w) * sign
            scale = math.sqrt(float(a @ a)) + 1e-300
            if not approach > 1e-9 * scale * w_norm:
                continue
            binding = room * self.dt / approach  # sd_i
            bound = ROW_SHARE * binding  # sd <= share room dt / (A w)
            if bound > v_star:  # the braking curve that meets the falling share at v*
                reach = v_star * v_star + 2.0 * brake * tb * (binding - v_star / ROW_SHARE)
                bound = min(bound, math.sqrt(adt * adt + reach) - adt)
            if not bound < limit:
                continue
            # N a^T = a^T - J^T (J J^T)^-1 J a^T
            np.dot(J, a, out=ja)
            _, y, info = _dposv(self._JJt, ja)
            np.dot(J.T, y, out=k)
            np.subtract(a, k, out=k)
            na = float(k @ a)  # a N a^T = |N a^T|^2
            if info == 0 and na > ROW_HOLDABLE * scale * scale:
                k *= self.dt / na  # kappa = N c^T / (c N c^T): c kappa = 1, J kappa = 0
                np.multiply(k, approach / self.dt, out=h)
                np.multiply(w, sign, out=absh)
                np.subtract(absh, h, out=h)  # h = sign w - (c w sign) kappa
                np.abs(h, out=absh)
                absh += 1e-300
                np.copysign(1.0, h, out=side)
                side *= k
                side *= room  # s_j room k_j
                np.subtract(self._qd_share, side, out=end)
                end /= absh
                speed = float(end.min())  # the smallest upper end
                np.negative(self._qd_share, out=end)
                end -= side
                end /= absh
                floor = float(end.max())  # the largest lower end
                if speed > 0.0:
                    np.multiply(k, room / speed, out=side)
                    h += side
                    h *= sign  # the joint motion per unit sd at that speed
                    held = min(speed, self._joint_cap(h, q, direction, deceleration))
                    if held >= floor:
                        bound = max(bound, held)
            cap = min(cap, bound)
        return cap

    def _constrained_motion(self, J, gamma, w, rows_A, rows_room, sign: float, speed: float) -> float:
        """For the near obstacle rows that w (J^+ Gamma) would violate: the axis speed their
        dampers allow along w (inf if none), and into ``_w_held`` the smallest joint motion
        that keeps those of them that bind at the axis speed ``speed`` [m/s or rad/s]
        (``_has_held`` False if there is none)."""
        self._has_held = False
        near = rows_room < ROW_ROOM
        if not near.any():
            return math.inf
        A = rows_A[near]
        approach = A @ w
        approach *= sign
        scale = np.sqrt(np.einsum("ij,ij->i", A, A)) + 1e-300
        hit = approach > 1e-9 * scale * math.sqrt(float(w @ w))
        if not hit.any():
            return math.inf
        # row: (A / dt) qd <= room, qd = w sd  ->  sd <= room dt / (A w)
        binding = rows_room[near][hit] / approach[hit]
        row_cap = float(np.min(binding)) * self.dt
        binding *= self.dt
        bind = binding <= speed
        if not bind.any():
            return row_cap
        C = (A[hit] / scale[hit, None])[bind]  # unit rows: c_i w = 0 to hold
        N = self._normal
        np.dot(J.T, J, out=N)
        N += C.T @ C
        N += self._eye_eps
        np.dot(J.T, gamma, out=self._rhs)
        _, x, info = _dposv(N, self._rhs)
        if info == 0 and float(np.linalg.norm(J @ x - gamma)) + float(np.linalg.norm(C @ x)) < ROW_CONFLICT:
            self._w_held[:] = x
            self._has_held = True
        return row_cap
