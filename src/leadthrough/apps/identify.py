"""``leadthrough identify``: the identification procedure end to end (an application).

* :func:`record_trajectory`: drive the plant's servo along an excitation, log what it measures;
* :func:`identify_from_logs`: filter, identify (both methods), Table 2 on the validation log;
* :func:`evaluate_observer`: the momentum observer with nominal / identified parameters on the
  simulated robot: force error while moving and pushed with 10-30 N, bias and noise without
  push, at rest and moving;
* :func:`write_outputs`: friction.toml, inertia.toml, validation.json, validation.md.

Nothing here runs in the control loop; this is set-up time code, so it raises
:class:`~leadthrough.errors.LeadThroughError` subclasses on bad input.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from .. import _checks
from ..estimation.datalog import JointLog, LogRecorder
from ..sim.record import progress_bar as _progress, record_trajectory
from ..estimation.excitation import ExcitationConfig, FourierExcitation
from ..estimation.identification import (IdentificationConfig, IdentificationResult, TorqueErrorTable,
                                         identify, preprocess, validation_table)
from ..estimation.observer import MomentumObserver, ObserverConfig
from ..io.joint_log_csv import read_csv
from ..errors import ConfigError, DataError
from ..io.files import write_json
from ..io.friction_file import save_friction
from ..io.inertia_file import save_inertia
from ..io.output_dir import OutputDirectory
from ..robot.friction import FrictionParameters
from ..robot.model import RobotModel
from .interrupts import deferred_interrupt

IDENTIFY_FILES = ("friction.toml", "inertia.toml", "validation.json", "validation.md")

from ..sim.truth import default_friction as default_truth


@dataclass(frozen=True)
class IdentificationRun:
    """Results of :func:`identify_from_logs`."""

    results: dict[str, IdentificationResult]          # by method
    tables: dict[str, TorqueErrorTable]               # by model variant label
    identification_samples: int
    validation_samples: int
    # per log ("identification", "validation"): the continuous segments fitted and those too
    # short to filter, (first, last) t [s] each (estimation/identification.py ``preprocess``)
    segments: dict = field(default_factory=dict)


VARIANTS = ("nominal friction", "identified friction", "identified friction + inertia")


def variant_models(model: RobotModel, results: dict[str, IdentificationResult]):
    """(label, model, friction) of every parameter set compared in the report."""
    out = [("no friction", model, FrictionParameters.zero(model.n)),
           ("nominal friction", model, model.friction)]
    if "friction" in results:
        out.append(("identified friction", model, results["friction"].friction))
    if "friction+inertia" in results:
        res = results["friction+inertia"]
        out.append(("identified friction + inertia", res.model(model), res.friction))
    return out


def identify_from_logs(model: RobotModel, identification: JointLog, validation: JointLog,
                       config: IdentificationConfig | None = None, *, source: str = "log",
                       validation_source: str = "validation log") -> tuple[IdentificationRun, list]:
    """Identify with both methods on ``identification`` and build Table 2 for every variant
    on ``validation``. Returns the run and the variant list (label, model, friction)."""
    cfg = config or IdentificationConfig()
    data_id = _preprocess(identification, cfg, source)
    data_val = _preprocess(validation, cfg, validation_source)
    results = {method: identify(model, data_id, replace(cfg, method=method))
               for method in ("friction", "friction+inertia")}
    for method, result in results.items():
        _check_plausible(model, result, source, method)
    variants = variant_models(model, results)
    tables = {label: validation_table(m, f, data_val) for label, m, f in variants}
    segments = {name: {"kept": [list(s) for s in data.segments], "dropped": [list(s) for s in data.dropped]}
                for name, data in (("identification", data_id), ("validation", data_val))}
    return IdentificationRun(results, tables, len(data_id), len(data_val), segments), variants


def _preprocess(log: JointLog, cfg: IdentificationConfig, source: str):
    """The filtered log; a log sampled too slowly for the filter is the log's fault, and says so."""
    try:
        return preprocess(log, cfg.filter, source, cfg.velocity_eps)
    except ConfigError as exc:
        if exc.field != "filter.cutoff_hz":
            raise
        rate = 1.0 / log.dt if len(log) > 1 else 0.0
        raise DataError(f"{source}: sampled at {rate:.4g} Hz, too slowly for identification: the "
                        f"{cfg.filter.cutoff_hz:g} Hz low-pass filter needs more than "
                        f"{cfg.filter.cutoff_hz / 0.45:.4g} Hz") from None


def _check_plausible(model: RobotModel, result: IdentificationResult, source: str, method: str) -> None:
    """Identified friction is finite and below the joints' torque limits: anything else means
    the log does not determine it (too little motion, or values no robot produces)."""
    f = result.friction
    for name, values in (("viscous", f.viscous), ("static", f.static)):
        limit = np.asarray(model.tau_max, dtype=float) * (1.0 if name == "static" else 10.0)
        bad = np.flatnonzero(~np.isfinite(values) | (np.abs(values) > limit))
        if bad.size:
            j = int(bad[0])
            raise DataError(f"{source}: the {method} fit gives joint {model.joint_names[j]} a {name} friction "
                            f"of {values[j]:.4g}, beyond what its torque limit ({model.tau_max[j]:g} N m) allows: "
                            "the log does not determine the friction (too little motion, or implausible values)")


# -- observer evaluation ----------------------------------------------------------------------
@dataclass(frozen=True)
class ObserverEvaluationConfig:
    """Scenarios of :func:`evaluate_observer`.

    Attributes:
        rest_duration: [s] holding the home pose, nobody pushing.
        moving_duration: [s] moving along a trajectory, nobody pushing.
        pushes: number of pushes while moving.
        push_force: [N] (min, max) magnitude of each push (random direction).
        push_ramp: [s] raised-cosine rise and fall of each push.
        push_hold: [s] time each push is held at full magnitude.
        push_gap: [s] time between pushes.
        speed_fraction: peak joint speed of the trajectories, fraction of qd_max.
        settle: [s] discarded at the start of each scenario (observer start-up, 10 / K).
        seed: seed of the trajectories and pushes.
    """

    rest_duration: float = 2.0
    moving_duration: float = 5.0
    pushes: int = 3
    push_force: tuple[float, float] = (10.0, 30.0)
    push_ramp: float = 0.5
    push_hold: float = 1.5
    push_gap: float = 0.5
    speed_fraction: float = 0.25
    settle: float = 0.2
    seed: int = 7

    def __post_init__(self):
        _checks.positive("observer_evaluation.rest_duration", self.rest_duration)
        _checks.positive("observer_evaluation.moving_duration", self.moving_duration)
        _checks.integer("observer_evaluation.pushes", self.pushes, 1)
        lo, hi = _checks.vector("observer_evaluation.push_force", self.push_force, 2, minimum=0.0)
        if lo > hi:
            from ..errors import ConfigError
            raise ConfigError("observer_evaluation.push_force", list(self.push_force), "must be (min, max)")
        _checks.positive("observer_evaluation.push_ramp", self.push_ramp)
        _checks.non_negative("observer_evaluation.push_hold", self.push_hold)
        _checks.non_negative("observer_evaluation.push_gap", self.push_gap)
        _checks.in_range("observer_evaluation.speed_fraction", self.speed_fraction, 0.0, 1.0, lo_open=True)
        _checks.non_negative("observer_evaluation.settle", self.settle)
        _checks.integer("observer_evaluation.seed", self.seed, 0)


@dataclass
class ScenarioLog:
    """Measured signals and the true push of one simulated scenario."""

    name: str
    log: JointLog
    wrench: np.ndarray     # (N, 6) true wrench [N, N m] at the TCP, base axes


def push_profile(config: ObserverEvaluationConfig, t: np.ndarray, start: float) -> np.ndarray:
    """(len(t), 3) smooth pushes [N]: raised-cosine ramps, random directions and magnitudes."""
    rng = np.random.default_rng(config.seed)
    out = np.zeros((t.size, 3))
    period = 2 * config.push_ramp + config.push_hold + config.push_gap
    for i in range(config.pushes):
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        magnitude = rng.uniform(*config.push_force)
        t0 = start + i * period
        up = np.clip((t - t0) / config.push_ramp, 0.0, 1.0)
        down = np.clip((t - (t0 + config.push_ramp + config.push_hold)) / config.push_ramp, 0.0, 1.0)
        level = 0.5 * (1.0 - np.cos(np.pi * up)) - 0.5 * (1.0 - np.cos(np.pi * down))
        out += level[:, None] * magnitude * direction[None, :]
    return out


def simulate_scenarios(model: RobotModel, plant, config: ObserverEvaluationConfig | None = None, *,
                       progress: bool = False) -> list[ScenarioLog]:
    """Simulate: at rest (no push), moving (no push), moving and pushed."""
    cfg = config or ObserverEvaluationConfig()
    dt = plant.dt
    out = []
    # at rest
    steps = int(round(cfg.rest_duration / dt))
    plant.reset(model.home)
    rec = LogRecorder(model.n, steps)
    bar = _progress(steps, "observer: at rest", progress)
    for k in range(steps):
        s = plant.step()
        rec.append(s.t, s.q, s.qd, s.tau)
        if k % 500 == 499:
            bar.update(500)
    bar.close()
    out.append(ScenarioLog("at rest", rec.log(), np.zeros((steps, 6))))
    period = 2 * cfg.push_ramp + cfg.push_hold + cfg.push_gap
    for name, duration, pushed, seed in (("moving", cfg.moving_duration, False, cfg.seed + 1),
                                         ("moving, pushed", cfg.pushes * period + 1.0, True, cfg.seed + 2)):
        exc = FourierExcitation(model, ExcitationConfig(fast_duration=duration, slow_duration=0.0,
                                                        speed_fraction=cfg.speed_fraction,
                                                        acceleration_fraction=0.3, seed=seed))
        steps = int(round(exc.duration / dt))
        times = np.arange(steps) * dt
        q_ref, qd_ref, qdd_ref = exc.evaluate(times)
        force = push_profile(cfg, times, 0.5) if pushed else np.zeros((steps, 3))
        plant.reset(q_ref[0])
        rec = LogRecorder(model.n, steps)
        zero = np.zeros(3)
        bar = _progress(steps, f"observer: {name}", progress)
        for k in range(steps):
            plant.set_reference(q_ref[k], qd_ref[k], qdd_ref[k])
            plant.set_wrench(force[k], zero)
            s = plant.step()
            rec.append(s.t, s.q, s.qd, s.tau)
            if k % 500 == 499:
                bar.update(500)
        bar.close()
        out.append(ScenarioLog(name, rec.log(), np.column_stack([force, np.zeros((steps, 3))])))
    return out


def run_observer(model: RobotModel, friction, log: JointLog, dt: float,
                 config: ObserverConfig | None = None) -> tuple[np.ndarray, float]:
    """The observer over a log: (N, 6) wrench estimates and the mean time per update [s]."""
    obs = MomentumObserver(model, dt, friction, config)
    out = np.empty((len(log), 6))
    obs.reset(log.q[0], log.qd[0])
    start = time.perf_counter()
    for k in range(len(log)):
        out[k] = obs.update(log.q[k], log.qd[k], log.tau[k])
    elapsed = time.perf_counter() - start
    return out, elapsed / len(log)


def _first_order(x: np.ndarray, gain: float, dt: float) -> np.ndarray:
    """y_k = (y_{k-1} + dt K x_k) / (1 + dt K): what an ideal observer of gain K reports."""
    from scipy.signal import lfilter

    a = 1.0 / (1.0 + dt * gain)
    return lfilter([1.0 - a], [1.0, -a], x, axis=0)


def observer_metrics(estimate: np.ndarray, scenario: ScenarioLog, dt: float, gain: float,
                     settle: float) -> dict:
    skip = int(round(settle / dt))
    est = estimate[skip:]
    truth = scenario.wrench[skip:]
    err_f = est[:, :3] - truth[:, :3]
    out = {"samples": int(est.shape[0])}
    if np.any(scenario.wrench):
        lagged = _first_order(scenario.wrench, gain, dt)[skip:]
        pushing = np.linalg.norm(truth[:, :3], axis=1) > 1e-9
        out.update({
            "force_rms_error_N": float(np.sqrt(np.mean(np.sum(err_f ** 2, axis=1)))),
            "force_rms_error_pushing_N": float(np.sqrt(np.mean(np.sum(err_f[pushing] ** 2, axis=1)))),
            "force_rms_error_lag_free_N": float(np.sqrt(np.mean(np.sum((est[:, :3] - lagged[:, :3]) ** 2,
                                                                        axis=1)))),
            "force_max_error_N": float(np.max(np.linalg.norm(err_f, axis=1))),
            "moment_rms_error_Nm": float(np.sqrt(np.mean(np.sum((est[:, 3:] - truth[:, 3:]) ** 2, axis=1)))),
            "push_N": [float(np.min(np.linalg.norm(truth[pushing, :3], axis=1))),
                       float(np.max(np.linalg.norm(truth[:, :3], axis=1)))],
        })
    else:
        f = np.linalg.norm(est[:, :3], axis=1)
        m = np.linalg.norm(est[:, 3:], axis=1)
        out.update({"force_mean_N": float(f.mean()), "force_std_N": float(f.std()),
                    "moment_mean_Nm": float(m.mean()), "moment_std_Nm": float(m.std()),
                    "force_bias_vector_N": [float(x) for x in est[:, :3].mean(axis=0)]})
    return out


def evaluate_observer(variants, scenarios: list[ScenarioLog], dt: float,
                      observer_config: ObserverConfig | None = None, settle: float = 0.2,
                      *, progress: bool = False) -> tuple[dict, float]:
    """Metrics per variant label and scenario name; also the mean µs per update [s]."""
    cfg = observer_config or ObserverConfig()
    gain = float(np.mean(cfg.gains(variants[0][1].n)))
    results: dict[str, dict] = {}
    per_update = []
    from tqdm import tqdm

    jobs = [(v, s) for v in variants for s in scenarios]
    for (label, model, friction), scenario in tqdm(jobs, desc="observer: evaluating", leave=False,
                                                    disable=not progress):
        estimate, seconds = run_observer(model, friction, scenario.log, dt, cfg)
        per_update.append(seconds)
        results.setdefault(label, {})[scenario.name] = observer_metrics(estimate, scenario, dt, gain, settle)
    return results, float(np.median(per_update))


# -- outputs ------------------------------------------------------------------------------------
def gravity_error(model: RobotModel, truth_plant, variants, count: int = 50, seed: int = 0) -> dict:
    """RMS over random configurations of G_model - G_true [N m] per joint, per variant."""
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(model.q_min), model.q_min + 0.1, -np.pi)
    hi = np.where(np.isfinite(model.q_max), model.q_max - 0.1, np.pi)
    qs = rng.uniform(lo, hi, (count, model.n))
    zero = np.zeros(model.n)
    truth = np.array([truth_plant.true_dynamics(q, zero, zero) for q in qs])
    out = {}
    seen = {}
    for label, m, _ in variants:
        key = id(m)
        if key not in seen:
            g = np.array([m.gravity(q) for q in qs])
            seen[key] = np.sqrt(np.mean((g - truth) ** 2, axis=0)).tolist()
        out[label] = seen[key]
    return out


def _fmt(x, digits=3):
    return f"{x:.{digits}f}"


def markdown_report(report: dict) -> str:
    """validation.md from the report dictionary (the same content as validation.json)."""
    lines = [f"# Identification of `{report['robot']}`", ""]
    src = report["source"]
    if src["kind"] == "simulation":
        p = src["plant"]
        lines += [f"Simulated robot (MuJoCo, {p['rate_hz']:g} Hz): inertia error {p['inertia_error']:g}, "
                  f"torque noise {p['torque_noise']:g} N m, seed {p['seed']}.",
                  f"Identification trajectory {src['identification_duration_s']:g} s, validation "
                  f"trajectory {src['validation_duration_s']:g} s (other seed and frequencies).", ""]
    else:
        lines += [f"Logged data: `{src['identification_log']}` (validation: {src['validation']}).", ""]
    lines += ["## Identified friction", "",
              "| joint | Fv [N m s/rad] | Fs [N m] |" + (" true Fv | true Fs |" if "true_viscous" in report else ""),
              "| --- | ---: | ---: |" + (" ---: | ---: |" if "true_viscous" in report else "")]
    chosen = report["identification"][report["method"]]["friction"]
    for i, joint in enumerate(report["joints"]):
        row = f"| {i + 1} ({joint}) | {chosen['viscous'][i]:.4f} | {chosen['static'][i]:.4f} |"
        if "true_viscous" in report:
            row += f" {report['true_viscous'][i]:.4f} | {report['true_static'][i]:.4f} |"
        lines.append(row)
    lines += ["", f"Method written to friction.toml: `{report['method']}`.", ""]
    lines += ["## Dynamic model validation (paper Table 2)", "",
              "Torque error tau_measured - tau_model on the validation trajectory, in % of each "
              "joint's maximum torque.", ""]
    for label, table in report["table2"].items():
        lines += [f"### {label}", "", TorqueErrorTable(
            tuple(table["joints"]), np.array(table["mean_pct"]), np.array(table["max_abs_pct"]),
            np.array(table["std_pct"]), np.array(table["rms_Nm"]), np.array(table["tau_max_Nm"])).markdown(), ""]
    if "gravity_rms_error_Nm" in report:
        lines += ["## Gravity error against the simulated truth", "",
                  "RMS of G_model(q) - G_true(q) [N m] over 50 random configurations.", "",
                  "| model | " + " | ".join(f"j{i + 1}" for i in range(len(report["joints"]))) + " |",
                  "| --- |" + " ---: |" * len(report["joints"])]
        for label, values in report["gravity_rms_error_Nm"].items():
            lines.append(f"| {label} | " + " | ".join(_fmt(v) for v in values) + " |")
        lines.append("")
    if "observer" in report:
        obs = report["observer"]
        lines += ["## Observer accuracy on the simulated robot", "",
                  f"Momentum observer, K = {obs['gain_per_s']:g} 1/s, at {obs['rate_hz']:g} Hz; "
                  f"{obs['update_us']:.1f} µs per update (median). Pushes: {obs['pushes']} smooth pushes of "
                  f"{obs['push_force_N'][0]:g}-{obs['push_force_N'][1]:g} N at the TCP while moving. "
                  "'lag-free' compares with the push filtered by the ideal first-order response "
                  "(eq. 5), i.e. without the 1/K latency.", "",
                  "| parameters | force RMS error, pushed [N] | lag-free [N] | at rest: mean / std "
                  "\\|f\\| [N] | \\|m\\| [N m] | moving: mean / std \\|f\\| [N] | \\|m\\| [N m] |",
                  "| --- | ---: | ---: | ---: | ---: | ---: | ---: |"]
        for label, res in obs["results"].items():
            push, rest, mov = res["moving, pushed"], res["at rest"], res["moving"]
            lines.append(f"| {label} | {_fmt(push['force_rms_error_N'])} | {_fmt(push['force_rms_error_lag_free_N'])} | "
                         f"{_fmt(rest['force_mean_N'])} / {_fmt(rest['force_std_N'])} | "
                         f"{_fmt(rest['moment_mean_Nm'])} / {_fmt(rest['moment_std_Nm'])} | "
                         f"{_fmt(mov['force_mean_N'])} / {_fmt(mov['force_std_N'])} | "
                         f"{_fmt(mov['moment_mean_Nm'])} / {_fmt(mov['moment_std_Nm'])} |")
        lines.append("")
    lines += [f"Wall time: {report['wall_time_s']:.1f} s.", ""]
    return "\n".join(lines)


def friction_dict(f: FrictionParameters) -> dict:
    return {"viscous": f.viscous.tolist(), "static": f.static.tolist(), "velocity_eps": np.asarray(f.velocity_eps).tolist()}


def write_outputs(out: Path | OutputDirectory, model: RobotModel, run: IdentificationRun, report: dict,
                  method: str) -> list[Path]:
    """friction.toml (+ inertia.toml for "friction+inertia"), validation.json, validation.md,
    renamed into place together; an earlier identification's file that this one does not
    write (inertia.toml after a "friction" run) is removed."""
    directory = out if isinstance(out, OutputDirectory) else OutputDirectory.open(out, command="identify")
    if not isinstance(out, OutputDirectory):
        directory.adopt(IDENTIFY_FILES)
    created = datetime.now(timezone.utc).replace(microsecond=0).isoformat()
    chosen = run.results[method]
    try:
        save_friction(chosen.friction, directory.stage("friction.toml"), tuple(model.joint_names),
                      robot=model.name, method=method, created=created)
        if chosen.inertia is not None:
            save_inertia(chosen.inertia, directory.stage("inertia.toml"), method=method, created=created)
        write_json(directory.stage("validation.json"), report)
        directory.stage_text("validation.md", markdown_report(report))
        with deferred_interrupt():  # a Ctrl-C now comes too late: the results are complete
            paths, _ = directory.commit(replaces=IDENTIFY_FILES)
    finally:
        directory.discard()
    return paths


def build_report(model: RobotModel, run: IdentificationRun, method: str, source: dict, *,
                 truth: tuple[np.ndarray, np.ndarray] | None = None, gravity: dict | None = None,
                 observer: dict | None = None, wall_time: float = 0.0) -> dict:
    report = {"format": "leadthrough-identification-report", "version": 1, "robot": model.name,
              "joints": list(model.joint_names), "method": method, "source": source,
              "identification": {}, "table2": {k: t.as_dict() for k, t in run.tables.items()}}
    for m, res in run.results.items():
        entry = {"friction": friction_dict(res.friction), "fit_rms_Nm": res.fit_rms.tolist(),
                 "samples": res.samples}
        if res.inertia is not None:
            entry["masses_kg"] = res.inertia.masses().tolist()
            entry["nominal_masses_kg"] = res.nominal_inertia.masses().tolist()
            entry["plausibility_constraint_active"] = res.projected.tolist()
        report["identification"][m] = entry
    if truth is not None:
        report["true_viscous"] = [float(x) for x in truth[0]]
        report["true_static"] = [float(x) for x in truth[1]]
        def pct(found, true):
            return [None if t <= 0 else float(100.0 * (f / t - 1.0)) for f, t in zip(found, true)]

        for m, res in run.results.items():
            report["identification"][m]["error_pct"] = {
                "viscous": pct(res.friction.viscous, truth[0]), "static": pct(res.friction.static, truth[1])}
    if gravity is not None:
        report["gravity_rms_error_Nm"] = gravity
    if observer is not None:
        report["observer"] = observer
    report["wall_time_s"] = wall_time
    return report


# -- the two entry points of ``leadthrough identify`` ----------------------------------------
def run_simulated(model: RobotModel, out: Path, *, plant_config=None, excitation: ExcitationConfig | None = None,
                  config: IdentificationConfig | None = None, observer_config: ObserverConfig | None = None,
                  evaluation: ObserverEvaluationConfig | None = None, method: str = "friction+inertia",
                  torque_delay: float | None = None, progress: bool = False) -> tuple[list[Path], dict]:
    """Excite the simulated robot, identify, validate, evaluate the observer, write files.

    ``torque_delay`` [s]: None = half a plant period (the plant logs the torque applied over
    the last period with the state at its end), else overrides ``config.filter.torque_delay``.
    """
    from ..sim import Plant, PlantConfig

    start = time.perf_counter()
    if plant_config is None:
        viscous, static = default_truth(model)
        plant_config = PlantConfig(viscous=viscous, static=static, torque_noise=0.05, inertia_error=0.05,
                                   seed=0)
    excitation = excitation or ExcitationConfig(seed=plant_config.seed)
    cfg = config or IdentificationConfig()
    delay = 0.5 / plant_config.rate_hz if torque_delay is None else torque_delay
    cfg = replace(cfg, filter=replace(cfg.filter, torque_delay=delay))
    plant = Plant(model, plant_config)
    log_id = record_trajectory(plant, FourierExcitation(model, excitation), progress=progress,
                               desc="identification trajectory")
    log_val = record_trajectory(plant, FourierExcitation(model, excitation.validation()), progress=progress,
                                desc="validation trajectory")
    run, variants = identify_from_logs(model, log_id, log_val, cfg, source="identification trajectory",
                                       validation_source="validation trajectory")
    truth_plant = Plant(model, replace(plant_config, viscous=0.0, static=0.0, torque_noise=0.0,
                                       encoder_noise=0.0, velocity_noise=0.0))
    gravity = gravity_error(model, truth_plant, variants)
    evaluation = evaluation or ObserverEvaluationConfig(seed=plant_config.seed + 7)
    scenarios = simulate_scenarios(model, plant, evaluation, progress=progress)
    obs_cfg = observer_config or ObserverConfig()
    results, per_update = evaluate_observer(variants, scenarios, plant.dt, obs_cfg, evaluation.settle,
                                            progress=progress)
    observer = {"gain_per_s": float(np.mean(obs_cfg.gains(model.n))), "rate_hz": plant_config.rate_hz,
                "singular_eps": obs_cfg.singular_eps, "update_us": per_update * 1e6,
                "pushes": evaluation.pushes, "push_force_N": list(evaluation.push_force),
                "scenarios_s": {s.name: float(len(s.log) * plant.dt) for s in scenarios},
                "results": results}
    source = {"kind": "simulation",
              "plant": {"rate_hz": plant_config.rate_hz, "inertia_error": plant_config.inertia_error,
                        "viscous": plant.true_viscous.tolist(), "static": plant.true_static.tolist(),
                        "torque_noise": plant_config.torque_noise, "encoder_noise": plant_config.encoder_noise,
                        "velocity_noise": plant_config.velocity_noise, "seed": plant_config.seed},
              "identification_duration_s": excitation.duration,
              "validation_duration_s": excitation.validation().duration,
              "torque_delay_s": cfg.filter.torque_delay}
    report = build_report(model, run, method, source, truth=(plant.true_viscous, plant.true_static),
                          gravity=gravity, observer=observer)
    report["wall_time_s"] = time.perf_counter() - start
    paths = write_outputs(out, model, run, report, method)
    return paths, report


def run_logged(model: RobotModel, log_path: Path, out: Path, *, validation_path: Path | None = None,
               holdout: float = 0.3, config: IdentificationConfig | None = None,
               method: str = "friction+inertia") -> tuple[list[Path], dict]:
    """Identify from a user's CSV log (see docs/identification.md); validate on
    ``validation_path`` or on the last ``holdout`` fraction of the log."""
    start = time.perf_counter()
    _checks.in_range("--holdout", holdout, 0.05, 0.95)
    log = read_csv(log_path, joint_names=tuple(model.joint_names))
    if validation_path is not None:
        log_val = read_csv(validation_path, joint_names=tuple(model.joint_names))
        log_id, val_desc = log, f"`{validation_path}`"
        val_source = str(validation_path)
    else:
        cut = int(round(len(log) * (1.0 - holdout)))
        log_id, log_val = log.slice(0, cut), log.slice(cut, len(log))
        val_desc = f"the last {100 * holdout:g} % of the log"
        val_source = f"{log_path} (last {100 * holdout:g} %)"
    run, _ = identify_from_logs(model, log_id, log_val, config, source=str(log_path),
                                validation_source=val_source)
    source = {"kind": "log", "identification_log": str(log_path), "validation": val_desc,
              "samples": len(log)}
    report = build_report(model, run, method, source)
    report["wall_time_s"] = time.perf_counter() - start
    return write_outputs(out, model, run, report, method), report
