"""The momentum observer of the native core: :class:`NativeMomentumObserver` has the interface
of :class:`~leadthrough.estimation.observer.MomentumObserver` (which stays the specification;
``tests/test_native_equivalence.py`` holds them together) and runs eqs. (6), (7) in C++
(``src/native/observer.cpp``). Its arrays are views of the C++ buffers, updated in place."""

from __future__ import annotations

import numpy as np

from .. import _checks
from ..errors import ConfigError
from ..robot.model import RobotModel
from ..robot.native import NativeRobot, load_native
from .observer import ObserverConfig, ObserverStatus, resolve_friction

_STATUS = {int(s): s for s in (ObserverStatus.OK, ObserverStatus.DAMPED, ObserverStatus.BAD_INPUT)}


class NativeMomentumObserver:
    """Same arguments, attributes and methods as MomentumObserver."""

    def __init__(self, model: RobotModel, dt: float, friction="nominal",
                 config: ObserverConfig | None = None, robot: NativeRobot | None = None):
        self.model = model
        self.config = config = config or ObserverConfig()
        self.dt = _checks.positive("observer.dt", dt)
        self.n = n = model.n
        self.friction = resolve_friction(model, friction)
        self.gain = _checks.frozen_array(config.gains(n))
        self.robot = robot if robot is not None else NativeRobot(model)
        fr = self.friction
        self._core = core = load_native().MomentumObserver(self.robot.core, self.dt, np.array(self.gain), np.array(fr.viscous),
                              np.array(fr.static), fr.eps_per_joint, config.singular_eps, config.lambda_max,
                              self.robot.tcp)
        self.wrench = core.view("wrench")
        self.residual = core.view("residual")
        self.residual_raw = core.view("residual_raw")
        self.bias = core.view("bias")

    @property
    def status(self) -> ObserverStatus:
        return _STATUS[self._core.status]

    damping = property(lambda self: self._core.damping)
    s_min = property(lambda self: self._core.s_min)
    bad_samples = property(lambda self: self._core.bad_samples)
    cycles = property(lambda self: self._core.cycles)
    tared = property(lambda self: self._core.tared)

    def reset(self, q: np.ndarray, qd: np.ndarray) -> None:
        q = np.ascontiguousarray(q, dtype=float)
        qd = np.ascontiguousarray(qd, dtype=float)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
            raise ConfigError("observer.reset", [q.tolist(), qd.tolist()], "q and qd must be finite")
        self._core.reset(q, qd)

    def tare(self) -> None:
        self._core.tare()

    def clear_tare(self) -> None:
        self._core.clear_tare()

    def update(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """One observer cycle; never raises for a bad sample (it is held)."""
        try:
            self._core.update(q, qd, tau)
        except (TypeError, ValueError):  # not a float vector: held, like the Python block
            self._core.hold()
        return self.wrench

    @property
    def force(self) -> np.ndarray:
        return self.wrench[:3]

    @property
    def moment(self) -> np.ndarray:
        return self.wrench[3:]
