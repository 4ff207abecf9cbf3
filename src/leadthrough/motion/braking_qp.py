"""Braking, the last fallback when the motion QP has no solution even relaxed.

Brake as close to ``-qd/dt`` as the joint bounds (26c) and the obstacle rows (26f) allow:
min |u + qd/dt|^2 s.t. (26c), (26f). If the rows cannot all be kept within the bounds (a link
already approaching faster than the bounds can undo in one step), they are softened,
E u <= f + s with s >= 0 weighted 1e8, so the arm brakes while giving up as little clearance
as possible; only a solver failure leaves per-joint braking (:func:`brake_joints`).
"""

from __future__ import annotations

import numpy as np

from ..qp import QP, make_backend

SOFT_ROW_WEIGHT = 1e8


def brake_joints(qd: np.ndarray, dt: float, u_lower: np.ndarray, u_upper: np.ndarray,
                 out: np.ndarray) -> np.ndarray:
    """Every joint towards rest as fast as its bounds allow, without overshooting zero:
    u = clip(-qd / dt, u_inf, u_sup) [rad/s^2] (the bounds of (26c) always allow braking)."""
    np.multiply(qd, -1.0 / dt, out=out)
    np.clip(out, u_lower, u_upper, out=out)
    return out


def brake_reference(q_ref: np.ndarray, qd_ref: np.ndarray, u: np.ndarray, dt: float, u_lower: np.ndarray,
                    u_upper: np.ndarray) -> bool:
    """One period of a reference braking to rest (:func:`brake_joints`), integrated in place
    by eqs. (28), (29): q_ref [rad], qd_ref [rad/s], u [rad/s^2]. True once it is at rest."""
    brake_joints(qd_ref, dt, u_lower, u_upper, u)
    q_ref += dt * qd_ref + (0.5 * dt * dt) * u
    qd_ref += dt * u
    if not np.abs(qd_ref).max() > 1e-12:
        qd_ref[:] = 0.0
        return True
    return False


class BrakingQP:
    def __init__(self, n: int, dt: float, max_obstacle_rows: int, backend: str, recorder=None):
        self.n = n
        self.dt = dt
        self.qp = QP(n + max_obstacle_rows, max_obstacle_rows)
        self.qp.H[:] = SOFT_ROW_WEIGHT * np.eye(n + max_obstacle_rows)
        self.qp.H[:n, :n] = np.eye(n)
        self._solver = make_backend(backend)
        self._recorder = recorder

    def solve(self, qd, u_lower, u_upper, obstacle_A, obstacle_b, out: np.ndarray, cycle: int = -1) -> float:
        """Fill ``out`` with the braking accelerations [rad/s^2]; returns the solver time [s]."""
        n = self.n
        m_obs = 0 if obstacle_A is None else obstacle_A.shape[0]
        time_used = 0.0
        for soft in (False, True):
            bq = self.qp
            bq.set_rows(m_obs)
            np.multiply(qd, 1.0 / self.dt, out=bq.g[:n])
            bq.x_lower[:n] = u_lower
            bq.x_upper[:n] = u_upper
            bq.x_lower[n:] = 0.0
            bq.x_upper[n:] = np.inf if soft else 0.0
            if m_obs:
                bq.A[:, :n] = obstacle_A
                bq.A[:, n:n + m_obs] = -np.eye(m_obs)
                bq.A[:, n + m_obs:] = 0.0
                bq.lower[:] = -np.inf
                bq.upper[:] = obstacle_b
            bq.x_upper[n + m_obs:] = 0.0  # slacks of rows not in use this cycle
            sol = self._solver.solve(bq, None)
            if self._recorder is not None:
                self._recorder.record(bq, sol, tag="brake", cycle=cycle)
            time_used += sol.solve_time
            if sol.ok:
                out[:] = sol.x[:n]
                return time_used
            if not m_obs:
                break
        brake_joints(qd, self.dt, u_lower, u_upper, out)
        return time_used
