"""The simulated operator's hand: what it does at time t (scenario ``[[operator]]`` segments).

Outside every segment nothing pushes and the enabling device is held; the orientation flag
keeps the value of the last segment that started (False before the first). A push's force
ramps in and out with a raised cosine over ``ramp`` seconds, as a hand does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

DEFAULT_RAMP = 0.2  # [s] a hand's force ramps up and down, it does not step


@dataclass(frozen=True)
class OperatorSegment:
    """One scripted operator segment, ``start <= t < end`` [s].

    kind "push": constant ``force`` [N] / ``torque`` [N m] (base frame, at the TCP), ramped in
    and out over ``ramp`` [s]; "goal": a hand pulling the TCP to ``goal`` [m] with
    ``stiffness`` [N/m], capped at ``max_force`` [N]; "release": the enabling device released.
    """

    start: float
    end: float
    kind: str
    force: np.ndarray = field(default_factory=lambda: np.zeros(3))
    torque: np.ndarray = field(default_factory=lambda: np.zeros(3))
    orientation: bool = False
    goal: np.ndarray | None = None
    stiffness: float = 200.0
    max_force: float = 25.0
    enable: bool = True
    ramp: float = DEFAULT_RAMP

    @property
    def mode(self) -> str:
        return "rotation" if self.orientation else "translation"



class ScriptedOperator:
    """Evaluates the segments; ``at(t, tcp)`` fills ``wrench`` (6,), ``enable``,
    ``orientation`` and ``segment`` (index or -1)."""

    def __init__(self, segments: tuple[OperatorSegment, ...]):
        self.segments = segments
        self.wrench = np.zeros(6)
        self.enable = True
        self.orientation = False
        self.segment = -1
        self.ramping = False  # the last wrench was inside a ramp (it changes within a cycle)
        self._next = 0
        self._force, self._torque = self.wrench[:3], self.wrench[3:]
        # per push segment, (force, torque) as one vector: the envelope scales it in one call
        self._push = [np.concatenate([np.asarray(s.force, dtype=float), np.asarray(s.torque, dtype=float)])
                      if s.kind == "push" else None for s in segments]

    def reset(self) -> None:
        self.wrench[:] = 0.0
        self.enable = True
        self.orientation = False
        self.segment = -1
        self._next = 0

    def at(self, t: float, tcp_position) -> np.ndarray:
        """The wrench [N, N m] at time t [s] (monotonic calls). ``tcp_position``: the true TCP
        position [m], or a callable returning it (called only by goal segments)."""
        segments = self.segments
        while self._next < len(segments) and segments[self._next].end <= t:
            self._next += 1
        # a segment that starts or ends within the next 10 ms: evaluate every plant step
        upcoming = self._next < len(segments) and segments[self._next].start - t < 0.01
        self.enable = True
        self.segment = -1
        self.ramping = upcoming
        if self._next < len(segments) and segments[self._next].start <= t:
            seg = segments[self._next]
            self.segment = self._next
            self.orientation = seg.orientation
            if seg.kind == "push":
                w = envelope(t, seg.start, seg.end, seg.ramp)
                self.ramping = w < 1.0 or t + 0.01 >= seg.end - seg.ramp
                np.multiply(self._push[self._next], w, out=self.wrench)  # w * force, w * torque
                return self.wrench
            self.wrench[:] = 0.0
            if seg.kind == "release":
                self.enable = False
            else:
                tcp = tcp_position() if callable(tcp_position) else tcp_position
                pull = seg.stiffness * (seg.goal - tcp)
                norm = float(np.linalg.norm(pull))
                if norm > seg.max_force:
                    pull *= seg.max_force / norm
                w = envelope(t, seg.start, seg.end, seg.ramp)
                self.ramping = w < 1.0 or t + 0.01 >= seg.end - seg.ramp
                self.wrench[:3] = w * pull
        else:
            self.wrench[:] = 0.0
        return self.wrench


def envelope(t: float, start: float, end: float, ramp: float) -> float:
    """Raised-cosine ramp in over [start, start+ramp] and out over [end-ramp, end]."""
    if t < start or t >= end:
        return 0.0
    if ramp <= 0.0:
        return 1.0
    ramp = min(ramp, 0.5 * (end - start))
    x = min(t - start, end - t) / ramp
    return 1.0 if x >= 1.0 else 0.5 - 0.5 * math.cos(math.pi * x)
