"""Scenario files (contract version 1, ``../shared/docs/scenarios.md``; ours: docs/scenarios.md).

A scenario is one simulated lead-through session: robot, plant truth, controller settings,
obstacles and a scripted operator. Parsing is strict: unknown keys, wrong types and
out-of-range values raise :class:`ConfigError` naming the dotted key.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..io.files import read_toml
from ..controller.config import ControllerConfig
from ..motion.obstacles import Obstacle
from .controller_keys import CONTROLLER_KEYS, controller_config
from .obstacle_tables import obstacle_from_table
from ..errors import ConfigError, LeadThroughError
from ..sim.faults import FAULT_KINDS, FAULT_SIGNALS, Fault
from ..sim.hand import DEFAULT_RAMP, OperatorSegment
from ..drivers import DRIVERS
from .store_tables import parse_store_entries
from ..io.tables import Table

FRICTION_MODES = ("identified", "nominal", "none")
MAX_DURATION = 3600.0  # [s]
# what an operator's hand can do: ISO/TS 15066 allows 140 N of quasi-static contact on a hand
MAX_PUSH_FORCE = 150.0  # [N] norm of an [[operator]] force (and a goal's max_force)
MAX_PUSH_TORQUE = 30.0  # [N m] norm of an [[operator]] torque
MAX_STIFFNESS = 5000.0  # [N/m] of a goal hand
WORKSPACE = 5.0  # [m] every position (goals, obstacles) within this of the base, per axis
MAX_FAULT_CYCLES = 100000
MAX_CYCLES = 1_000_000  # control cycles of a run (3600 s at 250 Hz is 900 000)
MAX_ENTRIES = {"obstacles": 100, "operator": 10000, "faults": 1000, "store": 1000}
_FAULT_MAGNITUDE = {("spike", "q"): (1.0, "rad"), ("spike", "qd"): (20.0, "rad/s"),
                    ("spike", "tau"): (500.0, "N m"), ("jump", "q"): (1.0, "rad"), ("overrun", None): (1.0, "s")}

_TOP = ("name", "duration", "robot", "plant", "controller", "obstacles", "operator", "faults", "store")
_ROBOT = ("model", "urdf", "tcp", "locked_joints", "q0", "driver", "host", "port", "torque_signals", "torque_scale")
_PLANT = ("rate_hz", "inertia_error", "viscous", "static", "torque_noise", "seed",
          "encoder_noise", "velocity_noise", "servo_bandwidth_hz")
_CONTROLLER = ("friction",) + tuple(CONTROLLER_KEYS)
_SEGMENT = ("from", "to", "force", "torque", "orientation", "goal", "stiffness", "max_force",
            "enable", "enabled", "ramp")
# a real robot is pushed by the world: its entries only say what the operator's hands do
_REAL_SEGMENT = ("from", "to", "orientation", "enable", "enabled")
EGM_DEFAULT_PORT = 6510
_FAULT = ("at", "kind", "signal", "joint", "cycles", "magnitude")
# default signal and size of each kind: [rad], [rad/s], [N m] for spikes, [s] for overruns
_FAULT_DEFAULT_SIGNAL = {"nan": "tau", "spike": "tau", "jump": "q"}
_FAULT_DEFAULT_MAGNITUDE = {("spike", "q"): 0.3, ("spike", "qd"): 5.0, ("spike", "tau"): 50.0,
                            ("jump", "q"): 0.2, ("overrun", None): 0.01}


@dataclass(frozen=True)
class RobotSection:
    model: str | None = "panda"
    urdf: Path | None = None
    tcp: str | None = None
    locked_joints: tuple[str, ...] = ()
    q0: np.ndarray | None = None
    driver: str = "sim"            # "sim" | "franka" | "egm" (docs/scenarios.md, Real robots)
    host: str | None = None        # franka: the robot's address
    port: int | None = None        # egm: the UDP port this side listens on
    torque_signals: tuple[int, ...] | None = None  # egm: one testSignals index per joint
    torque_scale: np.ndarray | None = None         # egm: [N m per unit], one or one per joint

    @property
    def real(self) -> bool:
        """A real robot (its own physics, pushed by the world)."""
        return self.driver != "sim"

    @property
    def label(self) -> str:
        return self.model if self.urdf is None else self.urdf.stem

    def resolved_model(self, base_dir: Path | None) -> str | None:
        """``model`` as given, or a robot file path made relative to the scenario file."""
        if self.model is None or not self.model.endswith(".toml") or base_dir is None:
            return self.model
        path = Path(self.model).expanduser()
        return str(path if path.is_absolute() else base_dir / path)


@dataclass(frozen=True)
class PlantSection:
    """Truth of the simulated robot; ``viscous``/``static`` None = the defaults of
    :func:`leadthrough.sim.truth.default_friction` (scaled with each joint's effort limit)."""

    rate_hz: float = 1000.0
    inertia_error: float = 0.05
    viscous: np.ndarray | None = None
    static: np.ndarray | None = None
    torque_noise: float = 0.05
    seed: int = 1
    encoder_noise: float = 0.0
    velocity_noise: float = 0.0
    servo_bandwidth_hz: float | None = None  # None: the plant's default for its rate


@dataclass(frozen=True)
class Scenario:
    name: str
    duration: float
    robot: RobotSection
    plant: PlantSection
    controller: ControllerConfig
    friction: str
    obstacles: tuple[Obstacle, ...]
    operator: tuple[OperatorSegment, ...]
    faults: tuple[Fault, ...] = ()
    store: tuple = ()
    source: Path | None = None
    raw: dict = field(default_factory=dict, repr=False, compare=False)
    friction_dir: Path | None = None  # controller.friction naming a directory (friction.toml, inertia.toml)


def load_scenario(path: str | Path) -> Scenario:
    path = Path(path)
    data = read_toml(path, "scenario", LeadThroughError)
    return scenario_from_dict(data, base_dir=path.parent, source=path)


def scenario_from_dict(data: dict[str, Any], base_dir: Path | None = None,
                       source: Path | None = None) -> Scenario:
    top = Table(data, "", _TOP)
    name = top.string("name")
    if not name:
        raise ConfigError("name", name, "must be a non-empty string")
    duration = top.number("duration", exclusive_minimum=0.0, maximum=MAX_DURATION, unit="s")
    robot = _robot(top.table("robot", _ROBOT), base_dir)
    if robot.real:
        for key in ("plant", "faults"):
            if top.has(key):
                raise ConfigError(key, top.raw(key), f"is only for the simulated robot (robot.driver = 'sim'); "
                                  f"robot.driver = {robot.driver!r} is a real robot with its own physics")
    plant = _plant(top.table("plant", _PLANT))
    controller_table = top.table("controller", _CONTROLLER)
    friction, friction_dir = _friction(controller_table, robot, base_dir)
    controller = controller_config(controller_table)
    cycles = duration * controller.rate_hz
    if cycles > MAX_CYCLES + 1e-9:
        raise ConfigError("duration", top.raw("duration"), f"is {cycles:.0f} control cycles at controller.rate_hz = "
                          f"{controller.rate_hz:g}; at most {MAX_CYCLES} (a run's log holds every cycle)")
    for table, limit in MAX_ENTRIES.items():
        entries = top.raw(table, [])
        if isinstance(entries, list) and len(entries) > limit:
            raise ConfigError(table, f"[{len(entries)} tables]", f"at most {limit} [[{table}]] tables")
    obstacles = _obstacles(top)
    operator = _operator(top, duration, real=robot.real)
    faults = _faults(top, duration)
    store = parse_store_entries(top.array_of_tables("store"), duration=duration)
    return Scenario(name=name, duration=duration, robot=robot, plant=plant, controller=controller,
                    friction=friction, obstacles=obstacles, operator=operator, faults=faults,
                    store=tuple(store), source=source, raw=data, friction_dir=friction_dir)


def _friction(t: Table, robot: RobotSection, base_dir: Path | None) -> tuple[str, Path | None]:
    """``controller.friction``: a mode, or a directory holding friction.toml (and inertia.toml)
    written by ``leadthrough identify`` (relative to the scenario file)."""
    key = t.key("friction")
    value = t.string("friction", "nominal" if robot.real else "identified")
    if value in FRICTION_MODES:
        if value == "identified" and robot.real:
            raise ConfigError(key, value, "identifies the simulated plant; for a real robot run "
                              "'leadthrough identify --scenario FILE --out DIR' and set controller.friction = DIR")
        return value, None
    path = Path(value).expanduser()
    if not path.is_absolute() and base_dir is not None:
        path = base_dir / path
    if not path.is_dir():
        raise ConfigError(key, value, "must be one of 'identified', 'nominal' or 'none', or a directory holding "
                          f"friction.toml and inertia.toml ({path} is not a directory)")
    if not (path / "friction.toml").is_file():
        raise ConfigError(key, value, f"the directory {path} holds no friction.toml")
    return "directory", path


def _robot(t: Table, base_dir: Path | None) -> RobotSection:
    if t.has("model") and t.has("urdf"):
        raise ConfigError("robot.urdf", t.raw("urdf"), "give either robot.model or robot.urdf, not both")
    urdf = t.string("urdf", None)
    tcp = t.string("tcp", None)
    if urdf is not None:
        if tcp is None:
            raise ConfigError("robot.tcp", None, "is required with robot.urdf")
        path = Path(urdf).expanduser()
        if not path.is_absolute() and base_dir is not None:
            path = base_dir / path
        model = None
    else:
        if tcp is not None:
            raise ConfigError("robot.tcp", tcp, "is only allowed with robot.urdf")
        path = None
        model = t.string("model", "panda")
    locked = t.names("locked_joints", ())
    q0 = t.vector("q0", None, minimum=-100.0, maximum=100.0, unit="rad")
    driver = t.string("driver", "sim", DRIVERS)
    real = driver != "sim"
    if real:
        if model is not None and not model.endswith(".toml"):
            raise ConfigError("robot.model", model, f"a real robot (robot.driver = {driver!r}) needs its own model: "
                              "robot.urdf with robot.tcp, or a robot file (*.toml)")
        if q0 is not None:
            raise ConfigError("robot.q0", q0.tolist(), f"is only for the simulated robot: a real robot "
                              f"(robot.driver = {driver!r}) starts where it stands")
    uses = {"host": ("franka",), "port": ("egm",), "torque_signals": ("egm",), "torque_scale": ("egm",)}
    for key, drivers in uses.items():
        if t.has(key) and driver not in drivers:
            raise ConfigError(t.key(key), t.raw(key), f"is only used with robot.driver = {drivers[0]!r}")
    host = t.string("host", None)
    if driver == "franka" and not host:
        raise ConfigError("robot.host", host, "is required with robot.driver = 'franka' (the robot's address)")
    port = t.integer("port", EGM_DEFAULT_PORT, minimum=0, maximum=65535) if driver == "egm" else None
    signals = scale = None
    if driver == "egm":
        if not t.has("torque_signals"):
            raise ConfigError("robot.torque_signals", None, "is required with robot.driver = 'egm': one testSignals "
                              "index per joint (EGM's feedback carries no torques)")
        raw_signals = t.raw("torque_signals")
        if (not isinstance(raw_signals, list) or not raw_signals
                or not all(isinstance(i, int) and not isinstance(i, bool) and i >= 0 for i in raw_signals)):
            raise ConfigError("robot.torque_signals", raw_signals, "must be a list of testSignals indices (integers >= 0)")
        signals = tuple(raw_signals)
        scale = (t.vector("torque_scale", np.ones(1), minimum=-1e4, maximum=1e4, allow_scalar=True)
                 if t.has("torque_scale") else np.ones(1))
        if np.any(scale == 0.0):
            raise ConfigError("robot.torque_scale", t.raw("torque_scale"), "must be non-zero [N m per unit]")
    return RobotSection(model=model, urdf=path, tcp=tcp, locked_joints=locked, q0=q0, driver=driver, host=host,
                        port=port, torque_signals=signals, torque_scale=scale)


def _plant(t: Table) -> PlantSection:
    return PlantSection(
        rate_hz=t.number("rate_hz", 1000.0, minimum=100.0, maximum=20000.0, unit="Hz"),
        inertia_error=t.number("inertia_error", 0.05, minimum=0.0, maximum=0.5),
        viscous=t.vector("viscous", None, minimum=0.0, maximum=100.0, unit="N m s/rad", allow_scalar=True),
        static=t.vector("static", None, minimum=0.0, maximum=100.0, unit="N m", allow_scalar=True),
        torque_noise=t.number("torque_noise", 0.05, minimum=0.0, maximum=10.0, unit="N m"),
        seed=t.integer("seed", 1, minimum=0),
        encoder_noise=t.number("encoder_noise", 0.0, minimum=0.0, maximum=0.01, unit="rad"),
        velocity_noise=t.number("velocity_noise", 0.0, minimum=0.0, maximum=1.0, unit="rad/s"),
        servo_bandwidth_hz=t.number("servo_bandwidth_hz", None, minimum=1.0, maximum=1000.0, unit="Hz"),
    )


def _obstacles(top: Table) -> tuple[Obstacle, ...]:
    return tuple(obstacle_from_table(item, field=path) for path, item in top.array_of_tables("obstacles"))


def _operator(top: Table, duration: float, real: bool = False) -> tuple[OperatorSegment, ...]:
    """``[[operator]]``: on a real robot only what the operator's hands do (from, to,
    orientation, enabled); the push comes from the world."""
    segments: list[OperatorSegment] = []
    previous_end = -math.inf
    for path, item in top.array_of_tables("operator"):
        if real and isinstance(item, dict):
            extra = sorted(set(item) - set(_REAL_SEGMENT))
            if extra:
                raise ConfigError(f"{path}.{extra[0]}", item[extra[0]],
                                  f"a real robot is pushed by the world: its [[operator]] entries may only carry "
                                  f"{', '.join(k for k in _REAL_SEGMENT if k != 'enable')}")
        t = Table(item, path, _SEGMENT)
        start = t.number("from", minimum=0.0, maximum=MAX_DURATION, unit="s")
        end = t.number("to", maximum=2 * MAX_DURATION, unit="s")
        if end <= start:
            raise ConfigError(t.key("to"), end, f"must be > from ({start:g} s)")
        if start < previous_end:
            raise ConfigError(t.key("from"), start, f"must be >= the previous segment's to ({previous_end:g} s): "
                              "segments are consecutive")
        if start >= duration:
            raise ConfigError(t.key("from"), start, f"must be < duration ({duration:g} s)")
        previous_end = end
        if t.has("enable") and t.has("enabled"):
            raise ConfigError(t.key("enabled"), t.raw("enabled"), "give either enable or enabled (the same key)")
        enable = t.boolean("enabled" if t.has("enabled") else "enable", True)
        has_goal = t.has("goal")
        has_push = t.has("force") or t.has("torque")
        if has_goal and has_push:
            raise ConfigError(t.key("goal"), t.raw("goal"), "a segment is a push (force/torque) or a goal, not both")
        for key in ("stiffness", "max_force"):
            if t.has(key) and not has_goal:
                raise ConfigError(t.key(key), t.raw(key), "is only allowed with goal")
        if not enable and (has_goal or has_push):
            raise ConfigError(t.key("enable"), False, "a released enabling device cannot push")
        kind = "goal" if has_goal else ("push" if enable else "release")
        segments.append(OperatorSegment(
            start=start, end=end, kind=kind,
            force=t.vector("force", np.zeros(3), 3, max_norm=MAX_PUSH_FORCE, unit="N (an operator's push)"),
            torque=t.vector("torque", np.zeros(3), 3, max_norm=MAX_PUSH_TORQUE, unit="N m (an operator's push)"),
            orientation=t.boolean("orientation", False),
            goal=t.vector("goal", None, 3, minimum=-WORKSPACE, maximum=WORKSPACE, unit="m") if has_goal else None,
            stiffness=t.number("stiffness", 200.0, exclusive_minimum=0.0, maximum=MAX_STIFFNESS, unit="N/m"),
            max_force=t.number("max_force", 25.0, exclusive_minimum=0.0, maximum=MAX_PUSH_FORCE, unit="N"),
            enable=enable, ramp=t.number("ramp", DEFAULT_RAMP, minimum=0.0, maximum=60.0, unit="s"),
        ))
        if segments[-1].kind == "goal" and segments[-1].orientation:
            raise ConfigError(t.key("orientation"), True, "a goal segment pulls the TCP: it must be a translation")
    return tuple(segments)


def _faults(top: Table, duration: float) -> tuple[Fault, ...]:
    faults = []
    for path, item in top.array_of_tables("faults"):
        t = Table(item, path, _FAULT)
        at = t.number("at", minimum=0.0, unit="s")
        if at >= duration:
            raise ConfigError(t.key("at"), at, f"must be < duration ({duration:g} s)")
        kind = t.string("kind", choices=FAULT_KINDS)
        needs_signal = kind in ("nan", "spike", "jump")
        if t.has("signal") and not needs_signal:
            raise ConfigError(t.key("signal"), t.raw("signal"), f"is not used by kind {kind!r}")
        signal = t.string("signal", _FAULT_DEFAULT_SIGNAL.get(kind), FAULT_SIGNALS) if needs_signal else None
        if kind == "jump" and signal != "q":
            raise ConfigError(t.key("signal"), signal, "a jump is a step in 'q'")
        if t.has("joint") and not needs_signal:
            raise ConfigError(t.key("joint"), t.raw("joint"), f"is not used by kind {kind!r}")
        joint = t.integer("joint", 1, minimum=1, maximum=64)
        cycles = t.integer("cycles", 1, minimum=1, maximum=MAX_FAULT_CYCLES)
        default = _FAULT_DEFAULT_MAGNITUDE.get((kind, signal), _FAULT_DEFAULT_MAGNITUDE.get((kind, None), 0.0))
        if t.has("magnitude") and kind not in ("spike", "jump", "overrun"):
            raise ConfigError(t.key("magnitude"), t.raw("magnitude"), f"is not used by kind {kind!r}")
        limit, unit = _FAULT_MAGNITUDE.get((kind, signal), _FAULT_MAGNITUDE.get((kind, None), (0.0, "")))
        if kind == "overrun":
            magnitude = t.number("magnitude", default, exclusive_minimum=0.0, maximum=limit, unit=unit)
        else:
            magnitude = t.number("magnitude", default, minimum=-limit, maximum=limit, unit=unit)
        faults.append(Fault(at=at, kind=kind, signal=signal, joint=joint, cycles=cycles, magnitude=magnitude))
    return tuple(faults)
