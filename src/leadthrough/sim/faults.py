"""Fault injection (scenario ``[[faults]]``, a contract addition): corrupt what the
controller receives, never the simulated robot itself."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from ..events import Event, EventKind

FAULT_KINDS = ("nan", "stale", "drop", "spike", "jump", "overrun")
FAULT_SIGNALS = ("q", "qd", "tau")


@dataclass(frozen=True)
class Fault:
    """An injected fault (contract addition): from ``at`` [s], for ``cycles`` control cycles.

    kind: "nan" (the signal's joint reads NaN), "stale" (the sample repeats, time included),
    "drop" (no sample reaches the controller; the robot brakes its last reference to rest
    along its path, SimRobot._hold), "spike" (``magnitude`` added to the signal's joint),
    "jump" (``magnitude`` [rad] added to q: a step no robot makes), "overrun" (the cycle's
    compute takes ``magnitude`` [s] longer).
    joint: 1-based joint number (1 = the first joint of the robot).
    """

    at: float
    kind: str
    signal: str | None = None
    joint: int = 1
    cycles: int = 1
    magnitude: float = 0.0


class FaultInjector:
    """Applies the faults to each control cycle's measurement.

    ``apply(k, t, meas) -> bool`` corrupts ``meas`` in place and returns False if the sample
    is dropped (never reaches the controller); ``compute_time`` [s] is the overrun injected
    into the cycle; ``events`` the ``fault_injected`` events so far.
    """

    def __init__(self, faults: tuple[Fault, ...], n: int, dt: float):
        for i, fault in enumerate(faults):
            if fault.joint > n:
                raise ConfigError(f"faults[{i}].joint", fault.joint, f"must be in [1, {n}] (the robot has {n} joints)")
        self.faults = tuple(faults)
        self.dt = dt
        self._start = [int(math.ceil(f.at / dt - 1e-9)) for f in self.faults]
        self.events: list[Event] = []
        self.compute_time = 0.0
        self._stale = None

    def active(self, k: int):
        for fault, start in zip(self.faults, self._start):
            if start <= k < start + fault.cycles:
                yield fault, k == start

    def apply(self, k: int, t: float, meas) -> bool:
        self.compute_time = 0.0
        if not self.faults:  # nothing to inject (and no stale fault that would need the last sample)
            return True
        delivered = True
        stale = False
        for fault, first in self.active(k):
            if first:
                self.events.append(Event.of(t, EventKind.FAULT_INJECTED, fault=fault.kind, signal=fault.signal,
                                            joint=fault.joint, cycles=fault.cycles))
            j = fault.joint - 1
            if fault.kind == "nan":
                getattr(meas, fault.signal)[j] = np.nan
            elif fault.kind in ("spike", "jump"):
                getattr(meas, fault.signal)[j] += fault.magnitude
            elif fault.kind == "overrun":
                self.compute_time = fault.magnitude
            elif fault.kind == "drop":
                delivered = False
            elif fault.kind == "stale":
                stale = True
        if stale and self._stale is not None:
            meas.t = self._stale[0]
            meas.q[:], meas.qd[:], meas.tau[:] = self._stale[1:]
        elif not stale:
            self._stale = (meas.t, meas.q.copy(), meas.qd.copy(), meas.tau.copy())
        return delivered

    def pop_events(self) -> list[Event]:
        events, self.events = self.events, []
        return events
