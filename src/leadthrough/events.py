"""Events: what happened during a session, each with a time and a typed kind.

Every layer reports events the same way: the supervisor (faults, protective stops), the
controller (state changes, QP fallbacks), the simulated robot (injected faults, instability),
drivers (robot-side errors) and the teach recorder (stored poses). ``metrics.json`` lists
them as ``{"t": ..., "kind": "...", ...}`` objects (:meth:`Event.as_dict`).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Any, Mapping


class EventKind(enum.StrEnum):
    """The kind of an event; its value is the word written to metrics.json."""

    # the axis state machine (and plain mode's enable/disable)
    STATE = "state"
    # the motion stage
    QP_FALLBACK = "qp_fallback"
    QP_RECOVERED = "qp_recovered"
    # the supervisor's checks (see controller/supervisor.py)
    MALFORMED = "malformed"
    NON_FINITE = "non_finite"
    OUT_OF_RANGE = "out_of_range"
    STALE = "stale"
    MISSED_SAMPLES = "missed_samples"
    JUMP = "jump"
    EXCESSIVE_WRENCH = "excessive_wrench"
    JOINT_NEAR_LIMIT = "joint_near_limit"
    ENABLE_RELEASED_MOVING = "enable_released_moving"
    ORIENTATION_TOGGLED_MOVING = "orientation_toggled_moving"
    DEADLINE_OVERRUN = "deadline_overrun"
    ROWS_UNAVAILABLE = "rows_unavailable"
    REFERENCES_NON_FINITE = "references_non_finite"
    PROTECTIVE_STOP_RESET = "protective_stop_reset"
    # the native supervisor's event queue was full: ``dropped`` events were lost (controller/native.py)
    EVENTS_DROPPED = "events_dropped"
    # the robot side
    FAULT_INJECTED = "fault_injected"
    SIMULATION_UNSTABLE = "simulation_unstable"
    ROBOT_ERROR = "robot_error"
    INTERRUPTED = "interrupted"
    # teach
    STORE = "store"
    STORE_WAITING = "store_waiting"
    STORE_MISSED = "store_missed"
    ZONE_IGNORED = "zone_ignored"


@dataclass(frozen=True, slots=True)
class Event:
    """One event at time ``t`` [s] of kind ``kind``; ``info`` holds what explains it
    (JSON-ready values: numbers, strings, booleans, lists)."""

    t: float
    kind: EventKind
    info: Mapping[str, Any] = field(default_factory=dict)

    @classmethod
    def of(cls, t: float, kind: EventKind, **info) -> "Event":
        """An event with ``info`` made JSON-ready (numpy scalars become floats)."""
        clean = {}
        for key, value in info.items():
            if hasattr(value, "item") and not hasattr(value, "__len__"):
                value = value.item()
            clean[key] = value
        return cls(float(t) if math.isfinite(t) else t, EventKind(kind), clean)

    def __getitem__(self, key: str) -> Any:
        if key == "t":
            return self.t
        if key == "kind":
            return self.kind.value
        return self.info[key]

    def __contains__(self, key: str) -> bool:
        return key in ("t", "kind") or key in self.info

    def get(self, key: str, default: Any = None) -> Any:
        try:
            return self[key]
        except KeyError:
            return default

    def as_dict(self) -> dict[str, Any]:
        """The metrics.json object: ``{"t": t, "kind": kind, **info}``."""
        return {"t": self.t, "kind": self.kind.value, **self.info}


def sort_events(events) -> list[Event]:
    """Events in time order (stable: events of the same time keep their order)."""
    return sorted(events, key=lambda e: e.t)
