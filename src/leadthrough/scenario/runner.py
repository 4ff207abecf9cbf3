"""Run a scenario: the simulated robot, the scripted operator and the controller, in time.

The plant steps at its own rate; every ``plant.rate_hz / controller.rate_hz`` steps the
controller gets a measurement and returns references, which the servo follows as the
quadratic hold of eqs. (28), (29) until the next cycle. Ground truth is logged once per
control cycle; contacts are counted over every plant step.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..controller import BLOCKS, CycleStatus, LeadThroughController, Measurement
from ..errors import ConfigError
from ..guidance.state_machine import State
from ..motion.obstacles import obstacles_from_list
from ..robot.model import RobotModel
from ..sim.distance_schedule import DistanceSchedule
from ..sim.plant import Plant, PlantConfig
from .metrics import compute_metrics
from .faults import FaultInjector
from .operator import ScriptedOperator
from .runlog import RunLog
from .schema import Scenario

LINK_SPEED_BOUND = 2.0  # [m/s] no point of the arm moves faster in lead-through (for the schedule)


@dataclass
class RunResult:
    metrics: dict
    log: RunLog
    events: list[dict]
    model: RobotModel
    scenario: Scenario
    wall_time: float
    files: list[Path] = field(default_factory=list)
    program: object = None  # the taught Program when [[store]] stored waypoints


def build_model(scenario: Scenario) -> RobotModel:
    r = scenario.robot
    if r.urdf is not None:
        return RobotModel.from_urdf(r.urdf, tcp=r.tcp, locked_joints=r.locked_joints)
    if r.locked_joints:
        raise ConfigError("robot.locked_joints", list(r.locked_joints),
                          "is only allowed with robot.urdf (bundled robots lock their own joints)")
    return RobotModel.load(r.resolved_model(scenario.source.parent if scenario.source else None))


def plant_config(scenario: Scenario, model: RobotModel) -> PlantConfig:
    from ..estimation.procedure import default_truth

    p = scenario.plant
    viscous, static = default_truth(model)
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
    outside = np.flatnonzero((q0 < model.q_min) | (q0 > model.q_max))
    if outside.size:
        j = outside[0]
        raise ConfigError("robot.q0", q0.tolist(), f"joint {model.joint_names[j]} = {q0[j]:g} rad is outside "
                          f"[{model.q_min[j]:g}, {model.q_max[j]:g}]")
    return q0


def run_scenario(scenario: Scenario, *, progress: bool = False, friction=None, observer_model=None,
                 recorder=None, model: RobotModel | None = None, cache: Path | None = None,
                 parameters_from: Path | None = None) -> RunResult:
    """Simulate ``scenario``. ``controller.friction = "identified"`` identifies the plant
    first (cached, see :mod:`leadthrough.scenario.identified`); ``friction`` and
    ``observer_model`` override what the scenario would use (``parameters_from``: where they
    came from, for metrics.json)."""
    wall_start = time.perf_counter()
    model = model or build_model(scenario)
    obstacles = obstacles_from_list(scenario.obstacles) if scenario.obstacles else ()
    pcfg = plant_config(scenario, model)
    plant = Plant(model, pcfg, obstacles)
    q0 = initial_pose(scenario, model)
    plant.reset(q0)
    cfg = scenario.controller
    ratio = pcfg.rate_hz / cfg.rate_hz
    substeps = int(round(ratio))
    if abs(ratio - substeps) > 1e-9 or substeps < 1:
        raise ConfigError("controller.rate_hz", cfg.rate_hz,
                          f"must divide plant.rate_hz ({pcfg.rate_hz:g} Hz) into a whole number of steps")
    identified_from = parameters_from
    if friction is None:
        if scenario.friction == "identified":
            from .identified import identified_parameters

            friction, identified_model, identified_from = identified_parameters(
                model, pcfg, progress=progress, cache=cache)
            observer_model = observer_model or identified_model
        else:
            friction = scenario.friction
    controller = LeadThroughController(model, cfg, friction=friction, obstacles=obstacles,
                                       observer_model=observer_model, recorder=recorder)
    controller.reset(q0)
    controller.wall_clock_deadline = False  # the host's clock is not the robot's: faults inject overruns
    operator = ScriptedOperator(scenario.operator)
    injector = FaultInjector(scenario.faults, model.n, cfg.dt)
    recorder_events: list[dict] = []
    store = None
    if scenario.store:
        from ..teach.store import StoreRecorder

        store = StoreRecorder(scenario.store, model, name=scenario.name,
                              source=str(scenario.source) if scenario.source else None)

    cycles = int(math.floor(scenario.duration * cfg.rate_hz + 1e-9))
    log = RunLog(cycles, model.n, model.joint_names, BLOCKS)
    distances = DistanceSchedule(plant, LINK_SPEED_BOUND)
    meas = Measurement.zeros(model.n)
    dt = cfg.dt
    q_hold = np.array(q0, dtype=float)  # where the servo holds when a sample is dropped
    q_start = np.zeros(model.n)
    qd_start = np.zeros(model.n)
    status = "ok"
    bar = _progress_bar(cycles, scenario.name, progress)
    sample = plant._sample
    tcp = np.zeros(3)
    for k in range(cycles):
        t = plant.time
        tcp[:], rotation = plant.tcp_pose()
        wrench = operator.at(t, tcp)
        meas.t = t
        meas.q[:] = sample.q
        meas.qd[:] = sample.qd
        meas.tau[:] = sample.tau
        meas.enabled = operator.enable
        meas.orientation = operator.orientation
        if injector.apply(k, t, meas, controller) == "drop":
            # no command this cycle: the servo holds the last commanded position
            cmd = controller.command
            plant.set_reference(q_hold, np.zeros(model.n))
        else:
            cmd = controller.step(meas)
            # the step's start, from the command by eqs. (28), (29) (it is not the previous
            # command after the controller restarted its references from the measurement)
            np.multiply(cmd.u, dt, out=qd_start)
            np.subtract(cmd.qd_ref, qd_start, out=qd_start)
            np.multiply(cmd.u, 0.5 * dt * dt, out=q_start)
            q_start += dt * qd_start
            np.subtract(cmd.q_ref, q_start, out=q_start)
            plant.set_reference(q_start, qd_start, cmd.u)
            q_hold[:] = cmd.q_ref
        _log_cycle(log, k, t, sample, plant, tcp, rotation, cmd, operator, wrench, distances)
        if store is not None:
            recorder_events += store.update(t, controller._at_rest(), cmd.q_ref, controller.kin.position,
                                            controller.kin.rotation)
        contacts = 0
        for sub in range(substeps):
            # the push is evaluated at every plant step while it ramps (a hand's pull follows
            # the TCP position of this control cycle); between ramps it is constant
            if sub == 0 or operator.ramping:
                wrench_now = operator.at(plant.time, tcp)
                plant.set_wrench(wrench_now[:3], wrench_now[3:])
            contacts += plant.step().contacts > 0
        log.contacts[k] = contacts
        log.count = k + 1
        if bar is not None and k % 50 == 0:
            bar.update(min(50, cycles - k))
    if bar is not None:
        bar.close()
    if store is not None:
        recorder_events += store.finish(plant.time)
    events = sorted(controller.pop_events() + injector.events + recorder_events, key=lambda e: e["t"])
    metrics = compute_metrics(
        scenario, log, robot_label=model.name, q_min=model.q_min, q_max=model.q_max,
        qd_max=model.qd_max, qp_failure_codes={int(CycleStatus.RELAXED), int(CycleStatus.BRAKING)},
        status=status, events=events,
        extra={"friction": scenario.friction,
               "identified_parameters": None if identified_from is None else str(identified_from),
               "protective_stops": sum(1 for e in events if e.get("outcome") == "protective_stop"),
               "faults_injected": len(injector.events),
               "waypoints_stored": len(store.waypoints) if store is not None else 0})
    return RunResult(metrics=metrics, log=log, events=events, model=model, scenario=scenario,
                     wall_time=time.perf_counter() - wall_start,
                     program=store.program() if store is not None else None)


def _log_cycle(log: RunLog, k, t, sample, plant: Plant, tcp, rotation, cmd, operator, wrench, distances):
    log.t[k] = t
    log.q[k] = sample.q
    log.qd[k] = sample.qd
    log.tau[k] = sample.tau
    log.q_true[k] = sample.q_true
    log.qd_true[k] = sample.qd_true
    log.q_ref[k] = cmd.q_ref
    log.qd_ref[k] = cmd.qd_ref
    log.wrench_estimate[k] = cmd.wrench
    log.wrench_applied[k] = wrench
    log.tcp_position[k] = tcp
    log.tcp_rotation[k] = rotation
    log.tcp_twist[k] = plant.tcp_twist()
    log.min_distance[k] = distances.measure(t)
    log.state[k] = int(cmd.state)
    log.majority[k] = -1 if cmd.majority is None else cmd.majority
    log.axis[k] = -1 if cmd.axis is None else cmd.axis
    log.qp_status[k] = int(cmd.status)
    log.safety[k] = int(cmd.safety)
    log.enable[k] = operator.enable
    log.orientation[k] = operator.orientation
    log.segment[k] = operator.segment
    log.cycle_time[k] = cmd.cycle_time
    log.block_time[k] = cmd.timing


def _progress_bar(total: int, name: str, enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=name, unit="cycle", leave=False, mininterval=0.25)


STATE_NAMES = {int(s): s.name.lower() for s in State}
STATUS_NAMES = {int(s): s.name.lower() for s in CycleStatus}
