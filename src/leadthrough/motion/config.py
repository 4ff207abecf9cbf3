"""Parameters of the motion stage (eqs. 26-29) and of its obstacle rows (eq. 19), each
validated once, at construction. Checks that need the control period (the CLIK gains, the
activation distance) are made by :class:`~leadthrough.controller.ControllerConfig`, which
knows it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .. import _checks
from ..errors import ConfigError
from ..qp.backends import BACKENDS as QP_BACKENDS

OBSTACLE_FORMULATIONS = ("damper", "vertex")
LINK_GEOMETRIES = ("convex", "capsules")  # the links' geometry for obstacle distances
ACTIVATION_SPEED = 1.0  # [m/s] link point speed up to which far pairs cannot bind


def default_margin(dt: float) -> float:
    """[m] ``dt * ACTIVATION_SPEED``: one control step of travel at the activation speed.

    Both row formulations are first-order conditions at the sampling instant; within a step
    the distance can fall short of its first-order prediction (curved point paths, a witness
    that switches, e.g. a link turning about its closest point). The shortfall is O(dt):
    measured at most 0.3 mm at 250 Hz with 0.25-1 m/s pushes into boxes
    (``bench/formulations/``, docs/obstacle-constraints.md section 8). The rows therefore
    use ``clearance + margin``.
    """
    return dt * ACTIVATION_SPEED


@dataclass(frozen=True)
class MotionConfig:
    """The motion and redundancy QPs (26), (27) and the references (28), (29).

    Attributes:
        v_max [m/s], w_max [rad/s]: TCP speed limits (26d).
        task_acceleration [m/s^2], task_angular_acceleration [rad/s^2]: limits on the task
            acceleration along the axis (26e).
        clik_kp [1/s^2], clik_kd [1/s]: CLIK gains of the equality (26b).
        weight_position Qp, weight_velocity Qv: cost weights of (26a).
        qp_backend: the QP solver (see :data:`leadthrough.qp.BACKENDS`).
        joint_margin [rad]: distance kept from the joint position limits (26c).
        joint_speed_share: share of each joint's velocity limit the references may use; the
            servo needs the rest to correct its tracking error.
        rest_gain [1/s]: pull of the redundancy QP's null space towards the start posture.
        rest_speed [m/s], rest_angular_speed [rad/s]: below both the commanded TCP is at rest.
    """

    v_max: float = 0.25
    w_max: float = math.radians(180.0)
    task_acceleration: float = 2.5
    task_angular_acceleration: float = math.radians(720.0)
    clik_kp: float = 400.0
    clik_kd: float = 40.0
    weight_position: float = 100.0
    weight_velocity: float = 1.0
    qp_backend: str = "daqp"
    joint_margin: float = 0.01
    joint_speed_share: float = 0.9
    rest_gain: float = 0.5
    rest_speed: float = 1e-3
    rest_angular_speed: float = math.radians(0.5)

    def __post_init__(self):
        for name in ("v_max", "w_max", "task_acceleration", "task_angular_acceleration", "clik_kp",
                     "clik_kd", "weight_position", "weight_velocity", "rest_speed", "rest_angular_speed"):
            _checks.positive(f"motion.{name}", getattr(self, name))
        _checks.in_range("motion.joint_margin", self.joint_margin, 0.0, 0.2)
        _checks.in_range("motion.joint_speed_share", self.joint_speed_share, 0.1, 1.0)
        _checks.non_negative("motion.rest_gain", self.rest_gain)
        _checks.choice("motion.qp_backend", self.qp_backend, QP_BACKENDS)

    def check_rate(self, dt: float) -> None:
        """The discrete CLIK of (26b) at the control period dt [s]: Kp dt^2 < 1/4, Kd dt < 1."""
        if self.clik_kp * dt ** 2 >= 0.25:
            raise ConfigError("motion.clik_kp", self.clik_kp,
                              f"must be < 0.25 / dt^2 = {0.25 / dt ** 2:g} 1/s^2 at rate_hz = {1.0 / dt:g}")
        if self.clik_kd * dt >= 1.0:
            raise ConfigError("motion.clik_kd", self.clik_kd,
                              f"must be < 1 / dt = {1.0 / dt:g} 1/s at rate_hz = {1.0 / dt:g}")


@dataclass(frozen=True)
class SafetyConfig:
    """The whole-arm obstacle rows (26f) from requirement (19).

    Attributes:
        clearance [m]: Delta, the distance kept from every obstacle.
        braking_time [s]: T_s in (19).
        obstacle_rows: "damper" (velocity damper on the witness points, default) or "vertex"
            (the paper's form); see docs/obstacle-constraints.md.
        activation_distance [m]: pairs farther than this give no rows (None: the default of
            :func:`leadthrough.motion.safety_rows.default_activation_distance`).
        link_geometry: "convex" (the links' convex collision geometry, the plant's own) or
            "capsules" (one enclosing capsule per link; conservative); None (default):
            "convex" for "damper" rows, "capsules" for "vertex" rows (they need a segment per
            link; docs/decisions.md, "Convex link geometry the default"). :attr:`geometry` is
            the one in use, and every layer below (the stage's rows, the replay's path check
            and statistics, the start-pose check) is given it.
    """

    clearance: float = 0.05
    braking_time: float = 0.2
    obstacle_rows: str = "damper"
    activation_distance: float | None = None
    link_geometry: str | None = None

    def __post_init__(self):
        _checks.non_negative("safety.clearance", self.clearance)
        _checks.positive("safety.braking_time", self.braking_time)
        _checks.choice("safety.obstacle_rows", self.obstacle_rows, OBSTACLE_FORMULATIONS)
        if self.link_geometry is not None:
            _checks.choice("safety.link_geometry", self.link_geometry, LINK_GEOMETRIES)
        if self.obstacle_rows == "vertex" and self.link_geometry == "convex":
            raise ConfigError("safety.obstacle_rows", self.obstacle_rows,
                              "\"vertex\" needs link_geometry = \"capsules\" (a segment per link)")
        if self.activation_distance is not None:
            _checks.positive("safety.activation_distance", self.activation_distance)

    @property
    def geometry(self) -> str:
        """The links' geometry in use: ``link_geometry``, or its default for the rows
        ("convex"; "capsules" with ``obstacle_rows = "vertex"``)."""
        if self.link_geometry is not None:
            return self.link_geometry
        return "capsules" if self.obstacle_rows == "vertex" else "convex"

    def check_rate(self, dt: float) -> None:
        """The activation distance must exceed what the rows keep at the period dt [s]."""
        if self.activation_distance is None:
            return
        floor = self.clearance + default_margin(dt)
        if self.activation_distance <= floor:
            raise ConfigError("safety.activation_distance", self.activation_distance,
                              f"must be > clearance + margin ({floor:g} m: {self.clearance:g} m + one "
                              f"step at 1 m/s)")
