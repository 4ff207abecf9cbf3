"""Run a scenario: the simulated robot, the scripted operator and the controller, in one loop.

:func:`build_session` assembles what a scenario describes (the model, the simulated robot
with its operator and faults, the controller), :func:`run_scenario` drives it through the
:class:`~leadthrough.loop.ControlLoop` with the observers that make a run's outputs: the
run log, the events, the store recorder, a progress bar. The metrics follow from the log.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..controller import BLOCKS, LeadThroughController
from ..errors import ConfigError
from ..events import Event
from ..guidance.state_machine import State
from ..loop import ControlLoop, EventLog, LoopObserver, LoopResult, SimulatedClock
from ..motion.stage import MotionStatus
from ..robot.model import RobotModel
from ..sim.hand import ScriptedOperator
from ..sim.plant import PlantConfig
from ..sim.sim_robot import SimRobot
from ..sim.truth import default_friction
from ..teach.store import StoreObserver, StoreRecorder
from .metrics import compute_metrics
from .runlog import RunLog, RunLogger
from .schema import Scenario
from .start_pose import check_start_pose
from ..io.robot_files import load_robot, robot_from_urdf


@dataclass
class RunResult:
    metrics: dict
    log: RunLog
    events: list[Event]
    model: RobotModel
    scenario: Scenario
    wall_time: float
    loop: LoopResult | None = None
    files: list[Path] = field(default_factory=list)
    program: object = None  # the taught Program when [[store]] stored waypoints
    notes: list[str] = field(default_factory=list)  # about the start (one line each)


def build_model(scenario: Scenario) -> RobotModel:
    r = scenario.robot
    if r.urdf is not None:
        return robot_from_urdf(r.urdf, tcp=r.tcp, locked_joints=r.locked_joints)
    if r.locked_joints:
        raise ConfigError("robot.locked_joints", list(r.locked_joints),
                          "is only allowed with robot.urdf (bundled robots lock their own joints)")
    return load_robot(r.resolved_model(scenario.source.parent if scenario.source else None))


def plant_config(scenario: Scenario, model: RobotModel) -> PlantConfig:
    p = scenario.plant
    viscous, static = default_friction(model)
    viscous = _per_joint("plant.viscous", p.viscous, model.n, viscous)
    static = _per_joint("plant.static", p.static, model.n, static)
    return PlantConfig(rate_hz=p.rate_hz, inertia_error=p.inertia_error, viscous=viscous, static=static,
                       torque_noise=p.torque_noise, encoder_noise=p.encoder_noise,
                       velocity_noise=p.velocity_noise, servo_bandwidth_hz=p.servo_bandwidth_hz,
                       seed=p.seed)


def _per_joint(field_name: str, value, n: int, default):
    if value is None:
        return default
    if value.size == 1:
        return np.full(n, value[0])
    if value.size != n:
        raise ConfigError(field_name, value.tolist(), f"must have {n} entries (one per joint) or one")
    return value


def initial_pose(scenario: Scenario, model: RobotModel) -> np.ndarray:
    q0 = scenario.robot.q0
    if q0 is None:
        return np.array(model.home)
    if q0.size != model.n:
        raise ConfigError("robot.q0", q0.tolist(), f"must have {model.n} entries (one per joint)")
    model.check_within_limits("robot.q0", q0)
    return q0


@dataclass
class Session:
    """What a scenario runs: the model, the simulated robot, the controller, and where the
    observer's parameters came from (``parameters_from``, for metrics.json)."""

    scenario: Scenario
    model: RobotModel
    robot: SimRobot
    controller: LeadThroughController
    parameters_from: Path | None = None
    notes: list[str] = field(default_factory=list)  # about the start (one line each)

    def loop(self, observers=()) -> ControlLoop:
        """The control loop of this session (simulated clock: as fast as it goes, the
        scenario's injected overruns as the compute time)."""
        robot = self.robot
        return ControlLoop(robot, self.controller, SimulatedClock(lambda: robot.injected_compute_time),
                           observers)


@dataclass
class RunWatchers:
    """What watches a run's loop (``run`` and ``drive`` alike): its log of ``cycles`` cycles,
    the ``[[store]]`` recorder (None without one), the event log, and ``watchers``, all of
    them in the order the loop hands them each cycle (the user's ``observers`` last)."""

    cycles: int
    log: RunLog
    store: StoreObserver | None
    event_log: EventLog
    watchers: list[LoopObserver]

    @classmethod
    def of(cls, scenario: Scenario, model: RobotModel, *, progress: bool = False, observers=()) -> "RunWatchers":
        cycles = int(math.floor(scenario.duration * scenario.controller.rate_hz + 1e-9))
        log = RunLog(cycles, model.n, model.joint_names, BLOCKS)
        store = None
        if scenario.store:
            store = StoreObserver(StoreRecorder(scenario.store, model, name=scenario.name,
                                                source=str(scenario.source) if scenario.source else None))
        event_log = EventLog(*(s for s in (store,) if s is not None))
        watchers: list[LoopObserver] = [RunLogger(log, model)]
        if store is not None:
            watchers.append(store)
        watchers.append(event_log)
        if progress:
            watchers.append(ProgressBar(cycles, scenario.name))
        watchers += list(observers)
        return cls(cycles, log, store, event_log, watchers)


def build_session(scenario: Scenario, *, model: RobotModel | None = None, friction=None, observer_model=None,
                  recorder=None, tracer=None, cache: Path | None = None, progress: bool = False,
                  parameters_from: Path | None = None) -> Session:
    """The scenario's model, simulated robot and controller. ``controller.friction =
    "identified"`` identifies the plant first (cached, see :mod:`leadthrough.scenario.identified`);
    ``friction`` and ``observer_model`` override what the scenario would use."""
    if scenario.robot.real:
        raise ConfigError("robot.driver", scenario.robot.driver, "is a real robot; 'leadthrough run' simulates "
                          "(use 'leadthrough drive', or robot.driver = 'sim')")
    model = model or build_model(scenario)
    pcfg = plant_config(scenario, model)
    q0 = initial_pose(scenario, model)
    cfg = scenario.controller
    robot = SimRobot(model, pcfg, rate_hz=cfg.rate_hz, obstacles=scenario.obstacles,
                     hand=ScriptedOperator(scenario.operator), faults=scenario.faults, q0=q0)
    notes = check_start_pose(model, q0, scenario.obstacles, cfg.safety.clearance, robot,
                             geometry=cfg.safety.geometry)
    identified_from = parameters_from
    if friction is None:
        if scenario.friction_dir is not None:  # identified earlier (leadthrough identify --scenario)
            from .robot_setup import friction_from_directory

            friction, identified_model, identified_from = friction_from_directory(scenario.friction_dir, model)
            observer_model = observer_model or identified_model
        elif scenario.friction == "identified":
            from .identified import identified_parameters

            friction, identified_model, identified_from = identified_parameters(
                model, pcfg, progress=progress, cache=cache)
            observer_model = observer_model or identified_model
        else:
            friction = scenario.friction
    controller = LeadThroughController(model, cfg, friction=friction, obstacles=scenario.obstacles,
                                       observer_model=observer_model, recorder=recorder, tracer=tracer)
    return Session(scenario, model, robot, controller, identified_from, notes)


def run_scenario(scenario: Scenario, *, progress: bool = False, friction=None, observer_model=None,
                 recorder=None, tracer=None, model: RobotModel | None = None, cache: Path | None = None,
                 parameters_from: Path | None = None, observers=()) -> RunResult:
    """Simulate ``scenario`` (see :func:`build_session` for the overrides); ``observers``
    watch the loop too."""
    session = build_session(scenario, model=model, friction=friction, observer_model=observer_model,
                            recorder=recorder, tracer=tracer, cache=cache, progress=progress,
                            parameters_from=parameters_from)
    model = session.model
    w = RunWatchers.of(scenario, model, progress=progress, observers=observers)
    cycles, log, store, event_log = w.cycles, w.log, w.store, w.event_log
    loop_result = session.loop(w.watchers).run(cycles)
    events = event_log.events
    status = "ok" if loop_result.status == "ok" else loop_result.status
    metrics = compute_metrics(
        scenario, log, robot_label=model.name, q_min=model.q_min, q_max=model.q_max,
        qd_max=model.qd_max, qp_failure_codes={int(MotionStatus.RELAXED), int(MotionStatus.BRAKING)},
        status=status, events=[e.as_dict() for e in events],
        extra={"friction": scenario.friction,
               "identified_parameters": None if session.parameters_from is None else str(session.parameters_from),
               "protective_stops": sum(1 for e in events if e.get("outcome") == "protective_stop"),
               "faults_injected": sum(1 for e in events if e.kind == "fault_injected"),
               "model_min_obstacle_distance": _finite_min(log.model_distance[:log.count])
               if scenario.obstacles else None,
               "waypoints_stored": len(store.recorder.waypoints) if store is not None else 0,
               "error": loop_result.error, "notes": list(session.notes)})
    return RunResult(metrics=metrics, log=log, events=events, model=model, scenario=scenario,
                     wall_time=loop_result.wall_time, loop=loop_result,
                     program=store.recorder.program() if store is not None else None, notes=list(session.notes))


def _finite_min(values: np.ndarray) -> float | None:
    finite = values[np.isfinite(values)]
    return float(finite.min()) if finite.size else None


class ProgressBar(LoopObserver):
    """A tqdm bar over the cycles of a run."""

    def __init__(self, cycles: int, name: str):
        from tqdm import tqdm

        self.bar = tqdm(total=cycles, desc=name, unit="cycle", leave=False, mininterval=0.25)

    def on_cycle(self, loop, record) -> None:
        if record.k % 50 == 0:
            self.bar.update(min(50, self.bar.total - record.k))

    def on_stop(self, loop, result) -> None:
        self.bar.close()


STATE_NAMES = {int(s): s.name.lower() for s in State}
STATUS_NAMES = {int(MotionStatus.OPTIMAL): "ok", int(MotionStatus.RELAXED): "relaxed",
                int(MotionStatus.BRAKING): "braking"}
