"""The supervisor of the native back end: :class:`NativeSupervisor` runs every check of the
Python :class:`~leadthrough.controller.supervisor.Supervisor`, its specification, in C++
(``src/native/supervisor.cpp``): the same checks in the same order, the same outcomes, latches
and counters, and the same events (kinds, times and info dicts) — tests/test_native_supervisor.py
runs both in lockstep.

What stays in Python is the binding boundary: a sample whose time is not a float or whose q, qd,
tau are not float64 vectors of n entries is type-checked here as the Python supervisor does it
(``malformed``; well-formed integer or float32 arrays are converted to float64 and checked
natively; time stamps are converted to float [s]: a numpy float32 or longdouble stamp is then
compared in float64, where the Python supervisor, under NumPy 2's promotion rules, compares it
in its own precision).

Events: the C++ checks write plain structs into a queue of fixed capacity (``event_capacity``,
allocated once: the checks allocate nothing); they become :class:`~leadthrough.events.Event`
objects when read (:meth:`pop_events`, :attr:`events`). A note's info (``note``, ``stop`` with
info) is kept here, the note's place in the queue in C++; the notes of the fused controller
cycle (``src/native/controller.cpp``: qp_fallback, qp_recovered, rows_unavailable,
enable_released_moving, orientation_toggled_moving, protective_stop_reset) have kinds of their
own and numeric info in the C++ event (motion status, slack), made into the same info dicts here. A full queue keeps its oldest events
and counts the others: the next read appends one ``events_dropped`` event (info ``dropped``,
``capacity``; dated by the first dropped event) and adds the count to :attr:`events_dropped`.
The controller reads the events every cycle, far below the capacity.
"""

from __future__ import annotations

import math

import numpy as np

from ..events import Event, EventKind
from ..guidance.state_machine import State
from ..motion.stage import MotionStatus
from ..robot.native import load_native
from .command import Command, Measurement, Status
from .supervisor import ROWS_UNAVAILABLE_REASON, Outcome, Supervisor, SupervisorConfig

EVENT_CAPACITY = 1024
_OUTCOMES = tuple(Outcome)  # by value
_STATUSES, _MOTION_STATUSES, _STATES = tuple(Status), tuple(MotionStatus), tuple(State)
_HOLD, _STOP = 1, 2          # the event outcomes of supervisor.hpp (SupervisorEventOutcome)
_MOTION_NAMES = ("ok", "relaxed", "braking")  # MotionStatus by value, as controller.py names it


def _kinds():
    names = load_native().SUPERVISOR_EVENT_KINDS
    return names, {name: code for code, name in enumerate(names) if name != "note"}, names.index("note")


class NativeSupervisor:
    """The supervisor with its checks in C++; the interface of :class:`Supervisor`.

    ``event_capacity`` [events]: the size of the native event queue (events between two reads).
    ``events_dropped`` [events]: how many events a full queue could not hold (also reported as
    ``events_dropped`` events).
    """

    def __init__(self, model, dt: float, config: SupervisorConfig | None = None, *,
                 event_capacity: int = EVENT_CAPACITY):
        spec = Supervisor(model, dt, config)  # the thresholds, computed by the specification
        self.config, self.dt, self.deadline = spec.config, spec.dt, spec.deadline
        self.q_min, self.q_max, self.warn_min, self.warn_max = spec.q_min, spec.q_max, spec.warn_min, spec.warn_max
        self.qd_limit, self.qd_max, self.tau_limit = spec.qd_limit, spec.qd_max, spec.tau_limit
        self.joint_names = spec.joint_names
        self._n, self._shape = spec._n, spec._shape
        cfg = self.config

        def vec(x):
            return np.ascontiguousarray(x, dtype=float)

        if isinstance(event_capacity, bool) or not isinstance(event_capacity, int) or event_capacity < 1:
            raise ValueError(f"event_capacity = {event_capacity!r}: must be an integer >= 1")
        self._names, self._codes, self._note_code = _kinds()
        self._core = core = load_native().Supervisor(
            vec(spec._q_center), vec(spec._half_range), vec(spec.q_min), vec(spec.q_max), vec(spec.warn_min),
            vec(spec.warn_max), vec(spec.qd_limit), vec(spec.tau_limit), vec(spec._jump_rate), float(dt),
            float(spec.deadline), float(cfg.max_force), float(cfg.max_moment), float(cfg.jump_slack),
            float(spec._warning), int(cfg.bad_sample_limit), int(cfg.overrun_limit), event_capacity)
        self._check, self._wrench, self._cycle = core.check_measurement, core.check_wrench, core.check_cycle
        self._last_q, self._near = core.view_last_q(), core.view_near()  # views of the C++ buffers
        self._signal_bits = load_native().SUPERVISOR_SIGNAL_BITS
        self._notes: list[tuple[EventKind, dict]] = []  # kind and info of the queued notes, by index
        self._events: list[Event] = []
        self._external_cause = None
        self.events_dropped = 0

    # -- the latches and counters (C++) --------------------------------------------------------
    @property
    def stopped(self) -> bool:
        return self._core.stopped

    @property
    def sample_ok(self) -> bool:
        return self._core.sample_ok

    @property
    def bad_samples(self) -> int:
        return self._core.bad_samples

    @property
    def overruns(self) -> int:
        return self._core.overruns

    @property
    def stop_cause(self):
        code = self._core.stop_cause
        if code < 0:
            return None
        return self._external_cause if code == self._note_code else self._names[code]

    @property
    def _last_t(self):
        return self._core.last_t

    @property
    def _good_t(self):
        return self._core.good_t

    @property
    def _has_last(self) -> bool:
        return self._core.has_last

    @property
    def _missed(self) -> bool:
        return self._core.missed

    # -- Supervisor's interface -----------------------------------------------------------------
    def reset(self, q: np.ndarray | None, t: float | None = None) -> None:
        """Clear every latch (the explicit reset of a protective stop)."""
        tt = None if t is None else float(t)
        if q is None:
            self._core.reset(None, tt)
        else:
            last_q = np.empty(self._n)
            last_q[:] = q  # what the Python supervisor's assignment accepts
            self._core.reset(last_q, tt)

    def check_measurement(self, m) -> Outcome:
        """The outcome for this sample; ``sample_ok`` says whether the sample may be used."""
        try:
            return _OUTCOMES[self._check(m.t, m.q, m.qd, m.tau)]
        except TypeError:  # not a float and three float64 vectors: type-checked here
            return self._check_other(m.t, m.q, m.qd, m.tau)

    _well_formed = Supervisor._well_formed

    def _check_other(self, t, q, qd, tau) -> Outcome:
        if not self._well_formed(t, q, qd, tau):
            t = t if isinstance(t, (int, float)) and not isinstance(t, bool) else math.nan
            return _OUTCOMES[self._core.malformed(float(t))]
        return _OUTCOMES[self._check(float(t), np.ascontiguousarray(q, dtype=float),
                                     np.ascontiguousarray(qd, dtype=float), np.ascontiguousarray(tau, dtype=float))]

    def check_wrench(self, t: float, wrench: np.ndarray) -> Outcome:
        """excessive_wrench: |force| [N] > max_force or |moment| [N m] > max_moment (6 entries)."""
        try:
            return _OUTCOMES[self._wrench(t, wrench)]
        except TypeError:
            return _OUTCOMES[self._wrench(float(t), np.ascontiguousarray(wrench, dtype=float))]

    def check_cycle(self, t: float, cycle_time: float) -> Outcome:
        """deadline_overrun: a cycle longer than the deadline [s]; overrun_limit in a row brake."""
        return _OUTCOMES[self._cycle(t, cycle_time)]

    def note(self, t: float, kind: str, **info) -> None:
        """An event raised by the controller itself (QP fallback, flag changes...)."""
        kind = EventKind(kind)
        index = len(self._notes)
        if self._core.note(t, self._note_code, index):
            self._notes.append((kind, info))

    def stop(self, t: float, cause: str, **info) -> Outcome:
        code = self._codes.get(cause)
        if code is not None and not info:
            return _OUTCOMES[self._core.stop(t, code)]
        if self._core.stopped:
            return Outcome.PROTECTIVE_STOP
        kind = EventKind(cause)
        if code is None:
            code, self._external_cause = self._note_code, cause
        self._notes.append((kind, info))
        return _OUTCOMES[self._core.stop(t, code, len(self._notes) - 1)]

    @property
    def events(self) -> list[Event]:
        """The events not yet popped, in the order they were raised."""
        self._drain()
        return self._events

    def pop_events(self) -> list[Event]:
        self._drain()
        events, self._events = self._events, []
        return events

    # -- events ---------------------------------------------------------------------------------
    def _drain(self) -> None:
        core = self._core
        if not core.pending and not core.dropped:
            return
        raw, dropped, dropped_t = core.pop_events()
        notes, self._notes = self._notes, []
        for e in raw:
            self._events.append(self._event_of(notes, *e))
        if dropped:
            self.events_dropped += dropped
            self._events.append(Event.of(dropped_t, EventKind.EVENTS_DROPPED, dropped=dropped,
                                         capacity=core.capacity))

    def _event_of(self, notes, kind, outcome, t, joint, signals, note, consecutive, missed, step, force, moment,
                  cycle_time, q, last_t, motion_status, slack) -> Event:
        """The Python supervisor's event (the same keys in the same order, supervisor.py _event calls)."""
        if note >= 0:
            event_kind, extra = notes[note]
            info = {"outcome": "protective_stop"} if outcome == _STOP else {}
            info.update(extra)
            return Event.of(t, event_kind, **info)
        name = self._names[kind]
        if outcome == _HOLD:
            info = {"outcome": "hold"}
            if name == "stale":
                info["last_t"] = last_t
            elif name == "non_finite":
                info["signals"] = [signal for signal, bit in self._signal_bits if signals & bit]
            elif name == "jump":
                info["joint"], info["step"] = self.joint_names[joint], step
        elif outcome == _STOP:
            info = {"outcome": "protective_stop"}
            if consecutive:  # bad_sample_limit held samples in a row
                info["consecutive"] = consecutive
            elif name == "out_of_range":
                info["joint"] = self.joint_names[joint]
            elif name == "excessive_wrench":
                info["force"], info["moment"] = force, moment
        elif name == "missed_samples":
            info = {"missed": missed}
        elif name == "joint_near_limit":
            info = {"joint": self.joint_names[joint], "q": q}
        elif name == "deadline_overrun":
            info = {"cycle_time": cycle_time, "deadline": self.deadline, "consecutive": consecutive}
        elif name in ("qp_fallback", "qp_recovered"):  # the fused controller's notes (controller.cpp)
            info = {"status": _MOTION_NAMES[motion_status], "slack": slack}
        elif name == "rows_unavailable":
            info = {"outcome": "brake", "reason": ROWS_UNAVAILABLE_REASON}
        else:
            info = {}
        return Event.of(t, EventKind(name), **info)


# -- the fused controller cycle (src/native/controller.cpp) -----------------------------------
def _field(name: str, get, put):
    return property(lambda self: get(getattr(self._core, name)),
                    lambda self, value: setattr(self._core, name, put(value)))


def _optional_index(value: int):
    return None if value < 0 else value


def _index_or_none(value) -> int:
    return -1 if value is None else int(value)


class NativeCommand(Command):
    """The :class:`Command` of the fused native cycle: q_ref, qd_ref, u and the TCP pose are
    the blocks' buffers (as for every back end), wrench [N, N m] and timing [s] views of the
    C++ controller's; the scalar fields read (and write) the C++ command when they are read,
    so a cycle sets none of them in Python."""

    def __init__(self, core, q_ref, qd_ref, u, tcp_position, tcp_rotation):
        self._core = core
        self.q_ref, self.qd_ref, self.u = q_ref, qd_ref, u
        self.tcp_position, self.tcp_rotation = tcp_position, tcp_rotation
        self.wrench = core.view("wrench")
        self.timing = core.view("timing")

    status = _field("status", _STATUSES.__getitem__, int)
    motion_status = _field("motion_status", _MOTION_STATUSES.__getitem__, int)
    safety = _field("safety", _OUTCOMES.__getitem__, int)
    protective_stop = _field("protective_stop", bool, bool)
    state = _field("state", _STATES.__getitem__, int)
    majority = _field("majority", _optional_index, _index_or_none)
    axis = _field("axis", _optional_index, _index_or_none)
    at_rest = _field("at_rest_flag", bool, bool)
    slack = _field("slack", float, float)
    min_distance = _field("min_distance", float, float)
    cycle_time = _field("cycle_time", float, float)


class NativeMeasurement(Measurement):
    """The controller's last good sample kept by the fused native cycle: q [rad], qd [rad/s],
    tau [N m] are views of the C++ buffers (written in place), t [s] and the flags read and
    write the C++ fields."""

    def __init__(self, core):
        self._core = core
        self.q, self.qd, self.tau = core.view("q"), core.view("qd"), core.view("tau")

    t = _field("good_t", float, float)
    enabled = _field("good_enabled", bool, bool)
    orientation = _field("good_orientation", bool, bool)


def fused_cycle(controller):
    """The C++ controller over ``controller``'s native blocks (the adapters own them and the
    controller keeps the adapters), its NativeCommand and its last good sample; None when a
    block is not native (a motion stage without its one-call core: a recorder or another QP
    backend)."""
    stage = controller.motion._native
    if stage is None:
        return None
    cfg, mc = controller.config, controller.config.motion
    pair = lambda a, b: np.array([a, b], dtype=float)  # noqa: E731
    core = load_native().Controller(
        controller.observer._core, controller.voting._core, controller.fsm._core, controller.translation._core,
        controller.rotation._core, controller.plain._core, controller.task._core, stage._core,
        controller.supervisor._core, np.ascontiguousarray(controller.motion.qd_max, dtype=float),
        float(controller.dt), bool(cfg.accurate), np.ascontiguousarray(controller._twist_limit, dtype=float),
        np.ascontiguousarray(controller._accel_limit, dtype=float), pair(mc.rest_speed, mc.rest_angular_speed),
        pair(cfg.voting.force_deadband, cfg.voting.moment_deadband))
    kin, refs = controller.kin, controller.references
    command = NativeCommand(core, refs.q, refs.qd, refs.u, kin.position, kin.rotation)
    return core, command, NativeMeasurement(core)


def fused_step_other(controller, m) -> None:
    """The fused cycle for a sample that is not a float time, two flags and three float64
    vectors of n entries: type-checked here as NativeSupervisor does it (malformed, or
    converted), then one native call."""
    core, t = controller._fused, m.t
    q, qd, tau = m.q, m.qd, m.tau
    if controller.supervisor._well_formed(t, q, qd, tau):
        f = np.ascontiguousarray
        core.step(float(t), bool(m.enabled), bool(m.orientation), f(q, dtype=float), f(qd, dtype=float),
                  f(tau, dtype=float))
        return
    t_check = t if isinstance(t, (int, float)) and not isinstance(t, bool) else math.nan
    finite = math.isfinite(t)  # a time that is no number raises here, as in the Python step
    core.step_malformed(float(t_check), float(t) if finite else math.nan)
