"""Shared memory between the pendant's page and its control loop, which run in two processes.

A :class:`SharedBlock` is a fixed set of named float64 fields in shared memory with one
writer and any number of readers. A sequence lock makes every read a consistent copy of one
write, and the writer never waits for a reader: the control loop publishes its snapshot in
one copy per cycle whatever the page does. (The counter is odd while a write is under way;
a reader retries when it saw an odd counter or the counter changed during its copy. Stores
are not reordered on x86-64, the platform of this project.) Writes back to back with no gap
would starve a reader, which can only finish a copy between two writes; the loop writes
once per cycle.

Two blocks exist: :data:`HAND_FIELDS`, written by the page (the handle, the enabling device,
the orientation flag, a heartbeat), read by the loop's hand; and :func:`snapshot_fields`,
written by the loop's observer, read by the page.
"""

from __future__ import annotations

import multiprocessing
import time

import numpy as np

#: the page's input to the hand: the heartbeat [s] (time.monotonic of the page's last write),
#: quit (1: end the session), grabbed (1: the handle is held), enable (1: the Enable button is
#: held), orientation (the toggle), the handle's pose (position [m], quaternion w, x, y, z) and
#: the count of simulated collisions asked for so far
HAND_FIELDS = (("heartbeat", 1), ("quit", 1), ("grabbed", 1), ("enable", 1), ("orientation", 1),
               ("handle_position", 3), ("handle_wxyz", 4), ("collisions", 1))

#: what the loop is doing (snapshot field ``mode``)
MODE_GUIDING, MODE_PLANNING, MODE_REPLAY, MODE_ENDED = 0.0, 1.0, 2.0, 3.0


def snapshot_fields(n: int) -> tuple[tuple[str, int], ...]:
    """The loop's snapshot for an arm of ``n`` joints (units: s, rad, m, N, N m).

    wall: time.monotonic() of the write [s]; t: the robot's time [s]; mode: MODE_*; pushes:
    1 if the robot takes the handle's push (a simulated robot); state, axis (-1: none),
    status, protective_stop, at_rest, enabled, orientation: the controller's command;
    q, qd: the arm (the simulated truth, else the measurement); tcp_position, tcp_rotation
    (row-major 3x3), tcp_speed [m/s], tcp_angular_speed [rad/s]: the TCP (truth, else the
    commanded pose); wrench: the controller's estimate; push: the hand's applied wrench (sim);
    min_distance: smallest robot–obstacle distance [m] (the plant's geometry in simulation,
    the controller's link geometry otherwise; inf: none); step_time, step_time_max: the
    controller's compute time of the cycle and its maximum over the last second [s];
    period [s]; cycles, late_cycles, overruns: totals since the pendant started (cycles run,
    periods the loop fell behind the wall clock or samples the robot missed,
    deadline_overrun events); replay_index, replay_moves: the move being replayed and how
    many there are.
    """
    return (("wall", 1), ("t", 1), ("mode", 1), ("pushes", 1), ("state", 1), ("axis", 1), ("status", 1),
            ("protective_stop", 1), ("at_rest", 1), ("enabled", 1), ("orientation", 1), ("q", n), ("qd", n),
            ("tcp_position", 3), ("tcp_rotation", 9), ("tcp_speed", 1), ("tcp_angular_speed", 1),
            ("wrench", 6), ("push", 6), ("min_distance", 1), ("step_time", 1), ("step_time_max", 1),
            ("period", 1), ("cycles", 1), ("late_cycles", 1), ("overruns", 1), ("replay_index", 1),
            ("replay_moves", 1))


class SharedBlock:
    """Named float64 fields in shared memory (see the module docstring).

    ``fields``: (name, size) pairs. The writer fills :attr:`local` (views by name from
    :meth:`views`) and calls :meth:`publish`; a reader calls :meth:`read` for a copy.
    Pass the block to a child process as a ``Process`` argument (it is shared, not copied).
    """

    def __init__(self, fields, context=None):
        self.fields = tuple((str(name), int(size)) for name, size in fields)
        self.size = sum(size for _, size in self.fields)
        ctx = context or multiprocessing.get_context("spawn")
        self._raw = ctx.RawArray("d", 1 + self.size)
        self._attach()

    def __getstate__(self):
        return {"fields": self.fields, "raw": self._raw}

    def __setstate__(self, state):
        self.fields = state["fields"]
        self.size = sum(size for _, size in self.fields)
        self._raw = state["raw"]
        self._attach()

    def _attach(self) -> None:
        self._shared = np.frombuffer(self._raw, dtype=np.float64)
        self.local = np.zeros(self.size)
        self._offsets = {}
        offset = 0
        for name, size in self.fields:
            self._offsets[name] = (offset, size)
            offset += size

    def views(self, values: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Views by field name into ``values`` (default :attr:`local`); size-1 fields too."""
        values = self.local if values is None else values
        return {name: values[o:o + s] for name, (o, s) in self._offsets.items()}

    def index(self, name: str) -> int:
        """The position of the size-1 field ``name`` in the block's values."""
        offset, size = self._offsets[name]
        if size != 1:
            raise KeyError(f"{name} has {size} values")
        return offset

    def peek(self, name: str) -> float:
        """The last written value of the size-1 field ``name`` (one aligned load: no lock needed)."""
        return float(self._shared[1 + self.index(name)])

    def publish(self, values: np.ndarray | None = None) -> None:
        """Write ``values`` (default :attr:`local`) as one consistent update."""
        shared = self._shared
        seq = shared[0]
        shared[0] = seq + 1.0
        shared[1:] = self.local if values is None else values
        shared[0] = seq + 2.0

    def read(self, out: np.ndarray | None = None) -> np.ndarray:
        """A consistent copy of the last write (into ``out`` if given)."""
        out = np.empty(self.size) if out is None else out
        shared = self._shared
        while True:
            before = shared[0]
            if before % 2.0 == 0.0:
                out[:] = shared[1:]
                if shared[0] == before:
                    return out
            time.sleep(0)  # a write is under way: let the writer finish

    @property
    def writes(self) -> int:
        """How many writes were published so far."""
        return int(self._shared[0] // 2)
