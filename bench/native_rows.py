"""Benchmark: the obstacle rows, Python (``SafetyConstraints``) against native
(``NativeSafetyConstraints``), side by side in one run (issue 15).

The Panda near ``bench/cycle.py``'s three boxes, at 200 configurations uniform in the joint
limits with some capsule within 0.25 m of a box and random joint velocities; the back ends take
turns at every configuration so that a shared machine's drift hits them alike. Per update [us]:

* ``python (stage)``: ``update(q, qd, kin)`` as the motion stage calls it, the kinematics
  (``ReferenceKinematics.update``) already done outside the timing;
* ``python (own kinematics)``: ``update(q, qd)``, its own Pinocchio pass included;
* ``native``: ``update(q, qd)``, kinematics, coal and rows in C++ (plus the Python adapter).

Then the whole control cycle (``bench/cycle.py``'s loop: the same Panda and boxes, goal-seeking
pushes on the ideal robot) with ``backend = "python"`` and ``"native"`` (the native back end
has the native observer, guidance, supervisor check and these rows): cycle time and the
obstacle block ("constraints": rows and joint bounds).

    .venv/bin/python -m bench.native_rows [--updates 4000] [--geometry capsules] [--cycles 2000]
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from leadthrough.io.robot_files import load_robot
from leadthrough.motion import SafetyConstraints
from leadthrough.motion.kinematics import ReferenceKinematics
from leadthrough.motion.native_rows import NativeSafetyConstraints

CLEARANCE, BRAKING_TIME, DT = 0.05, 0.2, 0.004


def _us(x) -> float:
    return round(float(x) * 1e6, 1)


def run(updates: int = 4000, geometry: str = "capsules", formulations=("damper", "vertex"), seed: int = 0) -> dict:
    from bench import cycle
    from bench.geometry import near_configurations

    model = load_robot("panda")
    obstacles = cycle.boxes()
    configs = near_configurations(model, obstacles, 200, seed)
    rng = np.random.default_rng(seed + 1)
    velocities = [rng.normal(0.0, 0.5, model.n) for _ in configs]
    kin = ReferenceKinematics(model)
    out = {"robot": model.name, "geometry": geometry, "obstacles": len(obstacles), "load_1min": os.getloadavg()[0]}
    perf = time.perf_counter
    for formulation in formulations:
        if geometry == "convex" and formulation == "vertex":
            continue
        args = (model, obstacles, CLEARANCE, BRAKING_TIME, DT)
        kw = dict(formulation=formulation, geometry=geometry)
        py, nat = SafetyConstraints(*args, **kw), NativeSafetyConstraints(*args, **kw)
        times = {"python (stage)": [], "python (own kinematics)": [], "native": []}
        rows = []
        k = 0
        while k < updates:
            for q, qd in zip(configs, velocities):
                kin.update(q, qd)
                t0 = perf()
                py.update(q, qd, kin)
                t1 = perf()
                py.update(q, qd)
                t2 = perf()
                r = nat.update(q, qd)
                t3 = perf()
                times["python (stage)"].append(t1 - t0)
                times["python (own kinematics)"].append(t2 - t1)
                times["native"].append(t3 - t2)
                rows.append(r.count)
                k += 1
                if k >= updates:
                    break
        stats = {name: {"median_us": _us(np.median(t)), "p90_us": _us(np.percentile(t, 90)),
                        "p99_us": _us(np.percentile(t, 99))} for name, t in times.items()}
        stats["updates"] = k
        stats["rows_mean"] = round(float(np.mean(rows)), 1)
        stats["speedup_vs_stage"] = round(stats["python (stage)"]["median_us"] / stats["native"]["median_us"], 1)
        out[formulation] = stats
    out["load_1min_after"] = os.getloadavg()[0]
    return out


def cycle_costs(cycles: int, geometry: str = "capsules") -> dict:
    """The controller's cycle per back end (bench/cycle.py's loop), the back ends in turn."""
    from bench import cycle

    block = list(cycle.BLOCKS).index("constraints")
    out = {}
    for backend in ("python", "native"):
        run = cycle.run(cycles, link_geometry=geometry, backend=backend)
        out[backend] = {"cycles": int(run.cycle_time.size),
                        "cycle_median_us": _us(np.median(run.cycle_time)),
                        "cycle_p99_us": _us(np.percentile(run.cycle_time, 99)),
                        "constraints_median_us": _us(np.median(run.block_time[:, block])),
                        "constraints_p99_us": _us(np.percentile(run.block_time[:, block], 99)),
                        "rows_max": int(run.rows.max()),
                        "min_distance_m": round(float(np.min(run.min_distance)), 5)}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=4000)
    parser.add_argument("--geometry", default="capsules", choices=("capsules", "convex"))
    parser.add_argument("--cycles", type=int, default=2000, help="whole-cycle comparison (0: skip)")
    args = parser.parse_args()
    res = run(args.updates, args.geometry)
    if args.cycles:
        res["cycle"] = cycle_costs(args.cycles, args.geometry)
    print(json.dumps(res, indent=1))
    for formulation in ("damper", "vertex"):
        if formulation not in res:
            continue
        s = res[formulation]
        print(f"{formulation}: " + "; ".join(f"{name} {s[name]['median_us']:.0f} / {s[name]['p99_us']:.0f} us"
                                             for name in ("python (stage)", "python (own kinematics)", "native"))
              + f" (median / p99; {s['rows_mean']} rows)")
    for backend, c in res.get("cycle", {}).items():
        print(f"cycle {backend}: {c['cycle_median_us']:.0f} / {c['cycle_p99_us']:.0f} us, constraints block "
              f"{c['constraints_median_us']:.0f} / {c['constraints_p99_us']:.0f} us (median / p99), "
              f"closest {c['min_distance_m']} m")


if __name__ == "__main__":
    main()
