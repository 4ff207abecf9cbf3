"""The pendant's observer of the control loop: a snapshot per cycle, the events, the requests.

It runs in the loop's thread, after the cycle's command was written (as every
:class:`~leadthrough.loop.LoopObserver`), and does three small things per cycle:

* copies what the page shows into the shared snapshot (one memory copy, no waiting: see
  :mod:`.shared`);
* forwards the cycle's events to the page (a queue; events are rare);
* carries out the page's requests between two cycles, so that they never race with
  ``step()``: reset a protective stop, store a pose (once the robot is at rest, as
  :class:`~leadthrough.teach.StoreRecorder` does), stop a replay. A replay or the end of the
  session ends the current loop (:meth:`should_stop`); the session runs the next one.
"""

from __future__ import annotations

import math
import queue
import time

from ..controller.supervisor import SupervisorConfig
from ..events import EventKind
from ..loop.clock import RealTimeClock
from ..loop.observer import LoopObserver
from ..teach.program import check_name
from ..teach.replay.execute import TrajectoryPlayer
from ..teach.store import StoreRecorder, StoreRequest
from .shared import MODE_GUIDING, MODE_REPLAY, SharedBlock

STEP_TIME_WINDOW = 1.0  # [s] step_time_max is the largest step time of the last one to two windows


class PendantObserver(LoopObserver):
    """Args:
        model: the robot model (store requests make waypoints of it).
        snapshot: the shared snapshot block (:func:`.shared.snapshot_fields`).
        hand: the page's input block (its ``quit`` field ends the session).
        commands: the page's requests (a queue of tuples). messages: to the page.
        pushes: the robot takes the handle's push (a simulated robot).
    """

    def __init__(self, model, snapshot: SharedBlock, hand: SharedBlock, commands, messages, *,
                 pushes: bool):
        self.model = model
        self.snapshot = snapshot
        self.hand = hand
        self.commands = commands
        self.messages = messages
        self.pushes = pushes
        self.v = snapshot.views()
        self.v["pushes"][0] = float(pushes)
        self.v["axis"][0] = -1.0
        self.v["min_distance"][0] = math.inf
        self.request = None  # ("replay", program dict) waiting for the loop to end
        self.mode = MODE_GUIDING
        self.loop = None
        self.push = None  # the hand's applied wrench (simulation)
        self._stores: list[tuple[StoreRecorder, dict]] = []
        self._late_before = 0  # late cycles of the loops that ended
        self._cycles = 0
        self._overruns = 0
        # set by on_start
        self._deadline, self._overrun_limit, self._in_a_row = math.inf, SupervisorConfig().overrun_limit, 0
        self._notify_overruns = False
        self._window_start = -math.inf
        self._window_max = self._last_max = 0.0

    # -- the session's side ---------------------------------------------------------------------
    @property
    def quit(self) -> bool:
        return self.hand.peek("quit") > 0.5

    def should_stop(self) -> bool:
        """End the current loop: the session ends, or a replay waits."""
        return self.quit or self.request is not None

    def take_request(self):
        request, self.request = self.request, None
        return request

    def set_mode(self, mode: float) -> None:
        """Publish a mode between loops (e.g. planning a replay)."""
        self.mode = mode
        self.v["mode"][0] = mode
        self.v["wall"][0] = time.monotonic()
        self.snapshot.publish()

    def send(self, *message) -> None:
        self.messages.put(message)

    def _count_overrun(self, t: float, step: float) -> None:
        """Cycles whose step took longer than the controller's deadline [s]; in simulation,
        a run of ``overrun_limit`` of them in a row is told to the page (where a real robot
        would brake)."""
        if step <= self._deadline:
            self._in_a_row = 0
            return
        self._overruns += 1
        self._in_a_row += 1
        if self._notify_overruns and self._in_a_row == self._overrun_limit:
            self.send("event", {"t": t, "kind": EventKind.DEADLINE_OVERRUN.value, "cycle_time": step,
                                "deadline": self._deadline, "consecutive": self._in_a_row,
                                "note": "the simulated robot waits; a real one would brake"})

    # -- the loop's side ------------------------------------------------------------------------
    def on_start(self, loop) -> None:
        self.loop = loop
        supervisor = getattr(loop.controller, "supervisor", None)  # replay's player has none
        self._deadline = supervisor.deadline if supervisor is not None else loop.robot.period
        self._overrun_limit = supervisor.config.overrun_limit if supervisor is not None else SupervisorConfig().overrun_limit
        self._in_a_row = 0
        # a real robot's controller brakes for overruns and says so; the simulated robot waits
        # for every command (RealTimeClock), so its overruns are only counted and told here
        self._notify_overruns = isinstance(loop.clock, RealTimeClock)
        self.mode = MODE_REPLAY if isinstance(loop.controller, TrajectoryPlayer) else MODE_GUIDING
        self.v["period"][0] = loop.robot.period
        hand = getattr(loop.robot, "hand", None)
        self.push = getattr(hand, "wrench", None) if self.pushes else None

    def on_cycle(self, loop, record) -> None:
        v, cmd, truth = self.v, record.command, record.truth
        now = time.monotonic()
        self._cycles += 1
        if record.events:
            for event in record.events:
                if event.kind != EventKind.STATE:
                    self.send("event", event.as_dict())
        step = cmd.cycle_time
        self._count_overrun(record.t, step)
        if now - self._window_start > STEP_TIME_WINDOW:
            self._last_max, self._window_max, self._window_start = self._window_max, 0.0, now
        if step > self._window_max:
            self._window_max = step
        v["wall"][0] = now
        v["t"][0] = record.t
        v["mode"][0] = self.mode
        v["state"][0] = int(cmd.state)
        v["axis"][0] = -1 if cmd.axis is None else cmd.axis
        v["status"][0] = int(cmd.status)
        v["protective_stop"][0] = cmd.protective_stop
        v["at_rest"][0] = cmd.at_rest
        m = record.measurement
        if m is not None:
            v["enabled"][0] = m.enabled
            v["orientation"][0] = m.orientation
        if truth is not None:
            v["q"][:] = truth.q
            v["qd"][:] = truth.qd
            v["tcp_position"][:] = truth.tcp_position
            v["tcp_rotation"][:] = truth.tcp_rotation.ravel()
            twist = truth.tcp_twist
            v["tcp_speed"][0] = math.sqrt(twist[0] ** 2 + twist[1] ** 2 + twist[2] ** 2)
            v["tcp_angular_speed"][0] = math.sqrt(twist[3] ** 2 + twist[4] ** 2 + twist[5] ** 2)
            v["min_distance"][0] = truth.min_distance if math.isfinite(truth.min_distance) else math.inf
        else:  # a real robot: the measurement and the commanded TCP (the page computes the speed)
            if m is not None:
                v["q"][:] = m.q
                v["qd"][:] = m.qd
            v["tcp_position"][:] = cmd.tcp_position
            v["tcp_rotation"][:] = cmd.tcp_rotation.ravel()
            v["tcp_speed"][0] = v["tcp_angular_speed"][0] = math.nan
            v["min_distance"][0] = cmd.min_distance
        v["wrench"][:] = cmd.wrench
        if self.push is not None:
            v["push"][:] = self.push
        v["step_time"][0] = step
        v["step_time_max"][0] = max(self._window_max, self._last_max)
        v["cycles"][0] = self._cycles
        v["late_cycles"][0] = self._late_before + loop.clock.late_cycles + loop.robot.missed_cycles
        v["overruns"][0] = self._overruns
        player = loop.controller if self.mode == MODE_REPLAY else None
        if player is not None:
            v["replay_index"][0] = player.move_index
            v["replay_moves"][0] = len(player.moves)
        self.snapshot.publish()
        if self._stores:
            self._update_stores(record)
        self._serve_commands(loop, record)
        if player is not None and self.quit and player.stop_cause is None:
            player.stop_cause = "pendant_closed"  # brake to rest, then the loop ends

    def on_stop(self, loop, result) -> None:
        self._late_before += result.late_cycles + result.missed_cycles
        for event in result.events:
            self.send("event", event.as_dict())
        for _, request in self._stores:
            self.send("store_failed", request["name"], "the loop ended before the robot came to rest")
        self._stores = []
        self.v["late_cycles"][0] = self._late_before
        self.snapshot.publish()

    def timing(self) -> dict:
        """Totals since the pendant started."""
        return {"cycles": self._cycles, "late_cycles": self._late_before, "deadline_overruns": self._overruns}

    # -- requests -------------------------------------------------------------------------------
    def _serve_commands(self, loop, record) -> None:
        while True:
            try:
                command = self.commands.get_nowait()
            except queue.Empty:
                return
            kind, args = command[0], command[1:]
            if kind == "reset":
                self._reset(loop, record)
            elif kind == "store":
                self._store(record, *args)
            elif kind == "replay":
                if self.mode == MODE_REPLAY:
                    self.send("replay", {"phase": "refused", "message": "a replay is already running"})
                elif record.command.protective_stop:
                    self.send("replay", {"phase": "refused", "message": "the robot is in a protective stop: "
                                         "reset it first"})
                elif not self.pushes:
                    self.send("replay", {"phase": "refused", "message": "replay runs on the simulated robot "
                                         "only; this session drives a real robot"})
                elif not record.command.at_rest or record.measurement is None or record.measurement.enabled:
                    self.send("replay", {"phase": "refused", "message": "replay starts with the robot at rest "
                                         "and nobody guiding it (release Enable and the handle)"})
                else:
                    self.request = command
            elif kind == "stop_replay":
                if self.mode == MODE_REPLAY and loop.controller.stop_cause is None:
                    loop.controller.stop_cause = "stopped_from_pendant"

    def _reset(self, loop, record) -> None:
        controller = loop.controller
        if self.mode == MODE_REPLAY:
            self.send("reset", False, "a replay is running")
        elif not record.command.protective_stop:
            self.send("reset", False, "there is no protective stop to reset")
        elif controller.reset_protective_stop(record.t):
            self.send("reset", True, "protective stop cleared")
        else:
            self.send("reset", False, "the robot is still moving: reset once it is at rest")

    def _store(self, record, request: dict) -> None:
        if self.mode == MODE_REPLAY:
            self.send("store_failed", request.get("name"), "poses are stored while guiding, not during a replay")
            return
        try:
            check_name("name", request["name"])
            store = StoreRequest(at=record.t, name=request["name"], motion=request["motion"],
                                 speed=request["speed"], zone=request["zone"])
            recorder = StoreRecorder([store], self.model, name="pendant")
        except Exception as exc:  # a bad request from the page is reported, never raised
            self.send("store_failed", request.get("name"), str(exc))
            return
        self._stores.append((recorder, request))

    def _update_stores(self, record) -> None:
        cmd = record.command
        keep = []
        for recorder, request in self._stores:
            try:
                events = recorder.update(record.t, cmd.at_rest, cmd.q_ref, cmd.tcp_position, cmd.tcp_rotation)
            except Exception as exc:  # e.g. an invalid speed for the motion: reported to the page
                self.send("store_failed", request["name"], str(exc))
                continue
            for event in events:
                if event.kind == EventKind.STORE_WAITING:
                    self.send("event", event.as_dict())
            if recorder.waypoints:
                self.send("stored", recorder.waypoints[-1].to_dict(), request)
            else:
                keep.append((recorder, request))
        self._stores = keep
