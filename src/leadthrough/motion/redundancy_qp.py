"""The redundancy QP, eq. (27) as corrected in design.md.

    min 1/2 dt u^T u + (qd - qd_rest)^T u      s.t. J u = J u0, (26c), (26f)

i.e. the smallest |qd_{k+1} - qd_rest| that gives the same task acceleration as the motion
QP's u0. qd_rest = K_rest (q_rest - q) is our addition (K_rest = 0 gives the paper's (27a)):
the smallest joint velocity alone lets the null space wander, and after an obstacle has
pushed the elbow aside nothing would bring it back, so over a session the joints drift to
their limits; a weak pull (1/K_rest = 2 s) to the posture the session started in stops that.
The pull acts while the arm is guided, scaled by ``pull_scale`` in [0, 1] (the controller sets
it from the commanded TCP speed, 0 at rest): a pull at rest would move the joints of an arm
the operator has let go (a Panda whose elbow an obstacle had pushed aside turned joints 1 and 3
back at up to 0.2 rad/s for seconds), and the posture comes back over the next guided motion.
Solved only when the arm is redundant (n > 6).

With effort rows (:attr:`RedundancyQP.torque_rows`, torque_rows.py) the problem keeps them too,
after the obstacle rows, whenever the motion QP's u0 kept them (``held``): u0 is then feasible.
"""

from __future__ import annotations

import numpy as np

from ..qp import QP, QPSolution, make_backend


class RedundancyQP:
    def __init__(self, n: int, dt: float, max_obstacle_rows: int, backend: str, recorder=None):
        self.n = n
        self.qp = QP(n, 6 + max_obstacle_rows + n)
        self.torque_rows = None  # TorqueRows (torque_rows.py), filled by the motion QP's build
        self.qp.H[:] = dt * np.eye(n)
        self._solver = make_backend(backend)
        self._warm: QPSolution | None = None
        self._recorder = recorder
        self.q_rest: np.ndarray | None = None
        self.rest_gain = 0.0
        self.pull_scale = 1.0
        self._pull = np.zeros(n)
        self._Ju0 = np.zeros(6)

    def set_rest_posture(self, q_rest: np.ndarray | None, gain: float) -> None:
        """The posture q_rest [rad] the null space is pulled towards, with gain K_rest [1/s]."""
        self.q_rest = None if q_rest is None else np.array(q_rest, dtype=float)
        self.rest_gain = float(gain)

    def set_pull_scale(self, scale: float) -> None:
        """Scale the pull to the rest posture by ``scale`` in [0, 1] (0: no pull)."""
        self.pull_scale = min(max(float(scale), 0.0), 1.0)

    def reset_warm_start(self) -> None:
        self._warm = None

    def solve(self, J_next: np.ndarray, q: np.ndarray, qd: np.ndarray, u0: np.ndarray,
              u_lower: np.ndarray, u_upper: np.ndarray, obstacle_A: np.ndarray | None,
              obstacle_b: np.ndarray | None, cycle: int = -1) -> QPSolution:
        """J_next = J + dt Jdot at the references (q [rad], qd [rad/s]); u0 the motion QP's
        solution [rad/s^2], which satisfies every constraint of (27)."""
        m_obs = 0 if obstacle_A is None else obstacle_A.shape[0]
        torque = self.torque_rows
        m_torque = self.n if torque is not None and torque.held else 0
        rq = self.qp
        rq.set_rows(6 + m_obs + m_torque)
        rq.g[:] = qd
        gain = self.rest_gain * self.pull_scale
        if gain and self.q_rest is not None:
            np.subtract(self.q_rest, q, out=self._pull)
            self._pull *= gain
            rq.g -= self._pull
        rq.A[:6] = J_next
        np.dot(J_next, u0, out=self._Ju0)
        rq.lower[:6] = self._Ju0
        rq.upper[:6] = self._Ju0
        if m_obs:
            rq.A[6:6 + m_obs] = obstacle_A
            rq.lower[6:6 + m_obs] = -np.inf
            rq.upper[6:6 + m_obs] = obstacle_b
        if m_torque:
            start = 6 + m_obs
            rq.A[start:] = torque.A
            rq.lower[start:] = torque.lower
            rq.upper[start:] = torque.upper
        rq.x_lower[:] = u_lower
        rq.x_upper[:] = u_upper
        sol = self._solver.solve(rq, self._warm)
        if self._recorder is not None:
            self._recorder.record(rq, sol, tag="redundancy", cycle=cycle)
        self._warm = sol if sol.ok else None
        return sol
