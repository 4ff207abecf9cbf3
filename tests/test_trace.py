"""Golden traces: the measurement streams of short scenario runs replayed into a fresh
controller reproduce every block's recorded outputs, block by block, to 1e-9 (these traces
are also what the compiled core is checked against). Regenerate after a deliberate change
to a block's maths with ``python tests/golden/make_golden.py``."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent / "golden"))

from golden_cases import CASES, scenario_of  # noqa: E402

from leadthrough.controller import BlockTracer, LeadThroughController, Measurement  # noqa: E402
from leadthrough.controller.trace import FIELDS, first_difference  # noqa: E402
from leadthrough.io.trace_file import load_trace, save_trace  # noqa: E402
from leadthrough.scenario.runner import initial_pose  # noqa: E402

GOLDEN = Path(__file__).parent / "golden"


def replay(model, scenario, golden: dict) -> dict:
    """Feed the golden measurement stream to a new controller with a tracer."""
    tracer = BlockTracer(model.n)
    ctrl = LeadThroughController(model, scenario.controller, friction="nominal", obstacles=scenario.obstacles,
                                 tracer=tracer)
    ctrl.reset(initial_pose(scenario, model))
    m = Measurement.zeros(model.n)
    for k in range(len(golden["measurement.t"])):
        m.t = float(golden["measurement.t"][k])
        m.q[:], m.qd[:], m.tau[:] = golden["measurement.q"][k], golden["measurement.qd"][k], golden["measurement.tau"][k]
        m.enabled = bool(golden["measurement.enabled"][k])
        m.orientation = bool(golden["measurement.orientation"][k])
        ctrl.step(m)
        ctrl.account_compute_time(m.t, float(golden["measurement.compute_time"][k]))
    return tracer.arrays()


@pytest.mark.parametrize("name", sorted(CASES))
def test_every_block_reproduces_its_golden_trace(panda, name):
    golden, meta = load_trace(GOLDEN / f"{name}.npz")
    assert meta["scenario"] == name and len(golden["measurement.t"]) > 400
    trace = replay(panda, scenario_of(name), golden)
    assert first_difference(golden, trace) is None


def test_the_traces_exercise_every_block(panda):
    """Together the golden runs take every axis kind, fall back, hold, brake and stop."""
    traces = [load_trace(GOLDEN / f"{name}.npz")[0] for name in CASES]
    states = set(np.concatenate([t["state_machine.state"] for t in traces]).astype(int))
    assert {1, 2, 5} <= states  # Stop, Translate X, Rotate X
    assert max(t["motion.rows"].max() for t in traces) > 0  # obstacle rows
    outcomes = set(np.concatenate([t["supervisor.outcome"] for t in traces]).astype(int))
    assert {0, 1, 2} <= outcomes  # continue, hold, brake
    assert any(not t["supervisor.sample_ok"].all() for t in traces)


def test_a_changed_block_is_named_first(panda, tmp_path):
    """The comparison points at the block that diverged, at the first cycle it did."""
    golden, _ = load_trace(GOLDEN / "exp1.npz")
    altered = {k: v.copy() for k, v in golden.items()}
    altered["voting.majority"][300] = 2 if golden["voting.majority"][300] != 2 else 1
    altered["motion.u"][400, 3] += 1e-6
    where = first_difference(golden, altered)
    assert where[:2] == (300, "voting.majority")
    path = save_trace(altered, tmp_path / "t.npz", scenario="x")
    again, meta = load_trace(path)
    assert meta == {"scenario": "x"} and set(again) == {f"{b}.{f}" for b, fs in FIELDS.items() for f in fs}


_REPLAYS = """
import sys
sys.path[:0] = [{tests!r}, {golden!r}]
import numpy as np
from golden_cases import scenario_of
from test_trace import GOLDEN, replay
from leadthrough.io.robot_files import load_robot
from leadthrough.io.trace_file import load_trace
panda = load_robot("panda")
out = {{}}
for i, name in enumerate(sys.argv[2].split(",")):
    trace = replay(panda, scenario_of(name), load_trace(GOLDEN / f"{{name}}.npz")[0])
    for key in ("motion.u", "motion.min_distance", "motion.rows", "motion.qd_ref"):
        out[f"{{i}}.{{key}}"] = trace[key]
np.savez(sys.argv[1], **out)
"""


def _replays_in_a_new_process(tmp_path, names: str) -> dict:
    """The traces of replays of the golden streams ``names`` (comma-separated), one after
    another on one model, in a fresh interpreter (nothing computed before them)."""
    import subprocess

    here = Path(__file__).parent
    path = tmp_path / f"{names.replace(',', '_')}.npz"
    code = _REPLAYS.format(tests=str(here), golden=str(GOLDEN))
    subprocess.run([sys.executable, "-c", code, str(path), names], check=True, timeout=600)
    return dict(np.load(path))


def test_an_obstacle_run_does_not_depend_on_what_ran_before(tmp_path):
    """Two convex-geometry controllers built one after another on the same model give
    bit-identical traces, and a capsule run before them changes nothing: each starts from
    the same state (coal's box support kept a static from the first query of the process,
    see robot.convex.box_convex; exp3_convex then differed by 2e-7 rad/s^2 at cycle 432
    depending on whether exp3 had run before)."""
    alone = _replays_in_a_new_process(tmp_path, "exp3_convex,exp3_convex")
    after = _replays_in_a_new_process(tmp_path, "exp3,exp3_convex")
    assert alone["0.motion.rows"].max() > 0
    for key in ("motion.u", "motion.min_distance", "motion.rows", "motion.qd_ref"):
        assert np.array_equal(alone[f"0.{key}"], alone[f"1.{key}"]), key
        assert np.array_equal(alone[f"0.{key}"], after[f"1.{key}"]), key
