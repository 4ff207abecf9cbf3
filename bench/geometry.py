"""Benchmark: the links' convex geometry against capsules, side by side in one run (issue 14).

Two measurements, each taking both geometries in turn so that a shared machine's drift hits
both alike:

1. the whole control cycle (``bench/cycle.py``: the Panda near three boxes, goal-seeking
   pushes on the ideal robot), once with ``link_geometry = "convex"`` (the default) and once
   with ``"capsules"``: cycle time and thread CPU time, the obstacle block ("constraints":
   distances and rows), rows per cycle, QP fallbacks;
2. ``SafetyConstraints.update`` alone (kinematics, coal, rows) at random configurations with
   some link within 0.25 m of a box and random joint velocities.

    .venv/bin/python -m bench.geometry [--cycles 5000] [--updates 2000]
    .venv/bin/python -m bench.geometry --backend native --cycles 20000 --rounds 4 --updates 0

``--backend native``: the cycle on the compiled core (``controller.backend``; default
"python"); ``--rounds R``: each geometry's cycles in R sessions of cycles / R, the geometries
alternating session by session (a shared machine's load then falls on both alike);
``--updates 0``: the cycle only.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from leadthrough.io.robot_files import load_robot
from leadthrough.motion import DistanceQuery, SafetyConstraints

GEOMETRIES = ("convex", "capsules")
CLEARANCE, BRAKING_TIME, DT = 0.05, 0.2, 0.004


def _us(x) -> float:
    return round(float(x) * 1e6, 1)


def cycle_costs(model, cycles: int, progress=None, backend: str = "python", rounds: int = 1) -> dict:
    """The controller's cycle on each geometry (bench/cycle.py's loop) on ``backend``: each
    geometry's ``cycles`` in ``rounds`` sessions (each from the home pose, with its warm-up),
    the geometries alternating session by session."""
    from bench import cycle

    if rounds < 1 or cycles < rounds:
        raise ValueError(f"rounds = {rounds}: must be in [1, cycles = {cycles}]")
    parts = {g: [] for g in GEOMETRIES}
    for r in range(rounds):
        n = cycles // rounds + (1 if r < cycles % rounds else 0)
        for geometry in GEOMETRIES:
            parts[geometry].append(cycle.run(n, model=model, progress=progress, link_geometry=geometry,
                                             backend=backend))
    out = {}
    constraints = list(cycle.BLOCKS).index("constraints") if "constraints" in cycle.BLOCKS else None
    for geometry in GEOMETRIES:
        runs = parts[geometry]
        ct = np.concatenate([r.cycle_time for r in runs])
        cpu = np.concatenate([r.cpu_time for r in runs])
        rows = np.concatenate([r.rows for r in runs])
        status = np.concatenate([r.status for r in runs])
        stats = {
            "backend": backend, "rounds": rounds,
            "cycles": int(ct.size),
            "cycle_median_us": _us(np.median(ct)), "cycle_p90_us": _us(np.percentile(ct, 90)),
            "cycle_p99_us": _us(np.percentile(ct, 99)), "cycle_p99.9_us": _us(np.percentile(ct, 99.9)),
            "cycle_max_us": _us(np.max(ct)),
            "cpu_median_us": _us(np.median(cpu)), "cpu_p99_us": _us(np.percentile(cpu, 99)),
            "cpu_max_us": _us(np.max(cpu)),
            "rows_median_when_active": int(np.median(rows[rows > 0])) if (rows > 0).any() else 0,
            "rows_max": int(rows.max()),
            "relaxed_cycles": int((status == 1).sum()), "braking_cycles": int((status == 2).sum()),
            "min_distance_m": round(float(min(np.min(r.min_distance) for r in runs)), 5),
        }
        if constraints is not None:
            block = np.concatenate([r.block_time[:, constraints] for r in runs])
            stats["constraints_median_us"] = _us(np.median(block))
            stats["constraints_p99_us"] = _us(np.percentile(block, 99))
        out[geometry] = stats
    return out


def near_configurations(model, obstacles, count: int, seed: int = 0) -> list[np.ndarray]:
    """Configurations uniform in the joint limits with some capsule within 0.25 m of a box
    (the capsules enclose the convex bodies: the same poses for both)."""
    rng = np.random.default_rng(seed)
    query = DistanceQuery(model, obstacles)
    out = []
    while len(out) < count:
        q = rng.uniform(model.q_min, model.q_max)
        if 0.0 < query.compute(model.capsule_segments(q)).distance.min() < 0.25:
            out.append(q)
    return out


def update_costs(model, updates: int, seed: int = 0) -> dict:
    """``SafetyConstraints.update`` [us] per geometry, the geometries taking turns."""
    from bench import cycle

    obstacles = cycle.boxes()
    configs = near_configurations(model, obstacles, 200, seed)
    rng = np.random.default_rng(seed + 1)
    velocities = [rng.normal(0.0, 0.5, model.n) for _ in configs]
    scs = {g: SafetyConstraints(model, obstacles, CLEARANCE, BRAKING_TIME, DT, geometry=g) for g in GEOMETRIES}
    for sc in scs.values():
        for q, qd in zip(configs[:20], velocities[:20]):
            sc.update(q, qd)
    times = {g: [] for g in GEOMETRIES}
    rows = {g: [] for g in GEOMETRIES}
    pairs = {g: [] for g in GEOMETRIES}
    perf = time.perf_counter
    k = 0
    while k < updates:
        for q, qd in zip(configs, velocities):
            for g, sc in scs.items():
                t0 = perf()
                r = sc.update(q, qd)
                times[g].append(perf() - t0)
                rows[g].append(r.count)
                pairs[g].append(r.distances.count)
            k += 1
            if k >= updates:
                break
    out = {}
    for g, sc in scs.items():
        t, nr = np.array(times[g]), np.array(rows[g])
        out[g] = {"updates": int(t.size), "time_median_us": _us(np.median(t)),
                  "time_p90_us": _us(np.percentile(t, 90)), "time_p99_us": _us(np.percentile(t, 99)),
                  "rows_mean": round(float(nr.mean()), 1), "rows_max": int(nr.max()),
                  "bodies": int(sc.k), "pairs_computed_mean": round(float(np.mean(pairs[g])), 1),
                  "max_rows": int(sc.max_rows)}
    return out


def run(model=None, cycles: int = 5000, updates: int = 2000, progress=None, backend: str = "python",
        rounds: int = 1) -> dict:
    model = model or load_robot("panda")
    t0 = time.perf_counter()
    out = {"cycle": cycle_costs(model, cycles, progress, backend, rounds)}
    if updates:
        out["update"] = update_costs(model, updates)
    out["wall_s"] = round(time.perf_counter() - t0, 1)
    return out


def markdown(res: dict) -> str:
    c, u = res["cycle"], res.get("update")
    backend = c["convex"].get("backend", "python")
    lines = ["Both geometries in one run, taking turns (`python -m bench.geometry`). The cycle: "
             f"`bench/cycle.py`'s loop (Panda, three boxes, goal-seeking pushes), `{backend}` back end, "
             f"{c['convex'].get('rounds', 1)} session(s) per geometry"
             + ("; the update: `SafetyConstraints.update` at 200 configurations with a link within 0.25 m "
                "of a box." if u else "."), "",
             "| | convex (default) | capsules |", "|---|---|---|"]
    rows = [("cycle median / p99 / p99.9 / max [us]",
             lambda s: f"{s['cycle_median_us']:.0f} / {s['cycle_p99_us']:.0f} / "
                       f"{s.get('cycle_p99.9_us', float('nan')):.0f} / {s.get('cycle_max_us', float('nan')):.0f}", c),
            ("cycle CPU median / p99 [us]", lambda s: f"{s['cpu_median_us']:.0f} / {s['cpu_p99_us']:.0f}", c),
            ("constraints block median / p99 [us]",
             lambda s: f"{s.get('constraints_median_us', float('nan')):.0f} / {s.get('constraints_p99_us', float('nan')):.0f}", c),
            ("rows per cycle, median when active / max", lambda s: f"{s['rows_median_when_active']} / {s['rows_max']}", c),
            ("relaxed / braking cycles", lambda s: f"{s['relaxed_cycles']} / {s['braking_cycles']}", c),
            ("closest approach [m]", lambda s: f"{s['min_distance_m']:.4f}", c),
            ("update median / p90 / p99 [us]",
             lambda s: f"{s['time_median_us']:.0f} / {s['time_p90_us']:.0f} / {s['time_p99_us']:.0f}", u),
            ("bodies; pairs computed per update (mean)", lambda s: f"{s['bodies']}; {s['pairs_computed_mean']}", u),
            ("rows per update, mean / max (buffer)", lambda s: f"{s['rows_mean']} / {s['rows_max']} ({s['max_rows']})", u)]
    for label, fmt, src in rows:
        if src is not None:
            lines.append(f"| {label} | {fmt(src['convex'])} | {fmt(src['capsules'])} |")
    return "\n".join(lines)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cycles", type=int, default=5000)
    p.add_argument("--updates", type=int, default=2000, help="row updates per geometry (0: none)")
    p.add_argument("--backend", default="python", choices=("python", "native"), help="the cycle's back end")
    p.add_argument("--rounds", type=int, default=1, help="sessions per geometry, alternating")
    p.add_argument("--json", default=None, help="also write the results here")
    args = p.parse_args()
    res = run(cycles=args.cycles, updates=args.updates, backend=args.backend, rounds=args.rounds)
    print(markdown(res))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=1)


if __name__ == "__main__":
    main()
