"""Voting system: which Cartesian axis is the operator pushing along?  (paper Sec. 3.2)

Every control cycle casts one vote into a circular buffer of the last ``buffer`` votes:

* translation mode (``orientation`` False): the axis of the largest |force component|
  ``mu[0:3]`` [N];
* orientation mode (``orientation`` True): the axis of the largest |moment component|
  ``mu[3:6]`` [N m];
* a *blank* vote when that largest |component| is <= the mode's deadband.  The paper casts a
  blank vote only when ``mu`` is exactly the null vector; an estimate is never exactly zero,
  so design.md turns this into a deadband on "the relevant component", which is the
  component that would receive the vote (the infinity norm of the relevant 3-vector).  A
  deadband of 0 gives the paper's rule back; a non-finite estimate also votes blank.

Ties go to the lower axis index (X before Y before Z).

``majority`` is ``None`` (the paper's *null*) or an :class:`Axis`.  With hysteresis:

* while ``None``: set to an axis once its count reaches ``maj_set`` (the largest count if
  several qualify, which needs ``maj_set <= buffer / 2``);
* while set: reset to ``None`` once its count falls below ``maj_reset``; in the same cycle
  another axis that already holds ``maj_set`` votes is taken.

Changing the orientation flag empties the buffer and resets the majority, before the vote of
that cycle is cast.  Hence the minimum time to a majority is ``maj_set`` cycles: the paper's
buffers of 100/75/50 votes with ``maj_set = buffer / 2`` at 250 Hz give 0.20/0.15/0.10 s.
The counts are kept incrementally, so an update is O(1) whatever the buffer length.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from .. import _checks
from ..errors import ConfigError


class Axis(IntEnum):
    """A base-frame Cartesian axis; the value is the index into a 3-vector.

    "No axis" is ``None`` rather than a member such as -1, which as an index would silently
    select Z.
    """

    X = 0
    Y = 1
    Z = 2


_AXES = (Axis.X, Axis.Y, Axis.Z)
_BLANK = 3  # slot codes 0..2 are axes; counts[3] counts blank votes
_EMPTY = 4  # a slot that holds no vote yet; counts[4] counts them


@dataclass(frozen=True)
class VotingConfig:
    """Voting-system parameters.

    Attributes:
        buffer: number of votes kept [cycles], >= 1.
        maj_set: votes an axis needs to become the majority [cycles], maj_reset < maj_set <= buffer.
        maj_reset: a majority axis with fewer votes than this is dropped [cycles], >= 1.
        force_deadband: largest |force component| that still votes blank [N], >= 0.
        moment_deadband: largest |moment component| that still votes blank [N m], >= 0.
    """

    buffer: int = 50
    maj_set: int = 25
    maj_reset: int = 10
    force_deadband: float = 3.0
    moment_deadband: float = 0.5

    def __post_init__(self):
        buffer = _checks.integer("voting.buffer", self.buffer, minimum=1)
        maj_set = _checks.integer("voting.maj_set", self.maj_set, minimum=2)
        if maj_set > buffer:
            raise ConfigError("voting.maj_set", maj_set, f"must be <= buffer ({buffer})")
        maj_reset = _checks.integer("voting.maj_reset", self.maj_reset, minimum=1)
        if maj_reset >= maj_set:
            raise ConfigError("voting.maj_reset", maj_reset, f"must be < maj_set ({maj_set})")
        object.__setattr__(self, "force_deadband",
                           _checks.non_negative("voting.force_deadband", self.force_deadband))
        object.__setattr__(self, "moment_deadband",
                           _checks.non_negative("voting.moment_deadband", self.moment_deadband))
        object.__setattr__(self, "buffer", buffer)
        object.__setattr__(self, "maj_set", maj_set)
        object.__setattr__(self, "maj_reset", maj_reset)


class VotingSystem:
    """Circular buffer of axis votes with a hysteretic majority (paper Sec. 3.2).

    Attributes (read after :meth:`update`):
        majority: ``Axis`` or ``None``.
        vote: the vote cast by the last update, ``Axis`` or ``None`` for blank.
        orientation: the orientation flag of the last update (False before the first).
        counts: read-only view, shape (3,), of the votes for X, Y, Z in the buffer [votes].
        filled: number of votes in the buffer, blanks included (<= buffer).
    """

    def __init__(self, config: VotingConfig | None = None):
        self.config = config if config is not None else VotingConfig()
        self._size = self.config.buffer
        self._maj_set = self.config.maj_set
        self._maj_reset = self.config.maj_reset
        self._deadband = (self.config.force_deadband, self.config.moment_deadband)
        self._slots = np.empty(self._size, dtype=np.intp)
        self._counts = np.empty(5, dtype=np.intp)
        self.counts = self._counts[:3]
        self.counts.flags.writeable = False
        self.orientation = False
        self.reset()

    def reset(self) -> None:
        """Empty the buffer and drop the majority (the orientation flag is kept)."""
        self._slots.fill(_EMPTY)
        self._counts.fill(0)
        self._counts[_EMPTY] = self._size
        self._head = 0
        self.majority: Axis | None = None
        self.vote: Axis | None = None

    @property
    def filled(self) -> int:
        return self._size - int(self._counts[_EMPTY])

    def update(self, mu: np.ndarray, orientation: bool) -> Axis | None:
        """Cast this cycle's vote and return the majority.

        Args:
            mu: estimated external wrench at the TCP, (6,), [N, N m], base frame (eq. 6).
            orientation: the operator's flag; True votes on moments, False on forces.
        """
        orientation = bool(orientation)
        if orientation != self.orientation:
            self.orientation = orientation
            self.reset()

        o = 3 if orientation else 0
        a0, a1, a2 = abs(mu[o]), abs(mu[o + 1]), abs(mu[o + 2])
        code, largest = (0, a0) if a0 >= a1 else (1, a1)
        if a2 > largest:
            code, largest = 2, a2
        if not (largest > self._deadband[orientation] and math.isfinite(a0 + a1 + a2)):
            code = _BLANK  # below the deadband, or a non-finite estimate

        counts = self._counts
        head = self._head
        counts[self._slots[head]] -= 1
        self._slots[head] = code
        counts[code] += 1
        self._head = head + 1 if head + 1 < self._size else 0
        self.vote = _AXES[code] if code != _BLANK else None

        if self.majority is not None and counts[self.majority] < self._maj_reset:
            self.majority = None
        if self.majority is None:
            best = 0 if counts[0] >= counts[1] else 1
            if counts[2] > counts[best]:
                best = 2
            if counts[best] >= self._maj_set:
                self.majority = _AXES[best]
        return self.majority
