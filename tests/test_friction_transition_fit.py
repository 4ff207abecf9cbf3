"""Fitting each joint's transition velocity eps of F = Fv qd + Fs sat(qd / eps) (identification).

Synthetic data: the static regressor is sat(qd / eps) exactly (no filter), torques with
white noise. The derivative-free fit (log grid + bounded Brent, NNLS inside) must recover
(Fv, Fs, eps) within the stated tolerances wherever the data resolve eps, and keep the prior
where they cannot (every sample faster than eps)."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from leadthrough.errors import ConfigError
from leadthrough.estimation.identification import TransitionFit, fit_transition

BOUNDS = (1e-3, 5.0)


def _speeds(rng, n=3000, top=3.0):
    """Speeds spread log-uniformly from 1 mrad/s to ``top``, both signs."""
    return rng.choice([-1.0, 1.0], n) * np.exp(rng.uniform(np.log(1e-3), np.log(top), n))


def _fit(qd, y, prior=0.01):
    return fit_transition(y, qd, lambda e: np.clip(qd / e, -1.0, 1.0), BOUNDS, prior)


def test_known_parameters_are_recovered_within_one_percent():
    rng = np.random.default_rng(3)
    qd = _speeds(rng)
    fv, fs, eps = 0.31, 0.52, 0.09
    y = fv * qd + fs * np.clip(qd / eps, -1, 1) + rng.normal(0, 0.005, qd.size)
    fv_hat, fs_hat, eps_hat, rms = _fit(qd, y)
    assert fv_hat == pytest.approx(fv, rel=0.01)
    assert fs_hat == pytest.approx(fs, rel=0.01)
    assert eps_hat == pytest.approx(eps, rel=0.02)
    assert rms == pytest.approx(0.005, rel=0.1)


@settings(max_examples=40, deadline=None)
@given(fv=st.floats(0.0, 2.0), fs=st.floats(0.05, 3.0), log_eps=st.floats(np.log(3e-3), np.log(1.0)),
       seed=st.integers(0, 2 ** 16))
def test_random_parameters_are_recovered(fv, fs, log_eps, seed):
    """Noise 1 % of Fs, speeds 1 mrad/s to 3 rad/s (>= 3 eps): Fs and eps within 5 %, Fv
    within 0.02 + 2 % [N m s/rad]."""
    eps = float(np.exp(log_eps))
    rng = np.random.default_rng(seed)
    qd = _speeds(rng)
    y = fv * qd + fs * np.clip(qd / eps, -1, 1) + rng.normal(0, 0.01 * fs, qd.size)
    fv_hat, fs_hat, eps_hat, _ = _fit(qd, y)
    assert fs_hat == pytest.approx(fs, rel=0.05)
    assert eps_hat == pytest.approx(eps, rel=0.05)
    assert abs(fv_hat - fv) <= 0.02 + 0.02 * fv


def test_the_prior_is_kept_where_every_sample_is_faster_than_eps():
    rng = np.random.default_rng(1)
    qd = rng.choice([-1.0, 1.0], 2000) * rng.uniform(0.05, 2.0, 2000)
    y = 0.2 * qd + 1.5 * np.sign(qd) + rng.normal(0, 1e-3, qd.size)   # true eps 0 (Coulomb)
    fv_hat, fs_hat, eps_hat, _ = _fit(qd, y, prior=0.01)
    assert fs_hat == pytest.approx(1.5, rel=1e-3)
    assert fv_hat == pytest.approx(0.2, rel=1e-2)
    assert eps_hat == pytest.approx(0.01, rel=0.2)   # the grid point nearest the prior


def test_the_fit_beats_the_fixed_width_law_on_a_wide_transition():
    """A 1 rad/s wide transition (the UR10 wrist's frictionloss) fitted with eps fixed at
    0.01 rad/s turns most of Fs into viscous friction; the fitted eps does not."""
    rng = np.random.default_rng(2)
    qd = _speeds(rng)
    y = 0.31 * qd + 0.52 * np.clip(qd / 1.07, -1, 1) + rng.normal(0, 0.01, qd.size)
    fixed = fit_transition(y, qd, lambda e: np.clip(qd / e, -1, 1), (0.01, 0.0100001), 0.01)
    fitted = _fit(qd, y)
    assert fixed[1] < 0.3 and fitted[1] == pytest.approx(0.52, rel=0.02)
    assert fitted[3] < 0.5 * fixed[3]


@pytest.mark.parametrize("kwargs, message", [
    ({"bounds": (0.1, 0.01)}, r"identification.transition.bounds = \(0.1, 0.01\): must be increasing"),
    ({"bounds": (0.0, 1.0)}, r"identification.transition.bounds\[0\] = 0.0"),
    ({"grid": 2}, r"identification.transition.grid = 2"),
])
def test_bad_transition_settings_name_the_field(kwargs, message):
    with pytest.raises(ConfigError, match=message):
        TransitionFit(**kwargs)
