"""Benchmark: ``MotionStage.step`` in three forms side by side in one run (issue 15).

The Panda near ``bench/cycle.py``'s three boxes, driven by an admittance and an axis task
(pushes of 15 N along x, y, z in turn, both signs, 2 s each): every cycle each stage gets the
same push, in turn, so that a shared machine's drift hits them alike. Per ``step`` [us]:

* ``python``: the Python blocks (``backend = "python"``);
* ``native glue``: the native blocks called one by one from ``motion/stage.py``
  (``backend = "native", single_call = False``);
* ``native single call``: one native call (``motion/native_stage.py``), the target the
  stage's own buffer (``MotionStage.task_target()``);
* ``native single call, any TaskTarget``: one native call, a plain TaskTarget passed as its
  arrays and scalars.

Also written: the non-optimal (RELAXED, BRAKING) cycles and how far each stage's q_ref [rad]
ended from the Python and the glue stage's after the run. Python and native part at ~1e-9
after ~560 cycles with 16 rows active and then drift apart (bench/cycle.py's boxes are axis
aligned: a box face parallel to a capsule has no unique witness point and rounding moves it,
see GENERIC_TILT in tests/test_native_qp.py); the glue path and the single call run the same
C++ in the same order and stay identical.

Then, with ``--controller-cycles``, the whole ``LeadThroughController.step`` per back end
(``bench/cycle.py``'s loop; the native back end's stage is the single call): ``python``,
``native, Python supervisor`` (the native back end with the Python Supervisor swapped in),
``native glue`` (controller.py's step calling the native blocks one by one) and ``native``
(the whole cycle in one native call, src/native/controller.cpp), each run ``--repeats`` times
in turn;
``median_us``, ``p99_us``, ``max_us``: the command's cycle_time (measured inside step, in C++
for the fused cycle); ``call_*``: step() timed by its caller (the Python call included);
``front_median_us``, ``front_p99_us``: the cycle's first block (the measurement check, the
observer, the wrench check).
And the supervisor alone: check_measurement + check_wrench + check_cycle per cycle [us], Python
and native called in turn on the same samples. ``--cycles 0`` skips the stage comparison.

    .venv/bin/python -m bench.native_stage [--cycles 10000] [--controller-cycles 2000] [--repeats 2]
        [--out bench/native_stage.json]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from leadthrough.guidance import TranslationAdmittance  # noqa: E402
from leadthrough.io.robot_files import load_robot  # noqa: E402
from leadthrough.motion import MotionConfig, MotionStage, SafetyConfig, TaskTarget  # noqa: E402
from leadthrough.motion.task import AxisTask  # noqa: E402

DT = 0.004
PUSH = 15.0          # [N]
SEGMENT = 500        # cycles per axis and sign
VARIANTS = {"python": ("python", True, False), "native glue": ("native", False, False),
            "native single call": ("native", True, True),
            "native single call, any TaskTarget": ("native", True, False)}


class Driver:
    """Admittance -> axis task -> stage (what the controller does around MotionStage.step)."""

    def __init__(self, model, obstacles, backend: str, single_call: bool, own_target: bool):
        config = MotionConfig(rest_gain=0.5)
        self.stage = MotionStage(model, DT, config, SafetyConfig(), tuple(obstacles), backend=backend,
                                 single_call=single_call)
        q0 = np.asarray(model.home, dtype=float)
        self.stage.set_rest_posture(q0, config.rest_gain)
        self.stage.reset(q0)
        self.target = self.stage.task_target() if own_target else TaskTarget()
        self.task, self.adm = AxisTask(), TranslationAdmittance(dt=DT)
        self.start(0)

    def start(self, axis: int) -> None:
        kin = self.stage.kin
        self.stage.reset_warm_start()
        self.task.start(kin.position, kin.rotation, axis, False)
        self.adm.start(kin.position, axis)

    def step(self, push: float) -> float:
        kin, f = self.stage.kin, self.adm.filter
        sigma, sigma_dot = f.sigma, f.sigma_dot
        self.adm.update(push)
        self.task.fill(kin, self.target, sigma, sigma_dot, f.sigma, f.sigma_dot)
        t0 = time.perf_counter()
        self.stage.step(self.target)
        t1 = time.perf_counter()
        self.adm.overwrite_from_position(kin.position, kin.twist[:3])
        return t1 - t0


def run(cycles: int = 10000) -> dict:
    from bench import cycle

    model = load_robot("panda")
    drivers = {name: Driver(model, cycle.boxes(), *args) for name, args in VARIANTS.items()}
    times = {name: np.zeros(cycles) for name in drivers}
    statuses = {name: np.zeros(cycles, dtype=int) for name in drivers}
    for k in range(cycles):
        segment = k // SEGMENT
        if k % SEGMENT == 0 and k:
            for d in drivers.values():
                d.start(segment % 3)
        push = PUSH if (segment // 3) % 2 == 0 else -PUSH
        for name, d in drivers.items():
            times[name][k] = d.step(push)
            statuses[name][k] = int(d.stage.result.status)
    ref = drivers["python"].stage.references.q
    glue = drivers["native glue"].stage.references.q
    out = {"robot": model.name, "obstacles": len(cycle.boxes()), "cycles": cycles, "load_1min": os.getloadavg()[0]}
    for name, t in times.items():
        out[name] = {"median_us": round(float(np.median(t)) * 1e6, 1),
                     "p99_us": round(float(np.percentile(t, 99)) * 1e6, 1),
                     "non_optimal_cycles": int(np.count_nonzero(statuses[name])),
                     "q_ref_vs_python_max": float(np.max(np.abs(drivers[name].stage.references.q - ref))),
                     "q_ref_vs_native_glue_max": float(np.max(np.abs(drivers[name].stage.references.q - glue)))}
    out["load_1min_after"] = os.getloadavg()[0]
    return out


def _python_supervisor(controller) -> None:
    from leadthrough.controller.supervisor import Supervisor

    controller.supervisor = Supervisor(controller.model, controller.dt, controller.config.supervisor)
    controller._fused = None  # the fused cycle points at the native supervisor: controller.py's step


def _glue(controller) -> None:
    controller._fused = None  # before reset: controller.py's step over the native blocks


CONTROLLER_VARIANTS = {"python": ("python", None), "native, Python supervisor": ("native", _python_supervisor),
                       "native glue": ("native", _glue), "native": ("native", None)}


def _stats(t: np.ndarray) -> dict:
    return {"median_us": round(float(np.median(t)) * 1e6, 1), "p99_us": round(float(np.percentile(t, 99)) * 1e6, 1),
            "max_us": round(float(np.max(t)) * 1e6, 1)}


def controller_cycles(cycles: int, repeats: int = 2) -> dict:
    """LeadThroughController.step [us] per variant (bench/cycle.py's run), the variants in turn,
    ``repeats`` times (a shared machine's drift hits them alike)."""
    from bench import cycle

    times = {name: [] for name in CONTROLLER_VARIANTS}
    calls = {name: [] for name in CONTROLLER_VARIANTS}
    front = {name: [] for name in CONTROLLER_VARIANTS}
    for _ in range(repeats):
        for name, (backend, instrument) in CONTROLLER_VARIANTS.items():
            run_ = cycle.run(cycles, backend=backend, instrument=instrument)
            times[name].append(run_.cycle_time)
            calls[name].append(run_.call_time)
            front[name].append(run_.block_time[:, 0])
    out = {}
    for name in CONTROLLER_VARIANTS:
        t = np.concatenate(times[name])
        f = _stats(np.concatenate(front[name]))
        c = _stats(np.concatenate(calls[name]))  # step() timed by the caller (Python overhead included)
        out[name] = {"cycles": int(t.size), **_stats(t), "front_median_us": f["median_us"], "front_p99_us": f["p99_us"],
                     "call_median_us": c["median_us"], "call_p99_us": c["p99_us"], "call_max_us": c["max_us"]}
    return out


def supervisor_calls(cycles: int) -> dict:
    """check_measurement + check_wrench + check_cycle [us] per cycle, Python and native in turn."""
    from leadthrough.controller import Measurement
    from leadthrough.controller.native import NativeSupervisor
    from leadthrough.controller.supervisor import Supervisor

    model = load_robot("panda")
    sups = {"python": Supervisor(model, DT), "native": NativeSupervisor(model, DT)}
    q = np.array(model.home, dtype=float)
    for s in sups.values():
        s.reset(q)
    rng = np.random.default_rng(0)
    times = {name: np.zeros(cycles) for name in sups}
    wrench = np.zeros(6)
    perf = time.perf_counter
    for k in range(cycles):
        q = q + rng.normal(0.0, 2e-4, model.n)
        m = Measurement(t=(k + 1) * DT, q=q, qd=rng.normal(0.0, 0.1, model.n), tau=rng.normal(0.0, 5.0, model.n))
        wrench[:] = rng.normal(0.0, 5.0, 6)
        for name, s in sups.items():
            t0 = perf()
            s.check_measurement(m)
            s.check_wrench(m.t, wrench)
            s.check_cycle(m.t, 0.0005)
            times[name][k] = perf() - t0
    return {name: _stats(t) for name, t in times.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=10000)
    parser.add_argument("--controller-cycles", type=int, default=2000, help="whole-step comparison (0: skip)")
    parser.add_argument("--repeats", type=int, default=2, help="runs of each controller variant, in turn")
    parser.add_argument("--out", default="bench/native_stage.json")
    args = parser.parse_args()
    res = run(args.cycles) if args.cycles else {}
    if args.controller_cycles:
        res["controller step"] = controller_cycles(args.controller_cycles, args.repeats)
        res["supervisor checks per cycle"] = supervisor_calls(10 * args.controller_cycles)
    text = json.dumps(res, indent=1)
    print(text)
    with open(args.out, "w") as f:
        f.write(text + "\n")


if __name__ == "__main__":
    main()
