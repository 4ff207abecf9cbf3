"""The pendant's read-outs on a real viser server (no browser): the text follows every refresh,
the plots sample every refresh but redraw at PLOT_HZ."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

viser = pytest.importorskip("viser")

from leadthrough.pendant.readouts import PLOT_HZ, PLOT_SECONDS, Readouts  # noqa: E402
from leadthrough.pendant.shared import MODE_GUIDING  # noqa: E402

PAGE_HZ = 25.0  # [Hz] the refresh rate driven below


def snapshot(k: int) -> SimpleNamespace:
    return SimpleNamespace(
        mode=MODE_GUIDING, state=1.0, status=0.0, protective_stop=0.0, enabled=1.0, orientation=0.0,
        min_distance=0.2, tcp_position=np.array([0.3, 0.0, 0.5 + 1e-3 * k]), step_time=1e-4,
        step_time_max=2e-4, period=4e-3, late_cycles=0.0, cycles=float(k), overruns=0.0,
        wrench=np.array([float(k), 0.0, 0.0, 0.0, 0.0, 0.0]), push=np.zeros(6))


@pytest.fixture(scope="module")
def server():
    s = viser.ViserServer(port=0, verbose=False)
    yield s
    s.stop()


def drive(readouts: Readouts, seconds: float):
    """Refreshes at PAGE_HZ for ``seconds``; returns the times [s] of the plots' redraws, the
    number of table changes and the last force data."""
    redraws, tables, last, table = [], 0, None, None
    for k in range(int(seconds * PAGE_HZ)):
        now = 100.0 + k / PAGE_HZ
        readouts.update(snapshot(k), now, page_rate=PAGE_HZ, speed=0.01 * k)
        data = readouts.force_plot.data
        if data is not last:
            redraws.append(now)
            last = data
        if readouts.table.content != table:
            tables += 1
            table = readouts.table.content
    return redraws, tables, last


@pytest.mark.parametrize("plot_hz", [PLOT_HZ, 2.0, 12.5])
def test_the_plots_redraw_at_their_rate_and_the_text_at_every_refresh(server, plot_hz):
    readouts = Readouts(server.gui, v_max=0.25, clearance=0.05, has_obstacles=True, pushes=True,
                        plot_hz=plot_hz)
    seconds = 4.0
    redraws, tables, force = drive(readouts, seconds)
    assert tables == int(seconds * PAGE_HZ)  # every refresh changes the cycle count in the table
    gaps = np.diff(redraws)
    assert len(redraws) == pytest.approx(seconds * plot_hz, abs=1.0)
    assert gaps.min() >= 1.0 / plot_hz - 1.0 / PAGE_HZ - 1e-9
    assert gaps.max() <= 1.0 / plot_hz + 1.0 / PAGE_HZ + 1e-9
    # a redraw carries every sample of the window, taken at every refresh, newest at t = 0
    x, estimated = force[0], force[1]
    k_last = round((redraws[-1] - 100.0) * PAGE_HZ)
    assert x[-1] == 0.0 and np.all(np.diff(x) > 0.0) and x[0] >= -PLOT_SECONDS
    assert len(x) == min(k_last + 1, int(PLOT_SECONDS * PAGE_HZ) + 1)
    assert estimated[-1] == pytest.approx(float(k_last))
    assert np.allclose(np.diff(estimated), 1.0)  # consecutive refreshes, none skipped


@pytest.mark.parametrize("bad", [0.0, -5.0, float("nan"), float("inf"), True, "5"])
def test_a_bad_plot_rate_names_the_field_and_the_range(server, bad):
    with pytest.raises(ValueError) as err:
        Readouts(server.gui, v_max=0.25, clearance=0.05, has_obstacles=False, pushes=False, plot_hz=bad)
    assert str(err.value) == f"plot_hz = {bad!r}: must be a finite rate > 0 [Hz]"
