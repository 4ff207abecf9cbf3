"""The floor of issue 15: the compiled library calls of the Python cycle, timed alone.

The cycle benchmark's workload (bench/cycle.py: Panda, three boxes, the goal-seeking hand)
runs with the Python back end while every call its ``LeadThroughController.step`` makes into
Pinocchio (kinematics, Jacobians, mass matrix, ...), coal (``pin.computeDistance``: GJK/EPA),
DAQP (``daqp.solve`` on the cycle's QPs) and LAPACK (``scipy.linalg.lapack.dsyev``) is
recorded with a copy of its arguments, cycle by cycle. The recorded calls are then replayed
in their order, each cycle's sequence timed by ``time.perf_counter`` around the whole of it:
no profiler, no Python of the controller, only the calls (and the replay loop's ~0.05 us per
call). The per-cycle sum is the floor the native cycle is compared with: what the same
library work costs when nothing else runs. Per library, the calls are timed one by one
(perf_counter around each: ~0.1 us more per call), for the split.

Pinocchio and coal calls replay on the recorded workspaces (``pin.Data``,
``pin.GeometryData``), so a call that reads what an earlier one of its cycle computed
(``getFrameJacobian`` after ``computeJointJacobians``) reads the same thing.
"""

from __future__ import annotations

import time

import numpy as np
import pinocchio as pin

LIBRARIES = ("pinocchio", "coal", "daqp", "lapack")
COAL_CALLS = ("computeDistance", "computeDistances", "computeCollision", "computeCollisions")


def _copied(value):
    return value.copy() if isinstance(value, np.ndarray) else value


class _Recording:
    """Patches the libraries' entry points (module attributes, as bench/cycle.py's
    visible_compiled_calls does) with wrappers that append (library, function, arguments)
    to the current cycle while ``active``."""

    def __init__(self):
        self.cycles: list[list[tuple[str, object, tuple, dict]]] = []
        self.active = False
        self._saved = []

    def _wrap(self, library: str, fn):
        def recorded(*args, **kwargs):
            if self.active:
                self.cycles[-1].append((library, fn, tuple(_copied(a) for a in args),
                                        {k: _copied(v) for k, v in kwargs.items()}))
            return fn(*args, **kwargs)
        return recorded

    def _patch(self, owner, attr, library: str) -> None:
        fn = getattr(owner, attr)
        self._saved.append((owner, attr, fn))
        setattr(owner, attr, self._wrap(library, fn))

    def __enter__(self):
        import daqp
        from scipy.linalg import lapack

        for name in dir(pin):
            fn = getattr(pin, name)
            if type(fn).__name__ == "function" and type(fn).__module__ == "Boost.Python":
                self._patch(pin, name, "coal" if name in COAL_CALLS else "pinocchio")
        self._patch(daqp, "solve", "daqp")
        self._patch(lapack, "dsyev", "lapack")
        return self

    def __exit__(self, *exc):
        for owner, attr, fn in reversed(self._saved):
            setattr(owner, attr, fn)
        return False


def record(cycles: int, model=None) -> list[list[tuple]]:
    """The library calls of ``cycles`` recorded cycles of bench/cycle.py's workload (Python
    back end; its warm-up cycles are recorded too and dropped here)."""
    from bench import cycle

    rec = _Recording()

    def instrument(ctl):
        step = ctl.step

        def recorded_step(m):
            rec.cycles.append([])
            rec.active = True
            try:
                return step(m)
            finally:
                rec.active = False
        ctl.step = recorded_step

    with rec:  # the controller is built inside: the DAQP back end binds daqp.solve then
        cycle.run(cycles, model=model, instrument=instrument, backend="python")
    return rec.cycles[-cycles:]


def replay(calls: list[list[tuple]], passes: int = 3) -> dict:
    """Floor per cycle [us]: each cycle's calls timed together; the fastest of ``passes``
    passes per cycle (hot caches, as in the loop), then the median and p99 over cycles; and
    the per-library split (each call timed alone)."""
    perf = time.perf_counter
    n = len(calls)
    whole = np.full(n, np.inf)
    split = np.full((n, len(LIBRARIES)), np.inf)
    index = {name: i for i, name in enumerate(LIBRARIES)}
    counts = np.zeros(len(LIBRARIES))
    for c in calls:
        for library, *_ in c:
            counts[index[library]] += 1
    for _ in range(passes):
        for k, c in enumerate(calls):
            t0 = perf()
            for _library, fn, args, kwargs in c:
                fn(*args, **kwargs)
            whole[k] = min(whole[k], perf() - t0)
        for k, c in enumerate(calls):
            parts = np.zeros(len(LIBRARIES))
            for library, fn, args, kwargs in c:
                t0 = perf()
                fn(*args, **kwargs)
                parts[index[library]] += perf() - t0
            np.minimum(split[k], parts, out=split[k])
    us = 1e6
    return {
        "floor_median_us": round(float(np.median(whole)) * us, 1),
        "floor_p99_us": round(float(np.percentile(whole, 99)) * us, 1),
        "floor_mean_us": round(float(whole.mean()) * us, 1),
        "parts_median_us": {name: round(float(np.median(split[:, i])) * us, 1) for name, i in index.items()},
        "parts_mean_us": {name: round(float(split[:, i].mean()) * us, 1) for name, i in index.items()},
        "calls_per_cycle": {name: round(float(counts[i]) / max(n, 1), 1) for name, i in index.items()},
        "cycles": n, "passes": passes,
        "method": __doc__.split("\n\n")[1].replace("\n", " ").strip(),
    }


def floor(cycles: int = 2000, model=None, passes: int = 3) -> dict:
    return replay(record(cycles, model=model), passes=passes)


if __name__ == "__main__":
    import json
    import sys

    print(json.dumps(floor(int(sys.argv[1]) if len(sys.argv) > 1 else 2000), indent=1))
