"""Friction and inertial-parameter identification on the simulated robot (Secs. 2, 4.1)."""

import json

import numpy as np
import pinocchio as pin
import pytest

from leadthrough.cli import main
from leadthrough.errors import ConfigError, DataError
from leadthrough.estimation import (ExcitationConfig, FilterConfig, FourierExcitation, IdentificationConfig,
                                    InertialParameters, JointLog, apply_inertial_parameters, identify, is_plausible,
                                    preprocess, project_plausible, validation_table)
from leadthrough.estimation.inertia import pseudo_inertia
from leadthrough.sim.record import record_trajectory
from leadthrough.robot import FrictionParameters
from leadthrough.sim import Plant, PlantConfig

from conftest import random_configurations
from leadthrough.io.friction_file import load_friction
from leadthrough.io.joint_log_csv import write_csv
from leadthrough.io.inertia_file import load_inertia, save_inertia

VISCOUS = np.array([0.5, 0.5, 0.5, 0.5, 0.3, 0.3, 0.2])
STATIC = np.array([0.8, 0.8, 0.6, 0.6, 0.4, 0.4, 0.3])
DELAY = FilterConfig(torque_delay=0.5e-3)    # the plant logs last period's torque


def simulate(model, inertia_error, seed):
    plant = Plant(model, PlantConfig(viscous=VISCOUS, static=STATIC, torque_noise=0.05,
                                     inertia_error=inertia_error, seed=seed))
    excitation = ExcitationConfig(seed=seed)
    log = record_trajectory(plant, FourierExcitation(model, excitation))
    validation = record_trajectory(plant, FourierExcitation(model, excitation.validation()))
    return log, validation


@pytest.fixture(scope="module")
def exact_inertia_logs(panda):
    return simulate(panda, 0.0, seed=4)


@pytest.fixture(scope="module")
def biased_inertia_logs(panda):
    return simulate(panda, 0.05, seed=1)


def test_excitation_respects_the_limits_and_starts_and_ends_at_rest(panda):
    cfg = ExcitationConfig(seed=3)
    exc = FourierExcitation(panda, cfg)
    peaks = exc.peaks(dt=1e-3)
    assert np.all(peaks["qd"] <= cfg.speed_fraction * panda.qd_max + 1e-9)
    assert np.all(peaks["qdd"] <= cfg.acceleration_fraction * panda.qdd_max + 1e-9)
    t = np.arange(0.0, exc.duration, 1e-3)
    q, qd, qdd = exc.evaluate(t)
    assert np.all(q >= panda.q_min + cfg.limit_margin - 1e-9) and np.all(q <= panda.q_max - cfg.limit_margin + 1e-9)
    assert np.all(np.abs(q - panda.home) <= cfg.amplitude_max + 1e-9)
    for end in (0.0, exc.duration):
        q_end, qd_end, qdd_end = exc.evaluate(end)
        assert np.allclose(q_end, panda.home, atol=1e-12) and np.allclose(qd_end, 0, atol=1e-12)
        assert np.allclose(qdd_end, 0, atol=1e-9)
    # derivatives are exact: compare with finite differences
    h = 1e-6
    for tk in (1.3, 7.7, 12.1):
        qa, qda, _ = exc.evaluate(tk - h)
        qb, qdb, _ = exc.evaluate(tk + h)
        _, qd_mid, qdd_mid = exc.evaluate(tk)
        assert np.allclose((qb - qa) / (2 * h), qd_mid, atol=1e-6)
        assert np.allclose((qdb - qda) / (2 * h), qdd_mid, atol=1e-5)
    # both slow and fast speeds are excited; the slow part peaks at slow_speed
    lo, hi = exc.slow_window()
    slow = (t > lo) & (t < hi)
    assert np.allclose(np.abs(qd[slow]).max(axis=0), cfg.slow_speed, rtol=0.1)
    assert np.all(np.mean((np.abs(qd) > 0.05) & (np.abs(qd) < 0.1), axis=0) > 0.05)
    other = FourierExcitation(panda, cfg.validation())
    assert not np.allclose(other.evaluate(3.0)[0], exc.evaluate(3.0)[0])


def test_friction_is_recovered_within_10_percent_from_noisy_data(panda, exact_inertia_logs):
    log, _ = exact_inertia_logs
    data = preprocess(log, DELAY)
    result = identify(panda, data, IdentificationConfig(method="friction", filter=DELAY))
    assert np.all(np.abs(result.friction.viscous / VISCOUS - 1.0) < 0.10)
    assert np.all(np.abs(result.friction.static / STATIC - 1.0) < 0.10)
    assert result.inertia is None and result.model(panda) is panda


def cut(log, spans):
    """The log without the samples whose t [s] falls in one of ``spans`` ((from, to), ...)."""
    keep = np.ones(len(log), dtype=bool)
    for a, b in spans:
        keep &= ~((log.t >= a) & (log.t < b))
    return JointLog(log.t[keep], log.q[keep], log.qd[keep], log.tau[keep]), keep


def test_a_log_cut_in_two_places_identifies_what_the_whole_log_does(panda, exact_inertia_logs):
    """Segments (a robot that braked and re-joined its trajectory): the log is cut at each gap
    longer than max_gap periods, each segment filtered on its own; the friction identified
    differs from the uncut log's by less than 3 % (Fv, Fs) and 10 % (eps), and stays within
    10 % of the truth. No filtered sample lies within ``trim`` of a cut."""
    log, _ = exact_inertia_logs
    T = log.t[-1] - log.t[0]
    gaps = [(log.t[0] + 0.3 * T, log.t[0] + 0.3 * T + 0.1), (log.t[0] + 0.6 * T, log.t[0] + 0.6 * T + 0.25)]
    pieces, _ = cut(log, gaps)
    whole = identify(panda, preprocess(log, DELAY), IdentificationConfig(method="friction", filter=DELAY)).friction
    data = preprocess(pieces, DELAY)
    assert len(data.segments) == 3 and data.dropped == ()
    part = identify(panda, data, IdentificationConfig(method="friction", filter=DELAY)).friction
    np.testing.assert_allclose(part.viscous, whole.viscous, rtol=0.03)
    np.testing.assert_allclose(part.static, whole.static, rtol=0.03)
    np.testing.assert_allclose(part.eps_per_joint, whole.eps_per_joint, rtol=0.10)
    assert np.all(np.abs(part.viscous / VISCOUS - 1.0) < 0.10)
    assert np.all(np.abs(part.static / STATIC - 1.0) < 0.10)
    # trimmed at every edge: nothing within trim of a cut (nor of the log's ends)
    trim, dt = DELAY.trim, log.dt
    edges = [(log.t[0], log.t[0])] + [(pieces.t[pieces.t < a][-1], pieces.t[pieces.t >= b][0]) for a, b in gaps] \
        + [(log.t[-1], log.t[-1])]
    for before, after in edges:
        inside = (data.t > before - trim + 0.5 * dt) & (data.t < after + trim - 0.5 * dt)
        assert not inside.any(), (before, after, data.t[inside])
    assert np.all(np.diff(data.t) > 0)


def test_a_segment_too_short_to_filter_is_dropped_and_listed(panda):
    exc = FourierExcitation(panda, ExcitationConfig(fast_duration=3.0, slow_duration=0.0, crawl_duration=0.0))
    t = np.arange(0.0, exc.duration, 1e-3)
    q, qd, qdd = exc.evaluate(t)
    tau = np.array([panda.inverse_dynamics(a, b, c, panda.friction) for a, b, c in zip(q, qd, qdd)])
    log, keep = cut(JointLog(t, q, qd, tau), [(1.0, 1.05), (1.45, 1.5)])   # 0.4 s between the cuts
    data = preprocess(log)
    assert data.dropped == ((pytest.approx(1.05, abs=1.5e-3), pytest.approx(1.45, abs=1.5e-3)),)
    assert len(data.segments) == 2
    assert not np.any((data.t > 1.0 - 0.25) & (data.t < 1.5 + 0.25))
    # the static regressor for another eps is each segment's, filtered on its own
    whole = preprocess(JointLog(t, q, qd, tau))
    first = data.t < 1.0
    rows = np.searchsorted(whole.t, data.t[first])
    assert np.allclose(whole.t[rows], data.t[first])
    np.testing.assert_allclose(data.static_column(2, 0.05)[first], whole.static_column(2, 0.05)[rows], atol=0.05)


def test_no_segment_long_enough_is_a_clear_error(panda):
    t = np.concatenate([np.arange(200) * 1e-3 + offset for offset in (0.0, 0.3, 0.6)])
    z = np.zeros((t.size, panda.n))
    with pytest.raises(DataError) as err:
        preprocess(JointLog(t, z, z, z), source="identification trajectory")
    assert str(err.value) == ("identification trajectory: 3 continuous segments (cut at gaps longer than 5 periods "
                              "of 0.001 s), the longest 200 samples (0.2 s): too few to filter; need a segment of "
                              "well over 0.531 s")


def test_each_joints_transition_velocity_is_the_simulated_frictionloss_width(panda, exact_inertia_logs):
    """MuJoCo's frictionloss is a soft constraint: in steady sliding Fs sat(qd / eps) with
    eps = Fs R / b, R = (1 - d) / d invweight0, b = 2 / (dmax timeconst) (docs/decisions.md,
    "Friction transition"). The identified eps matches it within 10 % wherever it is at least
    2 mrad/s (the crawl part resolves it), and stays below 3 mrad/s where it is sharper."""
    log, _ = exact_inertia_logs
    result = identify(panda, preprocess(log, DELAY), IdentificationConfig(method="friction", filter=DELAY))
    m = Plant(panda, PlantConfig(viscous=VISCOUS, static=STATIC)).mj_model
    dofs = [m.jnt_dofadr[m.joint(name).id] for name in panda.joint_names]
    d = m.dof_solimp[dofs, 0]
    b = 2.0 / (m.dof_solimp[dofs, 1] * m.dof_solref[dofs, 0])
    theory = STATIC * (1.0 - d) / d * m.dof_invweight0[dofs] / b
    eps = result.friction.eps_per_joint
    assert np.ptp(np.log10(theory)) > 1.0            # widths an order of magnitude apart
    wide = theory >= 2e-3
    assert wide.sum() >= 4 and (~wide).any()
    np.testing.assert_allclose(eps[wide], theory[wide], rtol=0.10, err_msg=str((eps, theory)))
    assert np.all(eps[~wide] < 3e-3), (eps, theory)


def test_inertial_correction_reduces_the_gravity_error(panda, biased_inertia_logs):
    log, validation = biased_inertia_logs
    data = preprocess(log, DELAY)
    result = identify(panda, data, IdentificationConfig(filter=DELAY))
    assert result.method == "friction+inertia"
    assert all(is_plausible(theta) for theta in result.inertia.theta)
    corrected = result.model(panda)
    truth = Plant(panda, PlantConfig(inertia_error=0.05, seed=1))       # the same seeded truth
    qs = random_configurations(panda, 30, seed=9)
    qs = np.clip(qs, panda.q_min + 0.05, panda.q_max - 0.05)
    zero = np.zeros(7)
    g_true = np.array([truth.true_dynamics(q, zero, zero) for q in qs])
    err_nominal = np.array([panda.gravity(q) for q in qs]) - g_true
    err_corrected = np.array([corrected.gravity(q) for q in qs]) - g_true
    rms_nominal = np.sqrt(np.mean(err_nominal ** 2))
    rms_corrected = np.sqrt(np.mean(err_corrected ** 2))
    assert rms_nominal > 0.05                     # 5 % inertia error is visible ...
    assert rms_corrected < 0.2 * rms_nominal      # ... and the correction removes most of it
    # friction identified jointly stays within 10 % despite the inertia error
    assert np.all(np.abs(result.friction.viscous / VISCOUS - 1.0) < 0.10)
    assert np.all(np.abs(result.friction.static / STATIC - 1.0) < 0.10)
    # Table 2 on the other trajectory: the correction removes the mean error of the shoulder
    val = preprocess(validation, DELAY)
    paper = identify(panda, data, IdentificationConfig(method="friction", filter=DELAY))
    before = validation_table(panda, paper.friction, val)
    after = validation_table(corrected, result.friction, val)
    assert np.all(after.rms <= 1.05 * before.rms + 1e-3) and after.rms.sum() < 0.8 * before.rms.sum()
    assert abs(after.mean_pct[1]) < 0.25 * abs(before.mean_pct[1])


def test_validation_table_is_zero_for_the_exact_model(panda):
    """Synthetic data from the model itself: the Table-2 error vanishes (up to filtering)."""
    exc = FourierExcitation(panda, ExcitationConfig(fast_duration=3.0, slow_duration=0.0))
    t = np.arange(0.0, exc.duration, 1e-3)
    q, qd, qdd = exc.evaluate(t)
    friction = FrictionParameters(VISCOUS, STATIC)
    tau = np.array([panda.inverse_dynamics(a, b, c, friction) for a, b, c in zip(q, qd, qdd)])
    data = preprocess(JointLog(t, q, qd, tau))
    table = validation_table(panda, friction, data)
    assert np.all(np.abs(table.mean_pct) < 0.02) and np.all(table.std_pct < 0.1)
    off = validation_table(panda, FrictionParameters(VISCOUS * 2, STATIC), data)
    assert np.all(off.std_pct > table.std_pct)


def test_projection_makes_a_body_plausible_and_keeps_plausible_ones(panda):
    theta = InertialParameters.of_model(panda).theta[2].copy()
    assert is_plausible(theta)
    assert np.array_equal(project_plausible(theta), theta)
    bad = theta.copy()
    bad[4] = -0.05                        # negative I_xx: violates the triangle inequality
    assert not is_plausible(bad)
    fixed = project_plausible(bad, length=0.1)
    assert is_plausible(fixed, tol=0.0)
    assert np.allclose(project_plausible(fixed, length=0.1), fixed)        # idempotent
    # the nearest plausible body (scaled pseudo-inertia, Frobenius): closer than the nominal one
    S = np.diag([10.0, 10.0, 10.0, 1.0])

    def dist(a, b):
        return np.linalg.norm(S @ (pseudo_inertia(a) - pseudo_inertia(b)) @ S)

    assert dist(fixed, bad) < dist(theta, bad)
    w = np.linalg.eigvalsh(S @ pseudo_inertia(bad) @ S)
    assert dist(fixed, bad) == pytest.approx(np.linalg.norm(w[w < 0]), rel=1e-3)


def test_inertial_parameters_round_trip_and_apply(panda, tmp_path):
    nominal = InertialParameters.of_model(panda)
    theta = nominal.theta.copy()
    theta[3] *= 1.1                       # 10 % heavier fourth body, same COM
    params = InertialParameters(nominal.joints, theta, "panda")
    path = save_inertia(params, tmp_path / "inertia.toml", method="friction+inertia")
    back = load_inertia(path, panda)
    assert np.allclose(back.theta, theta, rtol=1e-12, atol=1e-15)
    corrected = apply_inertial_parameters(panda, back)
    assert corrected is not panda
    assert corrected.pin_model.inertias[4].mass == pytest.approx(1.1 * panda.pin_model.inertias[4].mass)
    q = panda.home
    assert not np.allclose(corrected.gravity(q), panda.gravity(q))
    fresh = pin.computeGeneralizedGravity(corrected.pin_model, corrected.new_data(), q)
    assert np.allclose(corrected.gravity(q), fresh)
    assert np.allclose(InertialParameters.of_model(panda).theta, nominal.theta)   # original untouched


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_armature_is_identified_within_10_percent_when_the_model_guesses_it_wrong(name, tmp_path):
    from leadthrough.io.robot_files import load_robot

    model = load_robot(name)
    rng = np.random.default_rng(7)
    truth = np.asarray(model.armature) * rng.uniform(0.3, 0.7, model.n)   # the guess is 1.4-3x too high
    plant = Plant(model, PlantConfig(viscous=0.3, static=0.4, armature=truth, seed=3))
    log = record_trajectory(plant, FourierExcitation(model, ExcitationConfig(seed=3)))
    result = identify(model, preprocess(log, DELAY), IdentificationConfig(method="friction+inertia"))
    identified = result.inertia.armature
    assert np.all(np.abs(identified - truth) <= 0.1 * truth), (identified, truth)
    corrected = result.model(model)
    assert np.allclose(corrected.armature, identified)
    assert np.allclose(np.diag(corrected.mass_matrix(model.home)) - np.diag(model.mass_matrix(model.home)),
                       identified - model.armature, atol=0.05 * float(np.max(truth)))
    path = save_inertia(result.inertia, tmp_path / "inertia.toml")
    assert np.allclose(load_inertia(path, model).armature, identified, rtol=1e-12)


def test_armature_must_be_given_for_every_body_or_none(panda, tmp_path):
    params = InertialParameters.of_model(panda)
    text = save_inertia(params, tmp_path / "inertia.toml").read_text()
    first = text.index("armature = ")
    broken = text[:first] + text[text.index("\n", first) + 1:]
    (tmp_path / "broken.toml").write_text(broken)
    with pytest.raises(ConfigError, match=r"broken.toml: bodies = 'armature in 6 of 7 bodies': give armature "
                                          r"in every body or in none"):
        load_inertia(tmp_path / "broken.toml", panda)


def test_inertia_file_errors_name_the_field(panda, tmp_path):
    path = save_inertia(InertialParameters.of_model(panda), tmp_path / "inertia.toml")
    text = path.read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("mass = 3.", "mass = -3.", 1))
    with pytest.raises(ConfigError, match=r"^bad.toml: bodies\[2\].mass = -3.\d+: must be > 0$"):
        load_inertia(bad, panda)
    bad.write_text(text.replace('joint = "panda_joint2"', 'joint = "elbow"'))
    with pytest.raises(ConfigError, match=r"^bad.toml: bodies\[1\].joint = 'elbow': must be 'panda_joint2'"):
        load_inertia(bad, panda)
    bad.write_text(text.replace("version = 1", "version = 2"))
    with pytest.raises(ConfigError, match=r"^bad.toml: version = 2: must be 1$"):
        load_inertia(bad, panda)


def test_cli_identifies_from_a_logged_csv(panda, exact_inertia_logs, tmp_path, capsys):
    log, validation = exact_inertia_logs
    every_2nd = slice(None, None, 2)                  # a 500 Hz log, as a user might have
    log = JointLog(log.t[every_2nd], log.q[every_2nd], log.qd[every_2nd], log.tau[every_2nd])
    write_csv(tmp_path / "log.csv", log, panda.joint_names)
    write_csv(tmp_path / "val.csv", validation)
    out = tmp_path / "out"
    code = main(["identify", "--log", str(tmp_path / "log.csv"), "--validation-log", str(tmp_path / "val.csv"),
                 "--torque-delay", "0.0005", "--out", str(out), "--quiet"])
    printed = capsys.readouterr().out
    assert code == 0 and "panda_joint7" in printed and f"wrote {out / 'friction.toml'}" in printed
    friction = load_friction(out / "friction.toml", n=7)
    assert np.all(np.abs(friction.viscous / VISCOUS - 1.0) < 0.10)
    load_inertia(out / "inertia.toml", panda)
    report = json.loads((out / "validation.json").read_text())
    assert set(report["table2"]) == {"no friction", "nominal friction", "identified friction",
                                     "identified friction + inertia"}
    assert len(report["table2"]["identified friction"]["max_abs_pct"]) == 7
    assert "Table 2" in (out / "validation.md").read_text()
