"""Robot files: what a robot is made of, before any library builds it.

A robot file is TOML (see ``docs/robots.md``)::

    name = "my_arm"
    urdf = "urdf/my_arm.urdf"        # relative to the robot file, absolute, or package://
    tcp = "tool0"                    # a link of the URDF
    locked_joints = ["gripper_joint"]
    home = [...]                     # [rad] a default start pose
    armature = [...]                 # [kg m^2] reflected motor inertia per joint
    acceleration_limits = [...]      # [rad/s^2]
    velocity_limits = [...]          # optional override of the URDF [rad/s]
    effort_limits = [...]            # optional override of the URDF [N m]
    [friction]                       # optional a-priori friction (see FrictionParameters)
    viscous = [...]
    static = [...]
    [[capsules]]                     # optional; otherwise fitted to the collision geometry
    link = "link1"
    a = [0, 0, 0]                    # [m] in the link frame
    b = [0, 0, 0.3]
    radius = 0.06
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from .. import _checks
from .._files import read_toml
from ..errors import ConfigError, RobotModelError, choices_text
from .capsules import Capsule
from .friction import FrictionParameters
from .sources import PACKAGE_PREFIX, example_robot_data_share

DEFAULT_ACCELERATION_LIMIT = 10.0  # [rad/s^2] used when a robot file gives none

_CAPSULE_KEYS = ("link", "a", "b", "radius")
_KEYS = {"name", "urdf", "tcp", "locked_joints", "home", "armature", "acceleration_limits",
         "velocity_limits", "effort_limits", "friction", "capsules", "package_dirs"}


@dataclass(frozen=True)
class RobotSpec:
    """Everything needed to build a :class:`RobotModel` and its simulated twin.

    Arrays given here are per unlocked joint, in URDF order. ``None`` means "from the URDF"
    (limits), "zero" (armature, friction) or "fitted" (capsules).
    """

    name: str
    urdf: Path
    tcp: str
    locked_joints: tuple[str, ...] = ()
    home: np.ndarray | None = None
    armature: np.ndarray | float | None = None
    acceleration_limits: np.ndarray | float | None = None
    velocity_limits: np.ndarray | None = None
    effort_limits: np.ndarray | None = None
    friction: FrictionParameters | None = None
    capsules: tuple[Capsule, ...] | None = None
    package_dirs: tuple[Path, ...] = ()

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError("robot.name", self.name, "must be a non-empty string")
        if not isinstance(self.tcp, str) or not self.tcp:
            raise ConfigError("robot.tcp", self.tcp, "must be the name of a link of the URDF")
        object.__setattr__(self, "urdf", Path(self.urdf))
        object.__setattr__(self, "locked_joints", _checks.names("robot.locked_joints", self.locked_joints))
        object.__setattr__(self, "package_dirs", tuple(Path(p) for p in self.package_dirs))


def bundled_robot_names() -> list[str]:
    return sorted(p.stem for p in resources.files("leadthrough.robots").iterdir()
                  if p.name.endswith(".toml"))


def bundled_robot(name: str) -> RobotSpec:
    """The spec of a robot shipped with the package (``"panda"``, ``"ur5"``)."""
    names = bundled_robot_names()
    if name not in names:
        raise RobotModelError(f"unknown robot {name!r}; bundled robots are {choices_text(names)} "
                              "(or give a URDF path and a TCP frame)")
    path = resources.files("leadthrough.robots") / f"{name}.toml"
    return robot_spec_from_dict(tomllib.loads(path.read_text()), base_dir=None, source=f"{name}.toml")


def load_robot_file(path: str | Path) -> RobotSpec:
    path = Path(path)
    data = read_toml(path, "robot", RobotModelError)
    return robot_spec_from_dict(data, base_dir=path.parent, source=path.name)


def resolve_urdf(urdf: str, base_dir: Path | None) -> Path:
    if urdf.startswith(PACKAGE_PREFIX):
        rest = urdf[len(PACKAGE_PREFIX):]
        if rest.startswith("example-robot-data/"):
            return example_robot_data_share() / rest
        raise RobotModelError(f"cannot resolve {urdf!r}: only package://example-robot-data/ URDFs "
                              "are located automatically; give a file path")
    path = Path(urdf).expanduser()
    if not path.is_absolute() and base_dir is not None:
        path = base_dir / path
    return path


def robot_spec_from_dict(data: dict[str, Any], base_dir: Path | None, source: str) -> RobotSpec:
    for key in data:
        if key not in _KEYS:
            raise ConfigError(f"{source}: {key}", data[key],
                              f"unknown key; allowed keys are {', '.join(sorted(_KEYS))}")
    for key in ("name", "urdf", "tcp"):
        if key not in data:
            raise ConfigError(f"{source}: {key}", None, "is required")
    if not isinstance(data["urdf"], str):
        raise ConfigError(f"{source}: urdf", data["urdf"], "must be a path")

    def arr(key):
        return None if key not in data else _checks.vector(f"{source}: {key}", data[key])

    friction = None
    if "friction" in data:
        friction = FrictionParameters.from_toml_dict(data["friction"], source=f"{source}: friction")
    capsules = None
    if "capsules" in data:
        capsules = []
        for i, entry in enumerate(data["capsules"]):
            where = f"{source}: capsules[{i}]"
            _checks.table_keys(where, entry, _CAPSULE_KEYS, required=_CAPSULE_KEYS)
            capsules.append(Capsule(entry["link"], entry["a"], entry["b"], entry["radius"]))
        capsules = tuple(capsules)
    package_dirs = tuple((base_dir / p) if base_dir else Path(p) for p in data.get("package_dirs", ()))
    return RobotSpec(
        name=data["name"],
        urdf=resolve_urdf(data["urdf"], base_dir),
        tcp=data["tcp"],
        locked_joints=tuple(data.get("locked_joints", ())),
        home=arr("home"),
        armature=arr("armature"),
        acceleration_limits=arr("acceleration_limits"),
        velocity_limits=arr("velocity_limits"),
        effort_limits=arr("effort_limits"),
        friction=friction,
        capsules=capsules,
        package_dirs=package_dirs,
    )
