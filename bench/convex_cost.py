"""Benchmark: the native obstacle rows alone on the convex links, replayed (issue 15).

Records the references (q, qd) the native controller's constraints block sees during
bench/cycle.py's session (Panda, three boxes, operator pushing, convex links), then replays
them through a fresh native :class:`~leadthrough.motion.native_rows.NativeSafetyConstraints`
built with the controller's own settings, timing every ``update`` call [us] (one Python call
into the core each; its overhead, ~1 us, is included). Also counts, per update, the pairs
coal computed and the rows made. Measures only.

    .venv/bin/python -m bench.convex_cost [--cycles 20000] [--repeats 3] [--save /tmp/traj.npz]
    .venv/bin/python -m bench.convex_cost --load /tmp/traj.npz --repeats 5

``--load``: replay a saved trajectory (the same inputs for two builds compared side by side).
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from bench import cycle
from leadthrough.io.robot_files import load_robot
from leadthrough.loop import ControlLoop, LoopObserver, SimulatedClock
from leadthrough.sim.ideal_robot import IdealRobot


class _Refs(LoopObserver):
    """The references the next cycle's constraints block starts from: the command's q_ref, qd_ref."""

    def __init__(self, cycles: int, n: int):
        self.q = np.zeros((cycles, n))
        self.qd = np.zeros((cycles, n))

    def on_cycle(self, loop, record) -> None:
        k = record.k
        if k < self.q.shape[0] and record.command is not None:
            self.q[k] = record.command.q_ref
            self.qd[k] = record.command.qd_ref


def record(model, cycles: int) -> tuple[np.ndarray, np.ndarray]:
    """(q [rad], qd [rad/s]) (cycles, n): the native convex controller's references over
    bench/cycle.py's session from the home pose (warm-up included)."""
    ctl = cycle.make_controller(model, "convex", "native")
    q = np.array(model.home, dtype=float)
    start = model.tcp_pose(q)
    robot = IdealRobot(model, rate_hz=cycle.RATE_HZ, q0=q)
    robot.hand = cycle.GoalOperator(start.position, start.rotation, robot.truth)
    refs = _Refs(cycles, model.n)
    ControlLoop(robot, ctl, SimulatedClock(), [refs]).run(cycles)
    return refs.q, refs.qd


def merge_parts(model) -> int:
    """Experiment (not the controller's geometry): replace the convex bodies of each URDF link
    that has several collision geometries (the Panda's finger pads, four boxes per finger) by
    the convex hull of their union, which contains them (conservative). Returns how many
    bodies were merged away."""
    from leadthrough.robot.convex import ConvexBody, convex_hull_shape

    bodies = model.convex_bodies
    groups: dict = {}
    for b in bodies:
        stem = b.name.rsplit("_", 1)[0] if b.name.rsplit("_", 1)[-1].isdigit() else b.name
        groups.setdefault((b.link, b.joint, stem), []).append(b)
    merged = []
    for (link, joint, stem), members in groups.items():
        if len(members) == 1 or any(m.vertices is None for m in members):
            merged.extend(members)
            continue
        pts = np.vstack([m.vertices @ m.placement[:3, :3].T + m.placement[:3, 3] for m in members])
        shape, centre, radius, extreme, keep = convex_hull_shape(pts, stem)
        placement = np.eye(4)
        placement[:3, 3] = centre
        merged.append(ConvexBody(link, stem, joint, members[0].frame, placement, shape, radius, extreme, keep))
    model._convex.value = tuple(merged)
    return len(bodies) - len(merged)


def safety_of(model):
    """The native controller's own obstacle rows (same obstacles, settings and geometry)."""
    ctl = cycle.make_controller(model, "convex", "native")
    return ctl.motion.safety


def replay(safety, q: np.ndarray, qd: np.ndarray) -> dict:
    core = safety._core
    update = core.update
    n = q.shape[0]
    times = np.zeros(n)
    pairs = np.zeros(n, dtype=np.int32)
    rows = np.zeros(n, dtype=np.int32)
    clock = time.perf_counter_ns
    cpu0 = time.thread_time()
    for c in range(n):
        qc, qdc = q[c], qd[c]
        t0 = clock()
        update(qc, qdc)
        times[c] = clock() - t0
        pairs[c] = core.pair_count
        rows[c] = core.count
    cpu = (time.thread_time() - cpu0) / n * 1e6  # the loop's thread CPU time per update
    us = times * 1e-3
    return {"updates": n, "loop_cpu_us_per_update": round(cpu, 2), "median_us": round(float(np.median(us)), 2),
            "p90_us": round(float(np.percentile(us, 90)), 2), "p99_us": round(float(np.percentile(us, 99)), 2),
            "max_us": round(float(us.max()), 2), "mean_us": round(float(us.mean()), 2),
            "pairs_median": int(np.median(pairs)), "pairs_max": int(pairs.max()),
            "rows_median": int(np.median(rows)), "rows_max": int(rows.max()),
            "rows_sum": int(rows.sum())}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=20000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--save", default=None)
    ap.add_argument("--load", default=None)
    ap.add_argument("--merge-parts", action="store_true",
                    help="experiment: one hull per URDF link's several geometries (merge_parts)")
    args = ap.parse_args(argv)
    model = load_robot("panda")
    if args.load:
        data = np.load(args.load)
        q, qd = data["q"], data["qd"]
    else:
        q, qd = record(model, args.cycles)
        if args.save:
            np.savez(args.save, q=q, qd=qd)
    merged = merge_parts(model) if args.merge_parts else 0
    safety = safety_of(model)
    results = [replay(safety, q, qd) for _ in range(args.repeats)]
    print(json.dumps({"load": os.getloadavg(), "bodies": safety.k, "merged_away": merged, "replays": results}, indent=1))


if __name__ == "__main__":
    main()
