"""The motion QP, paper eq. (26): joint accelerations that track the task under the limits.

Variables x = (u, a): u [rad/s^2] the joint accelerations of the step, a the scalar task
acceleration along Gamma [m/s^2 or rad/s^2]::

    min  Qv (sd_{k+1} - sd_ref_{k+1})^2 + Qp (s_{k+1} - s_ref_{k+1})^2 + eps |qd_{k+1}|^2 (26a)
    s.t. (J + dt Jdot) u + Jdot qd = Gamma a + P (Kd edot + Kp e) + ff                   (26b)
         u_inf <= u <= u_sup                          joint limits, JointAccelerationBounds (26c)
         -sd_max <= sd_{k+1} <= sd_max,  -a_max <= a <= a_max          bounds on a   (26d, e)
         |(J qd + dt (Jdot qd + (J + dt Jdot) u))_i| <= v_max, w_max  each twist component (26d)
         d_v . v_{k+1} <= v_max,  d_w . w_{k+1} <= w_max   along the current motion (26d)
         E u <= f                                              obstacle rows, SafetyRows (26f)
         tau_lo - c <= B u <= tau_hi - c              effort limits, TorqueRows (torque_rows.py)

with s_{k+1} = s_k + dt sd_k + dt^2/2 a and sd_{k+1} = sd_k + dt a (so the cost depends on a
only; it is divided by dt^2 to keep H well scaled), P = I - Gamma Gamma^T: the closed-loop
inverse kinematics (Kp, Kd) corrects every direction except Gamma, along which the motion is
a alone. The speed limits bound the norm, not only the components: the two rows along the
current linear and angular velocity directions d_v, d_w hold |v_{k+1}| <= v_max to first
order in the change of direction over one step. This is the decision where the OCR'd (26b)
is silent: with the along-axis error left in the CLIK term the admittance would be tracked
twice. ff is a feed-forward acceleration used only by the 6-D plain mode and by replay. All
quantities are at the *references* (q_ref, qd_ref). The paper's J u becomes (J + dt Jdot) u:
with the reference update (28), (29) the twist of the next cycle is
J(q_{k+1}) qd_{k+1} = J qd + dt (Jdot qd + (J + dt Jdot) u) + O(dt^2), so this is the
acceleration that produces it; the plain J u leaves an O(dt) error per cycle that the CLIK
must then correct (measured: off-axis drift 5x larger over 0.2 m).

The effort rows (n rows after the obstacle rows, only with :attr:`MotionQP.torque_rows` set)
are a "should": when the QP is infeasible with them, :meth:`MotionQP.solve` solves it again
without them before any fallback.

When this QP is infeasible, :class:`~leadthrough.motion.relaxed_qp.RelaxedMotionQP` solves it
with a slack on (26b); :class:`~leadthrough.motion.stage.MotionStage` runs the sequence.
"""

from __future__ import annotations

import math

import numpy as np

from ..qp import QP, QPSolution, make_backend
from .config import MotionConfig
from .task_target import TaskTarget

REGULARIZATION = 1e-6  # eps on |u + qd/dt|^2 = |qd_{k+1}|^2/dt^2 in the dt^2-normalised cost
SPEED_MARGIN = 1e-3  # the linearised speed rows aim this fraction below the limits
TASK_ROWS = 14  # 6 CLIK equalities, 6 twist components, 2 speed norms
CAP_DECELERATION_SHARE = 0.5  # of the task acceleration limit the joints' cap may demand
# [x Qv] the weight pulling a to the cap's bound when the cap is released (see MotionQP.solve)
CAP_RELEASE_WEIGHT = 10.0


class MotionQP:
    """Eq. (26) in preallocated storage, refilled by :meth:`build` every cycle.

    Args:
        n: joints. dt: [s] control period. config: the limits, gains and weights.
        max_obstacle_rows: capacity for (26f). recorder: optional QPRecorder.
    """

    def __init__(self, n: int, dt: float, config: MotionConfig, max_obstacle_rows: int = 0, recorder=None):
        self.n = n
        self.dt = dt
        self.config = config
        self.kp, self.kd = config.clik_kp, config.clik_kd
        self.qp_weight, self.qv_weight = config.weight_position, config.weight_velocity
        self.a_max, self.alpha_max = config.task_acceleration, config.task_angular_acceleration
        self.v_max, self.w_max = config.v_max, config.w_max
        self.max_obstacle_rows = max_obstacle_rows
        self._twist_limit = np.r_[np.full(3, self.v_max), np.full(3, self.w_max)] * (1.0 - SPEED_MARGIN)
        self.qp = QP(n + 1, TASK_ROWS + max_obstacle_rows + n)
        self.torque_rows = None  # TorqueRows (torque_rows.py): the effort rows (attach_torque_rows)
        self._torque_q = None  # [rad] the references' position array the rows are evaluated at
        self._torque_start = -1  # the effort rows' first row this cycle (-1: none)
        self.qp.H[:n, :n] = 2.0 * REGULARIZATION * np.eye(n)
        self._solver = make_backend(config.qp_backend)
        self._warm: QPSolution | None = None
        self._recorder = recorder
        self.rhs = np.zeros(6)  # the right-hand side of (26b)
        self.J_next = np.zeros((6, n))  # J + dt Jdot
        self._tmp6 = np.zeros(6)
        self._pred = np.zeros(6)
        self._direction = np.zeros(3)
        # [m/s^2 or rad/s^2] a's bounds this cycle without the cap; the cap's bound, nan if it
        # did not narrow them
        self._a_lower = self._a_upper = 0.0
        self._cap_target = math.nan

    def reset_warm_start(self) -> None:
        self._warm = None

    def attach_torque_rows(self, rows, q_ref: np.ndarray) -> None:
        """Add the effort rows ``rows`` (TorqueRows), evaluated at the references whose
        position array [rad] (updated in place) is ``q_ref``, to every build."""
        self.torque_rows = rows
        self._torque_q = q_ref

    def build(self, kin, qd: np.ndarray, u_lower: np.ndarray, u_upper: np.ndarray, task: TaskTarget,
              obstacle_A: np.ndarray | None, obstacle_b: np.ndarray | None, cap: float) -> QP:
        """Fill the QP for the kinematics ``kin`` at the references (q, qd [rad/s]), the joint
        bounds (26c) [rad/s^2], the task, the obstacle rows (26f) and the axis speed cap
        [m/s or rad/s]."""
        n, dt = self.n, self.dt
        m_obs = 0 if obstacle_A is None else obstacle_A.shape[0]
        gamma = task.gamma
        has_task = bool(gamma.any())
        # CLIK right-hand side of (26b): P (Kd edot + Kp e) + ff - Jdot qd, P = I - Gamma Gamma^T
        rhs = self.rhs
        np.multiply(task.error, self.kp, out=rhs)
        np.multiply(task.error_dot, self.kd, out=self._tmp6)
        rhs += self._tmp6
        if has_task:
            rhs -= gamma * float(gamma @ rhs)
        rhs += task.feedforward
        rhs -= kin.jdot_qd

        J_next = self.J_next
        np.multiply(kin.Jdot, dt, out=J_next)
        J_next += kin.J
        qp = self.qp
        torque = self.torque_rows
        m_torque = n if torque is not None and torque.update(self._torque_q, qd, u_lower, u_upper) else 0
        if torque is not None and not m_torque:
            torque.held = False
        qp.set_rows(TASK_ROWS + m_obs + m_torque)
        A = qp.A
        A[:6, :n] = J_next
        A[:6, n] = -gamma
        qp.lower[:6] = rhs
        qp.upper[:6] = rhs
        # (26d) on every twist component: J qd + dt (Jdot qd + J u) within the limits
        np.multiply(J_next, dt, out=A[6:12, :n])
        A[6:12, n] = 0.0
        np.multiply(kin.jdot_qd, dt, out=self._pred)
        self._pred += kin.twist
        np.subtract(-self._twist_limit, self._pred, out=qp.lower[6:12])
        np.subtract(self._twist_limit, self._pred, out=qp.upper[6:12])
        self._speed_norm_rows(A, qp, kin.twist)
        if m_obs:
            A[TASK_ROWS:TASK_ROWS + m_obs, :n] = obstacle_A
            A[TASK_ROWS:TASK_ROWS + m_obs, n] = 0.0
            qp.lower[TASK_ROWS:TASK_ROWS + m_obs] = -np.inf
            qp.upper[TASK_ROWS:TASK_ROWS + m_obs] = obstacle_b
        self._torque_start = -1
        if m_torque:
            start = self._torque_start = TASK_ROWS + m_obs
            A[start:, :n] = torque.A
            A[start:, n] = 0.0
            qp.lower[start:] = torque.lower
            qp.upper[start:] = torque.upper
        qp.x_lower[:n] = u_lower
        qp.x_upper[:n] = u_upper
        self._task_cost_and_bounds(qp, task, has_task, qd, cap)
        return qp

    def solve(self, cycle: int = -1) -> QPSolution:
        """Solve the QP last built (warm-started from the last optimal solution)."""
        sol = self._solver.solve(self.qp, self._warm)
        if self._recorder is not None:
            self._recorder.record(self.qp, sol, tag="motion", cycle=cycle)
        start = self._torque_start
        if start >= 0:
            self.torque_rows.held = sol.ok
            if not sol.ok:  # the effort rows are a "should": (26) again without them
                qp = self.qp
                qp.lower[start:] = -np.inf
                qp.upper[start:] = np.inf
                sol = self._solver.solve(qp, None)
                if self._recorder is not None:
                    self._recorder.record(qp, sol, tag="motion", cycle=cycle)
        if not sol.ok and not math.isnan(self._cap_target):
            sol = self._release_cap(cycle)
        self._warm = sol if sol.ok else None
        return sol

    def _release_cap(self, cycle: int) -> QPSolution:
        """The axis speed cap is a "should" too: when (26) is infeasible with the deceleration
        it asks for (a joint at its acceleration bound cannot give it), solve again with a
        within its bounds without the cap, pulled to the cap's bound by CAP_RELEASE_WEIGHT Qv
        (a - bound)^2, so the axis slows as much as the joints allow instead of the tool
        leaving its axis (the relaxed QP, which also starts from this problem)."""
        qp, n = self.qp, self.n
        qp.x_lower[n] = self._a_lower
        qp.x_upper[n] = self._a_upper
        weight = 2.0 * CAP_RELEASE_WEIGHT * self.qv_weight
        qp.H[n, n] += weight
        qp.g[n] -= weight * self._cap_target
        sol = self._solver.solve(qp, None)
        if self._recorder is not None:
            self._recorder.record(qp, sol, tag="motion", cycle=cycle)
        return sol

    def _speed_norm_rows(self, A: np.ndarray, qp: QP, twist: np.ndarray) -> None:
        """Rows 12, 13: d . (predicted twist) <= limit, d the current direction (or none)."""
        n = self.n
        pred = self._pred
        for row, start, limit in ((12, 0, self._twist_limit[0]), (13, 3, self._twist_limit[3])):
            x, y, z = twist[start:start + 3].tolist()
            speed = math.sqrt(x * x + y * y + z * z)
            if speed < 1e-9:
                A[row] = 0.0
                qp.upper[row] = 1.0
                continue
            d = self._direction
            d[0], d[1], d[2] = x / speed, y / speed, z / speed
            np.dot(d, A[6 + start:9 + start, :n], out=A[row, :n])
            A[row, n] = 0.0
            px, py, pz = pred[start:start + 3].tolist()
            qp.upper[row] = limit - (d[0] * px + d[1] * py + d[2] * pz)

    def _task_cost_and_bounds(self, qp: QP, task: TaskTarget, has_task: bool, qd: np.ndarray,
                              cap: float) -> None:
        n, dt = self.n, self.dt
        self._cap_target = math.nan
        if not has_task:
            qp.H[n, n] = 1.0
            qp.g[n] = 0.0
            qp.x_lower[n] = 0.0
            qp.x_upper[n] = 0.0
            np.multiply(qd, 2.0 * REGULARIZATION / dt, out=qp.g[:n])
            return
        qv, qpw = self.qv_weight, self.qp_weight
        d1 = task.sigma_dot - task.sigma_dot_ref  # sd_{k+1} - sd_ref = dt a + d1
        d2 = task.sigma + dt * task.sigma_dot - task.sigma_ref  # s_{k+1} - s_ref = dt^2/2 a + d2
        # cost / dt^2 = Qv (a + d1/dt)^2 + Qp (dt/2 a + d2/dt)^2
        qp.H[n, n] = 2.0 * (qv + qpw * 0.25 * dt * dt)
        qp.g[n] = 2.0 * (qv * d1 / dt + qpw * 0.5 * d2)
        np.multiply(qd, 2.0 * REGULARIZATION / dt, out=qp.g[:n])
        a_max = self.alpha_max if task.rotational else self.a_max
        sd_max = (self.w_max if task.rotational else self.v_max) * (1.0 - SPEED_MARGIN)
        lo = max(-a_max, (-sd_max - task.sigma_dot) / dt)
        hi = min(a_max, (sd_max - task.sigma_dot) / dt)
        if lo > hi:  # faster than the limit already (e.g. the limit was lowered): brake
            lo = hi = -a_max if task.sigma_dot > 0 else a_max
        # the joints' cap is a "should": it may ask for at most half the deceleration, so it
        # never makes the QP infeasible on its own
        soft = CAP_DECELERATION_SHARE * a_max
        self._a_lower, self._a_upper = lo, hi
        capped_hi = min(hi, max((cap - task.sigma_dot) / dt, -soft))
        capped_lo = max(lo, min((-cap - task.sigma_dot) / dt, soft))
        if capped_lo > capped_hi:
            capped_lo = capped_hi = 0.5 * (capped_lo + capped_hi)
        if capped_lo > lo:  # the cap's bound, for _release_cap
            self._cap_target = capped_lo if capped_hi == hi else 0.5 * (capped_lo + capped_hi)
        elif capped_hi < hi:
            self._cap_target = capped_hi
        qp.x_lower[n] = capped_lo
        qp.x_upper[n] = capped_hi
