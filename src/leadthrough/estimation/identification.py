"""Friction (and inertial-parameter) identification and Table-2 validation (Secs. 2, 4.1).

Model (eq. 1 with tau_ext = 0):  tau = B(q) qdd + C(q, qd) qd + G(q) + F(qd),
F_i(qd) = Fv_i qd_i + Fs_i sat(qd_i / eps_i)   (design.md Sec. 3; eps_i fitted per joint,
see "Transition velocity" below, or one fixed eps = 0.01 rad/s with ``transition=None``).

Pipeline, on a log of measured (t, q, qd, tau) (:class:`~leadthrough.estimation.datalog.JointLog`):

1. :func:`preprocess`: cut the log at gaps the resampling cannot bridge (``max_gap``) into
   continuous segments, each processed on its own: resample to a uniform grid if needed;
   zero-phase Butterworth low-pass (``scipy.signal.filtfilt``) of q, qd and tau alike;
   Savitzky-Golay smoothing of all three and its derivative of qd for qdd (the same kernel,
   so the signals stay consistent); trim the edges and decimate to ``fit_rate_hz``; then
   concatenate the segments (those too short to filter are dropped and listed).
2. :func:`identify_friction` (the paper's method): per joint, non-negative least squares
   (``scipy.optimize.nnls``) of [Fv_i, Fs_i] on y_i = tau_i - (B qdd + C qd + G)_i with the
   nominal rigid-body model.
3. :func:`identify` with ``method="friction+inertia"`` (design.md: do not trust the data
   sheet): jointly the 10 inertial parameters per body (linear in the dynamics,
   ``pin.computeJointTorqueRegressor``) and the friction coefficients, by weighted least
   squares regularised towards the nominal parameters (a Gaussian prior of relative std
   ``prior_std``), friction coefficients bounded >= 0 (``scipy.optimize.lsq_linear``), and
   each joint's armature (reflected rotor inertia: a URDF has none and the model's default is
   a guess from the effort limit), bounded >= 0 with a weak prior (``armature_prior_std``).
   Combinations the data cannot see stay nominal (the regularised solution moves only the
   identifiable, i.e. base-parameter, directions). Each body is then projected to physical
   plausibility (pseudo-inertia positive definite, see :mod:`.inertia`) and the friction
   re-fitted with NNLS for the final inertias.
4. :func:`validation_table`: on *another* trajectory, the torque error
   tau_measured - tau_model per joint: mean, max |.| and std in % of the joint's maximum
   torque (``model.tau_max``), the columns of the paper's Table 2.

Samples where a joint is slower than ``min_speed`` (default 0.05 rad/s) anywhere within the
filter's support are left out of that joint's equations in the joint (inertia + friction)
least squares: around reversals the friction depends on the history (stiction) and, for a
soft (regularised) Coulomb friction, on the acceleration too, and would bias the inertias.

Transition velocity (:class:`TransitionFit`, :func:`fit_transition`): a regularised
Coulomb friction is, in steady sliding, Fs sat(qd / eps) with a width eps that differs from
joint to joint by three orders of magnitude. MuJoCo's ``frictionloss`` (the simulated
plant) is a soft constraint: its force is f = -(b qd + qdd) / R, clipped at Fs, with
b = 2 / (dmax timeconst) (solreffriction, default 0.02 s: b = 105 1/s) and
R = (1 - d) / d invweight0 (solimpfriction d = 0.9; invweight0 the dof's inverse inertia
when the model was compiled). In steady sliding that is Fs sat(qd / eps) with
eps = Fs R / b: below 1 mrad/s on a UR10's shoulder, 2.7 mrad/s on its elbow, 0.043, 0.089
and 1.07 rad/s on its wrists (measured at constant speed, matching the formula). A fixed 0.01 rad/s law
fits the wide ones wrongly (UR10 wrist 3: Fv 0.709, Fs 0.035 against 0.312, 0.516, with a
fit RMS of only 0.035 N m) and the sharp ones too softly (the observer then misses most of
Fs while a heavy joint breaks away, 1 N m on a UR10 shoulder). So each joint's eps is fitted
(derivative-free, in log eps, NNLS for (Fv, Fs) inside) on its samples faster than
``TransitionFit.min_speed`` (1 mrad/s: the excitation's crawl part supplies long stretches
between 1 and 10 mrad/s); where the data cannot tell widths apart the prior is kept.

Torque timing: ``FilterConfig.torque_delay`` advances the logged torque before fitting. The
simulated plant logs the torque applied over the *last* period with the state at its end,
i.e. half a period late; uncorrected, that lag looks like extra viscous friction
(~ B omega^2 dt/2, +11 % on the Panda's shoulder), so simulations use dt/2.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from scipy import linalg, ndimage, optimize, signal

from .. import _checks
from ..errors import ConfigError, DataError
from ..robot.friction import DEFAULT_VELOCITY_EPS, FrictionParameters
from ..robot.model import RobotModel
from .datalog import JointLog
from .inertia import (InertialParameters, apply_inertial_parameters, cholesky_jacobian, from_cholesky,
                      is_plausible,
                      project_plausible, to_cholesky)

METHODS = ("friction", "friction+inertia")
ARMATURE_FLOOR = 0.01  # [kg m^2] the armature prior's scale is at least this (a model with none)


@dataclass(frozen=True)
class FilterConfig:
    """Offline filtering of a log before fitting.

    Attributes:
        cutoff_hz: [Hz] Butterworth low-pass cut-off (zero phase), < 0.45 of the sample rate.
        order: Butterworth order (filtfilt doubles it).
        savgol_window: [s] Savitzky-Golay window (smoothing and d/dt of qd).
        savgol_order: Savitzky-Golay polynomial order.
        trim: [s] cut from both ends after filtering (filter edge effects).
        fit_rate_hz: [Hz] rate the filtered data are decimated to for fitting.
        max_gap: gaps in the time stamps longer than this many median periods cut the log
            into segments filtered on their own (shorter gaps are bridged by resampling).
        torque_delay: [s] how much the logged torque lags the logged q, qd (the torque is
            advanced by this much before fitting). A torque that is the command applied
            over the last period (the simulated plant) lags by half a period.
    """

    cutoff_hz: float = 20.0
    order: int = 4
    savgol_window: float = 0.031
    savgol_order: int = 3
    trim: float = 0.25
    fit_rate_hz: float = 200.0
    max_gap: float = 5.0
    torque_delay: float = 0.0

    def __post_init__(self):
        _checks.positive("filter.cutoff_hz", self.cutoff_hz)
        _checks.integer("filter.order", self.order, 1, 8)
        _checks.positive("filter.savgol_window", self.savgol_window)
        _checks.integer("filter.savgol_order", self.savgol_order, 2, 6)
        _checks.non_negative("filter.trim", self.trim)
        _checks.positive("filter.fit_rate_hz", self.fit_rate_hz)
        _checks.in_range("filter.max_gap", self.max_gap, 1.0, 1e6, lo_open=True)
        _checks.in_range("filter.torque_delay", self.torque_delay, -1.0, 1.0)


@dataclass(frozen=True)
class TransitionFit:
    """Fitting each joint's transition velocity eps of the static friction (see
    :func:`fit_transition`).

    Attributes:
        bounds: [rad/s] (lowest, highest) eps tried (0 < lowest < highest).
        prior: [rad/s] the eps kept where the data cannot tell (every sample faster).
        min_speed: [rad/s] a joint's samples slower than this (within the filter support)
            are not used for this fit: reversals, where the force depends on the history.
        grid: number of log-spaced eps values of the first pass (>= 3).
    """

    bounds: tuple[float, float] = (1e-3, 5.0)
    prior: float = DEFAULT_VELOCITY_EPS
    min_speed: float = 0.001
    grid: int = 25

    def __post_init__(self):
        if len(self.bounds) != 2:
            raise ConfigError("identification.transition.bounds", self.bounds, "must be (lowest, highest)")
        lo = _checks.positive("identification.transition.bounds[0]", self.bounds[0])
        hi = _checks.positive("identification.transition.bounds[1]", self.bounds[1])
        if hi <= lo:
            raise ConfigError("identification.transition.bounds", self.bounds, "must be increasing")
        object.__setattr__(self, "bounds", (lo, hi))
        _checks.positive("identification.transition.prior", self.prior)
        _checks.non_negative("identification.transition.min_speed", self.min_speed)
        _checks.integer("identification.transition.grid", self.grid, 3, 1000)


@dataclass(frozen=True)
class IdentificationConfig:
    """What to identify and how.

    Attributes:
        method: ``"friction"`` (the paper: friction on the nominal rigid-body model) or
            ``"friction+inertia"`` (also the inertial parameters, design.md Sec. 3).
        velocity_eps: [rad/s] width of the static friction's linear zone (when
            ``transition`` is None; otherwise the prior of each joint's fitted width).
        transition: :class:`TransitionFit` to fit each joint's width eps (default), or None
            to keep ``velocity_eps`` for every joint (the paper's law).
        min_speed: [rad/s] a joint's samples slower than this (within the filter support)
            are not fitted: stiction.
        prior_std: relative std of the nominal inertial parameters (regularisation).
        armature_prior_std: relative std of the model's armature (the reflected rotor inertias
            are identified too: a URDF has none and the default is a guess from the effort limit).
        length_scale: [m] the length that scales first/second moments in the prior and in
            the plausibility projection.
        filter: :class:`FilterConfig`.
    """

    method: str = "friction+inertia"
    velocity_eps: float = DEFAULT_VELOCITY_EPS
    transition: TransitionFit | None = field(default_factory=TransitionFit)
    min_speed: float = 0.05
    prior_std: float = 0.1
    armature_prior_std: float = 0.5
    length_scale: float = 0.1
    filter: FilterConfig = field(default_factory=FilterConfig)

    def __post_init__(self):
        _checks.choice("identification.method", self.method, METHODS)
        _checks.positive("identification.velocity_eps", self.velocity_eps)
        _checks.non_negative("identification.min_speed", self.min_speed)
        _checks.positive("identification.prior_std", self.prior_std)
        _checks.positive("identification.armature_prior_std", self.armature_prior_std)
        _checks.positive("identification.length_scale", self.length_scale)
        if not isinstance(self.filter, FilterConfig):
            raise ConfigError("identification.filter", self.filter, "must be a FilterConfig")
        if self.transition is not None and not isinstance(self.transition, TransitionFit):
            raise ConfigError("identification.transition", self.transition, "must be a TransitionFit or None")


@dataclass(frozen=True)
class FilteredData:
    """Filtered, decimated samples ready for fitting: t [s] (N,), q [rad], qd [rad/s],
    qdd [rad/s^2], tau [N m] (N, n); ``sat`` = the same filter applied to
    sat(qd_raw / velocity_eps) (N, n), the static-friction regressor filtered like tau;
    ``segments``: (first, last) t [s] of the filtered samples of each continuous segment kept,
    ``dropped``: (first, last) raw t [s] of each segment too short to filter (see :func:`preprocess`)."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    sat: np.ndarray
    speed_floor: np.ndarray
    velocity_eps: float = DEFAULT_VELOCITY_EPS
    sat_of: Callable[[int, float], np.ndarray] | None = field(default=None, repr=False, compare=False)
    segments: tuple[tuple[float, float], ...] = ()
    dropped: tuple[tuple[float, float], ...] = ()

    def fit_mask(self, min_speed: float) -> np.ndarray:
        """(N, n) samples a joint's friction can be fitted on: |qd| >= min_speed throughout
        the filter's support around the sample (see :func:`preprocess`)."""
        return self.speed_floor >= min_speed

    def static_regressor(self, velocity_eps) -> np.ndarray:
        """sat(qd / eps) filtered like tau (N, n); eps [rad/s] one value or one per joint.
        Falls back to sat of the filtered qd when the data were not prepared by
        :func:`preprocess` for this eps."""
        if np.ndim(velocity_eps) == 0 and velocity_eps == self.velocity_eps:
            return self.sat
        eps = np.broadcast_to(np.asarray(velocity_eps, dtype=float), (self.qd.shape[1],))
        if self.sat_of is not None:
            return np.column_stack([self.static_column(i, float(e)) for i, e in enumerate(eps)])
        return np.clip(self.qd / eps, -1.0, 1.0)

    def static_column(self, joint: int, velocity_eps: float) -> np.ndarray:
        """Joint ``joint``'s sat(qd_raw / eps) filtered like tau (N,), eps [rad/s]."""
        if velocity_eps == self.velocity_eps:
            return self.sat[:, joint]
        if self.sat_of is None:
            return np.clip(self.qd[:, joint] / velocity_eps, -1.0, 1.0)
        return self.sat_of(joint, velocity_eps)

    def __len__(self) -> int:
        return self.t.size


# -- 1. filtering -----------------------------------------------------------------------------
def uniform(log: JointLog, max_gap: float = 5.0, source: str = "log") -> JointLog:
    """The log on a uniform time grid of its median period (linear interpolation when the
    stamps jitter by more than 0.1 %). Raises DataError on gaps longer than ``max_gap`` periods."""
    steps = np.diff(log.t)
    dt = float(np.median(steps))
    worst = int(np.argmax(steps))
    if steps[worst] > max_gap * dt:
        raise DataError(f"{source}: gap of {steps[worst]:.6g} s after t = {log.t[worst]:.6g} s "
                        f"(row {worst + 1}); the median sample period is {dt:.6g} s and gaps "
                        f"longer than {max_gap:g} periods cannot be filtered")
    if np.max(np.abs(steps - dt)) <= 1e-3 * dt:
        return log
    t = log.t[0] + dt * np.arange(int(np.floor((log.t[-1] - log.t[0]) / dt)) + 1)

    def interp(x):
        return np.column_stack([np.interp(t, log.t, x[:, i]) for i in range(x.shape[1])])

    return JointLog(t, interp(log.q), interp(log.qd), interp(log.tau))


class _TooShort(DataError):
    """A continuous log too short to filter."""


def split_at_gaps(log: JointLog, max_gap: float = 5.0) -> list[tuple[int, int]]:
    """(start, stop) row ranges of the log's continuous segments: it is cut wherever two
    consecutive stamps are more than ``max_gap`` median periods apart."""
    steps = np.diff(log.t)
    cuts = (np.flatnonzero(steps > max_gap * float(np.median(steps))) + 1).tolist()
    bounds = [0, *cuts, len(log)]
    return list(zip(bounds[:-1], bounds[1:]))


def preprocess(log: JointLog, config: FilterConfig | None = None, source: str = "log",
               velocity_eps: float = DEFAULT_VELOCITY_EPS) -> FilteredData:
    """Zero-phase filtering, qdd by Savitzky-Golay differentiation, trimming, decimation.

    The static friction sat(qd / eps) jumps at every velocity reversal; low-passing tau
    smooths that jump, so the regressor must be filtered the same way ("parallel
    filtering"): ``sat`` is the filtered sat(qd_raw / eps), not sat of the filtered qd.
    The other regressors are smooth in (q, qd, qdd) and are evaluated on filtered signals.

    A log with gaps longer than ``config.max_gap`` median periods (a robot braked and
    re-joined its trajectory; a host that stalled) is split there into continuous segments
    (:func:`split_at_gaps`), each filtered, differentiated and trimmed on its own (no filter
    runs across a cut) and the results concatenated; ``FilteredData.segments`` lists the
    segments kept, ``.dropped`` those too short to filter. Raises DataError when none is
    long enough.
    """
    cfg = config or FilterConfig()
    spans = split_at_gaps(log, cfg.max_gap)
    if len(spans) == 1:
        return _preprocess_segment(log, cfg, source, velocity_eps)
    parts, dropped, longest = [], [], 0
    for a, b in spans:
        longest = max(longest, b - a)
        if b - a < 2:
            dropped.append((float(log.t[a]), float(log.t[b - 1])))
            continue
        segment = log.slice(a, b)
        try:
            parts.append(_preprocess_segment(segment, cfg, f"{source} [{a + 1}, {b}]", velocity_eps))
        except _TooShort:
            dropped.append((float(log.t[a]), float(log.t[b - 1])))
    if not parts:
        dt = log.dt
        raise DataError(f"{source}: {len(spans)} continuous segments (cut at gaps longer than {cfg.max_gap:g} "
                        f"periods of {dt:.6g} s), the longest {longest} samples ({longest * dt:.3g} s): too few "
                        f"to filter; need a segment of well over {2 * cfg.trim + cfg.savgol_window:.3g} s")
    return _concatenate(parts, tuple(dropped))


def _concatenate(parts: list[FilteredData], dropped: tuple) -> FilteredData:
    """One FilteredData of the segments' (in time order); the static regressor for another eps
    is each segment's, filtered on its own."""
    def cat(name):
        return np.concatenate([getattr(p, name) for p in parts])

    def sat_of(joint: int, eps: float) -> np.ndarray:
        return np.concatenate([p.static_column(joint, eps) for p in parts])

    segments = tuple(s for p in parts for s in p.segments)
    return FilteredData(cat("t"), cat("q"), cat("qd"), cat("qdd"), cat("tau"), cat("sat"), cat("speed_floor"),
                        parts[0].velocity_eps, sat_of, segments, dropped)


def _preprocess_segment(log: JointLog, cfg: FilterConfig, source: str, velocity_eps: float) -> FilteredData:
    """:func:`preprocess` of one continuous log (gaps of at most ``cfg.max_gap`` periods)."""
    log = uniform(log, cfg.max_gap, source)
    dt = log.dt
    rate = 1.0 / dt
    if cfg.cutoff_hz >= 0.45 * rate:
        raise ConfigError("filter.cutoff_hz", cfg.cutoff_hz,
                          f"must be < 0.45 x the sample rate ({0.45 * rate:g} Hz for this log)")
    window = int(round(cfg.savgol_window / dt)) | 1
    window = max(window, cfg.savgol_order + 2 | 1)
    trim = int(round(cfg.trim / dt))
    b, a = signal.butter(cfg.order, cfg.cutoff_hz / (0.5 * rate))
    padlen = 3 * max(len(a), len(b))
    if len(log) <= max(2 * trim + window, padlen + 1) + 10:
        raise _TooShort(f"{source}: {len(log)} samples ({len(log) * dt:.3g} s) are too few to "
                        f"filter; need well over {2 * cfg.trim + cfg.savgol_window:.3g} s of data")

    def smooth(x, deriv=0):
        y = signal.filtfilt(b, a, x, axis=0)
        return signal.savgol_filter(y, window, cfg.savgol_order, deriv=deriv, delta=dt, axis=0)

    q = smooth(log.q)
    qd = smooth(log.qd)
    qdd = smooth(log.qd, deriv=1)
    tau_log = log.tau
    if cfg.torque_delay != 0.0:  # tau_true(t) = tau_logged(t + delay)
        tau_log = np.column_stack([np.interp(log.t + cfg.torque_delay, log.t, log.tau[:, i])
                                   for i in range(log.n)])
    tau = smooth(tau_log)
    sat = smooth(np.clip(log.qd / velocity_eps, -1.0, 1.0))
    raw_qd = log.qd
    # smallest raw |qd| within the filter's support (+- 0.5 / cutoff): a sample whose window
    # contains a velocity reversal mixes stiction into the filtered torque
    half = int(np.ceil(0.5 / cfg.cutoff_hz / dt))
    floor = ndimage.minimum_filter1d(np.abs(log.qd), 2 * half + 1, axis=0, mode="nearest")
    step = max(1, int(round(rate / cfg.fit_rate_hz)))
    keep = slice(trim, len(log) - trim, step)

    def sat_of(joint: int, eps: float) -> np.ndarray:
        return smooth(np.clip(raw_qd[:, joint] / eps, -1.0, 1.0))[keep]

    t = log.t[keep].copy()
    return FilteredData(t, q[keep], qd[keep], qdd[keep], tau[keep], sat[keep],
                        floor[keep], float(velocity_eps), sat_of, ((float(t[0]), float(t[-1])),))


# -- model evaluation -------------------------------------------------------------------------
def rigid_body_torque(model: RobotModel, data: FilteredData) -> np.ndarray:
    """B qdd + C qd + G [N m] (armature included, no friction) for every sample (N, n)."""
    pm = model.pin_model
    pdata = model.new_data()
    out = np.empty_like(data.tau)
    for k in range(len(data)):
        out[k] = pin.rnea(pm, pdata, model.configuration(data.q[k]), data.qd[k], data.qdd[k])
    return out


def _nnls_friction(y: np.ndarray, qd: np.ndarray, sat: np.ndarray) -> tuple[np.ndarray, float]:
    """NNLS of [Fv, Fs] on y = Fv qd + Fs sat; returns (x, residual norm [N m])."""
    return optimize.nnls(np.column_stack([qd, sat]), y)


def fit_transition(y: np.ndarray, qd: np.ndarray, static_column: Callable[[float], np.ndarray],
                   bounds: tuple[float, float], prior: float, grid: int = 25,
                   tolerance: float = 1e-3) -> tuple[float, float, float, float]:
    """Per joint: (Fv, Fs, eps, rms) of y ~ Fv qd + Fs sat(qd / eps), eps [rad/s] fitted.

    For a given eps the law is linear in (Fv, Fs) >= 0 (NNLS); eps is found derivative-free:
    a log-spaced grid of ``grid`` values over ``bounds``, then a bounded Brent search
    (``scipy.optimize.minimize_scalar``) in log eps between the best grid point's neighbours.
    Where the data cannot tell eps values apart (a plateau: more than three grid steps within
    ``tolerance``, relative, of the best cost; e.g. every sample faster than eps, or no static
    term at all), the plateau's value nearest ``prior`` (in log) is kept.
    ``static_column(eps)`` is the static regressor for that eps, filtered like y.
    """
    lo, hi = np.log(bounds[0]), np.log(bounds[1])
    logs = np.linspace(lo, hi, grid)

    def cost(log_eps: float) -> float:
        return _nnls_friction(y, qd, static_column(float(np.exp(log_eps))))[1]

    costs = np.array([cost(e) for e in logs])
    best = int(np.argmin(costs))
    log_eps, best_cost = logs[best], costs[best]
    a, b = logs[max(best - 1, 0)], logs[min(best + 1, grid - 1)]
    sol = optimize.minimize_scalar(cost, bounds=(a, b), method="bounded", options={"xatol": 1e-3})
    if sol.fun < best_cost:
        log_eps, best_cost = float(sol.x), float(sol.fun)
    # a plateau (more than the refined bracket within tolerance): the data cannot tell
    near = np.flatnonzero(costs <= best_cost * (1.0 + tolerance) + 1e-12)
    if near.size and near.max() - near.min() >= 3:
        log_eps = float(np.clip(np.log(prior), logs[near.min()], logs[near.max()]))
    eps = float(np.exp(log_eps))
    x, norm = _nnls_friction(y, qd, static_column(eps))
    return float(x[0]), float(x[1]), eps, float(norm / np.sqrt(y.size))


def _fit_friction(residual: np.ndarray, data: FilteredData, eps, min_speed: float,
                  transition: "TransitionFit | None" = None):
    """Per-joint NNLS of [Fv, Fs] on ``residual`` = tau - rigid-body part; returns
    (viscous, static, eps (n,) [rad/s], rms of the fit per joint [N m]).

    With ``transition``, each joint's eps is fitted too (:func:`fit_transition`) on its
    samples faster than ``transition.min_speed``; otherwise eps is kept (one value or per joint)
    and the samples faster than ``min_speed`` are fitted."""
    qd = data.qd
    n = qd.shape[1]
    fv, fs, rms = np.zeros(n), np.zeros(n), np.zeros(n)
    eps = np.broadcast_to(np.asarray(eps, dtype=float), (n,)).copy()
    floor = transition.min_speed if transition is not None else min_speed
    mask = data.fit_mask(floor)
    for i in range(n):
        rows = mask[:, i]
        if rows.sum() < 10:
            raise DataError(f"joint {i + 1} moves faster than {floor:g} rad/s in only "
                            f"{int(rows.sum())} samples: the data do not excite its friction")
        y = residual[rows, i]
        if transition is not None:
            fv[i], fs[i], eps[i], rms[i] = fit_transition(
                y, qd[rows, i], lambda e, i=i, rows=rows: data.static_column(i, e)[rows],
                transition.bounds, transition.prior, transition.grid)
            continue
        x, norm = _nnls_friction(y, qd[rows, i], data.static_column(i, float(eps[i]))[rows])
        fv[i], fs[i] = x
        rms[i] = norm / np.sqrt(rows.sum())
    return fv, fs, eps, rms


def identify_friction(model: RobotModel, data: FilteredData, velocity_eps: float = DEFAULT_VELOCITY_EPS,
                      min_speed: float = 0.05, transition: TransitionFit | None = None) -> FrictionParameters:
    """The paper's identification (Sec. 2): NNLS of viscous and static coefficients per joint
    on tau - (B qdd + C qd + G) of the model's (nominal) rigid-body parameters; with
    ``transition`` each joint's eps is fitted too."""
    residual = data.tau - rigid_body_torque(model, data)
    fv, fs, eps, _ = _fit_friction(residual, data, velocity_eps, min_speed, transition)
    return FrictionParameters(fv, fs, velocity_eps if transition is None else eps)


@dataclass(frozen=True)
class IdentificationResult:
    """What :func:`identify` found.

    Attributes:
        method: the method used.
        friction: identified FrictionParameters (consistent with ``inertia``).
        inertia: identified InertialParameters (None for method "friction").
        nominal_inertia: the model's parameters before identification.
        fit_rms: [N m] per joint RMS of the fit residual on the identification data.
        projected: per body, whether the plausibility projection changed it.
        samples: number of filtered samples used.
    """

    method: str
    friction: FrictionParameters
    inertia: InertialParameters | None
    nominal_inertia: InertialParameters
    fit_rms: np.ndarray
    projected: np.ndarray
    samples: int

    def model(self, model: RobotModel) -> RobotModel:
        """The model to use with these parameters: a copy with the identified inertias (or
        ``model`` itself for method "friction")."""
        return model if self.inertia is None else apply_inertial_parameters(model, self.inertia)


def _prior_scales(theta: np.ndarray, length: float) -> np.ndarray:
    """Per-parameter scale of one body: mass, first moments, second moments."""
    m = max(abs(theta[0]), 1e-3)
    first = np.maximum(np.abs(theta[1:4]), m * length)
    inertia_scale = max(abs(theta[4]) + abs(theta[6]) + abs(theta[9]), 3.0 * m * length ** 2) / 3.0
    return np.concatenate([[m], first, np.full(6, inertia_scale)])


def identify(model: RobotModel, data: FilteredData,
             config: IdentificationConfig | None = None) -> IdentificationResult:
    """Identify friction (and, for method "friction+inertia", the inertial parameters)."""
    cfg = config or IdentificationConfig()
    n, eps = model.n, cfg.velocity_eps
    nominal = InertialParameters.of_model(model)
    residual = data.tau - rigid_body_torque(model, data)
    fv, fs, eps_fit, rms = _fit_friction(residual, data, eps, cfg.min_speed, cfg.transition)
    if cfg.transition is not None:
        eps = eps_fit
    if cfg.method == "friction":
        return IdentificationResult("friction", FrictionParameters(fv, fs, eps), None, nominal, rms,
                                    np.zeros(n, dtype=bool), len(data))

    # joint weighted, regularised least squares on [theta (10 n), Fv (n), Fs (n), armature (n)]
    pm, pdata = model.pin_model, model.new_data()
    N = len(data)
    nt = 10 * n
    armature0 = np.asarray(model.armature)
    lin, sat = data.qd, data.static_regressor(eps)
    sigma = np.maximum(rms, 1e-3 * np.asarray(model.tau_max))  # per-joint residual scale [N m]
    mask = data.fit_mask(cfg.min_speed)                         # (N, n) rows kept
    rows = int(mask.sum())
    p = nt + 3 * n
    A = np.zeros((rows + nt + n, p))
    y = np.zeros(rows + nt + n)
    at = 0
    for k in range(N):
        Y = pin.computeJointTorqueRegressor(pm, pdata, model.configuration(data.q[k]), data.qd[k],
                                            data.qdd[k])
        keep = np.flatnonzero(mask[k])
        if not keep.size:
            continue
        w = 1.0 / sigma[keep]
        block = np.arange(at, at + keep.size)
        A[block, :nt] = Y[keep] * w[:, None]
        A[block, nt + keep] = lin[k, keep] * w          # pairwise (row, column) indices
        A[block, nt + n + keep] = sat[k, keep] * w
        A[block, nt + 2 * n + keep] = data.qdd[k, keep] * w
        y[block] = data.tau[k, keep] * w
        at += keep.size
    theta0 = nominal.vector
    scales = np.concatenate([_prior_scales(t, cfg.length_scale) for t in nominal.theta])
    prior_w = 1.0 / (cfg.prior_std * scales)
    A[rows:rows + nt, :nt] = np.diag(prior_w)
    y[rows:rows + nt] = prior_w * theta0
    # the armature's prior: the model's (often a default from the effort limit) within a factor ~2
    armature_w = 1.0 / (cfg.armature_prior_std * np.maximum(armature0, ARMATURE_FLOOR))
    A[rows + nt:, nt + 2 * n:] = np.diag(armature_w)
    y[rows + nt:] = armature_w * armature0
    lower = np.concatenate([np.full(nt, -np.inf), np.zeros(3 * n)])
    upper = np.full(p, np.inf)
    # Reduce to the square root of the normal equations, once: |A x - y|^2 = |R x - z|^2 + c
    # with R^T R = A^T A, R^T z = A^T y (all later work is on p x p matrices; p = 13 n).
    # Columns are scaled first (parameters span orders of magnitude).
    col = np.linalg.norm(A, axis=0)
    col[col == 0.0] = 1.0
    As = A / col
    H = As.T @ As
    R = linalg.cholesky(H + 1e-12 * np.trace(H) / H.shape[0] * np.eye(H.shape[0]), lower=False)
    z = linalg.solve_triangular(R, As.T @ y, trans="T")
    sol = optimize.lsq_linear(R, z, bounds=(lower * col, upper * col), method="bvls")
    x = sol.x / col
    theta = x[:nt].reshape(n, 10)
    projected = np.array([not is_plausible(t) for t in theta])
    if projected.any():
        theta, x = _plausible_fit(R * col, z, x, n, cfg.length_scale)   # R acts on x * col
    armature = np.maximum(x[nt + 2 * n:], 0.0)
    inertia = InertialParameters(tuple(model.joint_names), theta, model.name, armature)
    corrected = apply_inertial_parameters(model, inertia)
    residual = data.tau - rigid_body_torque(corrected, data)
    fv, fs, eps_fit, rms = _fit_friction(residual, data, eps, cfg.min_speed, cfg.transition)
    if cfg.transition is not None:
        eps = eps_fit
    return IdentificationResult("friction+inertia", FrictionParameters(fv, fs, eps), inertia, nominal,
                                rms, projected, len(data))


def _plausible_fit(R: np.ndarray, z: np.ndarray, x: np.ndarray, n: int, length: float) -> np.ndarray:
    """The same least squares, |R x - z|^2, with every body constrained to be plausible.

    Each body is parametrised by the Cholesky factor of its pseudo-inertia
    (:func:`~leadthrough.estimation.inertia.from_cholesky`, plausible by construction) and the
    problem is solved by bounded non-linear least squares (friction and armature >= 0), starting
    from the projection of the unconstrained solution. Returns (theta (n, 10), all parameters)."""
    nt = 10 * n
    theta0 = x[:nt].reshape(n, 10)
    phi0 = np.concatenate([to_cholesky(project_plausible(t, length), length) for t in theta0])
    f0 = np.maximum(x[nt:], 0.0)
    start = np.concatenate([phi0, f0])

    def unpack(v):
        return np.concatenate([from_cholesky(v[10 * j:10 * j + 10], length) for j in range(n)])

    def residual(v):
        return R @ np.concatenate([unpack(v[:nt]), v[nt:]]) - z

    def jacobian(v):
        D = np.zeros((nt, nt))
        for j in range(n):
            D[10 * j:10 * j + 10, 10 * j:10 * j + 10] = cholesky_jacobian(v[10 * j:10 * j + 10], length)
        return np.hstack([R[:, :nt] @ D, R[:, nt:]])

    lower = np.concatenate([np.full(nt, -np.inf), np.zeros(len(x) - nt)])
    sol = optimize.least_squares(residual, start, jac=jacobian, bounds=(lower, np.inf), method="trf",
                                 x_scale="jac", xtol=1e-10, ftol=1e-10, max_nfev=100)
    # the optimum may sit on the boundary (a Cholesky diagonal driven to its clip, i.e. a
    # singular pseudo-inertia); keep every body strictly inside the plausible set
    theta = np.array([project_plausible(theta, length) for theta in unpack(sol.x[:nt]).reshape(n, 10)])
    return theta, np.concatenate([theta.reshape(-1), sol.x[nt:]])


# -- 4. validation (Table 2) ------------------------------------------------------------------
@dataclass(frozen=True)
class TorqueErrorTable:
    """The paper's Table 2: per joint, statistics of e = tau_measured - tau_model in % of
    the joint's maximum torque.

    Attributes:
        joints: joint names.
        mean_pct, max_pct, std_pct: mean error, max |error|, std of the error [% of tau_max].
        rms: [N m] RMS of the error per joint.
        tau_max: [N m] the normalisation.
    """

    joints: tuple[str, ...]
    mean_pct: np.ndarray
    max_pct: np.ndarray
    std_pct: np.ndarray
    rms: np.ndarray
    tau_max: np.ndarray

    def as_dict(self) -> dict:
        return {"joints": list(self.joints), "mean_pct": self.mean_pct.tolist(),
                "max_abs_pct": self.max_pct.tolist(), "std_pct": self.std_pct.tolist(),
                "rms_Nm": self.rms.tolist(), "tau_max_Nm": self.tau_max.tolist()}

    def markdown(self) -> str:
        lines = ["| joint | avg. error [%] | max \\|error\\| [%] | std. deviation [%] | RMS [N m] |",
                 "| --- | ---: | ---: | ---: | ---: |"]
        for i, name in enumerate(self.joints):
            lines.append(f"| {i + 1} ({name}) | {self.mean_pct[i]:+.3f} | {self.max_pct[i]:.3f} | "
                         f"{self.std_pct[i]:.3f} | {self.rms[i]:.3f} |")
        return "\n".join(lines)


def torque_error(model: RobotModel, friction: FrictionParameters, data: FilteredData) -> np.ndarray:
    """tau_measured - (B qdd + C qd + G + F) [N m] per sample (N, n)."""
    friction_torque = (friction.viscous * data.qd
                       + friction.static * data.static_regressor(friction.velocity_eps))
    return data.tau - rigid_body_torque(model, data) - friction_torque


def validation_table(model: RobotModel, friction: FrictionParameters, data: FilteredData) -> TorqueErrorTable:
    """Table 2 of the paper for ``model`` + ``friction`` on (validation) ``data``."""
    err = torque_error(model, friction, data)
    tau_max = np.asarray(model.tau_max, dtype=float)
    pct = 100.0 * err / tau_max
    return TorqueErrorTable(tuple(model.joint_names), pct.mean(axis=0), np.abs(pct).max(axis=0),
                            pct.std(axis=0), np.sqrt((err ** 2).mean(axis=0)), tau_max)
