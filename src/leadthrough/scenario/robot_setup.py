"""The scenario's robot through its driver (``[robot] driver``), and what drives it.

* ``sim`` — the simulated robot (:class:`~leadthrough.sim.sim_robot.SimRobot`: MuJoCo plant,
  servo, the scripted operator's hand and faults);
* ``franka`` — :class:`~leadthrough.drivers.franka.FrankaRobot` at ``robot.host``;
* ``egm`` — :class:`~leadthrough.drivers.egm.EgmRobot` listening on ``robot.port``.

On a real robot the operator's enabling device and orientation flag come from a *hand*: the
scenario's ``[[operator]]`` entries by default (their times count from the first control
cycle), or whatever the caller hands in (a pendant): an object with ``enable``,
``orientation``, ``reset()`` and optionally ``at(t, tcp)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..controller import LeadThroughController
from ..estimation.inertia import apply_inertial_parameters
from ..io.friction_file import load_friction
from ..io.inertia_file import load_inertia
from ..loop import Clock, ControlLoop, RealTimeClock, RobotClock, RobotInterface, SimulatedClock
from ..robot.model import RobotModel
from ..sim.hand import ScriptedOperator
from ..sim.sim_robot import SimRobot
from .schema import Scenario


def friction_from_directory(directory: Path, model: RobotModel):
    """(friction, observer model, directory) from ``leadthrough identify``'s outputs: friction.toml,
    and inertia.toml when present (the observer's model gets the identified inertias)."""
    friction = load_friction(directory / "friction.toml", n=model.n)
    inertia_path = directory / "inertia.toml"
    observer_model = model
    if inertia_path.is_file():
        observer_model = apply_inertial_parameters(model, load_inertia(inertia_path, model))
    return friction, observer_model, directory


def build_robot(scenario: Scenario, model: RobotModel, *, hand=None, rate_hz: float | None = None,
                guard_tcp_speed: bool = True) -> RobotInterface:
    """The robot interface of ``scenario.robot.driver`` for ``model`` at the controller's rate
    (``rate_hz`` overrides it). ``hand``: the operator (default: the scenario's entries).
    ``guard_tcp_speed``: a real driver keeps the controller's TCP speed limits in what it sends
    (off for identification, whose excitation has joint-space limits of its own)."""
    from .runner import initial_pose, plant_config

    r = scenario.robot
    rate = scenario.controller.rate_hz if rate_hz is None else rate_hz
    hand = hand if hand is not None else ScriptedOperator(scenario.operator)
    motion = scenario.controller.motion
    speed_limit = (motion.v_max, motion.w_max) if guard_tcp_speed else None
    if r.driver == "sim":
        return SimRobot(model, plant_config(scenario, model), rate_hz=rate, obstacles=scenario.obstacles,
                        hand=hand, faults=scenario.faults, q0=initial_pose(scenario, model))
    if r.driver == "franka":
        from ..drivers.franka import FrankaRobot

        return FrankaRobot(model, r.host, control_rate_hz=rate, hand=hand, speed_limit=speed_limit)
    from ..drivers.egm import EgmRobot

    scale = r.torque_scale if r.torque_scale is not None else np.ones(1)
    return EgmRobot(model, port=r.port, torque_signals=r.torque_signals,
                    torque_scale=scale[0] if scale.size == 1 else scale, control_rate_hz=rate, hand=hand,
                    speed_limit=speed_limit)


def native_rate(scenario: Scenario) -> float:
    """[Hz] the rate the scenario's robot streams at (a real robot's own; the controller's
    rate for the simulated one)."""
    driver = scenario.robot.driver
    if driver == "franka":
        from ..drivers.franka import PERIOD
    elif driver == "egm":
        from ..drivers.egm import PERIOD
    else:
        return scenario.controller.rate_hz
    return 1.0 / PERIOD


def clock_for(robot: RobotInterface, *, real_time: bool = False) -> Clock:
    """A real robot paces the loop (RobotClock); the simulated one runs as fast as it goes, or
    in step with the wall clock (``real_time``)."""
    if not isinstance(robot, SimRobot):
        return RobotClock()
    if real_time:
        return RealTimeClock(extra=lambda: robot.injected_compute_time)
    return SimulatedClock(lambda: robot.injected_compute_time)


@dataclass
class RobotSession:
    """The scenario's model, robot (through its driver) and lead-through controller."""

    scenario: Scenario
    model: RobotModel
    robot: RobotInterface
    controller: LeadThroughController
    parameters_from: Path | None = None

    def loop(self, observers=(), *, real_time: bool = True) -> ControlLoop:
        return ControlLoop(self.robot, self.controller, clock_for(self.robot, real_time=real_time), observers)


def robot_session(scenario: Scenario, *, model: RobotModel | None = None, hand=None, progress: bool = False,
                  cache: Path | None = None) -> RobotSession:
    """Model, robot and controller of ``scenario`` for ``leadthrough drive``. The observer's
    friction: the scenario's mode, or the identified directory (friction + inertia)."""
    from .runner import build_model

    model = model or build_model(scenario)
    robot = build_robot(scenario, model, hand=hand)
    observer_model = None
    parameters_from = None
    if scenario.friction_dir is not None:
        friction, observer_model, parameters_from = friction_from_directory(scenario.friction_dir, model)
    elif scenario.friction == "identified":  # the simulated robot only (schema)
        from .identified import identified_parameters
        from .runner import plant_config

        friction, observer_model, parameters_from = identified_parameters(
            model, plant_config(scenario, model), progress=progress, cache=cache)
    else:
        friction = scenario.friction
    controller = LeadThroughController(model, scenario.controller, friction=friction, obstacles=scenario.obstacles,
                                       observer_model=observer_model)
    return RobotSession(scenario, model, robot, controller, parameters_from)
