"""Benchmark 2: QP shoot-out on the QPs the bundled experiments solve.

Recording: each scenario ``scenarios/exp1.toml`` .. ``exp4.toml`` is simulated once with a
:class:`leadthrough.qp.QPRecorder` (``bench/qp_records/<exp>.npz``, git-ignored). Every QP
the controller solved is kept with its tag: ``motion`` (eq. 26), ``redundancy`` (eq. 27),
``relaxed`` (eq. 26 with the slack, solved when the motion QP was infeasible).

Replay: every (experiment, tag) stream is replayed in cycle order, and every problem is
handed to every solver back to back (so a load change on this shared machine hits all
solvers alike). Each solver warm-starts as the controller would: ``motion`` and
``redundancy`` from its own previous OPTIMAL answer of the same stream (the package
backends' rule: same n and n + m, else cold), ``relaxed`` cold. The whole replay is
repeated ``repeats`` times and each problem's times are the median over the repeats.

Solvers:

* ``daqp``, ``proxqp``, ``quadprog``, ``osqp``: ``leadthrough.qp.make_backend(name,
  verify=False)`` — the package's settings and tolerances (see ``leadthrough.qp.backends``),
  except that the answer is not verified, so that the raw answer's violation is measured
  (the controller verifies: an answer over the backend's ``feasibility_tol`` becomes
  NUMERICAL_ERROR and is re-solved cold; the count of such answers is reported).
* ``daqp_core``: the core's DAQP (DAQP's C code compiled into ``leadthrough._native``,
  :class:`leadthrough.qp.native.NativeDaqpBackend`, ``verify=False``): the same settings and
  warm-start rule as ``daqp``; its ``solve`` time is the daqp_quadprog call timed in C++.
* ``proxqp_cpp``: ProxQP dense from the proxsuite wheel's headers, called from C++
  (``bench/native``, the ``proxqp`` backend's settings, split of the rows and warm start);
  ``solve`` = init + solve timed in C++.
* ``qpoases_cpp``: qpOASES 3.2 (``cmeel-qpoases``) ``SQProblem`` called from C++ the way
  CasADi runs it (init, then hotstart per stream and size; qpOASES' default options;
  nWSR 5 (n + m)); ``solve`` = the init/hotstart call timed in C++. A failed call is repeated
  once on a fresh object.
* ``qpoases``: qpOASES through CasADi's ``conic`` interface (plugin "qpoases", dense,
  CasADi's qpOASES defaults, ``printLevel = "none"``, ``error_on_fail = False``), one conic
  Function per (stream, n, m): after its first call CasADi hot-starts qpOASES from the
  previous active set (SQProblem::hotstart), the way the paper used it. A failed call is
  repeated once on a fresh Function (cold init), times added, as the package backends do.

Times: ``solve`` = the solver library's own call (package backends: ``QPSolution.solve_time``,
perf_counter around the library call; qpOASES: CasADi's ``t_wall_solver`` statistic, the
qpOASES init/hotstart call alone); ``call`` = perf_counter around the whole Python call
(package backends: ``backend.solve(qp, warm)`` including the marshalling; qpOASES: the
``Function.call`` with numpy inputs, including CasADi's argument conversion).

Accuracy: violation = ``leadthrough.qp.constraint_violation`` (largest bound or row
violation, absolute). Objective gap: per problem, the reference is the lowest objective
among the answers of all solvers that succeeded with violation <= 1e-9 (a feasible point
cannot beat the optimum, so the lowest feasible objective is the most accurate answer);
the gap of a solver is ``(objective - reference) / max(1, |reference|)``. The solver that
attains the reference (to 1e-9 relative) most often is reported as the most accurate.
"""

from __future__ import annotations

import contextlib
import math
import os
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from leadthrough.io.qp_recording import QPRecorder, load_recorded
from leadthrough.qp import (DEFAULT_BACKEND, BackendUnavailableError, QPBackend, QPStatus,
                            constraint_violation, make_backend)
from leadthrough.robot import RobotModel
from leadthrough.scenario import load_scenario, run_scenario

ROOT = Path(__file__).resolve().parent.parent
EXPERIMENTS = ("exp1", "exp2", "exp3", "exp4")
PACKAGE_SOLVERS = ("daqp", "proxqp", "quadprog", "osqp")
FEASIBLE = 1e-9
WARM_TAGS = ("motion", "redundancy")


# -- recording ---------------------------------------------------------------------------------

def record(out_dir: Path, *, duration: float | None = None, model: RobotModel | None = None,
           progress=None) -> dict:
    """Simulate each experiment with a recorder; returns {exp: info}. ``duration`` [s]
    shortens the scenarios (quick mode)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    info = {}
    for name in EXPERIMENTS:
        scenario = load_scenario(ROOT / "scenarios" / f"{name}.toml")
        if duration is not None and duration < scenario.duration:
            scenario = replace(scenario, duration=duration)
        path = out_dir / f"{name}.npz"
        recorder = QPRecorder(path)
        result = run_scenario(scenario, recorder=recorder, model=model)
        recorder.save()
        with np.load(path) as npz:
            names, counts = np.unique(npz["tag"], return_counts=True)
        tags = {str(t): int(c) for t, c in zip(names, counts)}
        info[name] = {"file": str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path),
                      "duration_s": scenario.duration, "qps": len(recorder), "by_tag": tags,
                      "wall_s": round(result.wall_time, 3), "status": result.metrics.get("status")}
        if progress is not None:
            progress(name)
    return info


# -- qpOASES through CasADi --------------------------------------------------------------------

@contextlib.contextmanager
def _quiet_stdout():
    """qpOASES prints its licence banner on stdout (C level) the first time; hide it."""
    import sys

    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


class QpoasesCasadi:
    """qpOASES via ``casadi.conic(..., "qpoases", ...)``; one Function per key (hot start)."""

    name = "qpoases"
    OPTIONS = {"printLevel": "none", "error_on_fail": False}

    def __init__(self):
        import casadi

        self.ca = casadi
        self._functions: dict = {}
        with _quiet_stdout():  # load the plugin and print the banner once, out of sight
            f = self._make(1, 1)
            f.call({"h": np.eye(1), "g": np.zeros(1), "a": np.ones((1, 1)), "lbx": -np.ones(1),
                    "ubx": np.ones(1), "lba": -np.ones(1), "uba": np.ones(1)})

    def _make(self, n: int, m: int):
        ca = self.ca
        return ca.conic("qpoases", "qpoases", {"h": ca.Sparsity.dense(n, n), "a": ca.Sparsity.dense(m, n)},
                        dict(self.OPTIONS))

    def reset(self) -> None:
        self._functions.clear()

    def solve(self, key, qp) -> tuple[np.ndarray | None, bool, float, float, int, str]:
        """(x, ok, solve_time, call_time, iterations, status) for one problem."""
        n, m = qp.n, qp.m
        full_key = (key, n, m)
        solve_time = call_time = 0.0
        iterations = 0
        for attempt in range(2):
            f = self._functions.get(full_key)
            fresh = f is None
            args = {"h": qp.H, "g": qp.g, "a": qp.A, "lbx": qp.x_lower, "ubx": qp.x_upper,
                    "lba": qp.lower, "uba": qp.upper}
            if fresh:  # qpOASES prints its banner when a new problem object first solves
                with _quiet_stdout():
                    f = self._functions[full_key] = self._make(n, m)
                    t0 = time.perf_counter()
                    res = f.call(args)
                    t1 = time.perf_counter()
            else:
                t0 = time.perf_counter()
                res = f.call(args)
                t1 = time.perf_counter()
            stats = f.stats()
            call_time += t1 - t0
            solve_time += float(stats.get("t_wall_solver", math.nan))
            iterations += int(stats.get("iter_count", 0))
            ok = bool(stats.get("success", False))
            if ok:
                return (np.asarray(res["x"], dtype=float).ravel(), True, solve_time, call_time,
                        iterations, str(stats.get("return_status")))
            self._functions.pop(full_key, None)  # a failed qpOASES object cannot hot-start
        return None, False, solve_time, call_time, iterations, str(stats.get("return_status"))


# -- replay ------------------------------------------------------------------------------------

def load_streams(record_dir: Path, limit: int | None = None) -> dict[tuple[str, str], list]:
    streams: dict[tuple[str, str], list] = {}
    for name in EXPERIMENTS:
        path = record_dir / f"{name}.npz"
        if not path.is_file():
            continue
        for problem in load_recorded(path):
            streams.setdefault((name, problem.tag), []).append(problem)
    if limit is not None:
        streams = {k: v[:limit] for k, v in streams.items()}
    return streams


class _DaqpInternal:
    """Keeps the ``info`` of the last ``daqp.solve`` of a DAQP backend (DAQP's own C-side
    setup + solve time), by wrapping the function the backend holds (bench only)."""

    def __init__(self, backend):
        self.info = None
        inner = backend._daqp_solve

        def solve(*args, **kwargs):
            out = inner(*args, **kwargs)
            self.info = out[3]
            return out

        backend._daqp_solve = solve

    def take(self) -> float:
        info, self.info = self.info, None
        if not info:
            return math.nan
        return float(info.get("solve_time", math.nan)) + float(info.get("setup_time", 0.0))


class _PackageSolver:
    def __init__(self, name: str, backend=None):
        self.name = name
        self.backend = make_backend(name, verify=False) if backend is None else backend
        self.daqp = _DaqpInternal(self.backend) if name == "daqp" else None
        self.warm = None

    def reset(self) -> None:
        self.warm = None

    def solve(self, key, qp, use_warm: bool):
        t0 = time.perf_counter()
        sol = self.backend.solve(qp, self.warm if use_warm else None)
        call = time.perf_counter() - t0
        good = sol.status is QPStatus.OPTIMAL
        self.warm = sol if good else None
        internal = self.daqp.take() if self.daqp is not None else math.nan
        if self.daqp is not None and sol.iterations >= 0 and not good:
            internal = math.nan
        return sol.x, good, sol.solve_time, call, internal, sol.iterations, sol.status.value


class _QpoasesSolver:
    def __init__(self):
        self.solver = QpoasesCasadi()
        self.name = "qpoases"

    def reset(self) -> None:
        self.solver.reset()

    def solve(self, key, qp, use_warm: bool):
        x, good, st, ct, it, raw = self.solver.solve(key, qp)
        return x, good, st, ct, st, it, raw


class ProxqpCpp(QPBackend):
    """ProxQP dense called from C++ (bench/native), the ``proxqp`` backend's data layout,
    settings and warm start; ``solve_time`` = ``init`` + ``solve`` timed in C++."""

    name = "proxqp"
    package = "proxsuite"
    _SETTINGS = {"feasibility_tol": (1e-8, lambda f, v: v)}

    def __init__(self, module, **settings):
        super().__init__(**settings)
        self._module = module
        self._solvers: dict = {}

    def _solve(self, qp, warm_start):
        if self._bad_data(qp):
            return self._failure(qp, QPStatus.NUMERICAL_ERROR, 0.0, "nan or inf in the QP data")
        n, m = qp.n, qp.m
        lower, upper, A = qp.lower, qp.upper, qp.A
        eq = lower == upper
        ineq = ~eq
        n_eq = int(np.count_nonzero(eq))
        n_in = m - n_eq + n
        Ae, be = (np.ascontiguousarray(A[eq]), lower[eq].copy()) if n_eq else (None, None)
        C = np.concatenate((A[ineq], np.eye(n)))
        lo = np.concatenate((lower[ineq], qp.x_lower))
        up = np.concatenate((upper[ineq], qp.x_upper))
        x0 = y0 = z0 = None
        if warm_start is not None:
            rows = warm_start.dual[n:]
            x0 = np.ascontiguousarray(warm_start.x)
            y0 = rows[eq].copy() if n_eq else np.zeros(0)
            z0 = np.concatenate((rows[ineq], warm_start.dual[:n]))
        solver = self._solvers.get((n, n_eq, n_in))
        if solver is None:
            solver = self._solvers[(n, n_eq, n_in)] = self._module.ProxqpDense(n, n_eq, n_in)
        x, y, z, status, iters, seconds = solver.solve(np.ascontiguousarray(qp.H), qp.g, Ae, be, C, lo, up,
                                                       x0, y0, z0)
        dual = np.empty(n + m)
        dual[:n] = z[n_in - n:]
        rows = dual[n:]
        rows[ineq] = z[:n_in - n]
        if n_eq:
            rows[eq] = y
        status = {0: QPStatus.OPTIMAL, 1: QPStatus.ITERATION_LIMIT, 2: QPStatus.INFEASIBLE,
                  3: QPStatus.INFEASIBLE, 4: QPStatus.UNBOUNDED}.get(status, QPStatus.NUMERICAL_ERROR)
        return self._finish(qp, x, status, qp.objective(x), iters, seconds, dual, status.value)


class _QpoasesCppSolver:
    """qpOASES from C++ (bench/native): one SQProblem per (stream, n, m), hot-started."""

    name = "qpoases_cpp"

    def __init__(self, module):
        self._module = module
        self._objects: dict = {}

    def reset(self) -> None:
        self._objects.clear()

    def solve(self, key, qp, use_warm: bool):
        full_key = (key, qp.n, qp.m)
        solve_time = call_time = 0.0
        iterations = 0
        for attempt in range(2):
            obj = self._objects.get(full_key)
            if obj is None:
                obj = self._objects[full_key] = self._module.Qpoases(qp.n, qp.m)
            t0 = time.perf_counter()
            x, ok, rv, nwsr, seconds = obj.solve(np.ascontiguousarray(qp.H), qp.g, np.ascontiguousarray(qp.A),
                                                 qp.bounds_and_rows_lower, qp.bounds_and_rows_upper)
            call_time += time.perf_counter() - t0
            solve_time += seconds
            iterations += nwsr
            if ok:
                return x, True, solve_time, call_time, solve_time, iterations, "SUCCESSFUL_RETURN"
            self._objects.pop(full_key, None)  # the C++ side made a fresh object; cold init next
        return None, False, solve_time, call_time, solve_time, iterations, f"returnValue {rv}"


def make_solvers() -> tuple[dict, dict]:
    """({name: solver factory}, {name: reason unavailable})."""
    solvers, missing = {}, {}
    for name in PACKAGE_SOLVERS:
        try:
            make_backend(name, verify=False)
            solvers[name] = (lambda name=name: _PackageSolver(name))
        except BackendUnavailableError as exc:
            missing[name] = str(exc)
    try:
        from leadthrough.qp.native import NativeDaqpBackend

        NativeDaqpBackend(verify=False)
        solvers["daqp_core"] = lambda: _PackageSolver("daqp_core", NativeDaqpBackend(verify=False))
    except Exception as exc:  # noqa: BLE001  (the core not built)
        missing["daqp_core"] = f"{type(exc).__name__}: {exc}"
    try:
        from bench import native_solvers

        module = native_solvers.load()
        solvers["proxqp_cpp"] = lambda: _PackageSolver("proxqp_cpp", ProxqpCpp(module, verify=False))
        solvers["qpoases_cpp"] = lambda: _QpoasesCppSolver(module)
    except Exception as exc:  # noqa: BLE001  (bench extra or compiler missing)
        missing["proxqp_cpp"] = missing["qpoases_cpp"] = f"{type(exc).__name__}: {exc}"
    try:
        QpoasesCasadi()
        solvers["qpoases"] = _QpoasesSolver
    except Exception as exc:  # noqa: BLE001  (casadi missing, or its plugin)
        missing["qpoases"] = f"{type(exc).__name__}: {exc}"
    return solvers, missing


def replay(streams: dict, repeats: int = 2, isolated: bool = True, progress=None) -> dict:
    """Replay every stream ``repeats`` times interleaved (every problem to every solver in
    turn) and, if ``isolated``, once more solver by solver (each solver alone over all
    streams: hot caches, the best case)."""
    factories, missing = make_solvers()
    names = list(factories)
    problems = [(key, p) for key, stream in streams.items() for p in stream]
    P = len(problems)
    runs = [("interleaved", r) for r in range(repeats)] + ([("isolated", 0)] if isolated else [])
    times = {(mode, kind): {s: np.full((repeats if mode == "interleaved" else 1, P), np.nan) for s in names}
             for mode in ("interleaved", "isolated") for kind in ("solve", "call", "internal")}
    ok = {s: np.zeros(P, dtype=bool) for s in names}
    iters = {s: np.zeros(P) for s in names}
    viol = {s: np.full(P, np.nan) for s in names}
    obj = {s: np.full(P, np.nan) for s in names}
    statuses = {s: {} for s in names}
    tols = {s: make_backend(s).settings["feasibility_tol"] for s in names if s in PACKAGE_SOLVERS}

    def store(mode, r, j, s, out, first):
        x, good, st, ct, it_time, it, raw = out
        times[(mode, "solve")][s][r, j] = st
        times[(mode, "call")][s][r, j] = ct
        times[(mode, "internal")][s][r, j] = it_time
        if first:
            ok[s][j] = good
            iters[s][j] = it
            statuses[s][raw] = statuses[s].get(raw, 0) + 1
            if good:
                qp = problems[j][1].qp
                viol[s][j] = constraint_violation(qp, x)
                obj[s][j] = qp.objective(x)

    for mode, r in runs:
        solvers = {s: f() for s, f in factories.items()}  # fresh solver state every pass
        first = mode == "interleaved" and r == 0
        if mode == "interleaved":
            j = 0
            for key, stream in streams.items():
                for solver in solvers.values():
                    solver.reset()
                use_warm = key[1] in WARM_TAGS
                for problem in stream:
                    for s, solver in solvers.items():
                        store(mode, r, j, s, solver.solve(key, problem.qp, use_warm), first)
                    j += 1
                    if progress is not None and j % 500 == 0:
                        progress(500)
        else:
            for s, solver in solvers.items():
                j = 0
                for key, stream in streams.items():
                    solver.reset()
                    use_warm = key[1] in WARM_TAGS
                    for problem in stream:
                        store(mode, r, j, s, solver.solve(key, problem.qp, use_warm), False)
                        j += 1
                if progress is not None:
                    progress(P // len(solvers))

    # the most accurate solver: no failure, smallest largest violation (then p99)
    candidates = [s for s in names if ok[s].all()] or names
    reference_solver = min(candidates, key=lambda s: (np.nanmax(viol[s]) if np.isfinite(viol[s]).any() else np.inf,
                                                      np.nanpercentile(viol[s], 99) if np.isfinite(viol[s]).any() else np.inf))
    reference = np.where(ok[reference_solver], obj[reference_solver], np.nan)
    has_ref = np.isfinite(reference)
    scale = np.maximum(1.0, np.abs(np.where(has_ref, reference, 0.0)))
    tags = np.array([key[1] for key, _ in problems])
    result = {"problems": P, "repeats_interleaved": repeats, "isolated_pass": isolated,
              "unavailable": missing,
              "problems_by_tag": {t: int((tags == t).sum()) for t in sorted(set(tags.tolist()))},
              "problems_by_experiment": {e: int(sum(1 for k, _ in problems if k[0] == e))
                                         for e in sorted({k[0] for k, _ in problems})},
              "reference_solver": reference_solver, "solvers": {}}

    def pct(a, q):
        a = a[np.isfinite(a)]
        return _r(np.percentile(a, q)) if a.size else None

    for s in names:
        good = ok[s]
        gap = (obj[s] - reference) / scale
        gap_ok = good & has_ref
        v = viol[s][good]
        entry = {"solved": int(good.sum()), "failed": int((~good).sum()), "statuses": statuses[s],
                 "failed_by_experiment": {e: int(sum(1 for j, (k, _) in enumerate(problems)
                                                     if k[0] == e and not good[j]))
                                          for e in sorted({k[0] for k, _ in problems})}}
        for mode in ("interleaved", "isolated"):
            if mode == "isolated" and not isolated:
                continue
            for kind in ("solve", "call", "internal"):
                t = np.nanmedian(times[(mode, kind)][s], axis=0) * 1e6 \
                    if np.isfinite(times[(mode, kind)][s]).any() else np.full(P, np.nan)
                prefix = f"{kind}_" if mode == "interleaved" else f"isolated_{kind}_"
                entry[prefix + "median_us"] = pct(t, 50)
                entry[prefix + "p99_us"] = pct(t, 99)
                entry[prefix + "max_us"] = pct(t, 100)
                if mode == "interleaved":
                    times[(mode, kind)][s + "_per_problem"] = t
        entry.update({
            "iterations_median": _r(np.median(iters[s])),
            "violation_max": _e(v.max() if v.size else math.nan),
            "violation_p99": _e(np.percentile(v, 99) if v.size else math.nan),
            "answers_over_1e-9": int((v > FEASIBLE).sum()),
            "gap_max": _e(np.max(gap[gap_ok]) if gap_ok.any() else math.nan),
            "gap_min": _e(np.min(gap[gap_ok]) if gap_ok.any() else math.nan),
            "gap_abs_p99": _e(np.percentile(np.abs(gap[gap_ok]), 99) if gap_ok.any() else math.nan),
            "by_tag": {},
        })
        if s in tols:
            entry["package_feasibility_tol"] = tols[s]
            entry["answers_over_package_tol"] = int((v > tols[s]).sum())
        for t in sorted(set(tags.tolist())):
            sel = tags == t
            vt = viol[s][sel & good]
            solve_t = times[("interleaved", "solve")][s + "_per_problem"][sel]
            call_t = times[("interleaved", "call")][s + "_per_problem"][sel]
            entry["by_tag"][t] = {"problems": int(sel.sum()), "solve_median_us": pct(solve_t, 50),
                                  "solve_p99_us": pct(solve_t, 99), "call_median_us": pct(call_t, 50),
                                  "call_p99_us": pct(call_t, 99), "failed": int((sel & ~good).sum()),
                                  "violation_max": _e(vt.max() if vt.size else math.nan)}
        result["solvers"][s] = entry
    result["default_backend"] = DEFAULT_BACKEND
    if DEFAULT_BACKEND in result["solvers"] and "qpoases" in result["solvers"]:
        d, q = result["solvers"][DEFAULT_BACKEND], result["solvers"]["qpoases"]
        speed = {}
        for prefix in ("call_", "solve_", "internal_", "isolated_call_", "isolated_solve_", "isolated_internal_"):
            for stat in ("median", "p99"):
                a, b = d.get(f"{prefix}{stat}_us"), q.get(f"{prefix}{stat}_us")
                if a and b:
                    speed[f"{prefix}{stat}"] = _r(b / a)
        result["speedup_default_vs_qpoases"] = speed
        accurate = d["violation_max"] <= FEASIBLE and d["failed"] == 0
        result["goal"] = {
            "text": "default backend >= 5x faster than qpOASES at median and p99, violation <= 1e-9",
            "violation_max": d["violation_max"], "failed": d["failed"],
            "met_per_call": bool(accurate and speed.get("call_median", 0) >= 5 and speed.get("call_p99", 0) >= 5),
            "met_solver_call": bool(accurate and speed.get("solve_median", 0) >= 5 and speed.get("solve_p99", 0) >= 5),
            "met_internal": bool(accurate and speed.get("internal_median", 0) >= 5
                                 and speed.get("internal_p99", 0) >= 5),
        }
    core = result["solvers"].get("daqp_core")
    if core is not None:
        speed = {}
        for other in ("qpoases_cpp", "qpoases", "proxqp_cpp", "daqp"):
            o = result["solvers"].get(other)
            if o is None:
                continue
            for prefix in ("solve_", "isolated_solve_"):
                for stat in ("median", "p99"):
                    a, b = core.get(f"{prefix}{stat}_us"), o.get(f"{prefix}{stat}_us")
                    if a and b:
                        speed[f"{other}.{prefix}{stat}"] = _r(b / a)
        result["speedup_core_vs"] = speed
        ref = "qpoases_cpp" if "qpoases_cpp" in result["solvers"] else "qpoases"
        accurate = core["violation_max"] <= FEASIBLE and core["failed"] == 0
        result["goal_core"] = {
            "text": f"the core's DAQP library call >= 5x faster than qpOASES ({ref}) at median and p99, "
                    "violation <= 1e-9, no failure",
            "against": ref, "violation_max": core["violation_max"], "failed": core["failed"],
            "met": bool(accurate and speed.get(f"{ref}.solve_median", 0) >= 5
                        and speed.get(f"{ref}.solve_p99", 0) >= 5),
        }
    return result


def _r(x) -> float:
    return round(float(x), 2)


def _e(x) -> float:
    return float(f"{float(x):.3e}")
