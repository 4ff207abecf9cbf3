"""Excitation trajectories for identification: per-joint Fourier series (paper Sec. 4.1).

The paper identifies friction "on an identification data set" and validates on another; it
does not say how the data were produced. Here each joint follows a finite Fourier series
(a sum of sines, the classic periodic excitation of Swevers et al.) around a centre pose,

    s_i(t)   = sum_l a_il sin(2 pi l f0 t + phi_il)               l = 1 .. harmonics
    q_i(t)   = c_i + e_i(t) s_i(t)

with random amplitudes ``a_il`` (falling as 1/l so accelerations stay moderate) and phases
from ``seed``, and a smooth C2 envelope ``e_i(t)``:

    0 -> 1 over ``ramp`` (start at rest), 1 for the *fast* part, 1 -> kappa_i, kappa_i for the
    *slow* part, kappa_i -> lambda_i, lambda_i for the *crawl* part, -> 0 over ``ramp`` (end
    at rest).

The fast part covers high speeds (up to ``speed_fraction`` of each joint's velocity limit);
in the slow part each joint's peak speed is ``slow_speed`` (default 0.1 rad/s), so the data
hold plenty of samples in and just above the 0.01 rad/s linear zone of the static friction:
below ~0.05 rad/s they show the stiction transition (validation), between 0.05 and 0.1 rad/s
the static term dominates the friction, which is what separates Fs from Fv in the fit.
In the crawl part each joint's peak speed is ``crawl_speed`` (default 0.01 rad/s), so the
data hold long stretches between 1 and 10 mrad/s away from any reversal: there the fit of
each joint's transition velocity (identification.TransitionFit) sees whether the static
friction is already fully developed (a sharp transition, e.g. a heavy joint's) or still
growing (a wide one); without them any width below ~5 mrad/s fits the data equally well.
Each joint is scaled so that position (inside the limits with ``limit_margin``, and at most
``amplitude_max`` from the centre), velocity and acceleration limits hold with margin; the
bounds are checked on a fine time grid after scaling.

Positions are analytic, so velocities and accelerations are exact: the servo gets
consistent q_ref, qd_ref, qdd_ref.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import _checks
from ..errors import ConfigError
from ..robot.model import RobotModel


@dataclass(frozen=True)
class ExcitationConfig:
    """Shape of an excitation trajectory.

    Attributes:
        fast_duration: [s] length of the fast part (full amplitude).
        slow_duration: [s] length of the slow part (0 for none).
        ramp: [s] length of each envelope transition (start, fast -> slow, end).
        base_frequency_hz: [Hz] f0, the fundamental of the Fourier series.
        harmonics: number of harmonics l = 1 .. harmonics.
        amplitude_max: [rad] largest excursion of a joint from the centre.
        limit_margin: [rad] distance kept from the position limits.
        speed_fraction: peak joint speed as a fraction of ``qd_max`` (fast part).
        acceleration_fraction: peak joint acceleration as a fraction of ``qdd_max``.
        slow_speed: [rad/s] peak joint speed in the slow part.
        crawl_duration: [s] length of the crawl part (0 for none).
        crawl_speed: [rad/s] peak joint speed in the crawl part (< slow_speed).
        seed: seed of the random amplitudes and phases.
    """

    fast_duration: float = 10.0
    slow_duration: float = 4.0
    ramp: float = 0.5
    base_frequency_hz: float = 0.2
    harmonics: int = 5
    amplitude_max: float = 0.6
    limit_margin: float = 0.15
    speed_fraction: float = 0.5
    acceleration_fraction: float = 0.5
    slow_speed: float = 0.1
    crawl_duration: float = 6.0
    crawl_speed: float = 0.01
    seed: int = 0

    def __post_init__(self):
        _checks.positive("excitation.fast_duration", self.fast_duration)
        _checks.non_negative("excitation.slow_duration", self.slow_duration)
        _checks.positive("excitation.ramp", self.ramp)
        _checks.in_range("excitation.base_frequency_hz", self.base_frequency_hz, 0.0, 10.0, lo_open=True)
        _checks.integer("excitation.harmonics", self.harmonics, 1, 50)
        _checks.positive("excitation.amplitude_max", self.amplitude_max)
        _checks.non_negative("excitation.limit_margin", self.limit_margin)
        _checks.in_range("excitation.speed_fraction", self.speed_fraction, 0.0, 1.0, lo_open=True)
        _checks.in_range("excitation.acceleration_fraction", self.acceleration_fraction, 0.0, 1.0,
                         lo_open=True)
        _checks.positive("excitation.slow_speed", self.slow_speed)
        _checks.non_negative("excitation.crawl_duration", self.crawl_duration)
        _checks.positive("excitation.crawl_speed", self.crawl_speed)
        _checks.integer("excitation.seed", self.seed, 0)
        if self.fast_duration < self.ramp:
            raise ConfigError("excitation.fast_duration", self.fast_duration,
                              f"must be >= ramp = {self.ramp:g} s")

    @property
    def duration(self) -> float:
        """[s] total length: ramp + fast + (ramp + slow) + (ramp + crawl) + ramp."""
        slow = self.ramp + self.slow_duration if self.slow_duration > 0 else 0.0
        crawl = self.ramp + self.crawl_duration if self.crawl_duration > 0 else 0.0
        return self.ramp + self.fast_duration + slow + crawl + self.ramp

    def validation(self) -> "ExcitationConfig":
        """A different trajectory for validation: other seed and a 1.37x fundamental."""
        from dataclasses import replace

        return replace(self, seed=self.seed + 1000, base_frequency_hz=self.base_frequency_hz * 1.37)


def _smoothstep(x: np.ndarray):
    """Quintic 0 -> 1 on [0, 1] with zero 1st and 2nd derivatives at both ends: (s, s', s'')."""
    x = np.clip(x, 0.0, 1.0)
    s = x ** 3 * (10.0 - 15.0 * x + 6.0 * x ** 2)
    ds = 30.0 * x ** 2 * (1.0 - x) ** 2
    dds = 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x)
    return s, ds, dds


class FourierExcitation:
    """A per-joint Fourier-series trajectory around ``center`` (default: the model's home).

    ``evaluate(t)`` returns (q [rad], qd [rad/s], qdd [rad/s^2]) for scalar or array ``t`` [s]
    (shape (n,) or (len(t), n)). Outside [0, duration] the robot rests at the centre.
    """

    def __init__(self, model: RobotModel, config: ExcitationConfig | None = None,
                 center: np.ndarray | None = None):
        self.config = cfg = config or ExcitationConfig()
        self.n = n = model.n
        center = model.home if center is None else center
        self.center = _checks.frozen_array(_checks.vector("excitation.center", center, n))
        rng = np.random.default_rng(cfg.seed)
        harm = np.arange(1, cfg.harmonics + 1)
        self._omega = 2.0 * np.pi * cfg.base_frequency_hz * harm          # (L,)
        amp = rng.uniform(0.5, 1.0, (n, cfg.harmonics)) / harm[None, :]
        amp *= rng.choice([-1.0, 1.0], amp.shape)
        self._phase = rng.uniform(0.0, 2.0 * np.pi, (n, cfg.harmonics))
        self._amp = amp                                                   # (n, L), rescaled below
        self._kappa = np.ones(n)
        self._lambda = np.ones(n)
        lo = np.where(np.isfinite(model.q_min), model.q_min, -np.inf)
        hi = np.where(np.isfinite(model.q_max), model.q_max, np.inf)
        room = np.minimum(self.center - lo, hi - self.center) - cfg.limit_margin
        if np.any(room <= 0.0):
            j = int(np.argmin(room))
            raise ConfigError("excitation.center", self.center.tolist(),
                              f"joint {model.joint_names[j]!r} is within limit_margin = "
                              f"{cfg.limit_margin:g} rad of its limits")
        pos_max = np.minimum(room, cfg.amplitude_max)
        vel_max = cfg.speed_fraction * np.asarray(model.qd_max)
        acc_max = cfg.acceleration_fraction * np.asarray(model.qdd_max)
        self._grid = np.arange(0.0, cfg.duration + 1e-9, min(0.001, 0.02 / self._omega[-1]))
        # scale every joint so its peaks respect all three bounds (the envelope is included);
        # two passes: the envelope's own derivatives depend on the slow-part level kappa
        for _ in range(3):
            q, qd, qdd = self._raw(self._grid)
            peak_q = np.abs(q).max(axis=0)
            peak_qd = np.abs(qd).max(axis=0)
            peak_qdd = np.abs(qdd).max(axis=0)
            scale = np.min(np.stack([pos_max / peak_q, vel_max / peak_qd, acc_max / peak_qdd]), axis=0)
            self._amp *= scale[:, None]
            if cfg.slow_duration > 0 or cfg.crawl_duration > 0:
                fast_speed = self._fast_peak_speed()
                self._kappa = np.minimum(1.0, cfg.slow_speed / fast_speed)
                self._lambda = np.minimum(1.0, cfg.crawl_speed / fast_speed)
        self._amp *= 0.995  # the grid may miss the exact peak by a hair

    # -- evaluation -------------------------------------------------------------------------
    def _fast_peak_speed(self) -> np.ndarray:
        t = self._grid
        arg = self._omega[None, None, :] * t[:, None, None] + self._phase[None, :, :]
        sd = (self._amp[None] * self._omega[None, None, :] * np.cos(arg)).sum(axis=-1)
        return np.abs(sd).max(axis=0)

    def _levels(self) -> list[tuple[np.ndarray, float]]:
        """(level (n,), hold [s]) of the fast, slow and crawl parts that are present."""
        cfg = self.config
        levels = [(np.ones(self.n), cfg.fast_duration)]
        if cfg.slow_duration > 0:
            levels.append((self._kappa, cfg.slow_duration))
        if cfg.crawl_duration > 0:
            levels.append((self._lambda, cfg.crawl_duration))
        return levels

    def _envelope(self, t: np.ndarray):
        """(e, e', e'') (len(t), n): 0 -> each level in turn (smoothstep over ``ramp``, then
        held), -> 0 at the end."""
        r = self.config.ramp
        e = np.zeros((t.size, self.n))
        de = np.zeros_like(e)
        dde = np.zeros_like(e)
        previous = np.zeros(self.n)
        start = 0.0
        for level, hold in self._levels() + [(np.zeros(self.n), 0.0)]:
            s, ds, dds = _smoothstep((t - start) / r)
            step = (level - previous)[None, :]
            e += step * s[:, None]
            de += step * (ds / r)[:, None]
            dde += step * (dds / r ** 2)[:, None]
            previous = level
            start += r + hold
        return e, de, dde

    def _raw(self, t: np.ndarray):
        """Offsets from the centre: (q - c, qd, qdd), each (len(t), n)."""
        t = np.asarray(t, dtype=float)
        arg = self._omega[None, None, :] * t[:, None, None] + self._phase[None, :, :]
        sin, cos = np.sin(arg), np.cos(arg)
        a = self._amp[None]
        w = self._omega[None, None, :]
        s = (a * sin).sum(axis=-1)
        sd = (a * w * cos).sum(axis=-1)
        sdd = -(a * w ** 2 * sin).sum(axis=-1)
        e, de, dde = self._envelope(t)
        return e * s, de * s + e * sd, dde * s + 2.0 * de * sd + e * sdd

    def evaluate(self, t):
        """(q [rad], qd [rad/s], qdd [rad/s^2]) at time(s) ``t`` [s]."""
        scalar = np.ndim(t) == 0
        times = np.atleast_1d(np.asarray(t, dtype=float))
        dq, qd, qdd = self._raw(times)
        outside = (times < 0.0) | (times > self.config.duration)
        dq[outside] = qd[outside] = qdd[outside] = 0.0
        q = self.center[None, :] + dq
        if scalar:
            return q[0], qd[0], qdd[0]
        return q, qd, qdd

    @property
    def duration(self) -> float:
        return self.config.duration

    def peaks(self, dt: float = 1e-3) -> dict[str, np.ndarray]:
        """Peak |q - center| [rad], |qd| [rad/s], |qdd| [rad/s^2] per joint on a grid of ``dt``."""
        t = np.arange(0.0, self.duration + dt, dt)
        dq, qd, qdd = self._raw(t)
        return {"q": np.abs(dq).max(axis=0), "qd": np.abs(qd).max(axis=0), "qdd": np.abs(qdd).max(axis=0)}

    def slow_window(self) -> tuple[float, float]:
        """[s] start and end of the slow part (empty when there is none)."""
        cfg = self.config
        start = 2 * cfg.ramp + cfg.fast_duration
        return (start, start + cfg.slow_duration) if cfg.slow_duration > 0 else (start, start)

    def crawl_window(self) -> tuple[float, float]:
        """[s] start and end of the crawl part (empty when there is none)."""
        cfg = self.config
        start = cfg.ramp + cfg.fast_duration + (cfg.ramp + cfg.slow_duration if cfg.slow_duration > 0 else 0.0)
        if cfg.crawl_duration <= 0:
            return (start, start)
        return (start + cfg.ramp, start + cfg.ramp + cfg.crawl_duration)
