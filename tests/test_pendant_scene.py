"""The pendant scene's arrows without a browser: what a noisy estimate sends to the scene."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("viser")

from leadthrough.pendant.scene import HIDE_SHARE, SHOWN_MOMENT, PendantScene  # noqa: E402


class Arrow:
    """An arrows handle that counts what the pendant writes."""

    def __init__(self):
        self.__dict__.update(visible=False, points=None, writes=[])

    def __setattr__(self, key, value):
        self.writes.append(key)
        self.__dict__[key] = value


def test_a_moment_hovering_at_its_threshold_does_not_toggle_the_arrow():
    """The moment's estimate at rest hovers around SHOWN_MOMENT (0.1 N m): without hysteresis
    the arrow was hidden and shown every few frames (~9 scene messages/s, each a redraw).
    Once shown it stays until the moment falls below HIDE_SHARE of the threshold."""
    rng = np.random.default_rng(0)
    handle = Arrow()
    start = np.zeros(3)
    sizes = SHOWN_MOMENT * (1.0 + 0.05 * rng.standard_normal(500))  # around the threshold, 5 % noise
    toggles = 0
    for size in sizes:
        before = handle.visible
        PendantScene._vector(handle, start, np.array([size, 0.0, 0.0]), 0.1, SHOWN_MOMENT)
        toggles += handle.visible != before
    assert toggles == 1 and handle.visible  # shown once, never hidden by the noise
    assert handle.writes.count("visible") == 1
    # below the hysteresis band it goes, once; and a non-finite estimate hides it too
    PendantScene._vector(handle, start, np.array([0.99 * HIDE_SHARE * SHOWN_MOMENT, 0, 0]), 0.1, SHOWN_MOMENT)
    assert not handle.visible
    PendantScene._vector(handle, start, np.array([0.5 * SHOWN_MOMENT, 0, 0]), 0.1, SHOWN_MOMENT)
    assert not handle.visible and handle.writes.count("visible") == 2  # hidden: nothing re-sent
    PendantScene._vector(handle, start, np.array([2 * SHOWN_MOMENT, 0, 0]), 0.1, SHOWN_MOMENT)
    PendantScene._vector(handle, start, np.array([np.nan, 0, 0]), 0.1, SHOWN_MOMENT)
    assert not handle.visible
