"""Issue 14's per-arm table: Experiment 1 on every bundled arm, and the joint-hold test.

    .venv/bin/python docs/measure_arms.py [ARM ...] [--friction identified|nominal] [--json FILE]

For each arm (default: every robot file in src/leadthrough/robots): the Experiment-1-style
pushes of scenario/pushes.py (3 translations and 3 rotations with 30 % cross-talk) with the
given friction parameters, and the largest deflection of any joint under a step of 10 % of its
effort limit (the plant without friction, 1 s). Prints a Markdown table; tests/test_arms.py
asserts the same quantities against the issue's goals. "identified" identifies each arm's
plant once (friction with each joint's transition velocity, and inertias) and caches it
(scenario/identified.py; ``LEADTHROUGH_CACHE=<empty dir>`` measures from scratch).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from leadthrough.io.robot_files import bundled_robot_names, load_robot
from leadthrough.scenario import run_scenario, scenario_from_dict
from leadthrough.scenario.pushes import axis_pushes
from leadthrough.sim.plant import Plant, PlantConfig


def hold_deflection(arm, share: float = 0.10) -> float:
    """[rad] the largest joint deflection under a step of ``share`` of each effort limit."""
    plant = Plant(arm, PlantConfig(viscous=0.0, static=0.0))
    q0 = np.array(arm.home)
    worst = 0.0
    for j in range(arm.n):
        plant.reset(q0)
        for _ in range(100):
            plant.step()
        disturbance = np.zeros(arm.n)
        disturbance[j] = share * arm.tau_max[j]
        plant.set_joint_torque(disturbance)
        for _ in range(int(1.0 / plant.dt)):
            worst = max(worst, float(np.max(np.abs(plant.step().q_true - q0))))
    return worst


def measure(name: str, friction: str) -> dict:
    arm = load_robot(name)
    start = time.monotonic()
    m = run_scenario(scenario_from_dict(axis_pushes(arm, friction=friction)), model=arm).metrics
    segments = m["segments"]
    return {
        "arm": name, "joints": arm.n,
        "axes": "".join(s["selected_axis"] or "-" for s in segments),
        "off_axis_mm": 1e3 * max(s["off_axis_max"] for s in segments),
        "turn_deg": max(s["orientation_dev_max_deg"] for s in segments),
        "joint_limit_cycles": m["joint_limit_violations"],
        "force_rms_N": m["wrench_error_rms"]["force"],
        "moment_rms_Nm": m["wrench_error_rms"]["moment"],
        "protective_stops": m["protective_stops"],
        "qp_fallbacks": m["qp_failures"],
        "hold_mrad": 1e3 * hold_deflection(arm),
        "wall_s": time.monotonic() - start,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("arms", nargs="*", default=list(bundled_robot_names()))
    parser.add_argument("--friction", default="identified", choices=("identified", "nominal"))
    parser.add_argument("--json", help="also write the rows to this file")
    args = parser.parse_args()
    rows = []
    print("| arm | joints | axes | off-axis [mm] | turn [deg] | joint-limit cycles | force RMS [N] "
          "| moment RMS [N m] | protective stops | QP fallbacks | hold [mrad] |")
    print("|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for name in args.arms:
        r = measure(name, args.friction)
        rows.append(r)
        print(f"| {r['arm']} | {r['joints']} | {r['axes']} | {r['off_axis_mm']:.3f} | {r['turn_deg']:.3f} "
              f"| {r['joint_limit_cycles']} | {r['force_rms_N']:.2f} | {r['moment_rms_Nm']:.3f} "
              f"| {r['protective_stops']} | {r['qp_fallbacks']} | {r['hold_mrad']:.3f} |", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
