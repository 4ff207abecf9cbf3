"""The read-outs every page shows, refreshed from each snapshot the page publishes (>= 20 Hz).

* the state, ``#N Name``, and the overall status (``PROTECTIVE STOP`` included);
* the TCP speed against its limit, the smallest robot–obstacle distance against the
  clearance, the cycle time (the controller's step, its maximum over the last second) against
  the period, the loop's late cycles and deadline overruns since the start, the page's rate;
* live plots of the last :data:`PLOT_SECONDS` of the force (the estimate and, in simulation,
  the handle's spring) and of the TCP speed with its limit. They take a sample at every refresh
  but are redrawn only :data:`PLOT_HZ` times a second: each redraw sends and re-renders whole
  10 s windows, and at the page's full rate a browser with software WebGL on a busy laptop fell
  behind by seconds (clicks took up to 20 s; at 5 Hz, under 1.5 s).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
import viser.uplot as uplot

from .labels import PROTECTIVE_STOP, metres, seconds, state_label, status_text
from .shared import MODE_ENDED, MODE_PLANNING, MODE_REPLAY

PLOT_SECONDS = 10.0  # [s] the plots' window
PLOT_HZ = 5.0  # [Hz] the plots' redraws (the text read-outs follow every refresh)


class Readouts:
    """Args: gui (``server.gui``: every page), v_max [m/s], clearance [m], has_obstacles,
    pushes (simulated: the spring's force is plotted too), order: first GUI order to use,
    plot_hz [Hz]: the plots' redraw rate."""

    def __init__(self, gui, *, v_max: float, clearance: float, has_obstacles: bool, pushes: bool,
                 order: float = 100.0, plot_hz: float = PLOT_HZ):
        if isinstance(plot_hz, bool) or not (isinstance(plot_hz, (int, float)) and math.isfinite(plot_hz) and plot_hz > 0.0):
            raise ValueError(f"plot_hz = {plot_hz!r}: must be a finite rate > 0 [Hz]")
        self._plot_period = 1.0 / float(plot_hz)
        self._next_plot = -math.inf  # [s] page time the next redraw is due
        self.v_max, self.clearance, self.has_obstacles, self.pushes = v_max, clearance, has_obstacles, pushes
        self.state = gui.add_markdown("**#0 Disabled**", order=order)
        self.status = gui.add_markdown("Status: starting the control loop ...", order=order + 1)
        self.table = gui.add_markdown("", order=order + 2)
        self._texts: dict = {}
        self._t: deque = deque()
        self._force: deque = deque()
        self._spring: deque = deque()
        self._speed: deque = deque()
        empty = np.zeros(0)
        force_series = [uplot.Series(label="t [s]"),
                        uplot.Series(label="estimated |f| [N]", stroke="#d028c8", width=2)]
        if pushes:
            force_series.append(uplot.Series(label="spring |f| [N]", stroke="#808080", width=1))
        x_scale = {"x": uplot.Scale(time=False, range=(-PLOT_SECONDS, 0.0))}
        self.force_plot = gui.add_uplot(tuple(empty for _ in force_series), tuple(force_series),
                                        title="Force (last 10 s)", scales=x_scale, aspect=2.2, order=order + 3)
        self.speed_plot = gui.add_uplot(
            (empty, empty, empty),
            (uplot.Series(label="t [s]"), uplot.Series(label="TCP speed [m/s]", stroke="#1e78ff", width=2),
             uplot.Series(label="limit [m/s]", stroke="#e03030", width=1, dash=[6, 4])),
            title="TCP speed (last 10 s)", scales=x_scale, aspect=2.2, order=order + 4)

    def _set(self, handle, text: str) -> None:
        if self._texts.get(id(handle)) != text:
            self._texts[id(handle)] = text
            handle.content = text

    def update(self, snap, now: float, *, page_rate: float, speed: float) -> None:
        """One refresh at the page's time ``now`` [s] (monotonic); ``speed`` [m/s] the TCP
        speed (the snapshot's, or computed by the page for a real robot)."""
        mode = snap.mode
        if mode == MODE_ENDED:
            self._set(self.status, "Status: the control loop has ended")
            return
        self._set(self.state, f"**{state_label(snap.state)}**")
        status = status_text(snap.status)
        if snap.protective_stop > 0.5:
            line = f"Status: **{PROTECTIVE_STOP}**: bring the robot to rest, then press Reset"
        else:
            line = f"Status: {status}"
        line += " · enabled" if snap.enabled > 0.5 else " · not enabled"
        line += " · orientation on" if snap.orientation > 0.5 else ""
        if mode == MODE_PLANNING:
            line += " · planning the replay"
        elif mode == MODE_REPLAY:
            line += f" · replaying move {min(int(snap.replay_index) + 1, int(snap.replay_moves))} of " \
                    f"{int(snap.replay_moves)}"
        self._set(self.status, line)
        distance = snap.min_distance
        p = snap.tcp_position
        rows = [
            "| | now | limit |", "|---|---|---|",
            f"| TCP speed | {speed:.3f} m/s | {self.v_max:.3f} m/s |",
            (f"| Distance | {metres(distance)} | clearance {metres(self.clearance)} |" if self.has_obstacles
             else "| Distance | no obstacles | |"),
            f"| Cycle | {seconds(snap.step_time)} (max {seconds(snap.step_time_max)}) | "
            f"period {seconds(snap.period)} |",
            f"| Late cycles | {int(snap.late_cycles)} | of {int(snap.cycles)} |",
            f"| Deadline overruns | {int(snap.overruns)} | |",
            f"| TCP [m] | {p[0]:.4f}, {p[1]:.4f}, {p[2]:.4f} | |",
            f"| Page | {page_rate:.0f} Hz | |",
        ]
        self._set(self.table, "\n".join(rows))
        self._plot(now, snap, speed)

    def _plot(self, now: float, snap, speed: float) -> None:
        t = self._t
        t.append(now)
        self._force.append(float(np.linalg.norm(snap.wrench[:3])))
        self._spring.append(float(np.linalg.norm(snap.push[:3])))
        self._speed.append(speed if math.isfinite(speed) else 0.0)
        while t and now - t[0] > PLOT_SECONDS:
            t.popleft()
            self._force.popleft()
            self._spring.popleft()
            self._speed.popleft()
        if now < self._next_plot - 1e-9:
            return
        # due on a fixed schedule, so the rate holds whatever the refresh rate; after a stall
        # the schedule restarts rather than catching up
        self._next_plot += self._plot_period
        if self._next_plot <= now:
            self._next_plot = now + self._plot_period
        x = np.array(t) - now
        force = (x, np.array(self._force)) + ((np.array(self._spring),) if self.pushes else ())
        self.force_plot.data = force
        self.speed_plot.data = (x, np.array(self._speed), np.full(x.size, self.v_max))
