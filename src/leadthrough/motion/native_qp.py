"""The QPs of the motion stage in the native core: the interfaces of
:class:`~leadthrough.motion.motion_qp.MotionQP`,
:class:`~leadthrough.motion.relaxed_qp.RelaxedMotionQP`,
:class:`~leadthrough.motion.braking_qp.BrakingQP` and
:class:`~leadthrough.motion.redundancy_qp.RedundancyQP` (which stay the specification), built
and solved in C++ (``src/native/motion_qp.cpp`` ... ``redundancy_qp.cpp``) with DAQP's C code
(:mod:`leadthrough.qp.native`). Their ``qp`` are views of the C++ problems; the recorder
receives the same problems and solutions as from the Python classes.
``MotionStage(..., backend="native")`` uses these when ``qp_backend`` is ``"daqp"``.
Each ``qp`` takes over the C++ problem's row count when read (the one-call stage,
``native_stage.py``, builds them without these adapters).
"""

from __future__ import annotations

import numpy as np

from ..qp.native import NativeQP, solution
from ..qp.problem import QP, QPSolution
from ..robot.native import load_native
from .config import MotionConfig
from .motion_qp import TASK_ROWS
from .task_target import TaskTarget


def _synced(self) -> NativeQP:
    """The C++ problem as built last (its row count taken over)."""
    return self._qp.sync_rows()


class NativeMotionQP:
    """Eq. (26); same arguments and attributes as MotionQP."""

    qp = property(_synced)

    def __init__(self, n: int, dt: float, config: MotionConfig, max_obstacle_rows: int = 0, recorder=None):
        self.n = n
        self.dt = dt
        self.config = c = config
        self.max_obstacle_rows = max_obstacle_rows
        self._core = load_native().MotionQP(n, dt, c.clik_kp, c.clik_kd, c.weight_position, c.weight_velocity,
                                            c.task_acceleration, c.task_angular_acceleration, c.v_max, c.w_max,
                                            max_obstacle_rows)
        self._qp = NativeQP.over(self._core.qp)
        self.J_next = self._core.view_J_next()
        self.rhs = self._core.view_rhs()
        self._recorder = recorder

    def reset_warm_start(self) -> None:
        self._core.reset_warm_start()

    def build(self, kin, qd: np.ndarray, u_lower: np.ndarray, u_upper: np.ndarray, task: TaskTarget,
              obstacle_A: np.ndarray | None, obstacle_b: np.ndarray | None, cap: float) -> QP:
        """See MotionQP.build."""
        self._core.build(kin.J, kin.Jdot, kin.jdot_qd, kin.twist, qd, u_lower, u_upper, task.gamma, task.error,
                         task.error_dot, task.feedforward, bool(task.rotational), task.sigma, task.sigma_dot,
                         task.sigma_ref, task.sigma_dot_ref, obstacle_A, obstacle_b, cap)
        return self._qp.sync_rows()

    def solve(self, cycle: int = -1) -> QPSolution:
        sol = solution(self._core.solve())
        if self._recorder is not None:
            self._recorder.record(self.qp, sol, tag="motion", cycle=cycle)
        return sol


class NativeRelaxedMotionQP:
    """(26) with the slack on (26b); same arguments and methods as RelaxedMotionQP."""

    qp = property(_synced)

    def __init__(self, n: int, max_rows: int, backend: str = "daqp", recorder=None):
        self.n = n
        self._core = load_native().RelaxedMotionQP(n, max_rows)
        self._qp = NativeQP.over(self._core.qp)
        self._first_qp = NativeQP.over(self._core.first_qp)
        self._strict: NativeQP | None = None  # a native copy of a Python strict QP
        self._recorder = recorder

    def solve(self, strict: QP, cycle: int = -1) -> QPSolution:
        core_strict = getattr(strict, "core", None)
        if core_strict is None:  # a Python QP (tests): copied into native storage
            if self._strict is None or self._strict.max_rows < strict.m:
                self._strict = NativeQP(self.n + 1, strict.m)
            copy = self._strict
            copy.set_rows(strict.m)
            copy.H[:] = strict.H
            copy.g[:] = strict.g
            copy.A[:] = strict.A
            copy.bounds_and_rows_lower[:] = strict.bounds_and_rows_lower
            copy.bounds_and_rows_upper[:] = strict.bounds_and_rows_upper
            core_strict = copy.core
        core = self._core
        core.solve(core_strict)
        first = solution(core.first)
        second_ran = core.solved_second
        if self._recorder is not None:
            self._recorder.record((self._first_qp if second_ran else self.qp).sync_rows(), first, tag="relaxed",
                                  cycle=cycle)
        if not second_ran:
            return first
        second = solution(core.second)
        if self._recorder is not None:
            self._recorder.record(self.qp.sync_rows(), second, tag="relaxed_tracking", cycle=cycle)
        return second if second.ok else first

    def slack(self, sol: QPSolution) -> float:
        """[m/s^2 or rad/s^2] norm of the slack of an optimal solution."""
        return float(np.linalg.norm(sol.x[self.n + 1:]))


class NativeBrakingQP:
    """The braking fallback; same arguments and methods as BrakingQP."""

    qp = property(_synced)

    def __init__(self, n: int, dt: float, max_obstacle_rows: int, backend: str = "daqp", recorder=None):
        self.n = n
        self.dt = dt
        self._core = load_native().BrakingQP(n, dt, max_obstacle_rows)
        self._qp = NativeQP.over(self._core.qp)
        self._attempt_qps = (NativeQP.over(self._core.attempt_qp(0)), self._qp)
        self._recorder = recorder

    def solve(self, qd, u_lower, u_upper, obstacle_A, obstacle_b, out: np.ndarray, cycle: int = -1) -> float:
        """Fill ``out`` with the braking accelerations [rad/s^2]; returns the solver time [s]."""
        core = self._core
        time_used = core.solve(qd, u_lower, u_upper, obstacle_A, obstacle_b, out)
        if self._recorder is not None:
            attempts = core.attempts
            for k in range(attempts):
                qp = self._attempt_qps[k] if attempts == 2 else self.qp
                self._recorder.record(qp.sync_rows(), solution(core.attempt_solution(k)), tag="brake", cycle=cycle)
        return time_used


class NativeRedundancyQP:
    """Eq. (27); same arguments, attributes and methods as RedundancyQP."""

    qp = property(_synced)

    def __init__(self, n: int, dt: float, max_obstacle_rows: int, backend: str = "daqp", recorder=None):
        self.n = n
        self._core = load_native().RedundancyQP(n, dt, max_obstacle_rows)
        self._qp = NativeQP.over(self._core.qp)
        self._recorder = recorder
        self.q_rest: np.ndarray | None = None
        self.rest_gain = 0.0

    def set_rest_posture(self, q_rest: np.ndarray | None, gain: float) -> None:
        self.q_rest = None if q_rest is None else np.array(q_rest, dtype=float)
        self.rest_gain = float(gain)
        self._core.set_rest_posture(self.q_rest, self.rest_gain)

    def set_pull_scale(self, scale: float) -> None:
        self._core.set_pull_scale(float(scale))

    pull_scale = property(lambda self: self._core.pull_scale)

    def reset_warm_start(self) -> None:
        self._core.reset_warm_start()

    def solve(self, J_next: np.ndarray, q: np.ndarray, qd: np.ndarray, u0: np.ndarray,
              u_lower: np.ndarray, u_upper: np.ndarray, obstacle_A: np.ndarray | None,
              obstacle_b: np.ndarray | None, cycle: int = -1) -> QPSolution:
        sol = solution(self._core.solve(J_next, q, qd, u0, u_lower, u_upper, obstacle_A, obstacle_b))
        if self._recorder is not None:
            self._recorder.record(self.qp.sync_rows(), sol, tag="redundancy", cycle=cycle)
        return sol


def native_qps():
    """(MotionQP, RelaxedMotionQP, RedundancyQP, BrakingQP) of the native core."""
    return NativeMotionQP, NativeRelaxedMotionQP, NativeRedundancyQP, NativeBrakingQP


__all__ = ["NativeBrakingQP", "NativeMotionQP", "NativeRedundancyQP", "NativeRelaxedMotionQP", "TASK_ROWS",
           "native_qps"]
