"""Momentum observer: external joint torques and the TCP wrench (paper Sec. 3.1, eqs. 3-7).

Generalised momentum p = B(q) qd obeys (eq. 3 as corrected in design.md)

    pdot = C(q, qd)^T qd - G(q) - F(qd) + tau + tau_ext                        (3)

The residual r is a first-order filter of the external torque, rdot = K (tau_ext - r) (eq. 5),
computed without joint accelerations. Discretised as eq. (7), with
beta_k = tau_k + C(q_k, qd_k)^T qd_k - G(q_k) - F(qd_k) (the model part of pdot):

    p_k     = B(q_k) qd_k
    r_k     = (I + dt K)^-1 K [p_k - p_0 - v_k - beta_k dt]                    (7)
    v_{k+1} = v_k + (beta_k + r_k) dt
    mu_k    = (J(q_k)^T)^+ r_k                                                 (6)

This is the implicit (backward) Euler form of eq. (4): r_k = K (p_k - p_0 - v_{k+1}). If the
samples satisfy p_k - p_{k-1} = dt (beta_k + tau_ext_k), the residual obeys exactly

    r_k = (I + dt K)^-1 (r_{k-1} + dt K tau_ext_k)

i.e. the first-order response of eq. (5) with the pole 1 / (1 + dt K) (tested to 1e-9).

Gain K [1/s] (default 50 1/s for every joint): the estimate lags the push by 1/K = 20 ms and
settles (99 %) in 5/K = 0.1 s, well inside the voting delay (0.1-0.2 s, Sec. 3.2). Noise:
white torque noise of std s_tau passes with std s_tau sqrt(dt K / (2 + dt K)) (0.16 s_tau at
1 kHz), but velocity noise s_qd enters p directly and reaches r with std ~ K B s_qd, so K
must stay moderate on robots with noisy velocity; 20-100 1/s is the usual range.

Wrench (eq. 6): mu = (J^T)^+ r with J the TCP Jacobian (LOCAL_WORLD_ALIGNED: force [N]
at the TCP, moment [N m], both in base axes). The pseudo-inverse is *damped* near
singularities. With s_i the singular values of J (s_min the smallest of its rank
min(6, n)), threshold eps and maximum damping lambda_max:

    lambda^2 = 0                                          if s_min >= eps
    lambda^2 = lambda_max^2 (1 - (s_min / eps)^2)          otherwise
    mu = sum_i s_i / (s_i^2 + lambda^2) u_i v_i^T r

It equals the Moore-Penrose pseudo-inverse whenever s_min >= eps; with the default
lambda_max = eps the gain of every direction is at most 1 / eps. The damping used is exposed
every cycle (``damping``, ``s_min``, status flag ``DAMPED``).

Bad samples: if q, qd or tau holds a NaN or an infinity, ``update`` does not touch p or r,
returns the previous wrench, sets ``status`` to ``BAD_INPUT`` and advances the integral v
with the last good (beta + r) (zero-order hold), so one lost sample costs no transient.
``bad_samples`` counts consecutive bad cycles; the controller decides when to stop trusting
the estimate. ``update`` never raises for bad measurements.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.linalg import lapack

from .. import _checks
from ..errors import ConfigError
from ..robot.friction import FrictionParameters
from ..robot.model import LWA, RobotModel

DEFAULT_GAIN = 50.0          # [1/s]
DEFAULT_SINGULAR_EPS = 0.04  # smallest singular value of J without damping


class ObserverStatus(enum.IntFlag):
    """Flags of the last ``update``: OK (0), DAMPED (J near singular), BAD_INPUT (held)."""

    OK = 0
    DAMPED = 1
    BAD_INPUT = 2


@dataclass(frozen=True)
class ObserverConfig:
    """Parameters of the momentum observer.

    Attributes:
        gain: K [1/s], diagonal: one value for every joint or one per joint, each > 0.
        singular_eps: eps of the damping law, in the units of J's singular values
            ([m/rad] for position rows, [1] for orientation rows; > 0).
        damping_max: lambda_max of the damping law (None: = singular_eps, which bounds the
            gain of every direction by 1 / eps).
    """

    gain: float | tuple[float, ...] = DEFAULT_GAIN
    singular_eps: float = DEFAULT_SINGULAR_EPS
    damping_max: float | None = None

    def __post_init__(self):
        gain = self.gain
        if np.ndim(gain) == 0:
            _checks.positive("observer.gain", gain)
            object.__setattr__(self, "gain", float(gain))
        else:
            arr = _checks.vector("observer.gain", gain, positive_only=True)
            object.__setattr__(self, "gain", tuple(float(x) for x in arr))
        _checks.positive("observer.singular_eps", self.singular_eps)
        if self.damping_max is not None:
            _checks.positive("observer.damping_max", self.damping_max)

    def gains(self, n: int) -> np.ndarray:
        if isinstance(self.gain, float):
            return np.full(n, self.gain)
        if len(self.gain) == 1:
            return np.full(n, self.gain[0])
        if len(self.gain) != n:
            raise ConfigError("observer.gain", list(self.gain), f"must have 1 or {n} entries (one per joint)")
        return np.array(self.gain)

    @property
    def lambda_max(self) -> float:
        return self.singular_eps if self.damping_max is None else self.damping_max


def resolve_friction(model: RobotModel, friction) -> FrictionParameters:
    """``"nominal"`` (the robot file's), ``"none"`` (zero) or explicit FrictionParameters."""
    if isinstance(friction, FrictionParameters):
        if friction.n != model.n:
            raise ConfigError("observer.friction", list(friction.viscous),
                              f"must have {model.n} entries (one per joint)")
        return friction
    if friction is None or friction == "none":
        return FrictionParameters.zero(model.n)
    if friction == "nominal":
        return model.friction
    raise ConfigError("observer.friction", friction,
                      "must be 'nominal', 'none' or FrictionParameters (e.g. identified, "
                      "leadthrough.io.friction_file.load_friction('friction.toml'))")


class DampedPseudoInverse:
    """mu = (J^T)^+ r with the damping law of the module docstring, allocation-light.

    Computed from the eigen-decomposition of A = J J^T (6 x 6, eigenvalues s_i^2):
    (J^T)^+_damped r = U diag(1 / (s_i^2 + lambda^2)) U^T (J r), over the rank-many largest
    eigenvalues (the others are the structural null space of J^T when n < 6).
    """

    def __init__(self, n: int, singular_eps: float = DEFAULT_SINGULAR_EPS,
                 damping_max: float | None = None):
        self.n = n
        self.eps = _checks.positive("singular_eps", singular_eps)
        self.lambda_max = self.eps if damping_max is None else _checks.positive("damping_max", damping_max)
        self.rank = min(6, n)
        self._skip = 6 - self.rank          # eigenvalues come ascending: skip the null ones
        self._A = np.zeros((6, 6))
        self._Jr = np.zeros(6)
        self._c = np.zeros(6)
        self.damping = 0.0                  # lambda used by the last apply
        self.s_min = 0.0                    # smallest (rank-wise) singular value of J

    def apply(self, J: np.ndarray, r: np.ndarray, out: np.ndarray) -> bool:
        """Write (J^T)^+ r into ``out`` (6,); returns True when damping was active."""
        A = self._A
        if J.ndim == 1:                     # Pinocchio returns a 6 x 1 Jacobian as a vector
            J = J.reshape(6, 1)
        np.dot(J, J.T, out=A)
        w, U, info = lapack.dsyev(A)        # ascending eigenvalues, eigenvectors in columns
        np.dot(J, r, out=self._Jr)
        skip = self._skip
        s2_min = max(float(w[skip]), 0.0)
        self.s_min = math.sqrt(s2_min)
        eps2 = self.eps * self.eps
        if s2_min >= eps2 and info == 0:
            lam2 = 0.0
        else:
            lam2 = self.lambda_max ** 2 * max(0.0, 1.0 - s2_min / eps2)
        self.damping = math.sqrt(lam2)
        c = self._c
        np.dot(self._Jr, U, out=c)          # U^T (J r)
        if skip:
            c[:skip] = 0.0
            np.maximum(w, 1e-300, out=w)
        w += lam2
        c /= w
        np.dot(U, c, out=out)
        return lam2 > 0.0

    def matrix(self, J: np.ndarray) -> np.ndarray:
        """The full damped (J^T)^+ (6, n), for tests and reports (allocates)."""
        out = np.zeros((6, J.shape[1]))
        col = np.zeros(6)
        for i in range(J.shape[1]):
            e = np.zeros(J.shape[1])
            e[i] = 1.0
            self.apply(J, e, col)
            out[:, i] = col
        return out


class MomentumObserver:
    """Residual r ~ tau_ext (eq. 7) and TCP wrench mu (eq. 6), one ``update`` per cycle.

    Args:
        model: the controller's RobotModel (B, C, G from Pinocchio, armature included). Use
            :func:`leadthrough.estimation.apply_inertial_parameters` for identified inertias.
        dt: [s] control period (> 0).
        friction: ``"nominal"`` (model.friction), ``"none"`` or FrictionParameters
            (e.g. identified, from ``leadthrough.io.friction_file.load_friction``).
        config: :class:`ObserverConfig` (gain K, damping law).

    Per cycle: ``wrench = observer.update(q, qd, tau)`` with measured q [rad], qd [rad/s] and
    motor torque tau [N m] (each shape (n,)); returns mu (6,) = [force [N], moment [N m]] at
    the TCP in base axes. Also after each update (arrays are reused: copy what you keep):
    ``residual`` r (n,) [N m] (tared), ``residual_raw`` (untared), ``wrench``, ``status``,
    ``damping``, ``s_min``, ``bad_samples``.
    """

    def __init__(self, model: RobotModel, dt: float, friction="nominal",
                 config: ObserverConfig | None = None):
        self.model = model
        self.config = config = config or ObserverConfig()
        self.dt = _checks.positive("observer.dt", dt)
        self.n = n = model.n
        self.friction = resolve_friction(model, friction)
        self.gain = _checks.frozen_array(config.gains(n))
        self._k_eff = self.gain / (1.0 + self.dt * self.gain)    # (I + dt K)^-1 K, diagonal
        self._pin_model = model.pin_model
        self._data = model.new_data()
        self._tcp = model.tcp_frame_id
        self._config_buf = np.zeros(model.nq_pinocchio)
        self._pinv = DampedPseudoInverse(n, config.singular_eps, config.damping_max)
        # state and work buffers, preallocated (update's only allocations are LAPACK's outputs)
        self._p0 = np.zeros(n)
        self._v = np.zeros(n)
        self._p = np.zeros(n)
        self._beta = np.zeros(n)
        self._last_rate = np.zeros(n)    # beta + r of the last good sample (bad-sample hold)
        self._f = np.zeros(n)
        self._r_new = np.zeros(n)
        self._tmp = np.zeros(n)
        self.residual_raw = np.zeros(n)
        self.residual = np.zeros(n)
        self.bias = np.zeros(n)
        self.wrench = np.zeros(6)
        self.tared = False
        self.status = ObserverStatus.OK
        self.damping = 0.0
        self.s_min = 0.0
        self.bad_samples = 0
        self.cycles = 0
        self._initialised = False

    # -- state ----------------------------------------------------------------------------
    def _config(self, q: np.ndarray) -> np.ndarray:
        return self.model.configuration(q, self._config_buf)

    def reset(self, q: np.ndarray, qd: np.ndarray) -> None:
        """(Re)initialise: p_0 = B(q) qd, v = 0, r = mu = 0. The tare (bias) is kept."""
        q = np.asarray(q, dtype=float)
        qd = np.asarray(qd, dtype=float)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
            raise ConfigError("observer.reset", [q.tolist(), qd.tolist()], "q and qd must be finite")
        M = pin.crba(self._pin_model, self._data, self._config(q))
        np.dot(M, qd, out=self._p0)
        self._v[:] = 0.0
        self._last_rate[:] = 0.0
        self.residual_raw[:] = 0.0
        np.subtract(self.residual_raw, self.bias, out=self.residual)
        self.wrench[:] = 0.0
        self.status = ObserverStatus.OK
        self.bad_samples = 0
        self.cycles = 0
        self._initialised = True

    def tare(self) -> None:
        """Take the current raw residual as a bias subtracted from then on (design.md: tare
        while the enabling device is pressed and nobody pushes)."""
        self.bias[:] = self.residual_raw
        self.tared = True
        np.subtract(self.residual_raw, self.bias, out=self.residual)

    def clear_tare(self) -> None:
        self.bias[:] = 0.0
        self.tared = False
        self.residual[:] = self.residual_raw

    # -- the cycle ------------------------------------------------------------------------
    def update(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """One observer cycle (eqs. 6, 7); returns the TCP wrench mu (6,) [N, N m] (reused).

        Never raises for a bad sample (wrong shape or type, NaN, ...): it is held instead."""
        try:
            return self._update(q, qd, tau)
        except Exception:  # noqa: BLE001 - the control loop gets a status, never a raise
            return self._bad_sample()

    def _update(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """The cycle of :meth:`update`.

        The first update after construction initialises p_0 from this sample if ``reset``
        was not called. Non-finite input: see the module docstring (status BAD_INPUT).
        """
        if not self._initialised:
            if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
                return self._bad_sample()
            self.reset(q, qd)
        model, data, dt = self._pin_model, self._data, self.dt
        cfg = self._config(q)
        p, beta, tmp, r = self._p, self._beta, self._tmp, self._r_new
        # p_k = B(q_k) qd_k (the binding returns the full symmetric matrix)
        np.dot(pin.crba(model, data, cfg), qd, out=p)
        # beta_k = tau + C^T qd - G - F,  F = Fv qd + Fs clip(qd / eps, -1, 1) (eps per joint)
        np.dot(qd, pin.computeCoriolisMatrix(model, data, cfg, qd), out=beta)
        beta += tau
        beta -= pin.computeGeneralizedGravity(model, data, cfg)
        beta -= self.friction.torque(qd, out=self._f)
        # r_k = (I + dt K)^-1 K [p_k - p_0 - v_k - beta_k dt]
        np.subtract(p, self._p0, out=r)
        r -= self._v
        np.multiply(beta, dt, out=tmp)
        r -= tmp
        r *= self._k_eff
        # any NaN/inf in q, qd or tau reaches r: reject before the state is touched
        if not math.isfinite(r.sum()):
            return self._bad_sample()
        self.residual_raw[:] = r
        # v_{k+1} = v_k + (beta_k + r_k) dt
        rate = self._last_rate
        np.add(beta, r, out=rate)
        np.multiply(rate, dt, out=tmp)
        self._v += tmp
        np.subtract(self.residual_raw, self.bias, out=self.residual)
        # mu_k = (J^T)^+ r_k, damped near singularities
        J = pin.computeFrameJacobian(model, data, cfg, self._tcp, LWA)
        damped = self._pinv.apply(J, self.residual, self.wrench)
        self.damping = self._pinv.damping
        self.s_min = self._pinv.s_min
        self.status = ObserverStatus.DAMPED if damped else ObserverStatus.OK
        self.bad_samples = 0
        self.cycles += 1
        return self.wrench

    def _bad_sample(self) -> np.ndarray:
        """Non-finite input: hold r and mu, advance v with the last good (beta + r) dt."""
        self.status = ObserverStatus.BAD_INPUT
        self.bad_samples += 1
        if self._initialised:
            np.multiply(self._last_rate, self.dt, out=self._tmp)
            self._v += self._tmp
        return self.wrench

    @property
    def force(self) -> np.ndarray:
        """[N] estimated force at the TCP, base axes (a view of ``wrench``)."""
        return self.wrench[:3]

    @property
    def moment(self) -> np.ndarray:
        """[N m] estimated moment, base axes (a view of ``wrench``)."""
        return self.wrench[3:]
