"""DAQP's C code in the native core (``src/native/qp.cpp``) behind the package's QP interface.

* :class:`NativeQP`: a :class:`~leadthrough.qp.problem.QP` whose arrays are views of a C++ QP
  (``core``), so the compiled QPs of the motion stage and Python (the recorder, the tests) see
  the same storage.
* :class:`NativeDaqpBackend`: :class:`~leadthrough.qp.backends.DaqpBackend` with the library
  call made from C++: the same DAQP version (the pinned sdist's C sources compiled into the
  module, ``cmake/daqp.cmake``), the same settings, status map, verification and warm-start
  rule; ``solve_time`` [s] is the daqp_quadprog call alone, timed in C++. Only the defaults of
  the DAQP settings are available (``verify`` and ``feasibility_tol`` may be set).

DAQP's per-call workspace lives in an arena the C++ backend allocates once (its
malloc/calloc/free are redirected at compile time, ``src/native/daqp_arena.h``): a solve makes
no heap allocation.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .. import _checks
from ..errors import ConfigError
from ..robot.native import load_native
from .backends import DaqpBackend, QPBackend
from .problem import QP, QPSolution, QPStatus

STATUSES = (QPStatus.OPTIMAL, QPStatus.INFEASIBLE, QPStatus.UNBOUNDED, QPStatus.ITERATION_LIMIT,
            QPStatus.NUMERICAL_ERROR)  # the order of the C++ enum QPStatus


class NativeQP(QP):
    """A QP over the storage of a C++ ``_native.QP`` (``core``; made if not given)."""

    __slots__ = ("core",)

    def __init__(self, n_vars: int, max_rows: int = 0, core=None):
        if core is None:
            core = load_native().QP(_checks.integer("QP.n_vars", n_vars, minimum=1),
                                    _checks.integer("QP.max_rows", max_rows, minimum=0))
        self.core = core
        n = self._n = core.n
        self._max_rows = core.max_rows
        self._H = core.view_H()
        self._g = core.view_g()
        self._A_buf = core.view_A()
        self._bl_buf = core.view_bl()
        self._bu_buf = core.view_bu()
        self._x_lower = self._bl_buf[:n]
        self._x_upper = self._bu_buf[:n]
        self._m = -1
        self.set_rows(core.m)

    @classmethod
    def over(cls, core) -> "NativeQP":
        """The QP of an existing C++ QP (a native motion QP's, say)."""
        return cls(core.n, core.max_rows, core)

    def set_rows(self, m: int) -> None:
        if m == self._m:
            return
        super().set_rows(m)
        self.core.set_rows(self._m)

    def sync_rows(self) -> "NativeQP":
        """Take over the row count the C++ side set (after a native build)."""
        QP.set_rows(self, self.core.m)
        return self


def solution(core_solution, backend: str = "daqp") -> QPSolution:
    """A Python QPSolution holding copies of a C++ one."""
    x, dual, status, objective, iterations, solve_time, violation, raw = core_solution.fields()
    return QPSolution(x, STATUSES[status], objective, iterations, solve_time, dual, violation, backend, raw)


class NativeDaqpBackend(QPBackend):
    """The "daqp" backend with DAQP called from C++ (see the module notes)."""

    name = "daqp"
    package = "leadthrough._native"
    _SETTINGS = DaqpBackend._SETTINGS

    def __init__(self, **settings: Any):
        super().__init__(**settings)
        for key, (default, _) in self._SETTINGS.items():
            if self._settings[key] != default:
                raise ConfigError(f"qp.{self.name}.{key}", self._settings[key],
                                  f"must be {default!r} in the native core (only its DAQP defaults are compiled in)")
        self._native = load_native()
        self._cores: dict[tuple[int, int], tuple[Any, Any]] = {}

    def _core(self, n: int, m: int):
        pair = self._cores.get((n, m))
        if pair is None:
            if len(self._cores) >= 16:
                self._cores.pop(next(iter(self._cores)))
            core = self._native.DaqpBackend(n, m)
            core.verify = self._verify
            core.feasibility_tol = self._feasibility_tol
            pair = self._cores[(n, m)] = (core, self._native.QPSolution(n, m))
        return pair

    def _solve(self, qp: QP, warm_start: QPSolution | None) -> QPSolution:
        core, out = self._core(qp._n, qp._m)
        dual = None if warm_start is None else np.ascontiguousarray(warm_start.dual, dtype=float)
        core.attempt(qp._H, qp._g, qp._A, qp._bu, qp._bl, dual, out)
        return solution(out, self.name)
