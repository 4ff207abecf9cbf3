"""The two back ends on campaign runs (issue 15 item 5): every seed's closed-loop stream,
recorded with the Python back end, replayed into Python and two native controllers in
lockstep (tests/test_native_equivalence.py, replay_lockstep): one free-running (the 1e-9
test of ``assert_results_agree``), one resynchronised before every cycle (carry_state), which
compares every cycle's map on its own.

    nice -n 10 .venv/bin/python bench/equivalence.py --seeds 1500 1699 [--out bench/equivalence.json]
    (or parts in parallel, --seeds 1500 1566 --out a.json ..., then --merge a.json b.json ...)

Per seed: whether the free-running replay agrees (else the first assertion that fails, the
first cycle and block beyond 1e-9, the first cycle u leaves its tolerance); whether the
resynchronised one agrees at the flat tolerances (1e-9, u_tolerance) and at the conditioned
ones (cycle_tolerance, assert_cycles_agree), its largest per-cycle differences, the cycles
beyond the flat tolerances with the condition numbers there (cond_J, cond_held), the relaxed
cycles and the largest dqd_ref / relaxed_qd there (cycle_tolerance's relaxed-QP term).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parents[1] / "tests"))
import test_native_equivalence as T  # noqa: E402
from leadthrough.apps.campaign import random_scenario  # noqa: E402
from leadthrough.controller.trace import first_difference  # noqa: E402


def _cycle_max(a, b):
    d = np.abs(np.asarray(a, float) - np.asarray(b, float))
    d[~np.isfinite(d)] = 0.0
    return d.reshape(len(d), -1).max(axis=1)


def free_running(py, nat, dt: float) -> dict:
    try:
        T.assert_results_agree(py, nat, dt)
        return {"agree": True}
    except AssertionError as err:
        out = {"agree": False, "error": (str(err).strip().splitlines() or ["?"])[0][:160]}
    du = _cycle_max(py[0]["motion.u"], nat[0]["motion.u"])
    over = np.flatnonzero(du > T.u_tolerance(dt))
    out["first_u_over_tolerance"] = int(over[0]) if over.size else None
    first = first_difference(py[0], dict(nat[0], **{"motion.u": py[0]["motion.u"]}), atol=T.TOL, rtol=T.TOL)
    out["first_difference"] = None if first is None else [first[0], first[1]]
    out["statuses_equal"] = nat[1] == py[1]
    out["events_equal"] = [e[:2] for e in nat[2]] == [e[:2] for e in py[2]]
    return out


def resynchronised(py, nat, dt: float) -> dict:
    du = _cycle_max(py[0]["motion.u"], nat[0]["motion.u"])
    dq = _cycle_max(py[0]["motion.q_ref"], nat[0]["motion.q_ref"])
    dqd = _cycle_max(py[0]["motion.qd_ref"], nat[0]["motion.qd_ref"])
    others = dict(nat[0], **{k: py[0][k] for k in ("motion.u", "motion.q_ref", "motion.qd_ref")})
    first = first_difference(py[0], others, atol=T.TOL, rtol=T.TOL)
    cond, held, relaxed = py[0]["cond_J"], py[0]["cond_held"], py[0]["relaxed_qd"]
    over = np.flatnonzero((du > T.u_tolerance(dt)) | (dqd > T.TOL) | (dq > T.TOL))
    # the kappa the tolerance uses: cycle_kappa, raised to the 1e-9 floor's where that is larger
    # (so the ratio below is 10 dqd / 1e-9 there, and <= CONDITIONING_SAFETY means within tolerance)
    kappa = T.cycle_tolerance(py[0]) / (T.CONDITIONING_SAFETY * T.EPS * float(py[0]["qd_max"]))
    k = int(du.argmax())
    try:
        T.assert_cycles_agree(py, nat, dt)
        conditioned = None
    except AssertionError as err:
        conditioned = (str(err).strip().splitlines() or ["?"])[0][:200]
    return {"statuses_equal": nat[1] == py[1], "events_equal": [e[:2] for e in nat[2]] == [e[:2] for e in py[2]],
            "other_fields_first_difference": None if first is None else [first[0], first[1]],
            "agree_1e-9": first is None and not over.size and nat[1] == py[1],
            "agree_conditioned": conditioned is None, "conditioned_failure": conditioned,
            # dqd_ref / (eps kappa qd_max) where dqd_ref > 1e-10: the constant that cycle_tolerance
            # bounds by CONDITIONING_SAFETY
            "max_dqd_over_eps_kappa_qd_max": float((dqd / (T.EPS * kappa * float(py[0]["qd_max"])))[dqd > 1e-10].max(initial=0.0)),
            # dqd_ref / relaxed_qd in the relaxed cycles (cycle_tolerance's band term, bounded by
            # CONDITIONING_SAFETY too), and how many relaxed cycles there were
            "max_dqd_over_relaxed_band": float((dqd / np.where(relaxed > 0, relaxed, np.inf)).max(initial=0.0)),
            "relaxed_cycles": int((relaxed > 0).sum()),
            "max_du": float(du.max()), "max_dq_ref": float(dq.max()), "max_dqd_ref": float(dqd.max()),
            "worst_cycle": k, "cond_J_at_worst": float(cond[k]), "max_cond_J": float(cond.max()),
            "max_cond_held": float(held.max()),
            # [cycle, du, dqd_ref, cond_J, cond_held] of the cycles beyond the flat tolerances
            "cycles_over_tolerance": [[int(c), float(du[c]), float(dqd[c]), float(cond[c]), float(held[c])]
                                      for c in over[:50]],
            "count_over_tolerance": int(over.size)}


def run(seed: int) -> dict:
    scenario = T.scenario_from_dict(random_scenario(seed))
    session, stream = T.record_stream(scenario)
    py, free, sync = T.replay_lockstep(session.model, scenario, stream, ("free", "resync"), friction="nominal")
    dt = scenario.controller.dt
    return {"seed": seed, "cycles": len(stream["measurement.t"]), "free": free_running(py, free, dt),
            "resync": resynchronised(py, sync, dt)}


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, nargs=2, default=(1500, 1699), metavar=("FIRST", "LAST"))
    p.add_argument("--only", type=int, nargs="*", help="these seeds instead of the range")
    p.add_argument("--out", type=Path, default=Path(__file__).parent / "equivalence.json")
    p.add_argument("--merge", type=Path, nargs="*", help="combine these outputs (parallel runs) into --out")
    args = p.parse_args(argv)
    if args.merge:
        parts = [json.loads(f.read_text()) for f in args.merge]
        runs = sorted({r["seed"]: r for part in parts for r in part["runs"]}.values(), key=lambda r: r["seed"])
        seconds = sum(part["summary"]["seconds"] for part in parts)
        seeds, run_seed = [r["seed"] for r in runs], {r["seed"]: r for r in runs}.__getitem__
    else:
        seeds, runs, seconds = args.only or list(range(args.seeds[0], args.seeds[1] + 1)), [], 0
    done, start = [], time.time()
    for i, seed in enumerate(seeds, 1):
        r = run_seed(seed) if args.merge else run(seed)
        done.append(r)
        f, s = r["free"], r["resync"]
        print(f"[{i}/{len(seeds)} {time.time() - start:.0f} s] seed {seed}: free {'agree' if f['agree'] else 'DIFFER'}, "
              f"resync at 1e-9 {'agree' if s['agree_1e-9'] else 'DIFFER'}, conditioned "
              f"{'agree' if s['agree_conditioned'] else 'DIFFER'} (max du {s['max_du']:.1e} at {s['worst_cycle']}, "
              f"max cond_held {s['max_cond_held']:.1e}, {s['count_over_tolerance']} cycles over 1e-9, "
              f"dqd/(eps kappa qd_max) {s['max_dqd_over_eps_kappa_qd_max']:.2f}, "
              f"{s.get('relaxed_cycles', 0)} relaxed cycles, dqd/relaxed band {s.get('max_dqd_over_relaxed_band', 0):.2f})",
              flush=True)
        summary = {"runs": len(done), "free_agree": sum(r["free"]["agree"] for r in done),
                   "resync_agree_1e-9": sum(r["resync"]["agree_1e-9"] for r in done),
                   "resync_agree_conditioned": sum(r["resync"]["agree_conditioned"] for r in done),
                   "max_dqd_over_eps_kappa_qd_max": max(r["resync"]["max_dqd_over_eps_kappa_qd_max"] for r in done),
                   "max_dqd_over_relaxed_band": max(r["resync"].get("max_dqd_over_relaxed_band", 0.0) for r in done),
                   "relaxed_cycles": sum(r["resync"].get("relaxed_cycles", 0) for r in done),
                   "free_differ": [r["seed"] for r in done if not r["free"]["agree"]],
                   "seconds": seconds + round(time.time() - start)}
        args.out.write_text(json.dumps({"summary": summary, "runs": done}, indent=1))
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
