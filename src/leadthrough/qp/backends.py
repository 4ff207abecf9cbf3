"""QP solvers behind one interface: ``make_backend(name, **settings).solve(qp, warm_start)``.

Every backend solves a :class:`~leadthrough.qp.problem.QP` and returns a
:class:`~leadthrough.qp.problem.QPSolution`; ``solve`` never raises for an infeasible,
unbounded or numerically bad problem (NaN data included): it returns a status. It raises
only at set-up time: unknown backend or setting (:class:`ConfigError`), solver package not
installed (:class:`BackendUnavailableError`).

Backends (the solver packages are imported when the backend is made, never before):

``"daqp"`` (default)
    DAQP dual active-set solver, one stateless ``daqp.solve`` per call (see
    :class:`DaqpBackend` for why not ``daqp.Model``). Warm start: the active set of the
    previous solution (signs of its multipliers). Handles a positive *semi*definite H by
    DAQP's proximal iterations (settings tuned here, see :class:`DaqpBackend`).
``"proxqp"``
    ProxSuite ProxQP, dense (see :class:`ProxqpBackend` for the details). The simple bounds are
    passed as general inequality rows, not as ProxQP box constraints, because ProxQP 0.8
    cannot warm start the box multipliers (it fails to converge from a warm start that
    includes them). Warm start: previous x and multipliers.
``"quadprog"``
    Goldfarb-Idnani ``quadprog.solve_qp``. It needs H strictly positive definite: a singular
    H is reported as NUMERICAL_ERROR unless the opt-in ``regularization`` is set (see
    :class:`QuadprogBackend`). No warm start (the argument is ignored).
``"osqp"`` (optional: ``pip install osqp``)
    OSQP ADMM with solution polishing, dense sparsity patterns so that each call is an
    in-place data update of one solver per problem size. Warm start: previous x and y.

Verification: by default every backend checks an OPTIMAL answer against the data it was
given, ``constraint_violation(qp, x) <= feasibility_tol``; a failed check (violation too large,
or NaN anywhere: DAQP, for one, reports NaN data as "optimal") turns the status into
NUMERICAL_ERROR. Cost: about 2 us per call; ``verify=False`` switches it off.

Tolerances (defaults; all overridable as settings):

* daqp: ``primal_tol = 1e-10`` (DAQP's default is 1e-6; it is applied to DAQP's internally
  normalised rows, hence an order below the goal) and ``feasibility_tol = 1e-9``: an OPTIMAL
  DAQP answer violates no row or bound by more than 1e-9 (absolute, in the units of the
  row; measured worst case on the tests ~3e-10). ``dual_tol = 1e-12`` (DAQP's default),
  ``iter_limit = 1000``, ``eps_prox = -1e-3``, ``eta_prox = 1e-12`` (semidefinite H, see
  :class:`DaqpBackend`), ``eq_reduction = -1`` (off), ``sing_tol = 1e-14`` (DAQP's default
  3.7e-11 called feasible motion QPs infeasible, see :class:`DaqpBackend`).
* proxqp: ``eps_abs = 1e-9``, ``eps_rel = 0`` (ProxQP's primal and dual residual, infinity
  norm) and duality gap ``eps_duality_gap_abs = 1e-9``, ``max_iter = 1000``,
  ``feasibility_tol = 1e-8``.
* quadprog: exact active-set solve, ``feasibility_tol = 1e-9``.
* osqp: ``eps_abs = eps_rel = 1e-7`` then polishing (which solves the KKT system of the
  detected active set, so the result is usually exact to ~1e-12), ``feasibility_tol = 1e-7``.

Warm start (all backends): ``warm_start`` is used only if it is OPTIMAL and has the same n
and n + m as the problem; otherwise the call is a cold start. If a warm-started solve does
not end OPTIMAL, it is repeated cold (see :meth:`QPBackend.solve`), so a warm start never
changes the answer, only the work to reach it.
"""

from __future__ import annotations

import abc
import importlib
import inspect
import math
import time
from typing import Any, Callable, ClassVar

import numpy as np

from .. import _checks
from ..errors import ConfigError, LeadThroughError, choices_text
from .problem import QP, QPSolution, QPStatus, constraint_violation

BACKENDS: tuple[str, ...] = ("daqp", "proxqp", "quadprog", "osqp")
DEFAULT_BACKEND = "daqp"

_OPTIMAL = QPStatus.OPTIMAL
_INFEASIBLE = QPStatus.INFEASIBLE
_UNBOUNDED = QPStatus.UNBOUNDED
_ITERATION_LIMIT = QPStatus.ITERATION_LIMIT
_NUMERICAL_ERROR = QPStatus.NUMERICAL_ERROR
_perf_counter = time.perf_counter

_MAX_CACHED_SIZES = 16  # solver workspaces kept per backend, one per (n, m) seen


class BackendUnavailableError(LeadThroughError):
    """The solver package a QP backend needs is not installed."""


def _import(backend: str, module: str, package: str):
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise BackendUnavailableError(
            f"QP backend {backend!r} needs the Python package {package!r}, which is not "
            f"installed or does not import ({exc}); install it with: pip install {package}") from None


# -- settings -------------------------------------------------------------------------------

def _positive(field, value):
    return _checks.positive(field, value)


def _real(field, value):
    return _checks.real(field, value)


def _count(field, value):
    return _checks.integer(field, value, minimum=1)


def _boolean(field, value):
    return _checks.boolean(field, value)


def _eq_reduction(field, value):
    return _checks.choice(field, value, (-1, 0, 1))


_COMMON_SETTINGS: dict[str, tuple[Any, Callable]] = {
    "verify": (True, _boolean),
    "feasibility_tol": (1e-9, _positive),
}


class QPBackend(abc.ABC):
    """One QP solver. Make with :func:`make_backend`; reuse one instance per QP stream.

    One instance may solve problems of any size (it keeps one workspace per size seen), but
    the warm start is whatever solution you pass, so interleaving two QP streams (motion,
    redundancy) through one instance is correct; a backend per stream is just as cheap.
    """

    name: ClassVar[str]
    package: ClassVar[str]
    _SETTINGS: ClassVar[dict[str, tuple[Any, Callable]]] = {}

    def __init__(self, **settings: Any):
        schema = {**_COMMON_SETTINGS, **self._SETTINGS}
        values = {key: default for key, (default, _) in schema.items()}
        for key, value in settings.items():
            field = f"qp.{self.name}.{key}"
            if key not in schema:
                raise ConfigError(field, value, f"is not a setting of QP backend {self.name!r}; "
                                  f"the settings are {choices_text(sorted(schema))}")
            values[key] = schema[key][1](field, value)
        self._settings = values
        self._verify = values["verify"]
        self._feasibility_tol = values["feasibility_tol"]

    @property
    def settings(self) -> dict[str, Any]:
        """The effective settings (a copy)."""
        return dict(self._settings)

    def solve(self, qp: QP, warm_start: QPSolution | None = None) -> QPSolution:
        """Solve ``qp``; ``warm_start``: a previous solution of a similar QP, or None.

        A warm start is used only if it is OPTIMAL and of the same size (n and n + m); if
        the warm-started solve does not end OPTIMAL (verified), the QP is solved again cold
        and the returned ``iterations`` and ``solve_time`` are those of both attempts.
        """
        if (warm_start is None or warm_start.status is not _OPTIMAL or warm_start.dual is None
                or warm_start.dual.shape[0] != qp._n + qp._m or warm_start.x.shape[0] != qp._n):
            return self._solve(qp, None)
        sol = self._solve(qp, warm_start)
        if sol.status is _OPTIMAL:
            return sol
        cold = self._solve(qp, None)
        cold.solve_time += sol.solve_time
        if sol.iterations >= 0 and cold.iterations >= 0:
            cold.iterations += sol.iterations
        return cold

    @abc.abstractmethod
    def _solve(self, qp: QP, warm_start: QPSolution | None) -> QPSolution:
        """One attempt; ``warm_start`` is None or OPTIMAL and of the right size."""

    def _finish(self, qp: QP, x: np.ndarray, status: QPStatus, objective: float, iterations: int,
                solve_time: float, dual: np.ndarray | None, raw: object) -> QPSolution:
        violation = None
        if status is _OPTIMAL:
            if not math.isfinite(objective):  # free, and catches a nan x without verify
                status = _NUMERICAL_ERROR
            elif self._verify:
                violation = constraint_violation(qp, x)
                if not violation <= self._feasibility_tol:  # also catches nan
                    status = _NUMERICAL_ERROR
        if status is not _OPTIMAL:
            objective = float("nan")
        return QPSolution(x, status, objective, iterations, solve_time, dual, violation,
                          self.name, raw)

    @staticmethod
    def _bad_data(qp: QP) -> bool:
        """NaN or inf in H, g, A or NaN in a limit (~5 us; for the iterative solvers, which
        otherwise spend their whole iteration limit on such data: ProxQP ~5 s)."""
        return not (np.isfinite(qp._H).all() and np.isfinite(qp._g).all()
                    and np.isfinite(qp._A).all() and not np.isnan(qp._bl).any()
                    and not np.isnan(qp._bu).any())

    def _failure(self, qp: QP, status: QPStatus, solve_time: float, raw: object) -> QPSolution:
        return QPSolution(np.full(qp._n, np.nan), status, float("nan"), -1, solve_time, None,
                          None, self.name, raw)

    def __repr__(self) -> str:
        changed = {k: v for k, v in self._settings.items()
                   if v != {**_COMMON_SETTINGS, **self._SETTINGS}[k][0]}
        return f"{type(self).__name__}({', '.join(f'{k}={v!r}' for k, v in changed.items())})"


# -- DAQP -----------------------------------------------------------------------------------

_DAQP_STATUS = {1: _OPTIMAL, 2: _NUMERICAL_ERROR, -1: _INFEASIBLE, -2: _NUMERICAL_ERROR,
                -3: _UNBOUNDED, -4: _ITERATION_LIMIT, -5: _NUMERICAL_ERROR, -6: _NUMERICAL_ERROR,
                -7: _ITERATION_LIMIT, -8: _NUMERICAL_ERROR}


class DaqpBackend(QPBackend):
    """DAQP (Arnström, Bemporad, Axehill 2022) through ``daqp.solve``. See the module notes.

    Why ``daqp.solve`` and not the reusable ``daqp.Model``: measured on this package's QP sizes
    (9 variables, 40 rows) ``Model.update`` + ``Model.solve`` costs as much as one
    ``daqp.solve`` (Python-side argument handling dominates both, the C setup of a 9x9 problem
    is negligible), while a Model keeps state that can go stale: it aliases the caller's
    arrays and keeps constraint flags across updates (a row once detected as an equality stays
    one). ``daqp.solve`` is stateless: each call sees exactly the data it is given.
    Warm start: ``dual_start`` = the previous multipliers; DAQP starts from the active set
    they imply (nonzero entries, upper or lower by sign). DAQP 0.11 bug, seen in the tests:
    if that set together with the equality rows is linearly dependent, it returns x = nan
    with exitflag 1 ("optimal") instead of its "overdetermined initial set" flag. The nan
    objective marks such a result NUMERICAL_ERROR and :meth:`QPBackend.solve` repeats the
    call cold.

    Semidefinite H (the motion QP has no cost on the joint accelerations): DAQP then runs
    proximal-point outer iterations on H + eps I (eps = |eps_prox|; a negative eps_prox
    means "only if H is singular") and stops when an outer step changes x by less than
    eta_prox / eps in every component. DAQP's defaults (eps_prox = -1e-6, eta_prox automatic
    = 1e-6) make that x-tolerance 1: on motion-QP-like problems with H ~ 1e-5 (weights
    times dt^2) DAQP then stops after one outer step at a feasible point far from the optimum
    (15 % off in objective in one example) and calls it optimal; and at eps = 1e-6 the
    roundoff of the 1/sqrt(eps) transform leaves violations of ~1e-9. Defaults here: eps_prox = -1e-3,
    eta_prox = 1e-12, i.e. x settled to 1e-9 and a stationarity residual of ~1e-12. Measured
    on the test problems (random semidefinite, motion-like with H from 1e-5 to 1e3, and a
    slack-relaxed QP with curvatures from 2e-6 to 2e6): violations <= 3e-10, objective within
    ~1e-7 (relative) of the best feasible answer of any setting tried, 15-90 us per solve.
    Scaling the objective (dividing by max H_ii) was tried and rejected: on the
    slack-relaxed QP it pushes the small curvatures below DAQP's singularity threshold and
    leaves objective errors of 1e-4.

    Singular pivots: DAQP takes a working set whose LDL pivot falls below ``sing_tol`` as
    linearly dependent. In the motion QP of a 6-joint arm the six equalities (26b) fix u for
    every a, so an obstacle row is independent of them only through a's column, and on the
    proximal H + eps I (eps = 1e-3 on u, 2 on a) its pivot is ~1e-12 when the axis moves the
    row's point almost parallel to the obstacle (a forearm sliding along a box at the
    clearance): at DAQP's default 3.7e-11 DAQP reported such problems INFEASIBLE, quadprog and
    ProxQP solved them (violations 1e-14), and the relaxed QP took the tool off its axis
    (campaign seed 10820 ur3: 49 relaxed cycles). 1e-14 is DAQP's own floor for it
    (DAQP_BNB_MIN_SING_TOL); an answer it makes inaccurate fails the feasibility check.
    """

    name = "daqp"
    package = "daqp"
    _SETTINGS = {
        "primal_tol": (1e-10, _positive),
        "dual_tol": (1e-12, _positive),
        "zero_tol": (1e-11, _positive),
        "pivot_tol": (1e-8, _positive),
        "sing_tol": (1e-14, _positive),
        "iter_limit": (1000, _count),
        "cycle_tol": (10, _count),
        "eps_prox": (-1e-3, _real),
        "eta_prox": (1e-12, _positive),
        # equality elimination off: DAQP applies it to cold starts only, which would make a
        # cold and a warm solve of the same problem take different paths
        "eq_reduction": (-1, _eq_reduction),
        "time_limit": (0.0, _checks.non_negative),
    }

    def __init__(self, **settings: Any):
        super().__init__(**settings)
        self._daqp_solve = _import(self.name, "daqp", "daqp").solve
        # pass only what differs from this daqp's own defaults (fewer keyword arguments per call)
        try:
            daqp_defaults = {key: p.default for key, p in inspect.signature(self._daqp_solve).parameters.items()}
        except (TypeError, ValueError):
            daqp_defaults = {}
        self._kwargs = {key: self._settings[key] for key in self._SETTINGS
                        if key not in daqp_defaults or self._settings[key] != daqp_defaults[key]}

    def _solve(self, qp: QP, warm_start: QPSolution | None) -> QPSolution:
        H, g, A, bu, bl = qp._H, qp._g, qp._A, qp._bu, qp._bl
        kwargs = self._kwargs
        try:
            t0 = _perf_counter()
            if warm_start is None:
                x, fval, exitflag, info = self._daqp_solve(H, g, A, bu, bl, **kwargs)
            else:
                x, fval, exitflag, info = self._daqp_solve(H, g, A, bu, bl, dual_start=warm_start.dual,
                                                           **kwargs)
            t1 = _perf_counter()
        except Exception as exc:  # noqa: BLE001 - the control loop gets a status, never a raise
            return self._failure(qp, _NUMERICAL_ERROR, 0.0, f"daqp raised {exc!r}")
        return self._finish(qp, x, _DAQP_STATUS.get(exitflag, _NUMERICAL_ERROR), fval,
                            info["iterations"], t1 - t0, info["lam"], exitflag)


# -- ProxQP ---------------------------------------------------------------------------------

class ProxqpBackend(QPBackend):
    """ProxSuite ProxQP (Bambade et al. 2022), dense backend. See the module notes.

    One ``proxqp.dense.QP`` object per problem shape (n, equalities, inequalities), set up
    from scratch with ``init`` on every call (``update`` would keep the previous
    preconditioner). Not the one-shot ``proxqp.dense.solve``: in ProxSuite 0.8 it declares
    some small feasible problems primal infeasible after 2 iterations, which the QP object
    with the same settings solves. ``check_duality_gap`` is on: without it ProxQP stops with
    objective errors of up to 1e-4 (relative) at eps_abs = 1e-9.
    Equality rows go to ProxQP's ``A x = b``; the other rows and the simple bounds to
    ``l <= C x <= u`` (bounds as identity rows, see the module notes on box constraints).
    ProxQP does not detect a nonconvex H: it may return a stationary point as optimal.
    """

    name = "proxqp"
    package = "proxsuite"
    _SETTINGS = {
        "feasibility_tol": (1e-8, _positive),
        "eps_abs": (1e-9, _positive),
        "eps_rel": (0.0, _checks.non_negative),
        "max_iter": (1000, _count),
        "check_duality_gap": (True, _boolean),
        "eps_duality_gap_abs": (1e-9, _positive),
        "eps_duality_gap_rel": (0.0, _checks.non_negative),
        # ProxQP's default 1e-4 declares some small feasible test problems infeasible
        "eps_primal_inf": (1e-8, _positive),
        "eps_dual_inf": (1e-8, _positive),
    }

    def __init__(self, **settings: Any):
        super().__init__(**settings)
        proxsuite = _import(self.name, "proxsuite", "proxsuite")
        self._proxqp = proxqp = proxsuite.proxqp
        self._warm = proxqp.InitialGuess.WARM_START
        self._cold = proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
        out = proxqp.QPSolverOutput
        self._status = {out.PROXQP_SOLVED: _OPTIMAL,
                        out.PROXQP_MAX_ITER_REACHED: _ITERATION_LIMIT,
                        out.PROXQP_PRIMAL_INFEASIBLE: _INFEASIBLE,
                        out.PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE: _INFEASIBLE,
                        out.PROXQP_DUAL_INFEASIBLE: _UNBOUNDED}
        self._solvers: dict[tuple[int, int, int], Any] = {}
        self._eye: dict[int, np.ndarray] = {}

    def _solver(self, n: int, n_eq: int, n_in: int):
        if len(self._solvers) >= _MAX_CACHED_SIZES:
            self._solvers.pop(next(iter(self._solvers)))
        solver = self._proxqp.dense.QP(n, n_eq, n_in, False)
        s = solver.settings
        for key in ("eps_abs", "eps_rel", "max_iter", "check_duality_gap", "eps_duality_gap_abs",
                    "eps_duality_gap_rel", "eps_primal_inf", "eps_dual_inf"):
            setattr(s, key, self._settings[key])
        s.verbose = False
        self._solvers[(n, n_eq, n_in)] = solver
        return solver

    def _solve(self, qp: QP, warm_start: QPSolution | None) -> QPSolution:
        if self._bad_data(qp):
            return self._failure(qp, _NUMERICAL_ERROR, 0.0, "nan or inf in the QP data")
        n, m = qp._n, qp._m
        eye = self._eye.get(n)
        if eye is None:
            eye = self._eye[n] = np.eye(n)
        lower, upper, A = qp._lower, qp._upper, qp._A
        eq = lower == upper
        ineq = ~eq
        n_eq = int(np.count_nonzero(eq))
        n_in = m - n_eq
        Ae, be = (A[eq], lower[eq]) if n_eq else (None, None)
        C = np.concatenate((A[ineq], eye))
        lo = np.concatenate((lower[ineq], qp._x_lower))
        up = np.concatenate((upper[ineq], qp._x_upper))
        warm = warm_start is not None
        if warm:
            rows = warm_start.dual[n:]
            x0 = warm_start.x
            y0 = rows[eq] if n_eq else np.zeros(0)
            z0 = np.concatenate((rows[ineq], warm_start.dual[:n]))
        try:
            solver = self._solvers.get((n, n_eq, n_in + n))
            if solver is None:
                solver = self._solver(n, n_eq, n_in + n)
            t0 = _perf_counter()
            solver.init(qp._H, qp._g, Ae, be, C, lo, up)
            if warm:
                solver.settings.initial_guess = self._warm
                solver.solve(x0, y0, z0)
            else:
                solver.settings.initial_guess = self._cold
                solver.solve()
            t1 = _perf_counter()
            res = solver.results
            info = res.info
            x = np.array(res.x)
            z = res.z
            dual = np.empty(n + m)
            dual[:n] = z[n_in:]
            rows = dual[n:]
            rows[ineq] = z[:n_in]
            if n_eq:
                rows[eq] = res.y
        except Exception as exc:  # noqa: BLE001
            return self._failure(qp, _NUMERICAL_ERROR, 0.0, f"proxqp raised {exc!r}")
        status = self._status.get(info.status, _NUMERICAL_ERROR)
        return self._finish(qp, x, status, qp.objective(x), int(info.iter), t1 - t0, dual,
                            str(info.status))


# -- quadprog -------------------------------------------------------------------------------

class QuadprogBackend(QPBackend):
    """Goldfarb-Idnani dual active set (``quadprog`` package). See the module notes.

    quadprog needs H strictly positive definite, and on a nearly singular H whose Cholesky
    factorisation still succeeds it returns feasible but clearly suboptimal points (seen: 30 %
    off in objective). So every call checks the eigenvalues of H (~15 us for 9x9):
    lambda_min < -1e-10 lambda_max: NUMERICAL_ERROR (not convex);
    lambda_min < ``min_eigenvalue_ratio`` * lambda_max (default 1e-10): NUMERICAL_ERROR, unless
    ``regularization`` r > 0 is set, in which case H + (r lambda_max - lambda_min) I is solved
    instead (its smallest eigenvalue is then r lambda_max) and ``raw_status`` says so. The
    regularised answer is the optimum of a different QP: close to an optimum of a bounded
    semidefinite QP (objective error ~ r lambda_max |x|^2), bounded even when the original
    is unbounded. Off by default; quadprog's accuracy at condition numbers above ~1e7 is
    itself often worse than the default feasibility check allows.
    """

    name = "quadprog"
    package = "quadprog"
    _SETTINGS = {
        "min_eigenvalue_ratio": (1e-10, _positive),
        "regularization": (0.0, _checks.non_negative),
    }

    def __init__(self, **settings: Any):
        super().__init__(**settings)
        self._solve_qp = _import(self.name, "quadprog", "quadprog").solve_qp
        self._stack: dict[tuple[int, int], np.ndarray] = {}

    def solve(self, qp: QP, warm_start: QPSolution | None = None) -> QPSolution:
        return self._solve(qp, None)  # no warm start in quadprog

    def _solve(self, qp: QP, warm_start: QPSolution | None) -> QPSolution:
        n, m = qp._n, qp._m
        k = n + m
        H = qp._H
        t0 = _perf_counter()
        try:
            eig = np.linalg.eigvalsh(H)
        except (np.linalg.LinAlgError, ValueError) as exc:
            return self._failure(qp, _NUMERICAL_ERROR, _perf_counter() - t0, f"eigvalsh(H): {exc}")
        lam_min, lam_max = float(eig[0]), float(eig[-1])
        if not lam_max > 0.0 or lam_min < -1e-10 * lam_max:
            return self._failure(qp, _NUMERICAL_ERROR, _perf_counter() - t0,
                                 f"H is not positive semidefinite or zero (eigenvalues {lam_min:.3g} .. "
                                 f"{lam_max:.3g})")
        raw = "ok"
        if lam_min < self._settings["min_eigenvalue_ratio"] * lam_max:
            r = self._settings["regularization"]
            if r == 0.0:
                return self._failure(qp, _NUMERICAL_ERROR, _perf_counter() - t0,
                                     f"H is singular for quadprog (eigenvalues {lam_min:.3g} .. {lam_max:.3g});"
                                     " set regularization > 0 to solve a regularised QP")
            shift = r * lam_max - lam_min
            H = H + shift * np.eye(n)
            raw = f"ok, solved with H + {shift:.3g} I (H is singular)"
        # every row and bound as [I; A] x, limits bl <= . <= bu; quadprog wants C^T x >= b
        F = self._stack.get((n, k))
        if F is None:
            if len(self._stack) >= _MAX_CACHED_SIZES:
                self._stack.pop(next(iter(self._stack)))
            F = self._stack[(n, k)] = np.zeros((k, n))
            F[:n] = np.eye(n)
        F[n:] = qp._A
        bl, bu = qp._bl, qp._bu
        eq = bl == bu
        idx_eq = np.flatnonzero(eq)
        idx_lo = np.flatnonzero(~eq & (bl > -np.inf))
        idx_up = np.flatnonzero(~eq & (bu < np.inf))
        C = np.concatenate((F[idx_eq], F[idx_lo], -F[idx_up])).T
        b = np.concatenate((bl[idx_eq], bl[idx_lo], -bu[idx_up]))
        if b.size == 0:
            C = b = None
        meq = idx_eq.size
        try:
            x, _, _, iters, lagr, _ = self._solve_qp(H, -qp._g, C, b, meq)
        except ValueError as exc:
            text = str(exc)
            status = _INFEASIBLE if "inconsistent" in text else _NUMERICAL_ERROR
            return self._failure(qp, status, _perf_counter() - t0, text)
        except Exception as exc:  # noqa: BLE001
            return self._failure(qp, _NUMERICAL_ERROR, _perf_counter() - t0, f"quadprog raised {exc!r}")
        t1 = _perf_counter()
        dual = np.zeros(k)
        if b is not None:
            n_lo = idx_lo.size
            dual[idx_eq] = -lagr[:meq]
            np.subtract.at(dual, idx_lo, lagr[meq:meq + n_lo])
            np.add.at(dual, idx_up, lagr[meq + n_lo:])
        return self._finish(qp, x, _OPTIMAL, qp.objective(x), int(iters[0]), t1 - t0, dual, raw)


# -- OSQP -----------------------------------------------------------------------------------

class _OsqpSlot:
    __slots__ = ("solver", "F", "P_rows", "P_cols")

    def __init__(self, solver, F, P_rows, P_cols):
        self.solver = solver
        self.F = F
        self.P_rows = P_rows
        self.P_cols = P_cols


class OsqpBackend(QPBackend):
    """OSQP (Stellato et al. 2020) with polishing, optional dependency. See the module notes.

    One solver per problem size, set up once with dense sparsity patterns; each call updates
    q, l, u and the values of P and A in place and warm starts from the given solution (or
    from zero: the solver's own previous iterate is never reused implicitly). Limits of
    OSQP 1.1 seen in the tests: it does not detect a nonconvex H (a dense-pattern update is
    not re-checked); without an active constraint it does not polish, so an unconstrained
    answer is only ADMM-accurate (~1e-7); and it prints "Polishing not needed ..." to stdout
    even with verbose = False.
    """

    name = "osqp"
    package = "osqp"
    _SETTINGS = {
        "feasibility_tol": (1e-7, _positive),
        "eps_abs": (1e-7, _positive),
        "eps_rel": (1e-7, _checks.non_negative),
        "max_iter": (20000, _count),
        "polishing": (True, _boolean),
        "polish_refine_iter": (10, _count),
        "rho": (0.1, _positive),
        "adaptive_rho": (True, _boolean),
        "check_termination": (10, _count),
    }

    def __init__(self, **settings: Any):
        super().__init__(**settings)
        self._osqp = _import(self.name, "osqp", "osqp")
        from scipy import sparse
        self._sparse = sparse
        self._osqp_settings = {k: v for k, v in self._settings.items()
                               if k not in ("verify", "feasibility_tol")}
        self._slots: dict[tuple[int, int], _OsqpSlot] = {}

    def _slot(self, n: int, k: int) -> _OsqpSlot:
        sparse = self._sparse
        if len(self._slots) >= _MAX_CACHED_SIZES:
            self._slots.pop(next(iter(self._slots)))
        cols = np.concatenate([np.full(j + 1, j) for j in range(n)])
        rows = np.concatenate([np.arange(j + 1) for j in range(n)])
        # dense upper triangle of H and dense [I; A], explicit zeros kept, so every later
        # call only updates values (OSQP cannot change a sparsity pattern after setup)
        P = sparse.csc_matrix((np.ones(rows.size), rows, np.r_[0, np.cumsum(np.arange(1, n + 1))]),
                              shape=(n, n))
        F = np.zeros((k, n))
        F[:n] = np.eye(n)
        A = sparse.csc_matrix((np.ones(k * n), np.tile(np.arange(k), n), np.arange(0, k * n + 1, k)),
                              shape=(k, n))
        solver = self._osqp.OSQP()
        solver.setup(P, np.zeros(n), A, np.full(k, -np.inf), np.full(k, np.inf), verbose=False,
                     warm_starting=True, **self._osqp_settings)
        slot = self._slots[(n, k)] = _OsqpSlot(solver, F, rows, cols)
        return slot

    def _solve(self, qp: QP, warm_start: QPSolution | None) -> QPSolution:
        if self._bad_data(qp):
            return self._failure(qp, _NUMERICAL_ERROR, 0.0, "nan or inf in the QP data")
        n, m = qp._n, qp._m
        k = n + m
        try:
            slot = self._slots.get((n, k))
            if slot is None:
                slot = self._slot(n, k)
            F = slot.F
            F[n:] = qp._A
            solver = slot.solver
            if warm_start is not None:
                x0, y0 = warm_start.x, warm_start.dual
            else:
                x0, y0 = np.zeros(n), np.zeros(k)
            t0 = _perf_counter()
            solver.update(q=qp._g, l=qp._bl, u=qp._bu, Px=qp._H[slot.P_rows, slot.P_cols],
                          Ax=F.ravel(order="F"))
            solver.warm_start(x=x0, y=y0)
            res = solver.solve(raise_error=False)
            t1 = _perf_counter()
        except Exception as exc:  # noqa: BLE001
            self._slots.pop((n, k), None)
            return self._failure(qp, _NUMERICAL_ERROR, 0.0, f"osqp raised {exc!r}")
        info = res.info
        text = str(info.status).lower()
        if text == "solved":
            status = _OPTIMAL
        elif "primal infeasible" in text:
            status = _INFEASIBLE
        elif "dual infeasible" in text:
            status = _UNBOUNDED
        elif "maximum iterations" in text or "time limit" in text:
            status = _ITERATION_LIMIT
        else:  # "solved inaccurate", "non-convex", "unsolved", ...
            status = _NUMERICAL_ERROR
        x = np.array(res.x, dtype=float)
        return self._finish(qp, x, status, qp.objective(x), int(info.iter), t1 - t0,
                            np.array(res.y, dtype=float), info.status)


# -- factory --------------------------------------------------------------------------------

_CLASSES: dict[str, type[QPBackend]] = {
    "daqp": DaqpBackend, "proxqp": ProxqpBackend, "quadprog": QuadprogBackend, "osqp": OsqpBackend}


def make_backend(name: str = DEFAULT_BACKEND, **settings: Any) -> QPBackend:
    """The backend called ``name`` (one of :data:`BACKENDS`), with solver ``settings``.

    Raises ConfigError for an unknown name or setting, BackendUnavailableError if the solver
    package is not installed.
    """
    _checks.choice("qp_backend", name, BACKENDS)
    return _CLASSES[name](**settings)


def available_backends() -> tuple[str, ...]:
    """The backends whose solver package imports in this environment."""
    found = []
    for name in BACKENDS:
        try:
            importlib.import_module(_CLASSES[name].package)
        except ImportError:
            continue
        found.append(name)
    return tuple(found)
