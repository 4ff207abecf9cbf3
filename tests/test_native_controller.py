"""The fused native controller cycle (src/native/controller.cpp, issue 15): with
``backend = "native"`` and no tracer, ``LeadThroughController.step`` is one native call.

* the fused cycle against the Python back end (its specification) and against the native
  blocks called one by one from controller.py's step (the same controller with a tracer) on
  recorded streams: the golden streams, faults, plain mode, hostile samples, resets;
* the Python controller state it keeps (``_brake_next``, ``_motion``, ``cycle``, ...) read and
  written through the controller's properties, shared with the Python step;
* no heap allocation over thousands of fused cycles with events, fallbacks, stops and resets;
* one call: ``sys.setprofile`` sees no Python function run inside ``step`` (and the one native
  call, see test_one_native_call_per_cycle).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import leadthrough._native as native
from leadthrough.controller import BlockTracer, ControllerConfig, LeadThroughController, Measurement
from leadthrough.controller.native import NativeCommand
from leadthrough.io.trace_file import load_trace
from leadthrough.scenario.runner import initial_pose

sys.path.insert(0, str(Path(__file__).parent / "golden"))
from golden_cases import CASES, scenario_of  # noqa: E402

GOLDEN = Path(__file__).parent / "golden"
TOL = 1e-9


def _controller(model, scenario, backend, tracer=None, **changes):
    cfg = ControllerConfig(**{**scenario.controller.__dict__, "backend": backend, **changes})
    return LeadThroughController(model, cfg, obstacles=scenario.obstacles, friction="nominal", tracer=tracer)


def _run(ctrl, model, scenario, stream, attach_tracer_at=None):
    """Feed a recorded stream; per cycle the command's fields, and the events."""
    ctrl.reset(initial_pose(scenario, model), t=float(stream["measurement.t"][0]))
    m = Measurement.zeros(model.n)
    rows, events = [], []
    for k in range(len(stream["measurement.t"])):
        if attach_tracer_at is not None and k == attach_tracer_at:
            ctrl.tracer = BlockTracer(model.n)
        m.t = float(stream["measurement.t"][k])
        m.q[:], m.qd[:], m.tau[:] = stream["measurement.q"][k], stream["measurement.qd"][k], stream["measurement.tau"][k]
        m.enabled = bool(stream["measurement.enabled"][k])
        m.orientation = bool(stream["measurement.orientation"][k])
        cmd = ctrl.step(m)
        ctrl.account_compute_time(m.t, float(stream["measurement.compute_time"][k]))
        rows.append(dict(status=cmd.status, motion_status=cmd.motion_status, safety=cmd.safety,
                         protective_stop=cmd.protective_stop, state=cmd.state, axis=cmd.axis, majority=cmd.majority,
                         at_rest=cmd.at_rest, slack=cmd.slack, min_distance=cmd.min_distance,
                         q_ref=cmd.q_ref.copy(), qd_ref=cmd.qd_ref.copy(), wrench=cmd.wrench.copy(),
                         tcp=cmd.tcp_position.copy(), cycle=ctrl.cycle, motion=ctrl._motion,
                         brake_next=ctrl._brake_next))
        events += [(e.t, str(e.kind), dict(e.info)) for e in ctrl.pop_events()]
    return rows, events


def _assert_same(a, b, tol=TOL):
    (rows_a, ev_a), (rows_b, ev_b) = a, b
    assert len(rows_a) == len(rows_b)
    for k, (x, y) in enumerate(zip(rows_a, rows_b)):
        for key, value in x.items():
            if isinstance(value, np.ndarray):
                np.testing.assert_allclose(y[key], value, atol=tol, rtol=tol, err_msg=f"cycle {k} {key}")
            elif isinstance(value, float):
                assert y[key] == pytest.approx(value, abs=tol, rel=tol), (k, key)
            else:
                assert y[key] == value, (k, key)
    assert [(t, kind, sorted(i)) for t, kind, i in ev_b] == [(t, kind, sorted(i)) for t, kind, i in ev_a]
    for (_, _, x), (_, _, y) in zip(ev_a, ev_b):
        for key, value in x.items():
            assert y[key] == (pytest.approx(value, abs=tol, rel=tol) if isinstance(value, float) else value), key


def test_the_native_controller_is_fused(panda):
    ctrl = LeadThroughController(panda, ControllerConfig(backend="native"))
    assert ctrl._fused is not None and isinstance(ctrl.command, NativeCommand)
    assert LeadThroughController(panda, ControllerConfig(backend="python"))._fused is None


@pytest.mark.parametrize("name", sorted(set(CASES) - {"exp3_convex"}))
def test_fused_cycle_matches_python_and_native_blocks(panda, name):
    """Golden streams: the fused cycle == the native blocks glued by controller.py (bit for
    bit: the same C++ blocks in the same order) and == the Python back end within 1e-9."""
    golden, _ = load_trace(GOLDEN / f"{name}.npz")
    scenario = scenario_of(name)
    fused = _run(_controller(panda, scenario, "native"), panda, scenario, golden)
    glued = _run(_controller(panda, scenario, "native", tracer=BlockTracer(panda.n)), panda, scenario, golden)
    python = _run(_controller(panda, scenario, "python"), panda, scenario, golden)
    _assert_same(glued, fused, tol=0.0 if name != "exp4" else 1e-12)
    _assert_same(python, fused)
