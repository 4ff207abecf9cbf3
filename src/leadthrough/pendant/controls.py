"""The controlling page's controls: Enable, Orientation, Reset, and the handle.

* **Enable** is hold-to-run: viser reports the pressed button every 1/20 s (``on_hold``)
  and the release (``on_click``); the enabling device counts as held while ticks keep
  arriving within :data:`ENABLE_TIMEOUT`, so a lost connection or a stuck page releases it
  (and the loop's hand has its own heartbeat watchdog, :mod:`.hand`).
* **Orientation** is the paper's flag: rotations instead of translations.
* **Reset** clears a protective stop (refused while the robot moves).
* **Simulate collision** (simulation only) hits the tool with a short force pulse above the
  collision threshold: the supervisor's protective stop, to try Reset on.
* **Clearance shells** shows the obstacles' clearance shells.
* the **handle** (viser transform controls at the TCP, simulation only, its axes the base
  frame's): dragging it pulls the TCP through the hand's spring, turning its rings turns the
  tool (the spring's moment, once Orientation is on); released, it snaps back to the TCP.
"""

from __future__ import annotations

import math
import time

import numpy as np

from .shared import MODE_GUIDING

ENABLE_HZ = 20.0  # [Hz] hold ticks of the Enable button
ENABLE_TIMEOUT = 0.5  # [s] no hold tick for this long: released (a lost or stalled page)
HANDLE_SCALE = 0.25  # [m] the handle's size
SNAP_DISTANCE = 5e-4  # [m] a released handle follows the TCP once it is this far from it


class HoldToRun:
    """The state of a hold-to-run button: ``tick()`` on every hold report, ``release()`` on
    release; ``held(now)`` [s, monotonic]."""

    def __init__(self, timeout: float = ENABLE_TIMEOUT, clock=time.monotonic):
        self.timeout = timeout
        self.clock = clock
        self._last = -math.inf
        self._released = True

    def tick(self) -> None:
        self._last = self.clock()
        self._released = False

    def release(self) -> None:
        self._released = True

    def held(self, now: float | None = None) -> bool:
        now = self.clock() if now is None else now
        return not self._released and now - self._last < self.timeout


class Controls:
    """The controls of one page (the controlling one); ``app`` receives what the user does."""

    def __init__(self, client, app, *, pushes: bool, order: float = 0.0):
        gui = client.gui
        self.client = client
        self.app = app
        self.enable = gui.add_button("Enable", color="green", order=order,
                                     hint="Hold to run: the enabling device (the handle, when dragged, "
                                          "holds it too)")
        self.enable.on_hold(callback_hz=ENABLE_HZ)(lambda _: app.enable_tick())
        self.enable.on_click(lambda _: app.enable_release())
        self.orientation = gui.add_checkbox("Orientation", initial_value=app.orientation, order=order + 1,
                                            hint="The paper's flag: rotate about an axis instead of translating")
        self.orientation.on_update(lambda e: app.set_orientation(bool(e.target.value)))
        self.reset = gui.add_button("Reset", order=order + 2, hint="Clear a protective stop (robot at rest)")
        self.reset.on_click(lambda _: app.reset_protective_stop())
        self.shells = gui.add_checkbox("Clearance shells", initial_value=app.shells_shown, order=order + 3,
                                       hint="Show the clearance kept from each obstacle")
        self.shells.on_update(lambda e: app.show_shells(bool(e.target.value)))
        self.collision = None
        self.handle = None
        self._handles = 0  # handle nodes made so far
        self._renew = False  # a drag ended: the next update replaces the handle's node
        self._at = None
        if pushes:
            self.collision = gui.add_button("Simulate collision", color="red", order=order + 4,
                                            hint="A force pulse on the tool above the collision threshold")
            self.collision.on_click(lambda _: app.simulate_collision())
            self._new_handle()

    def _new_handle(self, position=(0.0, 0.0, 0.0), visible: bool = True) -> None:
        """The handle as a new scene node (a new name each time: see :meth:`release_handle`),
        made where it is to be shown [m] so that the page never draws it elsewhere first."""
        self._handles += 1
        name = "/handle" if self._handles == 1 else f"/handle_{self._handles}"
        self.handle = self.client.scene.add_transform_controls(
            name, scale=HANDLE_SCALE, depth_test=False, line_width=3.0, disable_sliders=True,
            position=tuple(position), visible=visible)
        self.handle.on_update(self._on_handle)

    def _on_handle(self, event) -> None:
        phase = event.phase
        target = event.target
        self.app.handle_moved(phase, np.array(target.position, dtype=float), np.array(target.wxyz, dtype=float))

    def update(self, snap, grabbed: bool) -> None:
        """A released handle follows the TCP, its axes the base frame's (the axes the state
        machine picks); it hides while a replay plays."""
        handle = self.handle
        if handle is None:
            return
        guiding = snap.mode == MODE_GUIDING
        if handle.visible != guiding:
            handle.visible = guiding
        if grabbed:
            return
        p = np.array(snap.tcp_position)
        if self._renew:
            self._renew = False
            handle.remove()
            self._new_handle(p, visible=guiding)
            self._at = p
            return
        if self._at is not None and np.linalg.norm(p - self._at) < SNAP_DISTANCE:
            return
        handle.position = p
        handle.wxyz = (1.0, 0.0, 0.0, 0.0)
        self._at = p

    def remove(self) -> None:
        for handle in (self.enable, self.orientation, self.reset, self.shells, self.collision, self.handle):
            if handle is not None:
                handle.remove()

    def release_handle(self) -> None:
        """After a drag: snap back to the TCP at the next update, as a new scene node.

        Measured (tests/test_pendant_app.py with the convex link geometry, Debian chromium,
        software WebGL): after the drag the old node left the page slow (frames 0.4-0.6 s apart,
        a screenshot 9-43 s, a hover 47-52 s: the later clicks timed out); with the handle hidden
        (viser's client unmounts hidden transform controls) frames were 17-25 ms apart and both
        took < 0.6 s, and they stayed so once it was shown again. Which state of the client's
        transform controls (drei's PivotControls) keeps its on-demand renderer busy was not
        found; a new node is a new component with no state left from the drag (hiding and
        showing the old one within one refresh would be merged into one message)."""
        self._at = None
        self._renew = True
