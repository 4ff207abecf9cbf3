"""The compiled core (``backend = "native"``) against the Python blocks, its specification.

* block by block: the native observer, voting system and state machine against the Python
  ones on random and recorded samples (bad samples, singular poses, tare, every robot);
* the whole controller: the golden measurement streams (tests/golden) and closed-loop streams
  of the scenarios (Exps. 1-4, hands-off, faults, randomized campaign runs) recorded with the
  Python back end and replayed into both back ends: the same states, statuses and events, and
  every block's outputs (wrench, task, u, q_ref, qd_ref, ...) within 1e-9;
* every cycle on its own: the native controller resynchronised to the Python one before each
  cycle (carry_state), within a tolerance set by the cycle's conditioning (cycle_tolerance);
* no heap allocation inside the native cycles (an allocation counter that can fail);
* the same one-line errors for bad values in either back end.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from leadthrough.controller import BlockTracer, ControllerConfig, LeadThroughController, Measurement
from leadthrough.controller.trace import first_difference
from leadthrough.errors import ConfigError
from leadthrough.estimation.observer import MomentumObserver, ObserverConfig, ObserverStatus
from leadthrough.guidance.state_machine import AxisStateMachine
from leadthrough.guidance.voting import VotingConfig, VotingSystem
from leadthrough.io.trace_file import load_trace
from leadthrough.scenario.runner import build_session, initial_pose
from leadthrough.scenario.schema import scenario_from_dict

sys.path.insert(0, str(Path(__file__).parent / "golden"))
from golden_cases import CASES, scenario_of  # noqa: E402

import leadthrough._native as native  # noqa: E402  (built by pip install -e .: a missing core fails here)
from leadthrough.estimation.native import NativeMomentumObserver  # noqa: E402
from leadthrough.guidance.native import NativeAxisStateMachine, NativeVotingSystem  # noqa: E402

GOLDEN = Path(__file__).parent / "golden"
SCENARIOS = Path(__file__).parents[1] / "scenarios"
TOL = 1e-9


# -- blocks ---------------------------------------------------------------------------------
def _observer_pair(model, friction="nominal", config=None, dt=0.004):
    return (MomentumObserver(model, dt, friction, config), NativeMomentumObserver(model, dt, friction, config))


def _assert_observers_agree(py, nat):
    assert nat.status == py.status and nat.bad_samples == py.bad_samples and nat.cycles == py.cycles
    np.testing.assert_allclose(nat.wrench, py.wrench, atol=TOL, rtol=TOL)
    np.testing.assert_allclose(nat.residual, py.residual, atol=TOL, rtol=TOL)
    np.testing.assert_allclose(nat.residual_raw, py.residual_raw, atol=TOL, rtol=TOL)
    assert nat.damping == pytest.approx(py.damping, abs=TOL)
    # s_min is a diagnostic (nothing reads it); at an exact singularity it is the square root of
    # an eigenvalue of J J^T that is rounding noise (~1e-17, LAPACK dsyev vs Eigen): compare s^2
    assert nat.s_min ** 2 == pytest.approx(py.s_min ** 2, abs=1e-14)


@pytest.mark.parametrize("robot", ["panda", "ur5", "my_arm"])
def test_observer_matches_the_python_observer(robot, request):
    """Random poses, speeds and torques, bad samples, a tare: every output within 1e-9."""
    model = request.getfixturevalue(robot)
    rng = np.random.default_rng(1)
    py, nat = _observer_pair(model)
    q0 = model.home.copy()
    py.reset(q0, np.zeros(model.n))
    nat.reset(q0, np.zeros(model.n))
    q = q0.copy()
    qd = np.zeros(model.n)
    statuses = set()
    for k in range(400):
        qd = 0.98 * qd + 0.05 * rng.standard_normal(model.n)
        q = q + 0.004 * qd
        tau = model.gravity(q) + 2.0 * rng.standard_normal(model.n)
        args = (q.copy(), qd.copy(), tau)
        if k % 97 == 13:
            args = (q.copy(), qd.copy(), np.full(model.n, np.nan))       # a NaN torque: held
        if k % 131 == 7:
            args = (q.copy(), qd[:-1].copy(), tau)                        # wrong shape: held
        if k == 200:
            py.tare()
            nat.tare()
        a = py.update(*args)
        b = nat.update(*args)
        statuses.add(py.status)
        np.testing.assert_allclose(b, a, atol=TOL, rtol=TOL)
        _assert_observers_agree(py, nat)
    assert ObserverStatus.BAD_INPUT in statuses and nat.tared


def test_observer_matches_with_a_transition_velocity_per_joint(panda):
    """Identified friction with one eps per joint (1 mrad/s to 1 rad/s): speeds on both
    sides of every joint's eps, so both branches of each sat() are compared."""
    from leadthrough.robot.friction import FrictionParameters

    n = panda.n
    eps = np.geomspace(1e-3, 1.0, n)
    friction = FrictionParameters(np.linspace(0.1, 0.5, n), np.linspace(0.3, 1.0, n), velocity_eps=eps)
    py, nat = _observer_pair(panda, friction)
    rng = np.random.default_rng(5)
    q = panda.home.copy()
    for obs in (py, nat):
        obs.reset(q, np.zeros(n))
    seen_inside = np.zeros(n, dtype=bool)
    for k in range(300):
        qd = eps * rng.uniform(-3.0, 3.0, n)
        seen_inside |= np.abs(qd) < eps
        q = q + 0.004 * qd
        tau = panda.gravity(q) + rng.standard_normal(n)
        np.testing.assert_allclose(nat.update(q, qd, tau), py.update(q, qd, tau), atol=TOL, rtol=TOL)
        _assert_observers_agree(py, nat)
    assert seen_inside.all()


def test_observer_matches_near_a_singularity(panda):
    """The stretched Panda: the damped pseudo-inverse is active in both (DAMPED)."""
    py, nat = _observer_pair(panda, "none")
    q = np.zeros(panda.n)
    for obs in (py, nat):
        obs.reset(q, q)
    tau = panda.gravity(q) + np.linspace(-3.0, 3.0, panda.n)
    for _ in range(20):
        py.update(q, q, tau)
        nat.update(q, q, tau)
        _assert_observers_agree(py, nat)
    assert py.status == ObserverStatus.DAMPED and py.damping > 0.0


def test_voting_and_state_machine_match_the_python_blocks():
    """Random wrench streams with flag toggles and enable changes: identical outputs."""
    rng = np.random.default_rng(2)
    cfg = VotingConfig(buffer=20, maj_set=10, maj_reset=4)
    pv, nv = VotingSystem(cfg), NativeVotingSystem(cfg)
    pf, nf = AxisStateMachine(max_events=50), NativeAxisStateMachine(max_events=50)
    orientation, enabled = False, True
    for k in range(3000):
        if rng.random() < 0.01:
            orientation = not orientation
        if rng.random() < 0.005:
            enabled = not enabled
        axis = (k // 150) % 3
        mu = rng.normal(0.0, 2.0, 6)
        mu[axis + 3 * orientation] += 6.0 * (rng.random() < 0.8)
        if k % 500 == 77:
            mu[1] = np.nan
        assert nv.update(mu, orientation) == pv.update(mu, orientation)
        assert (nv.vote, nv.majority, nv.filled, nv.orientation) == (pv.vote, pv.majority, pv.filled, pv.orientation)
        assert tuple(nv.counts) == tuple(pv.counts)
        at_rest = rng.random() < 0.7
        cause = "supervisor" if k % 2 else "enable_released"
        s1 = pf.update(enabled, orientation, pv.majority, at_rest, 0.004 * k, cause)
        s2 = nf.update(enabled, orientation, nv.majority, at_rest, 0.004 * k, cause)
        assert s2 is s1 and (nf.axis, nf.mode, nf.entered_axis) == (pf.axis, pf.mode, pf.entered_axis)
        np.testing.assert_array_equal(nf.n, pf.n)
        if k % 300 == 0:
            assert nf.pop_events() == pf.pop_events()
    assert nf.pop_events() == pf.pop_events()
    pv.reset(), nv.reset(), pf.reset(), nf.reset()
    assert (nv.majority, nf.state) == (pv.majority, pf.state)


# -- the whole controller -------------------------------------------------------------------
def load_sample(m: Measurement, stream: dict, k: int) -> None:
    """Sample k of a recorded measurement stream into m (in place)."""
    m.t = float(stream["measurement.t"][k])
    m.q[:], m.qd[:], m.tau[:] = stream["measurement.q"][k], stream["measurement.qd"][k], stream["measurement.tau"][k]
    m.enabled = bool(stream["measurement.enabled"][k])
    m.orientation = bool(stream["measurement.orientation"][k])


def replay(model, scenario, stream: dict, backend: str, **kwargs):
    """Feed a recorded measurement stream (and the compute times the loop reported) to a new
    controller of ``backend``; its block trace, statuses and events."""
    tracer = BlockTracer(model.n)
    cfg = ControllerConfig(**{**scenario.controller.__dict__, "backend": backend})
    ctrl = LeadThroughController(model, cfg, obstacles=scenario.obstacles, tracer=tracer, **kwargs)
    assert ctrl.backend == backend
    ctrl.reset(initial_pose(scenario, model), t=float(stream["measurement.t"][0]))
    m = Measurement.zeros(model.n)
    statuses, events = [], []
    for k in range(len(stream["measurement.t"])):
        load_sample(m, stream, k)
        cmd = ctrl.step(m)
        ctrl.account_compute_time(m.t, float(stream["measurement.compute_time"][k]))
        statuses.append((cmd.status, cmd.motion_status, cmd.safety, cmd.state, cmd.axis, cmd.majority))
        events += [(e.t, str(e.kind), dict(e.info)) for e in ctrl.pop_events()]
    return tracer.arrays(), statuses, events


def u_tolerance(dt: float) -> float:
    """[rad/s^2] the tolerance on the QP's joint acceleration u (docs/decisions.md, "Native
    core"): u reaches the commands only as dt u (eqs. 28, 29), so 1e-9 rad/s on qd_ref is
    1e-9 / dt on u. The redundancy QP (27) amplifies rounding-level differences of its inputs
    (1e-15, the observer's eigen-solver) to ~1e-9 rad/s^2 in u, while q_ref and qd_ref stay
    within 1e-11."""
    return TOL / dt


def assert_backends_agree(model, scenario, stream, **kwargs):
    py = replay(model, scenario, stream, "python", **kwargs)
    nat = replay(model, scenario, stream, "native", **kwargs)
    assert_results_agree(py, nat, scenario.controller.dt)
    return py


def assert_results_agree(py, nat, dt: float) -> None:
    """Two replays' (trace, statuses, events): the same statuses and events, u within
    :func:`u_tolerance`, every other traced field within 1e-9."""
    u_py, u_nat = py[0]["motion.u"], nat[0]["motion.u"]
    np.testing.assert_allclose(u_nat, u_py, atol=u_tolerance(dt), rtol=0.0)
    nat = (dict(nat[0], **{"motion.u": u_py}),) + tuple(nat[1:])  # every other field (q_ref, qd_ref included) within 1e-9
    assert first_difference(py[0], nat[0], atol=TOL, rtol=TOL) is None
    assert nat[1] == py[1]
    # the same events in the same order; numbers they carry (a slack, a distance) within 1e-9
    assert [(t, k, sorted(i)) for t, k, i in nat[2]] == [(t, k, sorted(i)) for t, k, i in py[2]]
    for (_, _, a), (_, _, b) in zip(nat[2], py[2]):
        for key, value in b.items():
            if isinstance(value, float):
                assert a[key] == pytest.approx(value, abs=TOL, rel=TOL, nan_ok=True), key
            else:
                assert a[key] == value, key


# exp3_convex: the convex link geometry's rows are discontinuous in their inputs, and the
# core's rounding-level differences grow there into another trajectory (docs/decisions.md)
@pytest.mark.parametrize("name", sorted(set(CASES) - {"exp3_convex"}))
def test_golden_streams_agree(panda, name):
    """The golden traces' streams through both back ends (test_trace.py holds the Python back
    end, which recorded them, to the golden traces themselves)."""
    golden, _ = load_trace(GOLDEN / f"{name}.npz")
    assert_backends_agree(panda, scenario_of(name), golden, friction="nominal")


def record_stream(scenario, **kwargs):
    """Run the scenario closed loop with the Python back end (pinned: the default is "native");
    its measurement stream."""
    python = ControllerConfig(**{**scenario.controller.__dict__, "backend": "python"})
    session = build_session(dataclasses.replace(scenario, controller=python), **kwargs)
    assert session.controller.backend == "python"
    tracer = BlockTracer(session.model.n)
    session.controller.tracer = tracer
    result = session.loop().run(int(round(scenario.duration * scenario.controller.rate_hz)))
    assert result.status in ("ok", "stopped", "ended") or result.cycles > 100
    return session, tracer.arrays()


def _scenario(file: str, duration: float | None = None, **changes):
    data = tomllib.loads((SCENARIOS / file).read_text())
    if duration is not None:
        data["duration"] = duration
        data["operator"] = [dict(s, to=min(s["to"], duration)) for s in data.get("operator", []) if s["from"] < duration]
    data.setdefault("controller", {})["friction"] = "nominal"
    data["controller"]["link_geometry"] = "capsules"  # see test_golden_streams_agree
    data.update(changes)
    return scenario_from_dict(data, base_dir=SCENARIOS)


@pytest.mark.parametrize("file,duration", [("exp1.toml", 12.0), ("exp2.toml", 8.0), ("exp3.toml", 8.0),
                                           ("exp4.toml", 6.0), ("hands_off.toml", 6.0)])
def test_scenario_streams_agree(file, duration):
    """Closed-loop streams of the experiments and the hands-off run, replayed into both."""
    session, stream = record_stream(_scenario(file, duration))
    assert_backends_agree(session.model, session.scenario, stream, friction="nominal")


FAULT_KINDS = [
    [{"at": 0.5, "kind": "nan", "signal": "q", "joint": 1, "cycles": 3},
     {"at": 0.9, "kind": "drop", "cycles": 12}, {"at": 1.5, "kind": "overrun", "cycles": 6, "magnitude": 0.02}],
    [{"at": 0.4, "kind": "spike", "signal": "tau", "joint": 3, "cycles": 2, "magnitude": 40.0},
     {"at": 1.1, "kind": "stale", "cycles": 5}, {"at": 1.6, "kind": "nan", "signal": "qd", "joint": 7, "cycles": 1}],
]


@pytest.mark.parametrize("faults", FAULT_KINDS, ids=["nan-drop-overrun", "spike-stale-nan"])
def test_fault_streams_agree(faults):
    scenario = scenario_from_dict({"name": "faults", "duration": 2.5, "controller": {"friction": "nominal"},
                                   "operator": [{"from": 0.2, "to": 2.5, "force": [-14.0, 2.0, 1.0]}],
                                   "faults": faults})
    session, stream = record_stream(scenario)
    py = assert_backends_agree(session.model, scenario, stream, friction="nominal")
    assert not py[0]["supervisor.sample_ok"].all()


def test_campaign_streams_agree():
    """Randomized safety-campaign runs (the campaign's own scenario generator)."""
    from leadthrough.apps.campaign import random_scenario
    for seed in range(int(os.environ.get("LEADTHROUGH_EQUIVALENCE_RUNS", "6"))):
        scenario = scenario_from_dict(random_scenario(1500 + seed))
        session, stream = record_stream(scenario)
        assert_backends_agree(session.model, scenario, stream, friction="nominal")


# -- resynchronised: every cycle's map, without the closed loop's accumulation ----------------
def carry_state(py: LeadThroughController, nat: LeadThroughController) -> None:
    """Copy into ``nat`` the state ``py`` carries into the next cycle that integrates the QP's
    output: the references (eqs. 28, 29) and the kinematics there, the joint bounds' widened
    limits (26c), the admittance filters with their start poses (eqs. 10-13, overwritten from
    the references by eqs. 30, 31), the axis task's start pose (26b). Not copied: the observer
    (it sees only the measurements), the discrete states (compared, not copied), the QPs' warm
    starts (an active set) and the axis speed cap's history (w of its last moved cycle, with no
    setter: it is recomputed every cycle at the copied references, one cycle's rounding)."""
    ps, ns = py.motion, nat.motion
    for name in ("q", "qd", "u"):
        getattr(ns.references, name)[:] = getattr(ps.references, name)
    ns.bounds.q_lo[:], ns.bounds.q_hi[:] = ps.bounds.q_lo, ps.bounds.q_hi
    ns.kin.update(ns.references.q, ns.references.qd)
    nat.task.p0[:], nat.task.R0[:] = py.task.p0, py.task.R0
    if py.translation.axis is not None:
        nat.translation.start(py.translation._p0, py.translation.axis)
        nat.translation.overwrite_from_position(ns.kin.position, ns.kin.twist[:3])  # p_ref, v_ref
    nat.translation.filter.overwrite(py.translation.filter.sigma, py.translation.filter.sigma_dot)
    if py.rotation.axis is not None:
        nat.rotation.start(py.rotation._R0, py.rotation.axis)
        nat.rotation.overwrite(py.rotation.filter.sigma, py.rotation.filter.sigma_dot)
    nat.plain.overwrite(py.plain.p_ref, py.plain.R_ref, py.plain.twist_ref)


def replay_lockstep(model, scenario, stream: dict, modes=("resync",), **kwargs):
    """Replay ``stream`` into a Python controller and one native controller per mode, cycle by
    cycle: "free" runs on its own (as :func:`replay`), "resync" gets :func:`carry_state` from
    the Python one before every cycle. A (trace, statuses, events) per controller, Python
    first; its trace has the condition numbers of the cycle too: ``cond_J`` of the TCP
    Jacobian at the references, ``cond_held`` of the normal equations of the axis speed cap's
    held motion (0: none solved); where the relaxed QP ran, ``relaxed_slack`` [m/s^2] and
    ``relaxed_qd`` [rad/s], the tolerances of :func:`relaxed_tolerance` on its slack and on
    qd_ref (0 elsewhere); and ``qd_max``, the fastest joint speed of the references."""
    ctrls, tracers = [], []
    for backend in ("python",) + ("native",) * len(modes):
        tracers.append(BlockTracer(model.n))
        cfg = ControllerConfig(**{**scenario.controller.__dict__, "backend": backend})
        ctrls.append(LeadThroughController(model, cfg, obstacles=scenario.obstacles, tracer=tracers[-1], **kwargs))
        ctrls[-1].reset(initial_pose(scenario, model), t=float(stream["measurement.t"][0]))
    py = ctrls[0]
    out = [([], []) for _ in ctrls]
    cond, cond_held, relaxed_slack, relaxed_qd = [], [], [], []
    cap, relaxed, dt = py.motion.cap, py.motion.relaxed, scenario.controller.dt
    relaxed_solves = []  # this cycle's solves of the Python relaxed QP: (solution, its H)
    solve = relaxed._solver.solve
    relaxed._solver.solve = lambda qp, warm=None: relaxed_solves.append((solve(qp, warm), qp.H.copy())) \
        or relaxed_solves[-1][0]
    m = Measurement.zeros(model.n)
    for k in range(len(stream["measurement.t"])):
        for ctrl, mode in zip(ctrls[1:], modes):
            if mode == "resync":
                carry_state(py, ctrl)
        s = np.linalg.svd(py.kin.J, compute_uv=False)
        cond.append(s[0] / s[-1] if s[-1] > 0.0 else np.inf)
        load_sample(m, stream, k)
        cap._has_held = False  # set again only if this cycle solves the held motion
        relaxed_solves.clear()
        for ctrl, (statuses, events) in zip(ctrls, out):
            cmd = ctrl.step(m)
            ctrl.account_compute_time(m.t, float(stream["measurement.compute_time"][k]))
            statuses.append((cmd.status, cmd.motion_status, cmd.safety, cmd.state, cmd.axis, cmd.majority))
            events += [(e.t, str(e.kind), dict(e.info)) for e in ctrl.pop_events()]
        cond_held.append(np.linalg.cond(cap._normal) if cap._has_held else 0.0)
        band, qd = relaxed_tolerance(relaxed, relaxed_solves, model.n, dt)
        relaxed_slack.append(band)
        relaxed_qd.append(qd)
    traces = [tr.arrays() for tr in tracers]
    traces[0]["cond_J"], traces[0]["cond_held"] = np.array(cond), np.array(cond_held)
    traces[0]["relaxed_slack"], traces[0]["relaxed_qd"] = np.array(relaxed_slack), np.array(relaxed_qd)
    traces[0]["qd_max"] = np.max(py.motion.qd_max)  # [rad/s] the references' fastest joint
    return [(tr, s, e) for tr, (s, e) in zip(traces, out)]


def relaxed_tolerance(relaxed, solves, n: int, dt: float) -> tuple[float, float]:
    """(slack [m/s^2], qd_ref [rad/s]) tolerances of a cycle from its relaxed QP's ``solves``
    ((solution, H) each; see cycle_tolerance): (0, 0) without one; where the second solve held
    the slack in its band, (2 |band|, dt 2 |band| slack_gain); where it failed and the first
    solve's answer was taken, (e, dt e) with e = eps cond(H_first) |x_first|_inf: the first
    solve's Hessian, the tracking cost scaled by TRACKING_SHARE, has a condition of ~1e8, and a
    backward-stable solve is exact to eps kappa in norm."""
    if len(solves) < 2 or not solves[0][0].ok:
        return 0.0, 0.0
    (first, h_first), (second, _) = solves[:2]
    if second.ok:
        band = 2.0 * float(np.linalg.norm(relaxed._band))
        return band, dt * band * slack_gain(relaxed.qp, second.x, n)
    error = EPS * float(np.linalg.cond(h_first)) * float(np.abs(first.x).max())
    return error, dt * error


def slack_gain(qp, x: np.ndarray, n: int, active_tol: float = 1e-9) -> float:
    """[rad/s^2 per m/s^2] the 2-norm of :func:`slack_sensitivity`: how far the relaxed QP's
    u moves per unit change of its slack (seed 1577, cycle 1094: 156, against 1 / s_min(J) = 5;
    a joint at its acceleration bound and an obstacle row make it far larger)."""
    return float(np.linalg.norm(slack_sensitivity(qp, x, n, active_tol), 2))


def slack_sensitivity(qp, x: np.ndarray, n: int, active_tol: float = 1e-9) -> np.ndarray:
    """(n, 6) du/ds of the relaxed QP's second solve (motion/relaxed_qp.py; x = (u, a, s)):
    the solution's KKT system on (u, a) at its active set (the six rows (26b), where s enters
    as the right side, and every row and bound within ``active_tol`` of a limit)."""
    m, k = qp.m, n + 1
    Ax = qp.A[:m] @ x
    rows = np.flatnonzero((np.abs(Ax - qp.lower[:m]) <= active_tol) | (np.abs(Ax - qp.upper[:m]) <= active_tol))
    rows = np.union1d(np.arange(6), rows)
    z = x[:k]
    bounds = np.flatnonzero((np.abs(z - qp.x_lower[:k]) <= active_tol) | (np.abs(z - qp.x_upper[:k]) <= active_tol))
    M = np.vstack([qp.A[rows, :k], np.eye(k)[bounds]])
    kkt = np.block([[qp.H[:k, :k], M.T], [M, np.zeros((len(M), len(M)))]])
    rhs = np.zeros((len(kkt), 6))
    rhs[k + np.arange(6), np.arange(6)] = 1.0  # rows 0..5 come first in M: J u - Gamma a = rhs + s
    return (np.linalg.pinv(kkt) @ rhs)[:n]


EPS = float(np.finfo(float).eps)
CONDITIONING_SAFETY = 10.0  # measured worst case 5.0 (seed 1577), 4.89 since the cap's held rows; see cycle_tolerance


def cycle_tolerance(trace: dict) -> np.ndarray:
    """[rad/s] per cycle, the tolerance on qd_ref (and on the axis speed sigma_dot, its
    projection) of one resynchronised cycle, over dt on u [rad/s^2] (docs/decisions.md, "Where
    the tolerance does not hold"). The axis speed cap solves (J J^T) x = Gamma, of condition
    cond_J^2, and the held motion's normal equations (cond_held); a backward-stable solve
    (LAPACK's dposv, Eigen's LLT) of condition kappa is exact to eps kappa relative, and the
    cap moves the axis speed bound by that share of sd_cap. The motion QP follows the bound
    with a = (sd_cap - sd) / dt, so qd_ref moves by |w| sd_cap eps kappa <= qd_max eps kappa
    (the cap keeps |w_i| sd_cap within the joints' speeds). The cap's history (w of the last
    moved cycle, not resynchronised) brings in the previous cycle's kappa. 1e-9 while
    eps kappa qd_max is below it (kappa < ~2e5 for the Panda).

    A cycle whose motion QP needed the slack (the relaxed QP, motion/relaxed_qp.py) is exact
    only to its band: the second solve holds each slack s_i within band_i = SLACK_TOLERANCE +
    1e-6 |s_i| of the first solve's, so the two back ends' slacks may differ by 2 |band|, and
    (26b), J u = rhs + Gamma a + s, passes that on to u by the solution's sensitivity at its
    active set (:func:`slack_gain`): qd_ref by ``relaxed_qd`` = dt 2 |band| slack_gain, with
    the same safety factor. Where the second solve failed, the first solve's answer is exact to
    its conditioning (:func:`relaxed_tolerance`)."""
    return np.maximum(TOL, CONDITIONING_SAFETY * np.maximum(EPS * cycle_kappa(trace) * float(trace["qd_max"]),
                                                            trace["relaxed_qd"]))


def cycle_kappa(trace: dict) -> np.ndarray:
    """The condition number each cycle's axis speed cap passes on (see cycle_tolerance)."""
    kappa = np.maximum(trace["cond_J"] ** 2, trace["cond_held"])
    kappa[1:] = np.maximum(kappa[1:], kappa[:-1].copy())
    return kappa


def assert_cycles_agree(py, nat, dt: float) -> None:
    """A resynchronised replay's (trace, statuses, events) against the Python one's: the same
    statuses and events, qd_ref, sigma_dot and u within :func:`cycle_tolerance` (u: / dt) of
    each cycle, the relaxed QP's slack within ``relaxed_slack`` (:func:`relaxed_tolerance`, the
    same safety factor), every other field within 1e-9."""
    tol = cycle_tolerance(py[0])
    slack_tol = np.maximum(TOL, CONDITIONING_SAFETY * py[0]["relaxed_slack"])
    for key, scale in (("motion.u", 1.0 / dt), ("motion.qd_ref", 1.0), ("admittance.sigma_dot", 1.0),
                       ("motion.slack", slack_tol / tol)):
        d = np.abs(nat[0][key] - py[0][key]).reshape(len(tol), -1).max(axis=1)
        bad = np.flatnonzero(~(d <= scale * tol))
        assert not bad.size, (f"{key} at cycle {bad[0]}: {d[bad[0]]:.3g} > {(scale * tol)[bad[0]]:.3g} "
                              f"(cond_J {py[0]['cond_J'][bad[0]]:.3g}, cond_held {py[0]['cond_held'][bad[0]]:.3g})")
    others = dict(nat[0], **{k: py[0][k] for k in ("motion.u", "motion.qd_ref", "admittance.sigma_dot",
                                                   "motion.slack")})
    assert_results_agree(py, (others,) + tuple(nat[1:]), dt)


def resynchronised_campaign_run(seed: int, duration: float, geometry: str | None = None):
    """Campaign run ``seed`` cut to ``duration`` [s] (its pushes and faults too), recorded, replayed
    resynchronised (replay_lockstep) and checked with assert_cycles_agree: (py, nat, dt)."""
    from leadthrough.apps.campaign import random_scenario
    data = random_scenario(seed)
    if geometry is not None:
        data["controller"]["link_geometry"] = geometry
    data["duration"] = duration
    data["operator"] = [dict(s, to=min(s["to"], duration)) for s in data["operator"] if s["from"] < duration]
    data["faults"] = [f for f in data.get("faults", []) if f["at"] < duration]
    scenario = scenario_from_dict(data)
    session, stream = record_stream(scenario)
    py, nat = replay_lockstep(session.model, scenario, stream, ("resync",), friction="nominal")
    dt = scenario.controller.dt
    assert_cycles_agree(py, nat, dt)
    return py, nat, dt


# 1576 was chosen on capsules (the default then) and is pinned to them to keep testing its
# ill-conditioned stretch there; 1680 has one on convex (cond_J 6.3e3 at cycle 1062; 1516, which
# had one, stays within the flat tolerances since the axis speed cap holds a near row only once
# it binds, bench/equivalence.json)
@pytest.mark.parametrize("seed,duration,geometry", [(1680, 4.3, None), (1576, 4.8, "capsules")])
def test_resynchronised_cycles_agree(seed, duration, geometry):
    """Two campaign runs with an ill-conditioned stretch (docs/decisions.md, "Where the tolerance
    does not hold"; 1576's free-running replay leaves 1e-9, 1680's stays within it), cut after
    that stretch: resynchronised before
    every cycle, the native cycle agrees with the Python one within cycle_tolerance, and the
    flat tolerances (1e-9 on qd_ref, 1e-9 / dt on u) fail only where the cap's condition
    number exceeds 1e6 (and do fail there: the seeds still test what they were chosen for).
    ``geometry``: the link geometry (None: the default, convex)."""
    py, nat, dt = resynchronised_campaign_run(seed, duration, geometry)
    du = np.abs(nat[0]["motion.u"] - py[0]["motion.u"]).max(axis=1)
    dqd = np.abs(nat[0]["motion.qd_ref"] - py[0]["motion.qd_ref"]).max(axis=1)
    over = (du > u_tolerance(dt)) | (dqd > TOL)
    assert over.any() and (cycle_kappa(py[0])[over] > 1e6).all()


@pytest.mark.parametrize("robot", ["panda", "ur5", "kinova"])
def test_slack_gain_is_the_finite_difference_sensitivity_of_the_relaxed_answer(robot):
    """cycle_tolerance's relaxed term rests on slack_gain, the sensitivity of the relaxed QP's
    second solve (u) to the slack it holds: holding the slack at its value + or - eps along
    each of its six directions (where that is feasible: the slack is the least the limits
    allow) and solving again gives the same columns (within 1e-3 of the largest entry).
    The problem: moving along x, a row whose value (26b) fixes (normal along y) 1 mm short of
    it, so (26) needs a slack."""
    from leadthrough.apps.campaign.draw import model_for
    from leadthrough.motion.kinematics import ReferenceKinematics
    from leadthrough.motion.motion_qp import MotionQP
    from leadthrough.motion.relaxed_qp import RelaxedMotionQP
    from leadthrough.motion.task_target import TaskTarget
    from leadthrough.motion import MotionConfig
    from leadthrough.qp import make_backend
    model = model_for(robot)
    n, dt = model.n, 0.004
    kin = ReferenceKinematics(model)
    kin.update(np.asarray(model.home, dtype=float), np.zeros(n))
    gamma = np.eye(6)[0]
    task = TaskTarget(gamma=gamma, sigma_dot=0.05, sigma_dot_ref=0.06)
    motion = MotionQP(n, dt, MotionConfig(), max_obstacle_rows=1)
    probe = motion.build(kin, np.zeros(n), -np.asarray(model.qdd_max), np.asarray(model.qdd_max), task, None, None,
                         np.inf)
    row = (1e-3 * np.eye(6)[1] @ motion.J_next)[None, :]
    fixed = 1e-3 * float(np.eye(6)[1] @ motion.rhs)
    strict = motion.build(kin, np.zeros(n), probe.x_lower[:n].copy(), probe.x_upper[:n].copy(), task, row,
                          np.array([fixed - 1e-3]), np.inf)
    assert not make_backend("daqp").solve(strict).ok
    relaxed = RelaxedMotionQP(n, strict.max_rows, "daqp")
    second = relaxed.solve(strict)
    assert second.ok and relaxed.slack(second) > 1e-3
    sensitivity = slack_sensitivity(relaxed.qp, second.x, n)
    qp, eps, solver = relaxed.qp, 1e-7, make_backend("daqp")
    slack = second.x[n + 1:].copy()
    checked = 0
    for i in range(6):
        for sign in (1.0, -1.0):  # the slack held at its value + sign eps e_i, where feasible
            qp.x_lower[n + 1:] = slack - 1e-11
            qp.x_upper[n + 1:] = slack + 1e-11
            qp.x_lower[n + 1 + i] += sign * eps
            qp.x_upper[n + 1 + i] += sign * eps
            shifted = solver.solve(qp, second)
            if shifted.ok:
                column = (shifted.x[:n] - second.x[:n]) / (sign * eps)
                np.testing.assert_allclose(column, sensitivity[:, i], atol=1e-3 * np.abs(sensitivity).max())
                checked += 1
                break
    assert checked >= 3


# -- no allocation, same errors -------------------------------------------------------------
def test_native_cycles_allocate_nothing(panda):
    """The allocation counter sees every allocation of the core's code (it counts the test
    hook's), and the native blocks make none in thousands of cycles."""
    native.reset_allocations_counted()
    native._allocate_while_counting(3)
    assert native.allocations_counted() >= 6
    golden, _ = load_trace(GOLDEN / "faults.npz")
    native.reset_allocations_counted()
    replay(panda, scenario_of("faults"), golden, "native", friction="nominal")
    assert native.allocations_counted() == 0


@pytest.mark.parametrize("change,field", [
    (dict(backend="cuda"), "controller.backend"),
    (dict(voting=VotingConfig(buffer=10, maj_set=5, maj_reset=2), rate_hz=5.0), "controller.rate_hz"),
])
def test_bad_values_give_one_line_errors(change, field):
    with pytest.raises(ConfigError) as err:
        ControllerConfig(**change)
    assert err.value.field == field and "\n" not in str(err.value)


@pytest.mark.parametrize("backend", ["python", "native"])
def test_the_same_errors_in_either_back_end(panda, backend):
    messages = []
    for kwargs in (dict(friction="bogus"), dict(config=ControllerConfig(observer=ObserverConfig(gain=(1.0, 2.0))))):
        cfg = kwargs.pop("config", ControllerConfig())
        cfg = ControllerConfig(**{**cfg.__dict__, "backend": backend})
        with pytest.raises(ConfigError) as err:
            LeadThroughController(panda, cfg, **kwargs)
        messages.append(str(err.value))
    expected = []
    for kwargs in (dict(friction="bogus"), dict(config=ControllerConfig(observer=ObserverConfig(gain=(1.0, 2.0))))):
        cfg = kwargs.pop("config", ControllerConfig())
        with pytest.raises(ConfigError) as err:
            LeadThroughController(panda, cfg, **kwargs)
        expected.append(str(err.value))
    assert messages == expected


def test_supervisor_matches_the_python_supervisor(panda):
    """Every check runs in C++ (tests/test_native_supervisor.py in depth): stale, missed,
    jumping, non-finite, out-of-range and near-limit float samples never take the Python
    type-checking path, and give the same outcomes and events."""
    from leadthrough.controller.native import NativeSupervisor
    from leadthrough.controller.supervisor import Supervisor

    rng = np.random.default_rng(5)
    dt = 0.004
    py, nat = Supervisor(panda, dt), NativeSupervisor(panda, dt)
    q0 = np.array(panda.home, dtype=float)
    py.reset(q0)
    nat.reset(q0)
    converted = 0
    other = nat._check_other
    def counting(*args):
        nonlocal converted
        converted += 1
        return other(*args)
    nat._check_other = counting
    m = Measurement.zeros(panda.n)
    t, q = 0.0, q0.copy()
    for k in range(3000):
        t += dt * (3 if k % 211 == 5 else 1) * (0 if k % 307 == 9 else 1)   # missed, stale
        q = q + rng.normal(0.0, 2e-4, panda.n)
        m.t, m.q[:], m.qd[:], m.tau[:] = t, q, rng.normal(0, 0.1, panda.n), rng.normal(0, 5, panda.n)
        if k % 401 == 17:
            m.q[:] += 0.05                                                    # a jump
        if 1200 < k < 1300:
            m.q[3] = panda.q_max[3] - 0.02                                    # near a limit
        if k % 503 == 11:
            m.tau[2] = np.nan
        if k % 997 == 3:
            m.qd[1] = 10.0                                                    # out of range
        assert nat.check_measurement(m) == py.check_measurement(m)
        assert (nat.sample_ok, nat.bad_samples, nat.stopped) == (py.sample_ok, py.bad_samples, py.stopped)
        np.testing.assert_array_equal(nat._last_q, py._last_q)
        np.testing.assert_array_equal(nat._near, py._near)
        if py.stopped:
            py.reset(q)
            nat.reset(q)
    events = py.pop_events()
    assert nat.pop_events() == events
    assert {"stale", "missed_samples", "jump", "non_finite", "out_of_range"} <= \
        {str(e.kind) for e in events}
    assert converted == 0


def test_hostile_samples_give_the_same_commands(panda):
    """Malformed and adversarial samples (NaN, inf, huge values, wrong shapes and types, bad
    time stamps) through both back ends: never a raise, the same statuses, events, commands."""
    rng = np.random.default_rng(19)
    ctrls = {b: LeadThroughController(panda, ControllerConfig(backend=b)) for b in ("python", "native")}
    for c in ctrls.values():
        c.reset(panda.home)
    q = np.array(panda.home, dtype=float)
    t = 0.0
    garbage = [np.nan, np.inf, -np.inf, 1e300, -1e300, 0.0, 5.0]
    for k in range(1500):
        t += 0.004
        q = q + rng.normal(0.0, 2e-4, panda.n)
        m = {"t": t, "q": q.copy(), "qd": rng.normal(0.0, 0.05, panda.n),
             "tau": panda.gravity(q) + rng.normal(0.0, 3.0, panda.n), "enabled": bool(rng.random() < 0.95),
             "orientation": bool(k // 400 % 2)}
        kind = rng.integers(12)
        if kind == 0:
            m[("q", "qd", "tau")[rng.integers(3)]][rng.integers(panda.n)] = garbage[rng.integers(len(garbage))]
        elif kind == 1:
            m[("q", "qd", "tau")[rng.integers(3)]] = np.zeros(panda.n - 1)         # wrong shape
        elif kind == 2:
            m["q"] = list(q)                                                        # not an array
        elif kind == 3:
            m["t"] = [np.nan, np.inf, t - 0.004, True, np.float64(t), int(t)][rng.integers(6)]
        elif kind == 4:
            m["qd"] = np.zeros(panda.n, dtype=int)                                  # integers
        out = []
        for c in ctrls.values():
            meas = Measurement.zeros(panda.n)
            for key, value in m.items():
                setattr(meas, key, value.copy() if isinstance(value, np.ndarray) else value)
            cmd = c.step(meas)
            c.account_compute_time(t, 0.0005)
            out.append((cmd.status, cmd.safety, cmd.state, cmd.q_ref.copy(), cmd.qd_ref.copy(),
                        [(e.t, str(e.kind)) for e in c.pop_events()]))
            if c.supervisor.stopped and not meas.enabled:
                c.reset(np.clip(q, panda.q_min, panda.q_max))
        (s1, o1, st1, q1, qd1, e1), (s2, o2, st2, q2, qd2, e2) = out
        assert (s2, o2, st2, e2) == (s1, o1, st1, e1), k
        np.testing.assert_allclose(q2, q1, atol=TOL, rtol=0)
        np.testing.assert_allclose(qd2, qd1, atol=TOL, rtol=0)


def test_native_is_the_default_back_end(panda):
    """ControllerConfig, a scenario without a backend key and the golden cases: "native" by
    default, "python" where the reference is pinned (tests/golden/golden_cases.py)."""
    assert ControllerConfig().backend == "native"
    scenario = scenario_from_dict({"name": "d", "duration": 1.0})
    assert scenario.controller.backend == "native"
    ctrl = LeadThroughController(panda, scenario.controller)
    assert ctrl.backend == "native" and isinstance(ctrl.observer, NativeMomentumObserver)
    assert {scenario_of(name).controller.backend for name in CASES} == {"python"}
