"""Joint friction model F(qd) = Fv qd + Fs sat(qd / eps)  (paper Sec. 2, design.md Sec. 3).

Viscous plus static friction, the static part linear for |qd| <= eps (0.01 rad/s by default),
per joint. eps is one value for every joint or one per joint: identification fits each
joint's transition velocity (a regularised Coulomb friction, e.g. MuJoCo's soft
``frictionloss``, is exactly this saturated law in steady sliding, with a width that differs
from joint to joint by orders of magnitude; see docs/identification.md). The parameters are what friction identification estimates (files: :mod:`leadthrough.io.friction_file`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import _checks

DEFAULT_VELOCITY_EPS = 0.01  # [rad/s] width of the linear zone of the static friction


@dataclass(frozen=True)
class FrictionParameters:
    """Per-joint friction coefficients.

    Attributes:
        viscous: Fv [N m s/rad] (or [N s/m] for prismatic joints), >= 0.
        static: Fs [N m], >= 0.
        velocity_eps: [rad/s] the static term is Fs * qd / eps for |qd| <= eps; one value
            (float) or one per joint (array, each > 0).
    """

    viscous: np.ndarray
    static: np.ndarray
    velocity_eps: float | np.ndarray = DEFAULT_VELOCITY_EPS
    _inv_eps: float | np.ndarray = field(init=False, repr=False, compare=False)
    _scratch: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        viscous = _checks.vector("friction.viscous", self.viscous, minimum=0.0)
        static = _checks.vector("friction.static", self.static, viscous.size, minimum=0.0)
        if np.ndim(self.velocity_eps) == 0:
            eps = _checks.positive("friction.velocity_eps", self.velocity_eps)
            inv_eps = 1.0 / eps
        else:
            eps = _checks.frozen_array(_checks.vector("friction.velocity_eps", self.velocity_eps, viscous.size,
                                                      positive_only=True))
            inv_eps = _checks.frozen_array(1.0 / eps)
        object.__setattr__(self, "viscous", _checks.frozen_array(viscous))
        object.__setattr__(self, "static", _checks.frozen_array(static))
        object.__setattr__(self, "velocity_eps", eps)
        object.__setattr__(self, "_inv_eps", inv_eps)
        object.__setattr__(self, "_scratch", np.zeros(viscous.size))

    @classmethod
    def zero(cls, n: int) -> "FrictionParameters":
        return cls(np.zeros(n), np.zeros(n))

    @property
    def n(self) -> int:
        return self.viscous.size

    @property
    def eps_per_joint(self) -> np.ndarray:
        """[rad/s] the transition velocity of every joint (n,), a new array."""
        return np.broadcast_to(np.asarray(self.velocity_eps, dtype=float), (self.n,)).copy()

    def torque(self, qd: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """F(qd) [N m] for joint velocities qd [rad/s]; writes into ``out`` when given."""
        if out is None:
            out = np.empty(self.viscous.size)
        np.multiply(qd, self._inv_eps, out=out)
        np.minimum(out, 1.0, out=out)
        np.maximum(out, -1.0, out=out)
        out *= self.static
        scratch = self._scratch
        np.multiply(self.viscous, qd, out=scratch)
        out += scratch
        return out

    def regressor(self, qd: np.ndarray) -> np.ndarray:
        """Columns [qd_i, sat(qd_i/eps)] for every joint: shape (len(qd), n, 2).

        F_i(qd) = regressor[:, i, :] @ [Fv_i, Fs_i]; used by identification.
        """
        qd = np.atleast_2d(qd)
        return np.stack([qd, np.clip(qd * self._inv_eps, -1.0, 1.0)], axis=-1)
