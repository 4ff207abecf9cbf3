"""Performance benchmarks of issue 7: writes results.json, README.md and profile.txt.

    python bench/run.py --out bench            # the full run (make bench), ~6-10 min
    python bench/run.py --out /tmp/b --quick   # a smoke run, ~1-2 min
    python -m bench.run --only cycle,qp        # a subset (cycle, profile, qp, sim, demo, formulations, campaign)

1. cycle   -- LeadThroughController.step, Panda, three boxes, operator pushing (bench/cycle.py);
              the true floor: that cycle's library calls replayed alone (bench/floor.py)
   profile -- cProfile of the same cycle (plain, and with compiled calls made visible)
2. qp      -- QP shoot-out on the QPs of scenarios/exp1..4 (bench/qp_shootout.py)
3. sim     -- real-time factor of Exp. 1 (bench/sim_speed.py)
4. demo    -- wall time of ``leadthrough demo`` (bench/sim_speed.py)
   formulations -- the two obstacle-row formulations compared (bench/formulations/,
               docs/obstacle-constraints.md section 8)
   geometry -- the links' convex geometry against capsules, per cycle and per row update
               (bench/geometry.py, docs/obstacle-constraints.md section 11)
   campaign -- campaign throughput, runs/s/core, on the local pool and on a local Ray
               instance with the same seeds (bench/campaign_throughput.py, issue 18)

No timing here is a pass/fail test: the numbers are compared with the issue's goals and
written down, whatever they are. A stage that fails is recorded with its error, and the
others still run.
"""

from __future__ import annotations

import os

# as the CLI does: small matrices everywhere, BLAS threads only cost (before numpy loads)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import datetime  # noqa: E402
import hashlib  # noqa: E402
import io  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import traceback  # noqa: E402
from importlib import metadata  # noqa: E402
from pathlib import Path  # noqa: E402
from leadthrough.io.robot_files import load_robot

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

STAGES = ("cycle", "profile", "qp", "sim", "demo", "formulations", "geometry", "campaign")
PACKAGES = ("leadthrough", "numpy", "scipy", "pin", "coal", "mujoco", "daqp", "proxsuite", "quadprog",
            "osqp", "casadi")


# -- machine ---------------------------------------------------------------------------------

def machine_info() -> dict:
    cpu, mhz = None, None
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name") and cpu is None:
                cpu = line.split(":", 1)[1].strip()
            elif line.startswith("cpu MHz") and mhz is None:
                mhz = float(line.split(":", 1)[1])
    except OSError:
        pass
    versions = {}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                                text=True, timeout=10).stdout.strip() or None
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "src"], cwd=ROOT, capture_output=True,
                               text=True, timeout=10).stdout.strip() != ""
        diff = subprocess.run(["git", "diff", "HEAD", "--", "src"], cwd=ROOT, capture_output=True,
                              timeout=10).stdout
        untracked = subprocess.run(["git", "ls-files", "--others", "--exclude-standard", "--", "src"], cwd=ROOT,
                                   capture_output=True, text=True, timeout=10).stdout.split()
        digest = hashlib.sha1(diff)
        for name in sorted(untracked):
            digest.update(name.encode())
            digest.update((ROOT / name).read_bytes())
        src_state = digest.hexdigest()[:12] if dirty else None
    except (OSError, subprocess.SubprocessError):
        commit, dirty, src_state = None, None, None
    return {
        "cpu": cpu or platform.processor(), "cpu_mhz": mhz, "logical_cpus": os.cpu_count(),
        "usable_cpus": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "platform": platform.platform(), "python": platform.python_version(),
        "versions": versions, "git_commit": commit, "src_modified": dirty,
        "src_diff_sha1": src_state,  # identifies uncommitted src/ changes (diff + untracked files)
        "blas_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
    }


def python_reference_us() -> float:
    """[us] best of 5 of ``sum(range(1000))``: how fast this machine runs Python right now.
    On a shared VM it moves by tens of percent within minutes, taking every timing with it;
    compare runs by it before comparing code."""
    import timeit

    return round(min(timeit.repeat("sum(range(1000))", number=2000, repeat=5)) / 2000 * 1e6, 2)


def load_average() -> list[float]:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return []


def cpu_counters() -> dict:
    """Machine-wide CPU counters (/proc/stat, seconds) and this process's CPU time."""
    out = {"t": time.perf_counter()}
    try:
        fields = Path("/proc/stat").read_text().splitlines()[0].split()[1:]
        hz = os.sysconf("SC_CLK_TCK")
        v = [int(x) / hz for x in fields]
        out.update(total=sum(v[:8]), busy=v[0] + v[1] + v[2] + v[5] + v[6], steal=v[7])
    except (OSError, ValueError, IndexError):
        pass
    t = os.times()
    out["own"] = t.user + t.system + t.children_user + t.children_system
    return out


def machine_usage(before: dict, after: dict) -> dict:
    """Over an interval: the share of all CPUs' time that other processes used, and the
    hypervisor's steal share (a vCPU taken away: time that even thread CPU clocks count)."""
    if "total" not in before or "total" not in after:
        return {}
    total = after["total"] - before["total"]
    if total <= 0:
        return {}
    others = (after["busy"] - before["busy"]) - (after["own"] - before["own"])
    return {"other_processes_cpu_share": round(max(others, 0.0) / total, 3),
            "steal_share": round((after["steal"] - before["steal"]) / total, 3),
            "seconds": round(after["t"] - before["t"], 1)}


# -- progress --------------------------------------------------------------------------------

def say(text: str) -> None:
    print(f"[bench {time.strftime('%H:%M:%S')}] {text}", file=sys.stderr, flush=True)


def bar(total: int, desc: str):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="it", leave=False, mininterval=0.5, file=sys.stderr)


# -- stages ----------------------------------------------------------------------------------

def stage_cycle(args, model, results: dict) -> None:
    from bench import cycle

    out = {"method": "kinematic closed loop (bench/cycle.py docstring): measured q, qd = the "
                     "last references; tau = RNEA + F - J^T w; three boxes; goal-seeking pushes; "
                     f"{cycle.WARMUP_CYCLES} warm-up cycles not counted",
           "rate_hz": cycle.RATE_HZ, "boxes": [{"center": c, "size": s} for c, s in cycle.BOXES],
           "goals": {"median_us": 100, "p99_us": 250, "max_us": 1000}}
    for backend in ("python", "native"):
        for label, enabled in (("gc_enabled", True), ("gc_disabled", False)):
            say(f"cycle ({backend}): {args.cycles} cycles, {label.replace('_', ' ')}")
            load0 = load_average()
            counters = cpu_counters()
            try:
                with bar(args.cycles + cycle.WARMUP_CYCLES, f"cycle {backend} ({label})") as b:
                    run_ = cycle.run(args.cycles, gc_enabled=enabled, model=model, progress=b.update,
                                     backend=backend)
            except Exception as exc:  # noqa: BLE001 - e.g. the native core not built
                out.setdefault(backend, {})["error"] = f"{type(exc).__name__}: {exc}"
                say(f"cycle ({backend}) failed: {exc}")
                break
            summary = cycle.summarize(run_)
            summary["backend"] = backend
            summary["machine_usage"] = machine_usage(counters, cpu_counters())
            summary["load_average_before"] = load0
            summary["load_average_after"] = load_average()
            summary["goals_met"] = {"median": summary["median_us"] <= 100, "p99": summary["p99_us"] <= 250,
                                    "max": summary["max_us"] < 1000}
            # the python back end's figures stay where they were (out[label]); native's beside them
            (out if backend == "python" else out.setdefault("native", {}))[label] = summary
            say(f"cycle {backend} ({label}): median {summary['median_us']:.0f} us, p99 {summary['p99_us']:.0f} us, "
                f"p99.9 {summary['p99.9_us']:.0f} us, max {summary['max_us']:.0f} us; CPU median "
                f"{summary['cpu_median_us']:.0f} us; rows in "
                f"{100 * summary['fraction_cycles_with_obstacle_rows']:.0f} % of cycles")
    if "gc_enabled" in out.get("native", {}):  # the same as a robot's real-time thread runs it
        say(f"cycle (native, SCHED_FIFO {cycle.REALTIME_PRIORITY}, memory locked): {args.cycles} cycles, gc enabled")
        try:
            with cycle.realtime_scheduling() as rt:
                if rt.active:
                    with bar(args.cycles + cycle.WARMUP_CYCLES, "cycle native real-time") as b:
                        run_ = cycle.run(args.cycles, model=model, progress=b.update, backend="native")
            if rt.active:
                summary = cycle.summarize(run_)
                summary.update(backend="native", scheduler=f"SCHED_FIFO {cycle.REALTIME_PRIORITY}",
                               memory_locked=rt.locked)
                summary["goals_met"] = {"median": summary["median_us"] <= 100, "p99": summary["p99_us"] <= 250,
                                        "max": summary["max_us"] < 1000}
                out["native"]["realtime_gc_enabled"] = summary
                say(f"cycle native real-time: median {summary['median_us']:.0f} us, p99 {summary['p99_us']:.0f} us, "
                    f"max {summary['max_us']:.0f} us")
            else:
                out["native"]["realtime_error"] = "SCHED_FIFO not permitted (needs root or CAP_SYS_NICE)"
        except Exception as exc:  # noqa: BLE001 - recorded, the other figures stand
            out["native"]["realtime_error"] = f"{type(exc).__name__}: {exc}"
    if "gc_enabled" in out.get("native", {}):  # the capsules beside the default (convex), gc on
        say(f"cycle (native, capsules): {args.cycles} cycles, gc enabled")
        try:
            with bar(args.cycles + cycle.WARMUP_CYCLES, "cycle native capsules") as b:
                run_ = cycle.run(args.cycles, model=model, progress=b.update, backend="native",
                                 link_geometry="capsules")
            summary = cycle.summarize(run_)
            summary.update(backend="native", link_geometry="capsules")
            out["native"]["capsules_gc_enabled"] = summary
            say(f"cycle native capsules: median {summary['median_us']:.0f} us, p99 {summary['p99_us']:.0f} us, "
                f"max {summary['max_us']:.0f} us")
        except Exception as exc:  # noqa: BLE001 - recorded, the other figures stand
            out["native"]["capsules_error"] = f"{type(exc).__name__}: {exc}"
    from bench import floor

    say("cycle: the floor, the Python cycle's library calls replayed alone (bench/floor.py)")
    try:
        out["floor"] = fl = floor.floor(cycles=min(args.cycles, 2000), model=model)
        say(f"cycle: floor median {fl['floor_median_us']:.0f} us (" + ", ".join(
            f"{k} {v:.0f}" for k, v in fl["parts_median_us"].items()) + " us)")
    except Exception as exc:  # noqa: BLE001 - recorded, the other figures stand
        out["floor"] = {"error": f"{type(exc).__name__}: {exc}"}
        say(f"cycle: floor failed: {exc}")
    results["cycle"] = out


def stage_profile(args, model, results: dict) -> None:
    import cProfile

    from bench import cycle

    text = [f"# Profile of LeadThroughController.step (bench/cycle.py workload, {args.profile_cycles} "
            f"cycles after {cycle.WARMUP_CYCLES} warm-up; profiler enabled around step() only)",
            f"# generated by bench/run.py on {datetime.datetime.now().isoformat(timespec='seconds')}, "
            f"load average {load_average()}", ""]
    say(f"profile: plain cProfile, {args.profile_cycles} cycles")
    prof = cProfile.Profile()
    with bar(args.profile_cycles + cycle.WARMUP_CYCLES, "profile (plain)") as b:
        cycle.run(args.profile_cycles, model=model, profile=prof, progress=b.update)
    text += ["=" * 100, "A. Plain cProfile, top 30 by tottime.",
             "   Compiled calls (pinocchio, coal, DAQP, LAPACK, numpy ufuncs and np.dot-like C functions)",
             "   are invisible to cProfile: their time is inside the CALLER's tottime here.",
             "=" * 100, cycle.profile_text(prof, 30)]
    say(f"profile: compiled calls made visible, {args.profile_cycles} cycles")
    with bar(args.profile_cycles + cycle.WARMUP_CYCLES, "profile (instrumented)") as b:
        prof2 = cProfile.Profile()
        with cycle.visible_compiled_calls():
            cycle.run(args.profile_cycles, model=model, profile=prof2, progress=b.update)
    split = cycle.library_split(prof2)
    total = sum(r[1] for r in split) or 1.0
    per = 1e6 / args.profile_cycles
    lines = [f"{'category':<66} {'tottime s':>9} {'share':>6} {'us/cycle':>9} {'calls/cycle':>11}"]
    for name, tt, calls in split:
        lines.append(f"{name:<66} {tt:9.3f} {100 * tt / total:5.1f}% {tt * per:9.1f} "
                     f"{calls / args.profile_cycles:11.1f}")
    text += ["=" * 100,
             "B. The same workload with every compiled entry point wrapped in a named Python function",
             "   (<pinocchio>, <coal>, <daqp>, <lapack>, <numpy>: see bench/cycle.py, visible_compiled_calls),",
             "   so that their own time is separated from the Python code calling them. Profiler overhead",
             "   inflates Python-level calls (~1 us per call), so the shares overstate Python somewhat;",
             "   the unprofiled per-block medians are in results.json / README.md.",
             "=" * 100, "Split by library (tottime):", *lines, "", cycle.profile_text(prof2, 30)]
    say(f"profile: per-function times without a profiler, {args.profile_cycles} cycles")
    with bar(args.profile_cycles + cycle.WARMUP_CYCLES, "function times") as b:
        functions = cycle.function_times(args.profile_cycles, model=model, progress=b.update)
    text += ["=" * 100,
             "C. Inclusive wall time of selected methods WITHOUT a profiler (perf_counter wrappers on the",
             "   controller's instances, ~0.2 us each); indented = called by the line above. Same workload.",
             "=" * 100,
             f"{'function':<60} {'calls/cycle':>11} {'median us':>10} {'us/cycle':>9}"]
    text += [f"{r['function']:<60} {r['calls_per_cycle']:11.2f} {r['median_us']:10.1f} {r['per_cycle_us']:9.1f}"
             for r in functions]
    text.append("")
    say("profile: kernel costs")
    kernels = cycle.kernel_costs(model)
    text += ["=" * 100, "D. Median cost of the compiled calls one cycle makes, called alone in a tight loop",
             "   (hot caches: a lower bound; at the benchmark's home pose, 3 boxes)", "=" * 100]
    text += [f"{name:<75} {us:8.2f} us" for name, us in kernels.items()]
    say("profile: Exp. 1 simulation (sim-speed goal)")
    import pstats

    from leadthrough.scenario import load_scenario, run_scenario

    prof3 = cProfile.Profile()
    scenario = load_scenario(ROOT / "scenarios" / "exp1.toml")
    from bench import sim_speed

    sim_speed.warm_identification(model, scenario)
    prof3.runcall(run_scenario, scenario, model=model)
    st = pstats.Stats(prof3)
    sim_total = st.total_tt
    step = sum(ct for (f, _l, name), (_cc, _nc, _tt, ct, _c) in st.stats.items()
               if name == "step" and f.endswith("controller/controller.py"))
    text += ["=" * 100,
             "E. Exp. 1 simulation (scenarios/exp1.toml, 12 s, plant 1 kHz) under plain cProfile: where the",
             f"   non-controller time goes. LeadThroughController.step: {step:.2f} s of {sim_total:.2f} s profiled "
             f"({100 * step / sim_total:.0f} %).",
             "=" * 100]
    stream = io.StringIO()
    pstats.Stats(prof3, stream=stream).sort_stats("tottime").print_stats(30)
    text.append(stream.getvalue())
    path = Path(args.out) / "profile.txt"
    path.write_text("\n".join(text) + "\n")
    results["profile"] = {"file": str(path), "cycles": args.profile_cycles, "function_times": functions,
                          "split_us_per_cycle": {name: round(tt * per, 1) for name, tt, _ in split},
                          "split_share": {name: round(tt / total, 3) for name, tt, _ in split},
                          "kernel_costs_us": kernels}
    say(f"profile: wrote {path}")


def stage_qp(args, model, results: dict) -> None:
    from bench import qp_shootout

    record_dir = Path(args.out) / "qp_records"
    say(f"qp: recording the QPs of {', '.join(qp_shootout.EXPERIMENTS)}"
        + (f" (first {args.qp_duration:g} s each)" if args.qp_duration else ""))
    info = qp_shootout.record(record_dir, duration=args.qp_duration, model=model,
                              progress=lambda name: say(f"qp: recorded {name}"))
    streams = qp_shootout.load_streams(record_dir, limit=args.qp_limit)
    total = sum(len(v) for v in streams.values())
    passes = args.qp_repeats + 1
    say(f"qp: replaying {total} QPs, {args.qp_repeats} interleaved pass(es) + 1 isolated pass")
    with bar(total * passes, "qp replay") as b:
        out = qp_shootout.replay(streams, repeats=args.qp_repeats, isolated=True, progress=b.update)
    out["recordings"] = info
    results["qp"] = out
    d = out["solvers"].get(out["default_backend"], {})
    q = out["solvers"].get("qpoases")
    if q:
        say(f"qp: daqp call {d.get('call_median_us')} us vs qpOASES {q.get('call_median_us')} us (median); "
            f"solver {d.get('solve_median_us')} vs {q.get('solve_median_us')} us")
    c, qc = out["solvers"].get("daqp_core"), out["solvers"].get("qpoases_cpp")
    if c and qc:
        say(f"qp: core DAQP {c.get('solve_median_us')} / {c.get('solve_p99_us')} us vs qpOASES (C++) "
            f"{qc.get('solve_median_us')} / {qc.get('solve_p99_us')} us (library call, median / p99)")


def stage_sim(args, model, results: dict) -> None:
    from bench import sim_speed

    say(f"sim: Exp. 1, {args.sim_runs} run(s)")
    out = sim_speed.exp1_speed(runs=args.sim_runs, model=model)
    say(f"sim: real-time factor {out['real_time_factor_median']}x (median of {args.sim_runs})")
    try:
        out["native"] = sim_speed.exp1_speed(runs=args.sim_runs, model=model, backend="native")
        say(f"sim (native): real-time factor {out['native']['real_time_factor_median']}x")
    except Exception as exc:  # noqa: BLE001
        out["native"] = {"error": f"{type(exc).__name__}: {exc}"}
    results["sim"] = out


def stage_demo(args, model, results: dict) -> None:
    from bench import sim_speed

    say("demo: leadthrough demo --out <tmp> (subprocess)")
    out = sim_speed.demo_time(timeout=args.demo_timeout)
    results["demo"] = out
    say(f"demo: exit {out.get('exit_code')} after {out.get('wall_s')} s")


def stage_formulations(args, model, results: dict) -> None:
    from bench import formulations

    say("formulations: damper vs vertex rows (update cost, conservatism against (19), closed loop)")
    with bar(formulations.total_work(args.quick), "formulations") as progress:
        out = formulations.run(quick=args.quick, model=model, progress=progress.update)
    results["formulations"] = out
    say(f"formulations: done in {out['wall_s']} s")


def stage_geometry(args, model, results: dict) -> None:
    from bench import geometry

    cycles, updates = (1000, 300) if args.quick else (5000, 2000)
    say(f"geometry: convex vs capsules, {cycles} cycles and {updates} row updates each")
    with bar(2 * (cycles + 500), "geometry") as b:
        out = geometry.run(model=model, cycles=cycles, updates=updates, progress=b.update)
    results["geometry"] = out
    c = out["cycle"]
    say(f"geometry: cycle CPU median convex {c['convex']['cpu_median_us']:.0f} us, capsules "
        f"{c['capsules']['cpu_median_us']:.0f} us")


def stage_campaign(args, model, results: dict) -> None:
    from bench import campaign_throughput

    results["campaign"] = campaign_throughput.measure(runs=args.campaign_runs, progress=say,
                                                      keep=Path(args.out) / "campaign_runs")


# -- report ----------------------------------------------------------------------------------

def _fmt(x, unit="", digits=0):
    if x is None:
        return "n/a"
    if isinstance(x, float) and digits:
        return f"{x:.{digits}f}{unit}"
    if isinstance(x, (int, float)):
        return f"{x:,.0f}{unit}" if abs(x) >= 10 or digits == 0 else f"{x:.2f}{unit}"
    return str(x)


def _ok(flag) -> str:
    return "n/a" if flag is None else ("**met**" if flag else "**not met**")


FLOOR_LIBRARIES = ("pinocchio (compiled)", "coal GJK/EPA (pin.computeDistance) + coal results",
                   "DAQP (daqp.solve)", "LAPACK dsyev (scipy)")


def cycle_floor(results: dict) -> dict:
    """The floor of issue 15: the compiled library calls one cycle makes (Pinocchio, coal,
    DAQP, LAPACK), each timed alone around its call (profile part B, a one-line wrapper per
    call), summed per cycle; no Python and no binding work of ours."""
    split = results.get("profile", {}).get("split_us_per_cycle") or {}
    parts = {name: split[name] for name in FLOOR_LIBRARIES if name in split}
    if not parts:
        return {}
    return {"floor_us": round(sum(parts.values()), 1), "parts_us": parts,
            "method": cycle_floor.__doc__.split("\n\n")[0].replace("\n", " ").strip()}


def write_readme(results: dict, path: Path, command: str) -> None:
    m = results["machine"]
    L = ["# Benchmarks (issue 7)", "",
         f"Generated by `{command}` on {results['started']} ({results['mode']} mode, "
         f"{results['elapsed_s']:.0f} s). Numbers are from this machine, shared with other test runs "
         "while it ran: see the load averages. Nothing here is a test; `make bench` only measures.", ""]
    # summary table
    L += ["## Results against the goals", "",
          "| # | what | measured | goal | |", "|---|---|---|---|---|"]
    c = results.get("cycle", {})
    for label in ("gc_enabled", "gc_disabled"):
        s = c.get(label)
        if not s:
            continue
        tag = "gc on" if label == "gc_enabled" else "gc off"
        L.append(f"| 1 | `step` cycle time, {tag}, {s['cycles']:,} cycles: median / p99 / p99.9 / max | "
                 f"{s['median_us']:.0f} / {s['p99_us']:.0f} / {s['p99.9_us']:.0f} / {s['max_us']:.0f} us | "
                 f"<= 100 / <= 250 / - / < 1000 us | median {_ok(s['goals_met']['median'])}, "
                 f"p99 {_ok(s['goals_met']['p99'])}, max {_ok(s['goals_met']['max'])} |")
        use = s.get("machine_usage", {})
        L.append(f"| 1 | same, thread CPU time of the call (preemption by other processes excluded) | "
                 f"{s['cpu_median_us']:.0f} / {s['cpu_p99_us']:.0f} / {s['cpu_p99.9_us']:.0f} / "
                 f"{s['cpu_max_us']:.0f} us | | {s['preempted_cycles']} cycles preempted; other processes "
                 f"used {100 * use.get('other_processes_cpu_share', float('nan')):.0f} % of the CPUs, "
                 f"steal {100 * use.get('steal_share', float('nan')):.1f} % |")
    if c.get("error"):
        L.append(f"| 1 | cycle benchmark | failed: {c['error']} | | |")
    nat = c.get("native", {})
    for label in ("gc_enabled", "gc_disabled"):
        s = nat.get(label)
        if not s:
            continue
        tag = "gc on" if label == "gc_enabled" else "gc off"
        L.append(f"| 1 | **native** `step` cycle time, {tag}, {s['cycles']:,} cycles: median / p99 / p99.9 / max | "
                 f"{s['median_us']:.0f} / {s['p99_us']:.0f} / {s['p99.9_us']:.0f} / {s['max_us']:.0f} us | "
                 f"<= 100 / <= 250 / - / < 1000 us | median {_ok(s['goals_met']['median'])}, "
                 f"p99 {_ok(s['goals_met']['p99'])}, max {_ok(s['goals_met']['max'])} |")
        if "cpu_max_us" in s:
            L.append(f"| 1 | same, thread CPU time of the call | {s['cpu_median_us']:.0f} / {s['cpu_p99_us']:.0f} / "
                     f"{s['cpu_p99.9_us']:.0f} / {s['cpu_max_us']:.0f} us | | {s['over_1ms']} cycles over 1 ms "
                     f"of wall time, {s['preempted_cycles']} preempted |")
    s = nat.get("realtime_gc_enabled")
    if s:  # a robot's real-time thread: SCHED_FIFO, memory locked
        L.append(f"| 1 | **native** `step`, {s['scheduler']}, memory {'locked' if s.get('memory_locked') else 'not locked'}, "
                 f"gc on, {s['cycles']:,} cycles: median / p99 / p99.9 / max | {s['median_us']:.0f} / "
                 f"{s['p99_us']:.0f} / {s['p99.9_us']:.0f} / {s['max_us']:.0f} us | <= 100 / <= 250 / - / < 1000 us | "
                 f"median {_ok(s['goals_met']['median'])}, p99 {_ok(s['goals_met']['p99'])}, "
                 f"max {_ok(s['goals_met']['max'])} ({s['over_1ms']} cycles over 1 ms) |")
    elif nat.get("realtime_error"):
        L.append(f"| 1 | native `step` at SCHED_FIFO | not run: {nat['realtime_error']} | | |")
    s = nat.get("capsules_gc_enabled")
    if s:
        L.append(f"| 1 | same, `link_geometry = \"capsules\"` (the default is convex), gc on, {s['cycles']:,} "
                 f"cycles: median / p99 / p99.9 / max | {s['median_us']:.0f} / {s['p99_us']:.0f} / "
                 f"{s['p99.9_us']:.0f} / {s['max_us']:.0f} us | | (for comparison) |")
    if nat.get("capsules_error"):
        L.append(f"| 1 | native cycle benchmark, capsules | failed: {nat['capsules_error']} | | |")
    if nat.get("error"):
        L.append(f"| 1 | native cycle benchmark | failed: {nat['error']} | | |")
    fl = results.get("floor", {})
    if fl.get("floor_us") and nat.get("gc_enabled"):
        ratio = nat["gc_enabled"]["median_us"] / fl["floor_us"]
        L.append(f"| 1 | native median / floor (the cycle's compiled library calls, each timed around "
                 f"itself in the profiled run: {fl['floor_us']:.0f} us) | {ratio:.1f}x | <= 2x | "
                 f"{_ok(ratio <= 2.0)} against a floor that is an upper bound (cProfile's per-call cost is in "
                 "it; LAPACK is, though the native observer does not call it) |")
    tf = c.get("floor", {})
    if tf.get("floor_median_us") and nat.get("gc_enabled"):
        ratio = nat["gc_enabled"]["median_us"] / tf["floor_median_us"]
        parts = ", ".join(f"{k} {v:.0f}" for k, v in tf["parts_median_us"].items())
        L.append(f"| 1 | native median / true floor (the Python cycle's library calls replayed alone, no profiler, "
                 f"`bench/floor.py`: median {tf['floor_median_us']:.0f} us, p99 {tf['floor_p99_us']:.0f} us; "
                 f"{parts} us) | {ratio:.2f}x | <= 2x | {_ok(ratio <= 2.0)} |")
    elif tf.get("error"):
        L.append(f"| 1 | true floor (bench/floor.py) | failed: {tf['error']} | | |")
    q = results.get("qp", {})
    if q.get("goal"):
        sp = q["speedup_default_vs_qpoases"]
        g = q["goal"]
        L.append(f"| 2 | {q['default_backend']} vs qpOASES (CasADi), whole Python call: speed-up median / p99 | "
                 f"{sp.get('call_median')}x / {sp.get('call_p99')}x | >= 5x / >= 5x | {_ok(g['met_per_call'])} |")
        L.append(f"| 2 | same, solver library call (DAQP Python wrapper vs qpOASES C++ `t_wall_solver`) | "
                 f"{sp.get('solve_median')}x / {sp.get('solve_p99')}x | >= 5x / >= 5x | {_ok(g['met_solver_call'])} |")
        L.append(f"| 2 | same, solvers' own C time (DAQP setup+solve vs `t_wall_solver`) | "
                 f"{sp.get('internal_median')}x / {sp.get('internal_p99')}x | >= 5x / >= 5x | {_ok(g['met_internal'])} |")
        L.append(f"| 2 | {q['default_backend']} largest violation, failures ({q['problems']:,} QPs) | "
                 f"{g['violation_max']:.1e}, {g['failed']} | <= 1e-9, 0 | "
                 f"{_ok(g['violation_max'] <= 1e-9 and g['failed'] == 0)} |")
    if q.get("goal_core"):
        gc, sc = q["goal_core"], q["speedup_core_vs"]
        ref = gc["against"]
        L.append(f"| 2 | **core** DAQP (C, timed in C++) vs qpOASES (`{ref}`), library call: speed-up median / p99 | "
                 f"{sc.get(ref + '.solve_median')}x / {sc.get(ref + '.solve_p99')}x | >= 5x / >= 5x | "
                 f"{_ok(gc['met'])} (largest violation {gc['violation_max']:.1e}, {gc['failed']} failed) |")
    elif q.get("error"):
        L.append(f"| 2 | QP shoot-out | failed: {q['error']} | | |")
    sim = results.get("sim", {})
    if sim.get("runs"):
        L.append(f"| 3 | Exp. 1 real-time factor (plant {sim['plant_rate_hz']:g} Hz, controller "
                 f"{sim['controller_rate_hz']:g} Hz), median of {len(sim['runs'])} | "
                 f"{sim['real_time_factor_median']}x | >= 20x | {_ok(sim['met'])} |")
    if sim.get("native", {}).get("runs"):
        sn = sim["native"]
        L.append(f"| 3 | Exp. 1 real-time factor, **native** back end, median of {len(sn['runs'])} | "
                 f"{sn['real_time_factor_median']}x | >= 20x | {_ok(sn['met'])} |")
    elif sim.get("error"):
        L.append(f"| 3 | Exp. 1 | failed: {sim['error']} | | |")
    demo = results.get("demo", {})
    if demo:
        what = (f"{demo.get('wall_s')} s, exit code {demo.get('exit_code')}"
                + (" (timed out)" if demo.get("timed_out") else "")
                + ("" if demo.get("ok") else " — FAILED" if "exit_code" in demo else f" — {demo.get('error')}"))
        L.append(f"| 4 | `leadthrough demo` wall time | {what} | <= 60 s | {_ok(demo.get('met'))} |")
    camp = results.get("campaign", {})
    if camp.get("backends"):
        parts = [f"{name} {b['runs_per_s_per_core']:.3f}" for name, b in camp["backends"].items() if "error" not in b]
        L.append(f"| 5 | campaign throughput, runs/s/core ({camp['runs']} runs, {camp['processes']} cores) | "
                 f"{' / '.join(parts)} | - | same results on both: "
                 f"{'yes' if camp.get('same_results') else 'NO' if 'same_results' in camp else 'n/a'} |")
    elif camp.get("error"):
        L.append(f"| 5 | campaign throughput | failed: {camp['error']} | | |")
    L.append("")
    # per block
    if c.get("gc_enabled"):
        s = c["gc_enabled"]
        L += ["## Cycle: per-block times (gc on)", "",
              "Blocks as `Command.timing` measures them (`leadthrough.controller.BLOCKS`). `constraints` "
              "is the obstacle rows (kinematics, coal distances, rows) and the joint bounds; `motion_qp` is "
              "everything in `MotionQP.solve` except the redundancy QP's *solver* time, so it includes "
              "building both QPs; `redundancy_qp` is the DAQP call of eq. (27) alone; `references` is "
              "eqs. (28)-(31) and the reference kinematics.", "",
              "| block | median us | p99 us | max us |", "|---|---|---|---|"]
        for name, med in s["block_median_us"].items():
            L.append(f"| {name} | {med:.1f} | {s['block_p99_us'][name]:.1f} | {s['block_max_us'][name]:.0f} |")
        L.append(f"| **cycle** | {s['median_us']:.1f} | {s['p99_us']:.1f} | {s['max_us']:.0f} |")
        L += ["", f"Workload: obstacle rows in {100 * s['fraction_cycles_with_obstacle_rows']:.1f} % of cycles "
              f"(median {s['obstacle_rows_median_when_active']} rows, max {s['obstacle_rows_max']}), "
              f"axis state in {100 * s['fraction_cycles_in_axis_state']:.1f} %, disabled "
              f"{100 * s['fraction_cycles_disabled']:.1f} %; QP status counts {s['status_counts']}; smallest "
              f"link-obstacle distance the controller computed {1000 * s['min_distance_m']:.1f} mm "
              "(clearance 50 mm). Garbage collections during the gc-on run: "
              f"{s['gc_collections']}. Cycles over 1 ms: {s['over_1ms']}, over the 4 ms period: "
              f"{s['over_4ms_deadline']}.", ""]
    prof = results.get("profile", {})
    if prof.get("split_us_per_cycle"):
        L += ["## Where the cycle's time goes (profile.txt, part B)", "",
              "| category | us/cycle (profiled) | share |", "|---|---|---|"]
        for name, us in prof["split_us_per_cycle"].items():
            L.append(f"| {name} | {us:.0f} | {100 * prof['split_share'][name]:.0f} % |")
        L.append("")
    if q.get("solvers"):
        L += ["## QP shoot-out", "",
              f"{q['problems']:,} QPs recorded from {', '.join(q['problems_by_experiment'])} "
              f"({', '.join(f'{k}: {v:,}' for k, v in q['problems_by_tag'].items())}); "
              f"{q['repeats_interleaved']} interleaved pass(es) (every problem to every solver in turn: caches "
              "as cold as in the controller) and one isolated pass (one solver at a time: hot caches). "
              "Times in us, median / p99 over the problems. *call* = the whole Python call; *solver* = the "
              "library call (qpOASES: CasADi's `t_wall_solver`; `daqp_core`, `proxqp_cpp`, `qpoases_cpp`: timed in C++ "
              "around the library call); *C* = the solver's own timer. Violation = "
              f"largest bound/row violation; gap = objective minus the most accurate solver's "
              f"(`{q['reference_solver']}`: no failure, smallest violation), relative to max(1, |objective|).",
              "",
              "| solver | call | solver | C | isolated call | isolated solver | failed | max violation | "
              "gap min / max |",
              "|---|---|---|---|---|---|---|---|---|"]
        for name, e in q["solvers"].items():
            def mp(prefix):
                a, b = e.get(f"{prefix}median_us"), e.get(f"{prefix}p99_us")
                return "-" if a is None else f"{a:.0f} / {b:.0f}"
            L.append(f"| {name} | {mp('call_')} | {mp('solve_')} | {mp('internal_')} | {mp('isolated_call_')} | "
                     f"{mp('isolated_solve_')} | {e['failed']} | {e['violation_max']:.1e} | "
                     f"{e['gap_min']:.1e} / {e['gap_max']:.1e} |")
        if q.get("unavailable"):
            L += ["", "Unavailable: " + "; ".join(f"{k}: {v}" for k, v in q["unavailable"].items())]
        L.append("")
    if sim.get("runs"):
        r0 = sim["runs"][0]
        L += ["## Simulation speed (Exp. 1)", "",
              f"{sim['duration_s']:g} s simulated, {r0['cycles']} control cycles; per run: "
              + "; ".join(f"{r['wall_s']} s wall ({r['real_time_factor']}x), controller {r['controller_s']} s "
                          f"({100 * r['controller_share']:.0f} %)" for r in sim["runs"])
              + f". Per control cycle: {r0['per_cycle_total_us']:.0f} us in total, of which the controller "
              f"{r0['per_cycle_controller_us']:.0f} us; the rest is 4 MuJoCo steps with the servo, the "
              "operator and the logging"
              + (f" (one `mj_step` alone: {sim['physics']['mj_step_median_us']:.1f} us median, so "
                 f"{sim['physics']['physics_per_cycle_us']:.0f} us of physics per cycle)" if sim.get("physics") else "")
              + ". Identification cache: "
              + ("already filled" if (sim.get("identification") or {}).get("was_cached") else
                 f"filled first, {(sim.get('identification') or {}).get('seconds')} s (not in the timing)") + ".", ""]
    if demo:
        files = demo.get("files_written", [])
        shown = ", ".join(files[:6]) + (f", ... ({len(files)} files)" if len(files) > 6 else "")
        L += ["## `leadthrough demo`", "", f"`{demo.get('command')}`: exit code {demo.get('exit_code')}, "
              f"{demo.get('wall_s')} s; files: {shown or 'none'}."]
        if not demo.get("ok"):
            L += ["", "```", *demo.get("stderr_tail", []), "```"]
        L.append("")
    if results.get("formulations"):
        from bench import formulations

        L += ["## Obstacle rows: damper vs vertex (docs/obstacle-constraints.md section 8)", "",
              formulations.markdown(results["formulations"]), ""]
    if results.get("geometry") and "cycle" in results["geometry"]:
        from bench import geometry

        L += ["## Link geometry: convex vs capsules (docs/obstacle-constraints.md section 11)", "",
              geometry.markdown(results["geometry"]), ""]
    if camp.get("backends"):
        from bench import campaign_throughput

        L += ["## Campaign throughput: local pool vs Ray (issue 18, docs/campaign.md)", "",
              campaign_throughput.markdown(camp), ""]
    L += ["## How to reproduce", "",
          "```sh",
          "make bench                                   # = python bench/run.py --out bench (~6-10 min)",
          ".venv/bin/python bench/run.py --out /tmp/b --quick   # smoke run (~1-2 min)",
          ".venv/bin/python bench/run.py --out /tmp/b --only cycle,profile --cycles 20000",
          "```", "",
          "Stages: `cycle`, `profile`, `qp`, `sim`, `demo`, `formulations`, `geometry`, `campaign`. The QP recordings go to `<out>/qp_records/` "
          "(git-ignored). casadi (qpOASES) comes from the `bench` extra (`make bench` installs it), osqp "
          "from the `test` extra; a solver that is missing is reported as unavailable.", "",
          "Method notes: the cycle loop is kinematic (no physics; `bench/cycle.py`), so 10^5 cycles cost "
          "little more than the controller; wall-clock percentiles on a shared machine include preemption, "
          "so the thread CPU time of every call is recorded next to it. On a VM that clock still counts "
          "hypervisor steal (the vCPU taken away), so its tail is not clean either when steal is high. The instrumented profile wraps "
          "compiled calls so their time is not charged to the calling Python function.", "",
          "Back ends (issue 15): the cycle stage runs the same workload with `backend = \"python\"` and "
          "`backend = \"native\"` one after the other in one run. The native back end runs every block in "
          "C++ (`src/native/`; the motion stage in one call, the supervisor's checks too) with the controller's "
          "glue, the conversion of the supervisor's events and the Command in Python. The *floor* is the Python cycle's compiled library calls "
          "alone (Pinocchio, coal, DAQP, LAPACK; profile part B, each call timed around itself, cProfile's "
          "per-call cost included), summed per cycle: an upper bound, which the native cycle now beats. "
          "The *true floor* (`bench/floor.py`) records the same calls of the Python cycle, cycle by cycle with "
          "copies of their arguments, and replays them alone, each cycle's calls timed together by "
          "`perf_counter` without a profiler (fastest of 3 passes per cycle, median over the recorded cycles: up to 2,000, after the warm-up).", "",
          "The core's DAQP call outside Python, and where its time goes: `.venv/bin/python bench/daqp_floor.py --perf` "
          "(the recorded QPs through `src/native/qp.cpp`, perf's split; not part of `make bench`; docs/decisions.md, "
          "\"The QP goal of 5x: DAQP's floor on these QPs\").", "",
          "## Machine", "",
          f"- CPU: {m['cpu']} ({m['cpu_mhz']} MHz), {m['logical_cpus']} logical CPUs ({m['usable_cpus']} usable)",
          f"- {m['platform']}, Python {m['python']}, OPENBLAS_NUM_THREADS={m['blas_threads']}",
          "- " + ", ".join(f"{k} {v}" for k, v in m["versions"].items() if v),
          f"- git {m['git_commit']}" + (f" + uncommitted src/ changes (sha1 {m['src_diff_sha1']})"
                                        if m["src_modified"] else ""),
          f"- load average (1, 5, 15 min) at start {results['load_average_start']}, at end "
          f"{results['load_average_end']}",
          f"- Python speed reference (`sum(range(1000))`, best of 5, lower is faster) at start "
          f"{results.get('python_reference_us_start')} us, at end {results.get('python_reference_us_end')} us",
          "- share of both CPUs used by other processes / hypervisor steal, per stage: "
          + ", ".join(f"{k} {100 * v.get('other_processes_cpu_share', float('nan')):.0f} % / "
                      f"{100 * v.get('steal_share', float('nan')):.1f} %"
                      for k, v in results.get("machine_usage", {}).items()), ""]
    path.write_text("\n".join(L))


# -- main ------------------------------------------------------------------------------------

def parse_args(argv=None):
    p = argparse.ArgumentParser(prog="bench/run.py", description=__doc__.splitlines()[0])
    p.add_argument("--out", default=str(ROOT / "bench"), help="output directory (default: bench/)")
    p.add_argument("--quick", action="store_true", help="small sizes: a smoke run of every stage")
    p.add_argument("--only", default=",".join(STAGES), help=f"comma-separated stages ({', '.join(STAGES)})")
    p.add_argument("--cycles", type=int, help="measured controller cycles per gc setting (default 100000)")
    p.add_argument("--profile-cycles", type=int, help="cycles per profile (default 10000)")
    p.add_argument("--qp-repeats", type=int, help="interleaved replay passes (default 2)")
    p.add_argument("--qp-limit", type=int, help="QPs per (experiment, tag) stream (default all)")
    p.add_argument("--qp-duration", type=float, help="simulate only this many seconds of each experiment")
    p.add_argument("--sim-runs", type=int, help="Exp. 1 runs (default 2)")
    p.add_argument("--demo-timeout", type=float, default=300.0, help="[s] (default 300)")
    p.add_argument("--campaign-runs", type=int, help="campaign runs per back end (default 24)")
    p.add_argument("--merge", action="store_true",
                   help="keep the other stages' results from an existing <out>/results.json")
    args = p.parse_args(argv)
    quick = args.quick
    defaults = {"cycles": 5000 if quick else 100_000, "profile_cycles": 2000 if quick else 10_000,
                "qp_repeats": 1 if quick else 2, "qp_limit": 300 if quick else None,
                "qp_duration": 3.0 if quick else None, "sim_runs": 1 if quick else 2,
                "campaign_runs": 4 if quick else 24}
    for key, value in defaults.items():
        if getattr(args, key) is None:
            setattr(args, key, value)
    args.stages = [s.strip() for s in args.only.split(",") if s.strip()]
    unknown = [s for s in args.stages if s not in STAGES]
    if unknown:
        p.error(f"unknown stage(s) {', '.join(unknown)}; the stages are {', '.join(STAGES)}")
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    results = {"started": datetime.datetime.now().isoformat(timespec="seconds"),
               "mode": "quick" if args.quick else "full", "stages": args.stages,
               "settings": {k: getattr(args, k) for k in ("cycles", "profile_cycles", "qp_repeats", "qp_limit",
                                                          "qp_duration", "sim_runs", "demo_timeout", "campaign_runs")},
               "machine": machine_info(), "load_average_start": load_average(),
               "python_reference_us_start": python_reference_us()}
    previous = out / "results.json"
    if args.merge and previous.is_file():
        old = json.loads(previous.read_text())
        for stage in STAGES:
            if stage not in args.stages and stage in old:
                results[stage] = old[stage]
                results.setdefault("merged_from_previous_run", {})[stage] = old.get("started")
                if stage in old.get("machine_usage", {}):
                    results.setdefault("machine_usage", {})[stage] = old["machine_usage"][stage]
    say(f"{results['mode']} run, stages {', '.join(args.stages)}; output in {out}; load average "
        f"{results['load_average_start']}")
    from leadthrough.robot import RobotModel

    model = load_robot("panda")
    functions = {"cycle": stage_cycle, "profile": stage_profile, "qp": stage_qp, "sim": stage_sim,
                 "demo": stage_demo, "formulations": stage_formulations, "geometry": stage_geometry,
                 "campaign": stage_campaign}
    failed = []
    for stage in STAGES:
        if stage not in args.stages:
            continue
        t0 = time.perf_counter()
        counters = cpu_counters()
        load0 = load_average()
        try:
            functions[stage](args, model, results)
        except Exception as exc:  # noqa: BLE001 - record and go on with the other stages
            failed.append(stage)
            key = stage if stage != "profile" else "profile"
            results.setdefault(key, {})["error"] = f"{type(exc).__name__}: {exc}"
            results[key]["traceback"] = traceback.format_exc()
            say(f"{stage}: FAILED ({type(exc).__name__}: {exc})")
        if isinstance(results.get(stage), dict):
            results[stage]["load_average_before"] = load0
            results[stage]["load_average_after"] = load_average()
        results.setdefault("stage_seconds", {})[stage] = round(time.perf_counter() - t0, 1)
        results.setdefault("machine_usage", {})[stage] = machine_usage(counters, cpu_counters())
    results["floor"] = cycle_floor(results)
    results["load_average_end"] = load_average()
    results["python_reference_us_end"] = python_reference_us()
    results["elapsed_s"] = round(time.perf_counter() - started, 1)
    (out / "results.json").write_text(json.dumps(results, indent=1, default=str) + "\n")
    command = "make bench" if (out.resolve() == (ROOT / "bench").resolve() and not args.quick
                               and tuple(args.stages) == STAGES) else \
        "python bench/run.py " + " ".join(argv if argv is not None else sys.argv[1:])
    write_readme(results, out / "README.md", command)
    say(f"wrote {out / 'results.json'} and {out / 'README.md'} in {results['elapsed_s']:.0f} s"
        + (f"; failed stages: {', '.join(failed)}" if failed else ""))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
