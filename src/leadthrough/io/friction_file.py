"""friction.toml: identified (or a-priori) joint friction, :class:`FrictionParameters`.

    format = "leadthrough-friction"
    version = 1
    velocity_eps = 0.01          # [rad/s] one value, or one per joint (identified: [...])
    viscous = [...]              # [N m s/rad] per joint
    static = [...]               # [N m] per joint
    joints = [...]               # optional: the joint names, in order
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import _checks
from ..errors import ConfigError
from ..robot.friction import DEFAULT_VELOCITY_EPS, FrictionParameters
from .files import read_toml, write_text_atomic

MAX_FRICTION = 1e4  # [N m s/rad], [N m]: beyond any robot joint
MAX_VELOCITY_EPS = 10.0  # [rad/s] transition velocity: identification fits up to a few rad/s
_ALLOWED = {"format", "version", "velocity_eps", "viscous", "static", "joints", "robot", "method", "created"}


def friction_table(params: FrictionParameters, joint_names: tuple[str, ...] | None = None, **meta) -> dict:
    data = {"format": "leadthrough-friction", "version": 1, **meta,
            "velocity_eps": (float(params.velocity_eps) if np.ndim(params.velocity_eps) == 0
                             else [float(x) for x in params.velocity_eps]),
            "viscous": [float(x) for x in params.viscous],
            "static": [float(x) for x in params.static]}
    if joint_names is not None:
        data["joints"] = list(joint_names)
    return data


def friction_from_table(data: dict, n: int | None = None, source: str = "friction") -> FrictionParameters:
    if not isinstance(data, dict):
        raise ConfigError(source, data, "must be a table with viscous and static")
    for key in data:
        if key not in _ALLOWED:
            raise ConfigError(f"{source}.{key}", data[key],
                              f"unknown key; allowed keys are {', '.join(sorted(_ALLOWED))}")
    for key in ("viscous", "static"):
        if key not in data:
            raise ConfigError(f"{source}.{key}", None, "is required")
    viscous = _checks.vector(f"{source}.viscous", data["viscous"], n, minimum=0.0)
    static = _checks.vector(f"{source}.static", data["static"], viscous.size, minimum=0.0)
    for key, values in (("viscous", viscous), ("static", static)):
        if values.size and float(values.max()) > MAX_FRICTION:
            raise ConfigError(f"{source}.{key}", data[key], f"every entry must be in [0, {MAX_FRICTION:g}] "
                              f"({'N m s/rad' if key == 'viscous' else 'N m'})")
    eps = data.get("velocity_eps", DEFAULT_VELOCITY_EPS)
    if isinstance(eps, (list, tuple)):
        eps = _checks.vector(f"{source}.velocity_eps", eps, viscous.size, positive_only=True)
        if float(eps.max()) > MAX_VELOCITY_EPS:
            raise ConfigError(f"{source}.velocity_eps", data["velocity_eps"],
                              f"every entry must be in (0, {MAX_VELOCITY_EPS:g}] (rad/s)")
    else:
        eps = _checks.in_range(f"{source}.velocity_eps", eps, 0.0, MAX_VELOCITY_EPS, lo_open=True)
    return FrictionParameters(viscous, static, eps)


def save_friction(params: FrictionParameters, path: str | Path, joint_names: tuple[str, ...] | None = None,
                  **meta) -> Path:
    import tomli_w

    return write_text_atomic(path, tomli_w.dumps(friction_table(params, joint_names, **meta)))


def load_friction(path: str | Path, n: int | None = None) -> FrictionParameters:
    path = Path(path)
    return friction_from_table(read_toml(path, "friction"), n, source=path.name)
