"""The words and numbers the page shows (pure functions: no viser here).

The labels are part of the interface: users and tests rely on them. The state is written
``#N Name`` as in the paper's Fig. 3 (``#0 Disabled``, ``#1 Stop``, ``#2 Translate X`` ...
``#7 Rotate Z``); a protective stop reads ``PROTECTIVE STOP``.
"""

from __future__ import annotations

import math

from ..controller.command import Status
from ..guidance.state_machine import State

PROTECTIVE_STOP = "PROTECTIVE STOP"

_STATUS_TEXT = {Status.OK: "OK", Status.RELAXED: "Relaxed (straight-line task softened)",
                Status.HOLDING: "Holding (unusable sample)", Status.BRAKING: "Braking",
                Status.PROTECTIVE_STOP: PROTECTIVE_STOP}


def state_label(state: int) -> str:
    """``#N Name`` of a state machine state (e.g. ``#2 Translate X``)."""
    s = State(int(state))
    words = s.name.split("_")
    name = " ".join([words[0].capitalize(), *words[1:]])
    return f"#{int(s)} {name}"


def status_text(status: int) -> str:
    return _STATUS_TEXT[Status(int(status))]


def seconds(value: float) -> str:
    """A duration [s] in ms with two decimals (``0.82 ms``)."""
    return "–" if not math.isfinite(value) else f"{value * 1e3:.2f} ms"


def metres(value: float, decimals: int = 3) -> str:
    return "–" if not math.isfinite(value) else f"{value:.{decimals}f} m"


_TITLES = {"qp_fallback": "QP fallback", "qp_recovered": "QP recovered", "store": "Stored",
           "deadline_overrun": "Deadline overruns: braking"}


def _title(kind: str) -> str:
    return _TITLES.get(kind, kind.replace("_", " ").capitalize())


def event_title(event: dict) -> tuple[str, str]:
    """(title, colour) of a notification for an event (``Event.as_dict()``)."""
    kind = str(event.get("kind", "event"))
    outcome = event.get("outcome")
    if outcome == "protective_stop" or kind == "robot_error":
        return "Protective stop", "red"
    if kind == "protective_stop_reset":
        return "Protective stop reset", "green"
    if kind == "deadline_overrun" and "note" in event:  # simulation: counted, nothing brakes
        return "Deadline overruns", "yellow"
    if kind in ("store", "qp_recovered"):
        return _title(kind), "green"
    if outcome == "brake" or kind in ("qp_fallback", "deadline_overrun", "missed_samples", "fault_injected",
                                      "simulation_unstable"):
        return _title(kind), "yellow"
    return _title(kind), "blue"


def event_body(event: dict) -> str:
    """The event's kind and its numbers, one line (``excessive_wrench at 12.340 s: force 152 N``)."""
    parts = []
    for key, value in event.items():
        if key in ("t", "kind", "outcome"):
            continue
        if isinstance(value, float):
            value = f"{value:.4g}"
        elif isinstance(value, list):
            value = "[" + ", ".join(f"{v:.3g}" if isinstance(v, float) else str(v) for v in value) + "]"
        parts.append(f"{key} {value}")
    head = f"{event.get('kind', 'event')} at t = {float(event.get('t', math.nan)):.3f} s"
    return head + (": " + ", ".join(parts) if parts else "")
