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

import os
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
from mtrace import MALLOC_DEBUG, mtrace_run  # noqa: E402
from test_native_equivalence import load_sample  # noqa: E402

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
        load_sample(m, stream, k)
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


def test_the_native_controller_is_fused(panda, tmp_path):
    """Fused with every block native; a recorder (the stage is then not one call) keeps
    controller.py's step over the native blocks, which still runs."""
    from leadthrough.io.qp_recording import QPRecorder
    ctrl = LeadThroughController(panda, ControllerConfig(backend="native"))
    assert ctrl._fused is not None and isinstance(ctrl.command, NativeCommand)
    assert LeadThroughController(panda, ControllerConfig(backend="python"))._fused is None
    glued = LeadThroughController(panda, ControllerConfig(backend="native"), recorder=QPRecorder(tmp_path / "qps.npz"))
    assert glued._fused is None and not isinstance(glued.command, NativeCommand)
    glued.reset(panda.home)
    m = Measurement(t=0.004, q=np.array(panda.home, dtype=float), qd=np.zeros(panda.n),
                    tau=panda.gravity(panda.home), enabled=True)
    for k in range(3):
        m.t = 0.004 * (k + 1)
        glued.step(m)
    assert glued.cycle == 3 and glued._brake_next is False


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


# -- a session that raises every controller event ---------------------------------------------
SESSION = {
    "name": "every_event", "duration": 5.0, "controller": {"friction": "nominal"},
    "operator": [
        {"from": 0.2, "to": 0.9, "force": [-16.0, 3.0, 2.0]},
        {"from": 0.9, "to": 1.0, "force": [-16.0, 3.0, 2.0], "orientation": True},   # toggled moving
        {"from": 1.0, "to": 1.6, "force": [3.0, 16.0, -2.0]},
        {"from": 1.6, "to": 1.8, "enabled": False},                                  # released moving
        {"from": 1.8, "to": 2.2, "force": [3.0, 16.0, -2.0]},
        {"from": 2.2, "to": 2.3, "force": [140.0, 0.0, 0.0]},                        # protective stop
        {"from": 2.3, "to": 2.8, "enabled": False},                                  # released ...
        {"from": 2.8, "to": 3.6, "force": [2.0, -3.0, 16.0]},                        # ... pressed: reset
        {"from": 3.6, "to": 4.4, "torque": [1.0, 0.3, -0.3], "orientation": True},
    ],
    "faults": [{"at": 0.6, "kind": "nan", "signal": "q", "joint": 1, "cycles": 2},
               {"at": 1.7, "kind": "drop", "cycles": 4}, {"at": 1.3, "kind": "overrun", "cycles": 6, "magnitude": 0.02},
               {"at": 3.1, "kind": "stale", "cycles": 3}],
}


def _record(scenario):
    """The session closed loop with the Python back end; its measurement stream."""
    import dataclasses
    from leadthrough.scenario.runner import build_session
    python = ControllerConfig(**{**scenario.controller.__dict__, "backend": "python"})
    session = build_session(dataclasses.replace(scenario, controller=python), friction="nominal")
    tracer = BlockTracer(session.model.n)
    session.controller.tracer = tracer
    session.loop().run(int(round(scenario.duration * scenario.controller.rate_hz)))
    return session.model, tracer.arrays()


# cycle -> what is done to the controller before its step (the same to either back end)
def _inject(ctrl, k: int, m: Measurement) -> None:
    from leadthrough.motion.stage import MotionStatus
    if k in (470, 1040):
        ctrl.references.q[0] = np.nan                    # non-finite references: rows, stop
    elif k == 480:
        ctrl._last_motion_status = MotionStatus.BRAKING  # the next cycle "recovers"
    elif k in (549, 1060):
        ctrl.reset_protective_stop(m.t)                  # the public reset (at rest or refused)
    elif k == 560:
        m.q = list(m.q)                                  # malformed
    elif k == 561:
        m.qd = np.zeros(len(m.q), dtype=int)             # well formed, converted
    elif k == 562:
        m.t = True                                       # malformed time


def _replay(model, scenario, stream, backend, reset_at=900, **changes):
    """The recorded stream into a new controller of ``backend`` with exp3's obstacles (so the
    rows exist), with the injections; per cycle the command and the cycle state, and the events."""
    cfg = ControllerConfig(**{**scenario.controller.__dict__, "backend": backend, **changes})
    ctrl = LeadThroughController(model, cfg, obstacles=scenario_of("exp3").obstacles, friction="nominal")
    q0 = initial_pose(scenario, model)
    ctrl.reset(q0, t=float(stream["measurement.t"][0]))
    rows, events = [], []
    for k in range(len(stream["measurement.t"])):
        m = Measurement(t=float(stream["measurement.t"][k]), q=stream["measurement.q"][k].copy(),
                        qd=stream["measurement.qd"][k].copy(), tau=stream["measurement.tau"][k].copy(),
                        enabled=bool(stream["measurement.enabled"][k]),
                        orientation=bool(stream["measurement.orientation"][k]))
        _inject(ctrl, k, m)
        cmd = ctrl.step(m)
        ctrl.account_compute_time(float(stream["measurement.t"][k]), float(stream["measurement.compute_time"][k]))
        rows.append(dict(status=cmd.status, motion_status=cmd.motion_status, safety=cmd.safety,
                         protective_stop=cmd.protective_stop, state=cmd.state, axis=cmd.axis, majority=cmd.majority,
                         at_rest=cmd.at_rest, slack=cmd.slack, q_ref=cmd.q_ref.copy(), qd_ref=cmd.qd_ref.copy(),
                         wrench=cmd.wrench.copy(), cycle=ctrl.cycle, motion=ctrl._motion,
                         brake_next=ctrl._brake_next, armed=ctrl._observer_armed,
                         released=ctrl._released_since_stop))
        events += [(e.t, str(e.kind), dict(e.info)) for e in ctrl.pop_events()]
        if k == reset_at:
            ctrl.reset(q0, t=float(stream["measurement.t"][k]))
    return rows, events


@pytest.fixture(scope="module")
def session_stream():
    from leadthrough.scenario.schema import scenario_from_dict
    scenario = scenario_from_dict(SESSION)
    model, stream = _record(scenario)
    return model, scenario, stream


EVERY_EVENT = {"state", "qp_recovered", "rows_unavailable", "references_non_finite", "enable_released_moving",
               "orientation_toggled_moving", "protective_stop_reset", "excessive_wrench", "deadline_overrun",
               "missed_samples", "malformed", "non_finite"}


@pytest.mark.parametrize("accurate", [True, False], ids=["accurate", "plain"])
def test_every_event_matches_python(session_stream, accurate):
    """Every event the controller raises itself (notes, stops, resets, state changes), faults
    and injected states: the fused cycle and the Python back end agree."""
    model, scenario, stream = session_stream
    python = _replay(model, scenario, stream, "python", accurate=accurate)
    fused = _replay(model, scenario, stream, "native", accurate=accurate)
    kinds = {kind for _, kind, _ in python[1]}
    needed = EVERY_EVENT - ({"orientation_toggled_moving", "enable_released_moving"} if not accurate else set())
    assert needed <= kinds, needed - kinds
    _assert_same(python, fused)


def test_the_python_step_and_the_fused_one_share_the_state(panda):
    """A tracer attached mid-session switches the native controller to controller.py's step
    over the same blocks and state: the session goes on as if fused throughout."""
    golden, _ = load_trace(GOLDEN / "faults.npz")
    scenario = scenario_of("faults")
    fused = _run(_controller(panda, scenario, "native"), panda, scenario, golden)
    mixed = _run(_controller(panda, scenario, "native"), panda, scenario, golden, attach_tracer_at=250)
    _assert_same(fused, mixed, tol=1e-12)


def test_fused_cycles_allocate_nothing(session_stream):
    """Thousands of fused cycles with every event, fallbacks, stops, resets, the public reset
    and malformed samples: no heap allocation inside the native calls (the counter sees the
    test hook's)."""
    native.reset_allocations_counted()
    native._allocate_while_counting(2)
    assert native.allocations_counted() >= 4
    model, scenario, stream = session_stream
    native.reset_allocations_counted()
    for accurate in (True, False):
        _, events = _replay(model, scenario, stream, "native", accurate=accurate)
        assert {"qp_fallback", "protective_stop_reset", "rows_unavailable"} <= {kind for _, kind, _ in events}
    assert native.allocations_counted() == 0


def test_one_native_call_per_cycle(panda):
    """sys.setprofile sees nothing run inside step() but step itself: no Python function and
    no builtin. nanobind's functions are not builtin functions (the profiler reports no event
    for them), so a second cycle wraps the native entry point in a Python function to count its
    calls: exactly one per step, and nothing else."""
    ctrl = LeadThroughController(panda, ControllerConfig(backend="native"))
    ctrl.reset(panda.home)
    m = Measurement.zeros(panda.n)
    m.q[:] = panda.home
    m.tau[:] = panda.gravity(panda.home)
    for k in range(5):
        m.t = 0.004 * (k + 1)
        ctrl.step(m)

    def profiled_step():
        seen = []

        def profile(frame, event, arg):
            seen.append((event, frame.f_code.co_name))

        m.t += 0.004
        cycle = ctrl.cycle
        sys.setprofile(profile)
        try:
            cmd = ctrl.step(m)
        finally:
            sys.setprofile(None)
        assert ctrl.cycle == cycle + 1 and cmd is ctrl.command
        assert seen[-1] == ("c_call", "profiled_step")  # sys.setprofile(None)
        return seen[:-1]

    assert profiled_step() == [("call", "step"), ("return", "step")]
    native_step = ctrl._fused_step

    def native_entry(*args):
        return native_step(*args)

    ctrl._fused_step = native_entry
    assert profiled_step() == [("call", "step"), ("call", "native_entry"), ("return", "native_entry"),
                               ("return", "step")]


@pytest.mark.parametrize("seed", [1501, 1504, 1506])
def test_campaign_runs_fused_equal_glued(seed):
    """Randomized safety-campaign runs (obstacles, faults, pushes): the fused cycle and the
    native blocks glued by controller.py, the same C++ in the same order, give the same
    commands and events (to rounding: 1e-12)."""
    from leadthrough.apps.campaign import random_scenario
    from leadthrough.scenario.schema import scenario_from_dict
    scenario = scenario_from_dict(random_scenario(seed))
    model, stream = _record(scenario)
    fused = _run(_controller(model, scenario, "native"), model, scenario, stream)
    glued = _run(_controller(model, scenario, "native", tracer=BlockTracer(model.n)), model, scenario, stream)
    _assert_same(glued, fused, tol=1e-12)


STEPS_TRACE = """
import sys
from pathlib import Path
import numpy as np
sys.path.insert(0, {tests!r})
import leadthrough._native as native
from leadthrough.io.trace_file import load_trace
from leadthrough.io.robot_files import load_robot
from leadthrough.scenario.runner import initial_pose
from test_native_controller import GOLDEN, _controller, scenario_of
golden, _ = load_trace(GOLDEN / "{case}.npz")
scenario = scenario_of({case!r})
model = load_robot("panda")
ctrl = _controller(model, scenario, "native")
t = np.ascontiguousarray(golden["measurement.t"], dtype=float)
ctrl.reset(initial_pose(scenario, model), t=float(t[0]))
q, qd, tau = (np.ascontiguousarray(golden["measurement." + k], dtype=float) for k in ("q", "qd", "tau"))
native._trace_steps(ctrl._fused, t, q, qd, tau, {extra})
print(ctrl.command.state.name, float(np.abs(ctrl.command.q_ref - q[0]).max()))
"""
def traced_steps(tmp_path, case: str, extra: int) -> tuple[str, float, list[tuple[str, int]]]:
    """(the state after the fused cycles of golden ``case``, how far q_ref moved [rad], every
    malloc glibc's mtrace logged during them) in a subprocess with libc_malloc_debug."""
    script = STEPS_TRACE.format(tests=str(Path(__file__).parent), case=case, extra=extra)
    stdout, allocated, _ = mtrace_run(script, tmp_path / f"steps-{case}-{extra}.trace")
    state, moved = stdout.split()[-2:]
    return state, float(moved), allocated


@pytest.mark.skipif(not os.path.exists(MALLOC_DEBUG), reason="glibc's malloc debug library (mtrace) is not installed")
def test_fused_cycles_allocate_nothing_in_any_library(tmp_path):
    """The allocation counter sees the module's own code only; Pinocchio's algorithms (crba,
    rnea, Coriolis, Jacobians) run in libpinocchio_default. glibc's mtrace logs every malloc
    of every library during Exp. 1's fused cycles (no obstacles: no coal query): none. The
    positive control: 3 allocations after the cycles are logged."""
    state, moved, allocated = traced_steps(tmp_path, "exp1", 0)
    assert moved > 0.05  # the pushes moved the arm: the QPs, observer and rows all ran
    assert allocated == []
    _, _, control = traced_steps(tmp_path, "exp1", 3)
    assert len(control) == 3
