"""Per-call time of the native blocks against the Python ones (issue 15), side by side.

For each block ported to C++ (admittance filters, joint bounds, references, reference
kinematics, axis speed cap, axis task) both versions are fed the same inputs, N calls each,
interleaved in rounds so that both see the same machine load; the median over rounds of the mean time per call is
printed, [us], with the ratio. The calls are the adapters' public methods, as the controller
and the motion stage make them (the Python-call overhead of the adapter is included).
Measures only; nothing is asserted. ``--step-cycles N`` also runs N cycles of the whole
``step()`` in each back end (bench/cycle.py's session: Panda, three boxes, capsule links) and
prints the medians of its thread CPU time and of every block (``Command.timing``).

    python bench/native_blocks.py [--calls 10000] [--rounds 5] [--robot panda] [--step-cycles 4000]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

from leadthrough.guidance.admittance import PlainAdmittance6D, RotationAdmittance, TranslationAdmittance
from leadthrough.guidance.native import (NativePlainAdmittance6D, NativeRotationAdmittance,
                                         NativeTranslationAdmittance)
from leadthrough.io.robot_files import load_robot
from leadthrough.motion.axis_speed_cap import AxisSpeedCap
from leadthrough.motion.joint_bounds import JointAccelerationBounds
from leadthrough.motion.kinematics import ReferenceKinematics
from leadthrough.motion.native import (NativeAxisSpeedCap, NativeAxisTask, NativeJointAccelerationBounds,
                                       NativeReferenceIntegrator, NativeReferenceKinematics)
from leadthrough.motion.task import AxisTask
from leadthrough.motion.task_target import TaskTarget
from leadthrough.motion.references import ReferenceIntegrator


def _cases(model, calls: int):
    """(name, python call, native call) with their inputs bound; each call is one cycle's use."""
    rng = np.random.default_rng(0)
    n, dt = model.n, 0.004
    q = np.array(model.home, dtype=float)
    qd = rng.normal(0.0, 0.3, n)
    u = rng.normal(0.0, 1.0, n)
    mus = rng.normal(0.0, 10.0, calls)
    wrenches = rng.normal(0.0, 5.0, (calls, 6))
    cases = []

    def pair(make_py, make_nat, run):
        py, nat = make_py(), make_nat()
        return (lambda: run(py)), (lambda: run(nat))

    def translation(a):
        a.start(np.zeros(3), 0)
        for k in range(calls):
            a.update(mus[k])
            a.overwrite_from_position(a.p_ref, a.v_ref)

    def rotation(a):
        a.start(np.eye(3), 2)
        for k in range(calls):
            a.update(mus[k])
            a.overwrite_from_orientation(a.R_ref, a.omega_ref)

    def plain(a):
        a.start(np.zeros(3), np.eye(3))
        for k in range(calls):
            a.update(wrenches[k])
            a.overwrite(a.p_ref, a.R_ref, a.twist_ref)

    cases.append(("TranslationAdmittance update + overwrite",
                  *pair(lambda: TranslationAdmittance(dt=dt), lambda: NativeTranslationAdmittance(dt=dt), translation)))
    cases.append(("RotationAdmittance update + overwrite",
                  *pair(lambda: RotationAdmittance(dt=dt), lambda: NativeRotationAdmittance(dt=dt), rotation)))
    cases.append(("PlainAdmittance6D update + overwrite",
                  *pair(lambda: PlainAdmittance6D(dt=dt), lambda: NativePlainAdmittance6D(dt=dt), plain)))

    bounds_args = (model.q_min, model.q_max, model.qd_max, model.qdd_max, dt)

    def bounds(b):
        b.reset(q)
        for _ in range(calls):
            b.update(q, qd)

    cases.append(("JointAccelerationBounds.update",
                  *pair(lambda: JointAccelerationBounds(*bounds_args), lambda: NativeJointAccelerationBounds(*bounds_args),
                        bounds)))

    def references(r):
        r.reset(q, qd)
        for _ in range(calls):
            r.step(u)

    cases.append(("ReferenceIntegrator.step",
                  *pair(lambda: ReferenceIntegrator(n, dt), lambda: NativeReferenceIntegrator(n, dt), references)))

    def kinematics(k):
        for _ in range(calls):
            k.update(q, qd)

    cases.append((f"ReferenceKinematics.update ({len(model.capsule_frame_ids)} capsules)",
                  *pair(lambda: ReferenceKinematics(model), lambda: NativeReferenceKinematics(model), kinematics)))

    reference = ReferenceKinematics(model)
    reference.update(q, qd)
    J = reference.J.copy()
    task = TaskTarget()
    task.gamma[0] = 1.0
    task.sigma_dot = task.sigma_dot_ref = 0.1
    rows_A = np.ascontiguousarray(rng.normal(0.0, 1.0, (8, n)) + 3.0 * J[0] / np.linalg.norm(J[0]))
    rows_room = np.full(8, 0.001)
    cap_args = (model.q_min, model.q_max, model.qd_max, model.qdd_max, dt)

    def cap(c, rows):
        c.reset()
        for k in range(calls):
            task.sigma = 1e-4 * k
            c.update(J, q, task, 1.0, *rows)

    for label, rows in (("no rows", (None, None)), ("8 rows near", (rows_A, rows_room))):
        cases.append((f"AxisSpeedCap.update ({label})",
                      *pair(lambda: AxisSpeedCap(*cap_args), lambda: NativeAxisSpeedCap(*cap_args),
                            lambda c, rows=rows: cap(c, rows))))

    target = TaskTarget()

    def axis_task(t):
        t.start(reference.position, reference.rotation, 1, True)
        for k in range(calls):
            t.fill(reference, target, 1e-4 * k, 0.1, 1e-4 * (k + 1), 0.1)

    cases.append(("AxisTask.fill (rotation)", *pair(AxisTask, NativeAxisTask, axis_task)))
    return cases


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=10_000)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--robot", default="panda")
    parser.add_argument("--step-cycles", type=int, default=0)
    args = parser.parse_args()
    model = load_robot(args.robot)
    print(f"{args.robot}, {args.calls} calls x {args.rounds} rounds, load average {os.getloadavg()[0]:.2f} "
          f"on {os.cpu_count()} CPUs")
    print(f"{'block':48s} {'python us':>10s} {'native us':>10s} {'speed-up':>9s}")
    for name, run_py, run_nat in _cases(model, args.calls):
        times = {"python": [], "native": []}
        for _ in range(args.rounds):
            for label, run in (("python", run_py), ("native", run_nat)):
                start = time.perf_counter()
                run()
                times[label].append((time.perf_counter() - start) / args.calls * 1e6)
        py, nat = statistics.median(times["python"]), statistics.median(times["native"])
        print(f"{name:48s} {py:10.2f} {nat:10.2f} {py / nat:8.1f}x")
    if args.step_cycles:
        whole_step(args.step_cycles)


def whole_step(cycles: int) -> None:
    """Median thread CPU time of step() and of each block [us], Python then native."""
    import cycle  # bench/cycle.py

    from leadthrough.controller import BLOCKS
    print(f"\nstep(), {cycles} cycles (bench/cycle.py, capsules), median [us]")
    print(f"{'back end':10s} {'step cpu':>9s} " + " ".join(f"{b:>13s}" for b in BLOCKS))
    for backend in ("python", "native"):
        run = cycle.run(cycles, backend=backend, link_geometry="capsules")
        blocks = " ".join(f"{np.median(run.block_time[:, i]) * 1e6:13.1f}" for i in range(len(BLOCKS)))
        print(f"{backend:10s} {np.median(run.cpu_time) * 1e6:9.1f} {blocks}")


if __name__ == "__main__":
    main()
