"""The controller's configuration: one validated config per block, nested.

    ControllerConfig(rate_hz, accurate,
                     observer=ObserverConfig(...),      # eq. (7)
                     voting=VotingConfig(...),          # Sec. 3.2
                     admittance=AdmittanceConfig(...),  # eqs. (10)-(13)
                     motion=MotionConfig(...),          # eqs. (26)-(29)
                     safety=SafetyConfig(...),          # eq. (19), (26f)
                     supervisor=SupervisorConfig(...))  # checks of every sample and result

Each block config validates its own fields; this one validates what depends on the control
period or joins two blocks (the discrete admittance, the CLIK gains, the activation distance,
a collision threshold above the voting deadband). Scenario files keep their flat
``[controller]`` keys; :mod:`leadthrough.scenario.controller_keys` maps them here.
``docs/parameters.md`` explains every field.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .. import _checks
from ..errors import ConfigError
from ..estimation.observer import ObserverConfig
from ..guidance.admittance import AdmittanceConfig
from ..guidance.voting import VotingConfig
from ..motion.config import MotionConfig, SafetyConfig
from .supervisor import SupervisorConfig

RATE_RANGE_HZ = (50.0, 2000.0)
# "python": the blocks of this package (the specification); "native": the compiled core
# (leadthrough._native, src/native/) for the blocks it has, the Python blocks for the rest
BACKENDS = ("python", "native")
DEFAULT_BACKEND = "native"


@dataclass(frozen=True)
class ControllerConfig:
    """Parameters of :class:`LeadThroughController` (units in brackets).

    Attributes:
        rate_hz [Hz]: control rate (dt = 1 / rate_hz).
        accurate: the paper's accurate mode (voting, state machine, one axis); False is the
            plain 6-D admittance of Experiment 4.
        observer, voting, admittance, motion, safety, supervisor: the blocks' configs.
        backend: "native" (default: the compiled core, src/native/, for every block of
            step(): observer, voting, state machine, admittance, task, kinematics, joint
            bounds, obstacle rows, the QPs with DAQP's C code, references, the supervisor's
            sample check, and the controller's own cycle: one native call per step,
            src/native/controller.cpp) or "python" (the readable
            specification, which the golden traces were recorded with). Both take the same
            validated configs and give the same results (tests/test_native_*.py;
            docs/decisions.md "Native core" for the tolerances and "Native by default").
    """

    rate_hz: float = 250.0
    accurate: bool = True
    observer: ObserverConfig = field(default_factory=ObserverConfig)
    voting: VotingConfig = field(default_factory=VotingConfig)
    admittance: AdmittanceConfig = field(default_factory=AdmittanceConfig)
    motion: MotionConfig = field(default_factory=MotionConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    supervisor: SupervisorConfig = field(default_factory=SupervisorConfig)
    backend: str = DEFAULT_BACKEND

    def __post_init__(self):
        _checks.in_range("controller.rate_hz", self.rate_hz, *RATE_RANGE_HZ)
        _checks.boolean("controller.accurate", self.accurate)
        _checks.choice("controller.backend", self.backend, BACKENDS)
        for name, kind in (("observer", ObserverConfig), ("voting", VotingConfig),
                           ("admittance", AdmittanceConfig), ("motion", MotionConfig),
                           ("safety", SafetyConfig), ("supervisor", SupervisorConfig)):
            if not isinstance(getattr(self, name), kind):
                raise ConfigError(f"controller.{name}", getattr(self, name), f"must be a {kind.__name__}")
        dt = self.dt
        self.admittance.check_rate(dt)
        self.motion.check_rate(dt)
        self.safety.check_rate(dt)
        for threshold, deadband, unit in (("max_force", "force_deadband", "N"),
                                          ("max_moment", "moment_deadband", "N m")):
            value = getattr(self.supervisor, threshold)
            floor = getattr(self.voting, deadband)
            if value <= floor:
                raise ConfigError(f"supervisor.{threshold}", value, f"must be > {deadband} ({floor:g} {unit})")

    @property
    def dt(self) -> float:
        """[s] the control period."""
        return 1.0 / self.rate_hz
