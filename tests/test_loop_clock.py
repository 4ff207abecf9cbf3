"""The loop's clocks: what paces a cycle and what the controller's deadline sees."""

from __future__ import annotations

import time

from leadthrough.events import EventKind
from leadthrough.loop import ControlLoop, RealTimeClock, RobotClock, SimulatedClock
from leadthrough.scenario import scenario_from_dict
from leadthrough.scenario.runner import build_session

SLOW = 0.006  # [s] added to every step: longer than the 4 ms period of 250 Hz


def test_the_deadline_sees_only_injected_time_in_simulation_and_the_wall_time_on_a_robot():
    injected = [0.0]
    for clock in (SimulatedClock(lambda: injected[0]), RealTimeClock(extra=lambda: injected[0])):
        assert clock.compute_time(0.5) == 0.0
        injected[0] = 0.02
        assert clock.compute_time(0.5) == 0.02
        injected[0] = 0.0
    assert RealTimeClock().compute_time(0.5) == 0.0
    assert RobotClock().compute_time(0.5) == 0.5


def test_a_slow_host_makes_the_simulated_robot_late_but_the_controller_still_takes_the_axis():
    scenario = scenario_from_dict({
        "name": "slow-host", "duration": 1.0, "robot": {"model": "panda"},
        "controller": {"friction": "nominal"},
        "operator": [{"from": 0.1, "to": 1.0, "force": [15.0, 0.0, 0.0]}]})
    session = build_session(scenario)
    controller = session.controller
    step = controller.step

    def slow_step(m):
        cmd = step(m)
        time.sleep(SLOW)
        cmd.cycle_time += SLOW  # the wall time the step took
        return cmd

    controller.step = slow_step
    clock = RealTimeClock(extra=lambda: session.robot.injected_compute_time)
    events = []

    class Collect:
        def on_start(self, loop): ...
        def on_cycle(self, loop, record): events.extend(record.events)
        def on_stop(self, loop, result): ...

    result = ControlLoop(session.robot, controller, clock, [Collect()]).run(cycles=150)  # 0.6 s
    assert result.status == "ok" and result.cycles == 150
    assert clock.late_cycles > 0  # the host could not keep the pace
    assert not [e for e in events if e.kind == EventKind.DEADLINE_OVERRUN]
    entered = [e.info["to"] for e in events if e.kind == EventKind.STATE]
    assert "translate_x" in entered, entered
