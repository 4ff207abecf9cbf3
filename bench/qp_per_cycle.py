"""Per-cycle time of the motion stage's QPs alone, Python classes vs the native ones (not part of
``make bench``; docs/decisions.md, "QP solver of the core").

The time of each cycle is the sum of the QP classes' ``build`` and ``solve`` calls as
:class:`~leadthrough.motion.stage.MotionStage` makes them (motion QP (26), its fallbacks,
redundancy QP (27)), wall time by ``perf_counter``, over whole scenario runs; each back end runs
twice, alternating. Usage::

    OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/qp_per_cycle.py exp3 exp1
"""

from __future__ import annotations

import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from leadthrough.motion import native_qp, stage
from leadthrough.motion.braking_qp import BrakingQP
from leadthrough.motion.motion_qp import MotionQP
from leadthrough.motion.redundancy_qp import RedundancyQP
from leadthrough.motion.relaxed_qp import RelaxedMotionQP
from leadthrough.scenario import load_scenario, run_scenario

ROOT = Path(__file__).resolve().parent.parent


def main(experiments: list[str]) -> None:
    spent = [0.0]
    per_cycle: list[float] = []

    def timed(cls, name):
        inner = getattr(cls, name)

        def call(self, *args, **kwargs):
            t0 = time.perf_counter()
            out = inner(self, *args, **kwargs)
            spent[0] += time.perf_counter() - t0
            return out

        setattr(cls, name, call)

    for cls in (MotionQP, native_qp.NativeMotionQP):
        timed(cls, "build")
        timed(cls, "solve")
    for cls in (RelaxedMotionQP, native_qp.NativeRelaxedMotionQP, BrakingQP, native_qp.NativeBrakingQP,
                RedundancyQP, native_qp.NativeRedundancyQP):
        timed(cls, "solve")
    stage_solve = stage.MotionStage.solve

    def cycle(self, *args, **kwargs):
        spent[0] = 0.0
        out = stage_solve(self, *args, **kwargs)
        per_cycle.append(spent[0])
        return out

    stage.MotionStage.solve = cycle
    for name in experiments:
        scenario = load_scenario(ROOT / "scenarios" / f"{name}.toml")
        for backend in ("python", "native", "python", "native"):
            per_cycle.clear()
            run_scenario(replace(scenario, controller=replace(scenario.controller, backend=backend)))
            t = np.array(per_cycle) * 1e6
            print(f"{name} {backend}: {len(t)} cycles, QPs median {np.median(t):.1f} us, "
                  f"p99 {np.percentile(t, 99):.1f} us", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:] or ["exp3", "exp1"])
