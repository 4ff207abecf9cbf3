"""The native supervisor (``src/native/supervisor.cpp``, ``controller/native.py``) against the
Python :class:`Supervisor`, its specification:

* lockstep over random streams (hypothesis) on every bundled arm: NaN and inf injection, stale
  and non-finite time stamps, jumps, missed samples, out-of-range values, entries into the
  warning band near a limit, malformed samples, overruns, wrenches above the limits, notes,
  stops and resets; after every call the same outcome, sample_ok, stopped, stop_cause,
  bad_samples, overruns, last sample, and the same events (kind, t, info with its key order);
* a full event queue counts what it drops and reports it (an ``events_dropped`` event);
* no heap allocation inside the native checks, events and a full queue included (the
  allocation counter, which can fail);
* the whole controller: the same commands and events (info included) in either back end.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

import leadthrough._native as native
from leadthrough.controller import ControllerConfig, LeadThroughController, Measurement, Outcome
from leadthrough.controller.native import NativeSupervisor
from leadthrough.controller.supervisor import Supervisor, SupervisorConfig
from leadthrough.events import EventKind
from leadthrough.io.robot_files import bundled_robot_names, load_robot

DT = 0.004
_models: dict[str, object] = {}
ACTIONS = ("good", "good", "good", "good", "non_finite", "stale", "jump", "missed", "out_of_range", "near",
           "malformed", "overrun", "wrench", "note", "stop", "reset", "pop")


def robot(name: str):
    if name not in _models:
        _models[name] = load_robot(name)
    return _models[name]


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def assert_events_agree(nat, py, tol: float = 0.0):
    """The same kinds, times and info (keys in the same order, values of the same type; floats
    within ``tol``, relative: the controller's wrench differs by rounding between back ends)."""
    assert len(nat) == len(py), (nat, py)
    for e_nat, e_py in zip(nat, py):
        assert e_nat.kind is e_py.kind and _same(e_nat.t, e_py.t), (e_nat, e_py)
        assert list(e_nat.info) == list(e_py.info), (e_nat, e_py)  # the same keys in the same order
        for key in e_py.info:
            a, b = e_nat.info[key], e_py.info[key]
            if tol and isinstance(b, float) and math.isfinite(b):
                assert a == pytest.approx(b, rel=tol, abs=tol), (key, e_nat, e_py)
                continue
            assert _same(a, b) and type(a) is type(b) or (key == "last_t" and a == b), (key, e_nat, e_py)


def assert_state_agrees(nat, py):
    assert (nat.sample_ok, nat.stopped, nat.stop_cause, nat.bad_samples, nat.overruns) == \
        (py.sample_ok, py.stopped, py.stop_cause, py.bad_samples, py.overruns)
    assert _same(nat._last_t, py._last_t) and _same(nat._good_t, py._good_t) and nat._has_last == py._has_last
    assert nat._missed == py._missed
    np.testing.assert_array_equal(nat._last_q, py._last_q)
    np.testing.assert_array_equal(nat._near, py._near)


class Stream:
    """A random measurement stream for one arm; ``apply`` runs one action on both supervisors."""

    def __init__(self, model, seed: int, strings: bool = True):
        self.model = model
        self.strings = strings  # a str time stamp among the malformed ones (the controller raises for it)
        self.n = n = model.n
        rng = np.random.default_rng(seed)
        lo = np.where(np.isfinite(model.q_min), model.q_min, -np.pi)
        hi = np.where(np.isfinite(model.q_max), model.q_max, np.pi)
        self.lo, self.hi = lo, hi
        self.q = lo + (hi - lo) * rng.uniform(0.2, 0.8, n)
        self.t = float(rng.uniform(0.0, 10.0))
        self.qd_max, self.tau_max = np.asarray(model.qd_max), np.asarray(model.tau_max)

    def sample(self, rng) -> Measurement:
        self.t += DT
        self.q = self.q + rng.normal(0.0, 2e-3, self.n)
        return Measurement(t=self.t, q=self.q.copy(), qd=rng.normal(0.0, 0.2, self.n) * self.qd_max,
                           tau=rng.normal(0.0, 0.2, self.n) * self.tau_max)

    def measurement(self, action: str, rng) -> Measurement | None:
        n = self.n
        if action == "good":
            return self.sample(rng)
        if action == "non_finite":
            m = self.sample(rng)
            value = [np.nan, np.inf, -np.inf][rng.integers(3)]
            if rng.random() < 0.2:
                m.t = value
            else:
                for _ in range(rng.integers(1, 3)):
                    getattr(m, ("q", "qd", "tau")[rng.integers(3)])[rng.integers(n)] = value
            return m
        if action == "stale":
            m = self.sample(rng)
            self.t -= DT * rng.integers(1, 4)
            m.t = self.t
            return m
        if action == "jump":
            m = self.sample(rng)
            m.q[rng.integers(n)] += rng.choice([-1, 1]) * rng.uniform(0.02, 1.0)
            return m
        if action == "missed":
            m = self.sample(rng)
            self.t += DT * (rng.integers(1, 12) if rng.random() < 0.9 else 10.0 ** rng.uniform(3, 15))
            m.t = self.t
            return m
        if action == "out_of_range":
            m = self.sample(rng)
            j, which = rng.integers(n), rng.integers(3)
            if which == 0:
                m.q[j] = (self.model.q_max[j] if rng.random() < 0.5 else self.model.q_min[j]) + \
                    rng.choice([-1, 1]) * rng.uniform(0.0, 0.05)
                if not np.isfinite(m.q[j]):
                    m.q[j] = rng.uniform(-1e3, 1e3)
            elif which == 1:
                m.qd[j] = rng.choice([-1, 1]) * self.qd_max[j] * rng.uniform(1.4, 3.0)
            else:
                m.tau[j] = rng.choice([-1, 1]) * self.tau_max[j] * rng.uniform(1.4, 3.0)
            return m
        if action == "malformed":
            m = self.sample(rng)
            kind = rng.integers(9)
            if kind == 0:
                m.q = m.q[:-1]
            elif kind == 1:
                m.qd = list(m.qd)
            elif kind == 2:
                m.t = True
            elif kind == 3:
                m.t = int(m.t)                 # well formed, not a float: converted
            elif kind == 4:
                m.tau = np.round(m.tau).astype(int)  # well formed integers: converted
            elif kind == 5:
                m.t = "now" if self.strings else np.int64(m.t)
            elif kind == 6:
                m.q = np.asfortranarray(np.stack([m.q, m.q]))[0]  # not contiguous: converted
            elif kind == 7:
                m.t = np.float64(m.t)          # a float subclass
            else:
                m.qd = m.qd.astype(complex)
            return m
        return None


def apply(action: str, stream: Stream, rng, py: Supervisor, nat: NativeSupervisor, popped: list):
    """One action on both supervisors; the outcomes (if any) must agree."""
    model = stream.model
    m = stream.measurement(action, rng)
    if m is not None:
        outcomes = [s.check_measurement(m) for s in (py, nat)]
    elif action == "near":  # restart with a joint in the warning band (the next good sample enters it)
        j = rng.integers(stream.n)
        band = py.config.limit_warning * rng.uniform(0.1, 0.9)
        lo_hi = [np.isfinite(model.q_min[j]), np.isfinite(model.q_max[j])]
        if any(lo_hi):
            upper = lo_hi[1] and (not lo_hi[0] or rng.random() < 0.5)
            stream.q[j] = model.q_max[j] - band if upper else model.q_min[j] + band
        for s in (py, nat):
            s.reset(stream.q.copy(), stream.t)
        return
    elif action == "overrun":
        cycle_time = py.deadline * [rng.uniform(0.1, 0.99), rng.uniform(1.01, 3.0), np.nan][rng.integers(3)]
        t = stream.t if rng.random() < 0.9 else np.nan
        outcomes = [s.check_cycle(t, cycle_time) for s in (py, nat)]
    elif action == "wrench":
        w = rng.normal(0.0, 1.0, 6) * np.repeat([py.config.max_force, py.config.max_moment], 3) * rng.uniform(0, 1.2)
        if rng.random() < 0.2:
            w[rng.integers(6)] = np.nan
        outcomes = [s.check_wrench(stream.t, w) for s in (py, nat)]
    elif action == "note":
        kind, info = [(EventKind.QP_FALLBACK, {"status": "relaxed", "slack": float(rng.random())}),
                      (EventKind.ENABLE_RELEASED_MOVING, {}),
                      ("rows_unavailable", {"outcome": "brake", "reason": "r"})][rng.integers(3)]
        t = stream.t if rng.random() < 0.8 else np.inf
        for s in (py, nat):
            s.note(t, kind, **info)
        outcomes = [None, None]
    elif action == "stop":
        cause, info = [("references_non_finite", {}), ("excessive_wrench", {"force": 1.0, "moment": 2.0}),
                       (EventKind.REFERENCES_NON_FINITE, {"why": "test"})][rng.integers(3)]
        outcomes = [s.stop(stream.t, cause, **info) for s in (py, nat)]
    elif action == "reset":
        q = None if rng.random() < 0.3 else stream.q.copy()
        t = None if rng.random() < 0.5 else stream.t
        for s in (py, nat):
            s.reset(q, t)
        return
    else:  # pop
        events = [s.pop_events() for s in (py, nat)]
        assert_events_agree(events[1], events[0])
        popped.extend(events[0])
        return
    assert outcomes[1] == outcomes[0] and type(outcomes[1]) is type(outcomes[0]), (action, outcomes)
    assert_state_agrees(nat, py)


def run_lockstep(name: str, actions, seed: int, config=None) -> list:
    model = robot(name)
    py, nat = Supervisor(model, DT, config), NativeSupervisor(model, DT, config)
    stream = Stream(model, seed)
    for s in (py, nat):
        s.reset(stream.q.copy())
    assert_state_agrees(nat, py)
    rng = np.random.default_rng(seed)
    popped = []
    for action in actions:
        apply(action, stream, rng, py, nat, popped)
    events = [s.pop_events() for s in (py, nat)]
    assert_events_agree(events[1], events[0])
    assert nat.events_dropped == 0
    return popped + events[0]


@pytest.mark.parametrize("name", bundled_robot_names())
@settings(max_examples=40, suppress_health_check=[HealthCheck.too_slow])
@given(actions=st.lists(st.sampled_from(ACTIONS), min_size=1, max_size=150), seed=st.integers(0, 2 ** 32 - 1),
       limit=st.integers(1, 6), overrun_limit=st.integers(1, 4))
def test_lockstep_random_streams(name, actions, seed, limit, overrun_limit):
    run_lockstep(name, actions, seed, SupervisorConfig(bad_sample_limit=limit, overrun_limit=overrun_limit))


@pytest.mark.parametrize("name", bundled_robot_names())
def test_long_streams_raise_every_kind(name):
    """Long random streams: every check of the table fires, and both agree throughout."""
    rng = np.random.default_rng(11)
    kinds = set()
    for seed in range(3):
        actions = list(rng.choice(ACTIONS, 1500))
        kinds |= {str(e.kind) for e in run_lockstep(name, actions, seed)}
    assert {"malformed", "non_finite", "stale", "jump", "missed_samples", "out_of_range", "joint_near_limit",
            "deadline_overrun", "excessive_wrench", "qp_fallback", "references_non_finite"} <= kinds, kinds


def test_a_full_queue_counts_and_reports_what_it_drops():
    model = robot("panda")
    nat = NativeSupervisor(model, DT, event_capacity=3)
    py = Supervisor(model, DT)
    for s in (py, nat):
        s.reset(np.asarray(model.home, dtype=float), 0.0)
    for k in range(7):
        for s in (py, nat):
            s.check_cycle(0.1 * (k + 1), 1.0)  # 7 overruns
    assert nat.overruns == py.overruns == 7
    events = nat.pop_events()
    expected = py.pop_events()
    assert_events_agree(events[:3], expected[:3])
    (dropped,) = events[3:]
    assert dropped.kind is EventKind.EVENTS_DROPPED and dropped.t == pytest.approx(0.4)
    assert dict(dropped.info) == {"dropped": 4, "capacity": 3} and nat.events_dropped == 4
    # the queue is empty again; notes that could not be queued are counted too
    for k in range(5):
        nat.note(1.0 + k, "qp_fallback", status="relaxed", slack=0.0)
    assert [str(e.kind) for e in nat.events] == ["qp_fallback"] * 3 + ["events_dropped"]
    assert nat.events_dropped == 6 and nat._notes == [] and [e.t for e in nat.pop_events()][:3] == [1.0, 2.0, 3.0]
    with pytest.raises(ValueError, match="event_capacity = 0: must be an integer >= 1"):
        NativeSupervisor(model, DT, event_capacity=0)


def test_the_native_checks_allocate_nothing():
    """Thousands of cycles through the adapter with events of every check, a protective stop,
    resets and a queue that overflows: no heap allocation inside the native calls."""
    model = robot("panda")
    nat = NativeSupervisor(model, DT, event_capacity=8)
    stream = Stream(model, 3)
    nat.reset(stream.q.copy())
    rng = np.random.default_rng(3)
    py = Supervisor(model, DT)
    nat.check_measurement(stream.sample(rng))  # first call outside the count
    native.reset_allocations_counted()
    kinds = set()
    wrench = np.zeros(6)
    for k in range(4000):
        action = ACTIONS[k % len(ACTIONS)] if k % 3 else "good"
        if action in ("malformed", "near", "reset", "note", "stop", "pop"):  # Python-side work
            action = "good"
        m = stream.measurement(action, rng) or stream.sample(rng)
        nat.check_measurement(m)
        wrench[:] = rng.normal(0.0, 30.0 if k % 11 == 0 else 5.0, 6)
        nat.check_wrench(m.t, wrench)
        nat.check_cycle(m.t, py.deadline * (2.0 if k % 7 == 0 else 0.5))
        if nat.stopped and k % 5 == 0:
            nat.reset(stream.q, m.t)
        if k % 400 == 0:
            assert native.allocations_counted() == 0
            kinds |= {str(e.kind) for e in nat.pop_events()}  # outside the count (Python objects)
    assert native.allocations_counted() == 0
    kinds |= {str(e.kind) for e in nat.pop_events()}
    assert {"non_finite", "stale", "jump", "missed_samples", "out_of_range", "deadline_overrun",
            "excessive_wrench", "events_dropped"} <= kinds, kinds
    # the counter does see allocations
    native._allocate_while_counting(2)
    assert native.allocations_counted() >= 4


def test_the_controller_gives_the_same_events_in_either_back_end(panda):
    """A faulty stream through the whole controller: the same states, statuses, safety outcomes,
    references and events, info included (tests/test_native_equivalence.py compares kinds)."""
    rng = np.random.default_rng(23)
    ctrls = {b: LeadThroughController(panda, ControllerConfig(backend=b)) for b in ("python", "native")}
    assert isinstance(ctrls["native"].supervisor, NativeSupervisor)
    for c in ctrls.values():
        c.reset(panda.home)
    stream = Stream(panda, 23, strings=False)
    stream.q = np.array(panda.home, dtype=float)
    stream.t = 0.0
    for k in range(1200):
        action = "good" if rng.random() < 0.85 else str(rng.choice(ACTIONS[4:11]))
        if action == "near":
            action = "good"
        m = stream.measurement(action, rng)
        if isinstance(m.tau, np.ndarray) and m.tau.dtype == float:
            m.tau = m.tau + panda.gravity(np.clip(stream.q, panda.q_min, panda.q_max))
        m.enabled = bool(rng.random() < 0.97)
        m.orientation = bool(k // 300 % 2)
        out = []
        for c in ctrls.values():
            meas = Measurement(t=m.t, q=np.copy(m.q) if isinstance(m.q, np.ndarray) else m.q,
                               qd=np.copy(m.qd) if isinstance(m.qd, np.ndarray) else m.qd,
                               tau=np.copy(m.tau) if isinstance(m.tau, np.ndarray) else m.tau,
                               enabled=m.enabled, orientation=m.orientation)
            cmd = c.step(meas)
            c.account_compute_time(stream.t, 0.0005 if k % 97 else 0.01)
            out.append((cmd.status, cmd.safety, cmd.state, cmd.protective_stop, cmd.q_ref.copy(), c.pop_events()))
            if c.supervisor.stopped and not meas.enabled:
                c.reset(np.clip(stream.q, panda.q_min, panda.q_max), t=stream.t)
        (*a, qa, ea), (*b, qb, eb) = out
        assert b == a, k
        np.testing.assert_allclose(qb, qa, atol=1e-9, rtol=0)
        assert_events_agree(eb, ea, tol=1e-9)
    assert ctrls["native"].supervisor.events_dropped == 0


def test_outcomes_are_the_python_enum(panda):
    nat = NativeSupervisor(panda, DT)
    nat.reset(np.asarray(panda.home, dtype=float))
    m = Measurement(t=0.004, q=np.asarray(panda.home, dtype=float), qd=np.zeros(panda.n), tau=np.zeros(panda.n))
    assert nat.check_measurement(m) is Outcome.CONTINUE and nat.sample_ok
    assert nat.check_wrench(0.004, np.array([100.0, 0, 0, 0, 0, 0])) is Outcome.PROTECTIVE_STOP
    assert nat.stop_cause == "excessive_wrench" and nat.check_cycle(0.004, 0.0) is Outcome.CONTINUE


def test_well_formed_samples_of_other_types_are_converted(panda):
    """Integer arrays, strided views and numpy or int time stamps: converted to float64 and
    checked natively (controller/native.py); a float32 stamp is compared in float64."""
    nat = NativeSupervisor(panda, DT)
    q = np.asarray(panda.home, dtype=float)
    nat.reset(q, 0.0)
    m = Measurement(t=np.float32(0.004), q=np.stack([q, q], axis=1)[:, 0], qd=np.zeros(panda.n, dtype=int),
                    tau=np.zeros(panda.n, dtype=np.float32))
    assert nat.check_measurement(m) is Outcome.CONTINUE and nat.sample_ok
    assert nat._last_t == float(np.float32(0.004)) and type(nat._last_t) is float
    m.t = 1  # an int stamp
    assert nat.check_measurement(m) is Outcome.BRAKE and nat.pop_events()[0].info == {"missed": 248}
    m.t = True  # a bool is no time stamp
    assert nat.check_measurement(m) is Outcome.HOLD and not nat.sample_ok
    (event,) = nat.pop_events()
    assert event.kind is EventKind.MALFORMED and event.t == 1.0 and dict(event.info) == {"outcome": "hold"}
