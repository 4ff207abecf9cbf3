"""Clocks: what paces the loop and what counts as a cycle's compute time.

* :class:`SimulatedClock` — a simulation as fast as it goes. The host's clock is not the
  robot's, so the controller's deadline sees only injected overruns (scenario faults).
* :class:`RealTimeClock` — a simulation kept in step with the wall clock (the pendant): the
  loop sleeps to the next period and counts the periods it fell behind. The simulated robot
  waits for every command, so a slow host makes it late, never makes it miss a sample: the
  deadline sees only injected overruns here too (the step's wall time is still measured, in
  ``Command.cycle_time``, for the read-outs).
* :class:`RobotClock` — a real robot paces the loop (``read`` blocks until its next sample):
  the deadline sees the wall-clock compute time of the cycle.
"""

from __future__ import annotations

import time
from typing import Callable


class Clock:
    """Base: no pacing, no compute time."""

    late_cycles = 0  #: periods the loop fell behind the wall clock (real-time clocks)

    def start(self, period: float) -> None:
        """The loop starts with this period [s]."""
        self.period = period

    def compute_time(self, cycle_time: float) -> float:
        """[s] the compute time the controller's deadline check sees for a cycle whose
        ``step`` took ``cycle_time`` [s] of wall time."""
        return 0.0

    def wait(self, k: int) -> None:
        """After cycle ``k`` (0-based): wait for the next period, if this clock paces."""


class SimulatedClock(Clock):
    """No pacing; ``extra()`` [s] is the injected compute time of the cycle (default none)."""

    def __init__(self, extra: Callable[[], float] | None = None):
        self._extra = extra

    def compute_time(self, cycle_time: float) -> float:
        return self._extra() if self._extra is not None else 0.0


class RealTimeClock(Clock):
    """Sleeps to the start of every period (absolute deadlines, no catching up in bursts);
    ``extra()`` [s] is the injected compute time of the cycle (default none), as in
    :class:`SimulatedClock`."""

    def __init__(self, speed: float = 1.0, extra: Callable[[], float] | None = None):
        self.speed = speed
        self.late_cycles = 0
        self._extra = extra

    def start(self, period: float) -> None:
        super().start(period)
        self._t0 = time.perf_counter()
        self._behind = 0

    def compute_time(self, cycle_time: float) -> float:
        return self._extra() if self._extra is not None else 0.0

    def wait(self, k: int) -> None:
        due = self._t0 + (k + 1 + self._behind) * self.period / self.speed
        now = time.perf_counter()
        if now < due:
            time.sleep(due - now)
        elif now - due > self.period / self.speed:  # a whole period late: re-base, count it
            missed = int((now - due) * self.speed / self.period)
            self.late_cycles += missed
            self._behind += missed


class RobotClock(Clock):
    """The robot paces the loop; the compute time is the wall time of the step."""

    def compute_time(self, cycle_time: float) -> float:
        return cycle_time
