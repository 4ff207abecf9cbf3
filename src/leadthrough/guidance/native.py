"""The voting system, the axis state machine (``src/native/guidance.cpp``) and the admittance
filters (``src/native/admittance.cpp``) of the native core: :class:`NativeVotingSystem`,
:class:`NativeAxisStateMachine`, :class:`NativeTranslationAdmittance`,
:class:`NativeRotationAdmittance` and :class:`NativePlainAdmittance6D` have the interfaces of
the Python blocks (``voting.py``, ``state_machine.py``, ``admittance.py``), which stay the
specification (``tests/test_native_equivalence.py``, ``tests/test_native_admittance.py``).
The adapters check the arguments with the Python blocks' own checks (the same errors)."""

from __future__ import annotations

import numpy as np

from .. import _checks
from ..robot.native import load_native
from .admittance import (_ROTATION, _TRANSLATION, DEFAULT_DAMPING, DEFAULT_INERTIA, DEFAULT_MASS,
                         DEFAULT_ROT_DAMPING, _axis_index, _coefficients)
from .state_machine import State, Transition
from .voting import Axis, VotingConfig

# the C++ Cause enum, in order
CAUSES = ("enable_released", "supervisor", "enabled", "majority", "majority_lost",
          "majority_changed", "orientation_changed")
_CAUSE_CODE = {c: i for i, c in enumerate(CAUSES)}
_AXES = (Axis.X, Axis.Y, Axis.Z)
_STATES = tuple(State)
_MODES = (None, "translation", "rotation")


class NativeVotingSystem:
    """Same attributes and methods as VotingSystem."""

    def __init__(self, config: VotingConfig | None = None):
        self.config = c = config if config is not None else VotingConfig()
        self._core = load_native().VotingSystem(c.buffer, c.maj_set, c.maj_reset, c.force_deadband,
                                                c.moment_deadband)

    def reset(self) -> None:
        self._core.reset()

    def update(self, mu: np.ndarray, orientation: bool) -> Axis | None:
        m = self._core.update(mu, bool(orientation))
        return None if m < 0 else _AXES[m]

    @property
    def majority(self) -> Axis | None:
        m = self._core.majority
        return None if m < 0 else _AXES[m]

    @property
    def vote(self) -> Axis | None:
        v = self._core.vote
        return None if v < 0 else _AXES[v]

    orientation = property(lambda self: self._core.orientation)
    filled = property(lambda self: self._core.filled)

    @property
    def counts(self) -> np.ndarray:
        out = np.array(self._core.counts, dtype=np.intp)
        out.flags.writeable = False
        return out


class NativeAxisStateMachine:
    """Same attributes and methods as AxisStateMachine."""

    def __init__(self, max_events: int = 1024):
        self._core = core = load_native().AxisStateMachine(max_events)
        self.n = core.view_n()
        self.n.flags.writeable = False
        self.gamma = self.n

    def reset(self) -> None:
        self._core.reset()

    def update(self, enabled: bool, orientation: bool, majority: int | None, at_rest: bool,
               t: float, disable_cause: str = "enable_released") -> State:
        return _STATES[self._core.update(bool(enabled), bool(orientation), -1 if majority is None else int(majority),
                                         bool(at_rest), float(t), _CAUSE_CODE[disable_cause])]

    state = property(lambda self: _STATES[self._core.state])
    entered_axis = property(lambda self: self._core.entered_axis)
    mode = property(lambda self: _MODES[self._core.mode])

    @property
    def axis(self) -> int | None:
        a = self._core.axis
        return None if a < 0 else a

    def pop_events(self) -> list[Transition]:
        return [Transition(t, _STATES[a], _STATES[b], CAUSES[c]) for t, a, b, c in self._core.pop_events()]


# -- admittance (eqs. 10-13, 30, 31) ----------------------------------------------------------
def _floats(x) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=float)


def NativeAdmittanceFilter(mass: float, damping: float, dt: float, *, names: tuple[str, str] = _TRANSLATION):
    """The 1-DOF filter of eqs. (10)-(12), with AdmittanceFilter's checks and attributes."""
    _coefficients(mass, damping, dt, names)
    return load_native().AdmittanceFilter(float(mass), float(damping), float(dt))


class NativeTranslationAdmittance:
    """Same arguments, attributes and methods as TranslationAdmittance."""

    def __init__(self, mass: float = DEFAULT_MASS, damping: float = DEFAULT_DAMPING, *, dt: float):
        _coefficients(mass, damping, dt, _TRANSLATION)
        self._core = core = load_native().TranslationAdmittance(float(mass), float(damping), float(dt))
        self.filter = core.filter
        self.p_ref = _checks.readonly_view(core.view("p_ref"))
        self.v_ref = _checks.readonly_view(core.view("v_ref"))

    # the axis [0..2] the C++ filter was started on (also by the fused controller cycle), None before
    axis = property(lambda self: None if self._core.axis < 0 else self._core.axis)
    sigma = property(lambda self: self.filter.sigma)
    sigma_dot = property(lambda self: self.filter.sigma_dot)
    sigma_ddot = property(lambda self: self.filter.sigma_ddot)

    def start(self, p0: np.ndarray, axis: int) -> None:
        self._core.start(_floats(p0), _axis_index(axis))

    def update(self, mu_prj: float) -> np.ndarray:
        if self.axis is None:
            raise RuntimeError("TranslationAdmittance.update() before start()")
        self._core.update(float(mu_prj))
        return self.p_ref

    def overwrite_from_position(self, p_cmd: np.ndarray, v_cmd: np.ndarray) -> None:
        if self.axis is None:
            raise RuntimeError("TranslationAdmittance.overwrite_from_position() before start()")
        try:
            self._core.overwrite_from_position(p_cmd, v_cmd)
        except TypeError:  # not float64 arrays
            self._core.overwrite_from_position(_floats(p_cmd), _floats(v_cmd))


class NativeRotationAdmittance:
    """Same arguments, attributes and methods as RotationAdmittance."""

    def __init__(self, inertia: float = DEFAULT_INERTIA, damping: float = DEFAULT_ROT_DAMPING, *, dt: float):
        _coefficients(inertia, damping, dt, _ROTATION)
        self._core = core = load_native().RotationAdmittance(float(inertia), float(damping), float(dt))
        self.filter = core.filter
        self.R_ref = _checks.readonly_view(core.view("R_ref"))
        self.omega_ref = _checks.readonly_view(core.view("omega_ref"))

    axis = property(lambda self: None if self._core.axis < 0 else self._core.axis)  # None before start()
    theta = property(lambda self: self.filter.sigma)
    theta_dot = property(lambda self: self.filter.sigma_dot)
    theta_ddot = property(lambda self: self.filter.sigma_ddot)

    def start(self, R0: np.ndarray, axis: int) -> None:
        self._core.start(_floats(R0), _axis_index(axis))

    def update(self, mu_prj: float) -> np.ndarray:
        if self.axis is None:
            raise RuntimeError("RotationAdmittance.update() before start()")
        self._core.update(float(mu_prj))
        return self.R_ref

    def overwrite(self, theta: float, theta_dot: float) -> None:
        self._core.overwrite(float(theta), float(theta_dot))

    def overwrite_from_orientation(self, R_cmd: np.ndarray, omega_cmd: np.ndarray) -> None:
        if self.axis is None:
            raise RuntimeError("RotationAdmittance.overwrite_from_orientation() before start()")
        try:
            self._core.overwrite_from_orientation(R_cmd, omega_cmd)
        except TypeError:
            self._core.overwrite_from_orientation(_floats(R_cmd), _floats(omega_cmd))


class NativePlainAdmittance6D:
    """Same arguments, attributes and methods as PlainAdmittance6D."""

    def __init__(self, mass: float = DEFAULT_MASS, damping: float = DEFAULT_DAMPING,
                 inertia: float = DEFAULT_INERTIA, rot_damping: float = DEFAULT_ROT_DAMPING, *, dt: float):
        _coefficients(mass, damping, dt, _TRANSLATION)
        _coefficients(inertia, rot_damping, dt, _ROTATION)
        self.dt = float(dt)
        self._core = core = load_native().PlainAdmittance6D(float(mass), float(damping), float(inertia),
                                                            float(rot_damping), self.dt)
        self.p_ref = _checks.readonly_view(core.view("p_ref"))
        self.R_ref = _checks.readonly_view(core.view("R_ref"))
        self.twist_ref = _checks.readonly_view(core.view("twist_ref"))
        self.accel = _checks.readonly_view(core.view("accel"))
        self._out = (self.p_ref, self.R_ref, self.twist_ref)

    def start(self, p0: np.ndarray, R0: np.ndarray) -> None:
        self._core.start(_floats(p0), _floats(R0))

    def update(self, wrench: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        try:
            self._core.update(wrench)
        except TypeError:
            self._core.update(_floats(wrench))
        return self._out

    def overwrite(self, p_cmd: np.ndarray, R_cmd: np.ndarray, twist_cmd: np.ndarray) -> None:
        try:
            self._core.overwrite(p_cmd, R_cmd, twist_cmd)
        except TypeError:
            self._core.overwrite(_floats(p_cmd), _floats(R_cmd), _floats(twist_cmd))


# what the controller builds in the native back end, in the order (translation, rotation, plain)
ADMITTANCES = (NativeTranslationAdmittance, NativeRotationAdmittance, NativePlainAdmittance6D)
