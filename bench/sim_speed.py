"""Benchmarks 3 and 4: simulation speed of Exp. 1, and the wall time of ``leadthrough demo``.

Exp. 1 (``scenarios/exp1.toml``: Panda, MuJoCo plant at 1 kHz, controller at 250 Hz, 12 s,
``friction = "identified"``) is run with :func:`leadthrough.scenario.run_scenario`, the
model built beforehand and the identification cache (``$LEADTHROUGH_CACHE`` or
``~/.cache/leadthrough``) filled beforehand, so the timed run is the session itself: plant
and controller construction, the loop (operator, controller, servo, physics, logging) and
the metrics. Real-time factor = simulated duration / ``RunResult.wall_time``. The log's
``cycle_time`` gives the controller's share of the loop; the rest is the plant, the
operator and the per-cycle logging.

The demo is run as the user runs it: ``leadthrough demo --out <tmp>`` in a subprocess
(the console script next to this Python), wall time from start to exit, its exit code and
the tail of its output recorded whatever happens.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from leadthrough.scenario import load_scenario, run_scenario
from leadthrough.scenario.runner import plant_config
from leadthrough.robot import RobotModel
from leadthrough.io.robot_files import load_robot

ROOT = Path(__file__).resolve().parent.parent


def warm_identification(model: RobotModel, scenario) -> dict:
    """Fill the identification cache for the scenario's plant (the first run would)."""
    from leadthrough.scenario.identified import cache_root, identified_parameters, truth_key

    pcfg = plant_config(scenario, model)
    directory = cache_root() / "identified" / truth_key(model, pcfg)
    cached = (directory / "friction.toml").is_file() and (directory / "inertia.toml").is_file()
    t0 = time.perf_counter()
    identified_parameters(model, pcfg)
    return {"was_cached": cached, "seconds": round(time.perf_counter() - t0, 3), "cache": str(directory)}


def physics_step_cost(model: RobotModel, scenario, steps: int = 4000) -> dict:
    """Median wall time [us] of one ``mujoco.mj_step`` on the scenario's plant, called alone in
    a loop (servo torques held at the start pose's gravity feed-forward, nobody pushing): the
    part of a control cycle no Python work can remove, ``substeps`` of them per cycle."""
    import mujoco

    from leadthrough.sim.plant import Plant

    pcfg = plant_config(scenario, model)
    plant = Plant(model, pcfg, scenario.obstacles)
    plant.reset(np.array(model.home if scenario.robot.q0 is None else scenario.robot.q0, dtype=float))
    plant._ctrl_view[:] = plant.servo.tau_ff
    m, d = plant.mj_model, plant.mj_data
    perf = time.perf_counter
    ts = np.empty(steps)
    for i in range(steps):
        t0 = perf()
        mujoco.mj_step(m, d)
        ts[i] = perf() - t0
    substeps = int(round(pcfg.rate_hz / scenario.controller.rate_hz))
    step = float(np.median(ts)) * 1e6
    return {"mj_step_median_us": round(step, 2), "substeps_per_cycle": substeps,
            "physics_per_cycle_us": round(substeps * step, 1), "steps_timed": steps}


def exp1_speed(runs: int = 2, model: RobotModel | None = None, progress=None, backend: str = "python") -> dict:
    import dataclasses

    scenario = load_scenario(ROOT / "scenarios" / "exp1.toml")
    scenario = dataclasses.replace(scenario, controller=dataclasses.replace(scenario.controller, backend=backend))
    model = model or load_robot(scenario.robot.model)
    ident = warm_identification(model, scenario) if scenario.friction == "identified" else None
    out = []
    for _ in range(runs):
        cpu0 = time.process_time()
        result = run_scenario(scenario, model=model)
        cpu = time.process_time() - cpu0
        log = result.log
        ct = log.cycle_time[:log.count]
        controller = float(ct.sum())
        out.append({
            "wall_s": round(result.wall_time, 3),
            "cpu_s": round(cpu, 3),
            "real_time_factor": round(scenario.duration / result.wall_time, 2),
            "controller_s": round(controller, 3),
            "controller_share": round(controller / result.wall_time, 3),
            "cycles": int(log.count),
            "per_cycle_total_us": round(1e6 * result.wall_time / log.count, 1),
            "per_cycle_controller_us": round(1e6 * controller / log.count, 1),
            "controller_cycle_median_us": round(float(np.median(ct)) * 1e6, 1),
            "controller_cycle_p99_us": round(float(np.percentile(ct, 99)) * 1e6, 1),
            "controller_cycle_max_us": round(float(ct.max()) * 1e6, 1),
            "status": result.metrics.get("status"),
        })
        if progress is not None:
            progress(1)
    rtf = [r["real_time_factor"] for r in out]
    best = max(range(len(out)), key=lambda i: rtf[i])
    physics = physics_step_cost(model, scenario)
    return {
        "scenario": "scenarios/exp1.toml", "backend": backend, "duration_s": scenario.duration,
        "plant_rate_hz": scenario.plant.rate_hz, "controller_rate_hz": scenario.controller.rate_hz,
        "friction": scenario.friction, "identification": ident,
        "runs": out, "real_time_factor_median": round(float(np.median(rtf)), 2),
        "real_time_factor_best": rtf[best], "goal": ">= 20x", "physics": physics,
        "met": bool(np.median(rtf) >= 20.0),
    }


def demo_time(timeout: float = 300.0) -> dict:
    exe = Path(sys.executable).with_name("leadthrough")
    cmd = [str(exe) if exe.exists() else "leadthrough", "demo", "--out"]
    with tempfile.TemporaryDirectory(prefix="leadthrough-bench-demo-") as tmp:
        cmd = cmd + [tmp]
        t0 = time.perf_counter()
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout,
                                  cwd=tempfile.gettempdir(), env=dict(os.environ))
            wall = time.perf_counter() - t0
            rc, stdout, stderr, timed_out = proc.returncode, proc.stdout, proc.stderr, False
        except subprocess.TimeoutExpired as exc:
            wall = time.perf_counter() - t0
            rc, timed_out = None, True
            stdout = exc.stdout.decode() if isinstance(exc.stdout, bytes) else (exc.stdout or "")
            stderr = exc.stderr.decode() if isinstance(exc.stderr, bytes) else (exc.stderr or "")
        except OSError as exc:
            return {"command": " ".join(cmd), "ok": False, "error": f"{type(exc).__name__}: {exc}",
                    "goal": "<= 60 s", "met": False}
        files = sorted(str(p.relative_to(tmp)) for p in Path(tmp).rglob("*") if p.is_file())
    ok = rc == 0 and not timed_out
    return {
        "command": " ".join(cmd[:-1] + ["<tmp>"]), "wall_s": round(wall, 2), "exit_code": rc,
        "timed_out": timed_out, "timeout_s": timeout, "ok": ok, "files_written": files,
        "stdout_tail": stdout.strip().splitlines()[-5:], "stderr_tail": stderr.strip().splitlines()[-10:],
        "goal": "<= 60 s", "met": bool(ok and wall <= 60.0),
    }
