"""Supervisor: one test per fault kind with its outcome, and adversarial measurements."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from leadthrough.controller import ControllerConfig, LeadThroughController, Measurement, Outcome
from leadthrough.scenario import run_scenario, scenario_from_dict

DT = 1 / 250


def faulted(faults, force=(14.0, 3.0, 0.0), duration=3.0, operator=None, **controller):
    return scenario_from_dict({
        "name": "fault", "duration": duration, "controller": {"friction": "nominal", **controller},
        "plant": {"inertia_error": 0.0},
        "operator": operator or [{"from": 0.2, "to": duration, "force": list(force)}],
        "faults": faults})


def run(panda, scenario):
    result = run_scenario(scenario, model=panda)
    return result.metrics, result.log


def assert_within_limits(panda, log, start=0, resync=None):
    """Joints inside their limits; the references' accelerations inside the limits, except
    across a resync (after missed samples the references restart from the measured state)."""
    k = log.count
    q, qd = log.q_true[start:k], log.qd_true[start:k]
    assert np.all(q >= panda.q_min) and np.all(q <= panda.q_max)
    assert np.all(np.abs(qd) <= panda.qd_max)
    accel = np.diff(log.qd_ref[start:k], axis=0) / DT
    if resync is not None:
        accel[resync - start - 1] = 0.0
    assert np.all(np.abs(accel) <= panda.qdd_max * (1 + 1e-6))


def events_of(metrics, kind):
    return [e for e in metrics["events"] if e["kind"] == kind]


def tcp_speed(log, i):
    return float(np.linalg.norm(log.tcp_twist[i, :3]))


def test_a_persisting_nan_is_held_then_stops_the_robot(panda):
    m, log = run(panda, faulted([{"at": 1.0, "kind": "nan", "signal": "tau", "joint": 2, "cycles": 20}]))
    (hold,) = [e for e in events_of(m, "non_finite") if e["outcome"] == "hold"]
    (stop,) = [e for e in events_of(m, "non_finite") if e["outcome"] == "protective_stop"]
    assert hold["t"] == pytest.approx(1.0) and stop["t"] == pytest.approx(1.0 + 4 * DT)
    assert m["protective_stops"] == 1
    assert tcp_speed(log, int(1.0 / DT) - 1) > 0.05  # it was moving...
    assert tcp_speed(log, log.count - 1) < 1e-3      # ...and is at rest, despite the push
    assert_within_limits(panda, log)


def test_a_short_nan_is_only_held(panda):
    m, log = run(panda, faulted([{"at": 1.0, "kind": "nan", "signal": "qd", "joint": 4, "cycles": 2}]))
    assert [e["outcome"] for e in events_of(m, "non_finite")] == ["hold"]
    assert m["protective_stops"] == 0
    assert tcp_speed(log, int(1.5 / DT)) > 0.05  # the guidance goes on
    assert_within_limits(panda, log)


def test_a_stale_sample_stream_stops_the_robot(panda):
    m, log = run(panda, faulted([{"at": 1.0, "kind": "stale", "cycles": 10}]))
    assert [e["outcome"] for e in events_of(m, "stale")] == ["hold", "protective_stop"]
    assert tcp_speed(log, log.count - 1) < 1e-3
    assert_within_limits(panda, log)


def test_dropped_samples_brake_and_rearm_the_observer(panda):
    m, log = run(panda, faulted([{"at": 1.0, "kind": "drop", "cycles": 5}]))
    (missed,) = events_of(m, "missed_samples")
    assert missed["missed"] == 5 and missed["t"] == pytest.approx(1.0 + 5 * DT)
    assert m["protective_stops"] == 0
    i = int(round(missed["t"] / DT))
    assert log.state[i] == 0  # braking: the state machine sees the device released
    # the servo held the robot meanwhile: the references restart from the measured state
    assert np.allclose(log.qd_ref[i], log.qd[i], atol=0.05)
    assert_within_limits(panda, log, resync=i)


@pytest.mark.parametrize("backend", ["python", "native"])
def test_a_late_sample_that_also_jumped_still_brakes(panda, backend):
    """Five samples dropped and the first one after them jumped (campaign seed 10983, z1: the
    jump hid the gap, the cycle held on a 20 ms old sample and went on along the axis while the
    robot had braked, and the true tool left the axis by 0.21 mm). The gap is seen before the
    sample is judged: the cycle brakes at once, and the references restart from the first good
    sample after it."""
    m, log = run(panda, faulted([{"at": 1.0, "kind": "drop", "cycles": 5},
                                 {"at": 1.0 + 4.5 * DT, "kind": "jump", "joint": 3, "cycles": 2}], backend=backend))
    (missed,) = events_of(m, "missed_samples")
    (jump,) = events_of(m, "jump")
    assert missed["missed"] == 5 and missed["t"] == pytest.approx(1.0 + 5 * DT)
    assert jump["t"] == missed["t"] and jump["outcome"] == "hold"
    assert m["protective_stops"] == 0
    i = int(round(missed["t"] / DT))
    assert log.state[i] == 0 and log.state[i + 1] == 0  # braking on both jumped samples
    good = i + 2  # the first good sample: the references restart from the measured state
    assert np.allclose(log.qd_ref[good], log.qd[good], atol=0.05)
    assert_within_limits(panda, log, resync=good)


def test_a_torque_spike_reads_as_a_collision(panda):
    m, log = run(panda, faulted([{"at": 1.0, "kind": "spike", "signal": "tau", "joint": 2, "cycles": 8,
                                  "magnitude": 60.0}]))
    (stop,) = events_of(m, "excessive_wrench")
    assert stop["outcome"] == "protective_stop" and (stop["force"] > 60.0 or stop["moment"] > 10.0)
    assert tcp_speed(log, log.count - 1) < 1e-3
    assert_within_limits(panda, log)


def test_a_reading_beyond_the_joint_range_stops_at_once(panda):
    """One torque sample beyond 1.5 x the effort limit (87 N m on joint 1): out_of_range,
    a protective stop in that very cycle, and the robot brakes to rest within its limits."""
    m, log = run(panda, faulted([{"at": 1.0, "kind": "spike", "signal": "tau", "joint": 1, "cycles": 1,
                                  "magnitude": 200.0}]))
    (stop,) = events_of(m, "out_of_range")
    assert stop["outcome"] == "protective_stop" and stop["joint"] == "panda_joint1"
    assert stop["t"] == pytest.approx(1.0) and m["protective_stops"] == 1
    i = int(round(1.0 / DT))
    assert log.safety[i] == 3 and log.state[i] == 0  # stopped: the state machine sees no enable
    assert tcp_speed(log, i - 1) > 0.05 and tcp_speed(log, log.count - 1) < 1e-3
    assert_within_limits(panda, log)


def test_an_impossible_jump_in_q_is_held_then_stops(panda):
    m, log = run(panda, faulted([{"at": 1.0, "kind": "jump", "joint": 3, "cycles": 10, "magnitude": 0.2}]))
    assert [e["outcome"] for e in events_of(m, "jump")] == ["hold", "protective_stop"]
    assert tcp_speed(log, log.count - 1) < 1e-3
    assert_within_limits(panda, log)


def test_repeated_overruns_brake(panda):
    m, log = run(panda, faulted([{"at": 1.0, "kind": "overrun", "cycles": 4, "magnitude": 0.01}]))
    overruns = events_of(m, "deadline_overrun")
    assert [e["consecutive"] for e in overruns] == [1, 2, 3, 4]
    i = int(round(1.0 / DT)) + 3
    assert log.state[i] == 0 and m["protective_stops"] == 0
    assert_within_limits(panda, log)


def test_a_collision_force_stops_and_release_and_press_resets(panda):
    # a 40 N blow where a push never exceeds 30 N
    scenario = faulted([], operator=[{"from": 0.2, "to": 1.0, "force": [40.0, 0.0, 0.0], "ramp": 0.05},
                                     {"from": 1.5, "to": 1.7, "enable": False},
                                     {"from": 2.0, "to": 3.0, "force": [0.0, 12.0, 0.0]}], collision_force=30.0)
    m, log = run(panda, scenario)
    (stop,) = events_of(m, "excessive_wrench")
    (reset,) = events_of(m, "protective_stop_reset")
    assert 0.2 < stop["t"] < 0.35 and reset["t"] == pytest.approx(1.7, abs=DT)
    assert m["segments"][0]["travel"] < 0.05 and tcp_speed(log, int(1.3 / DT)) < 1e-3  # stopped at once
    assert m["segments"][2]["selected_axis"] == "y" and m["segments"][2]["travel"] > 0.05
    assert_within_limits(panda, log)


@pytest.fixture(scope="module")
def controller(panda):
    return LeadThroughController(panda, ControllerConfig(), friction="nominal")


def test_reset_starts_a_session_like_a_new_controller(panda, controller):
    """The fuzz test below resets one controller per example: reset must equal a new one."""
    fresh = LeadThroughController(panda, ControllerConfig(), friction="nominal")
    rng = np.random.default_rng(3)
    meas = Measurement.zeros(panda.n)
    for ctrl in (controller, fresh):
        ctrl.reset(panda.home)
    controller.step(Measurement(t=1e300, q=np.full(panda.n, np.nan), qd=np.zeros(panda.n), tau=np.zeros(panda.n)))
    controller.reset(panda.home)  # whatever happened before is gone
    for k in range(40):
        meas.t = k * DT
        meas.q[:] = panda.home + 1e-4 * rng.standard_normal(panda.n)
        meas.tau[:] = panda.gravity(meas.q) + rng.normal(0.0, 2.0, panda.n)
        a = controller.step(meas)
        qa = a.q_ref.copy()
        b = fresh.step(meas)
        assert np.array_equal(qa, b.q_ref) and a.state == b.state and a.safety == b.safety


SPECIAL = np.array([np.nan, np.inf, -np.inf, 0.0, -0.0, 1e300, -1e300, 1e-300, 5e-324,
                    np.finfo(float).max, 3.0, -3.0, 100.0])


def adversarial(rng: np.random.Generator, n: int) -> np.ndarray:
    """n values, each a special one (not-a-number, infinities, signed zeros, huge, tiny,
    subnormal, plausible) or a float of any sign and magnitude 1e-300..1e300."""
    wide = rng.standard_normal(n) * 10.0 ** rng.uniform(-300.0, 300.0, n)
    return np.where(rng.random(n) < 0.5, SPECIAL[rng.integers(0, SPECIAL.size, n)], wide)


BAD_TIMES = ("same", "back", "nan", "inf", "-inf", "late")  # not advancing, out of order, not a number, late
SAMPLE = st.tuples(st.sampled_from(["plausible", "plausible", "garbage", "mixed"]),  # kind
                   st.booleans(), st.sampled_from(BAD_TIMES),  # a good time stamp, else which bad one
                   st.booleans(), st.booleans())  # enabled, orientation


@settings(max_examples=10_000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2 ** 63 - 1), samples=st.lists(SAMPLE, min_size=1, max_size=6))
def test_random_and_adversarial_measurements_never_raise(panda, controller, seed, samples):
    """Every example is a new session (reset) with time increasing by one period per sample,
    unless the draw corrupts it; plausible samples are a continuous walk near home.
    Hypothesis draws each sample's kind, time and flags in one strategy; the vectors come from
    a generator it seeds (drawing 21 floats a sample element by element, or each flag through
    ``st.data()``, cost most of the test's time)."""
    n = panda.n
    controller.reset(panda.home)
    meas = Measurement.zeros(n)
    q = np.array(panda.home)
    t = 0.0  # the latest finite time stamp so far
    rng = np.random.default_rng(seed)
    for mode, good_time, bad_time, enabled, orientation in samples:
        if mode == "plausible":
            q = q + rng.uniform(-1e-3, 1e-3, n)
            meas.q[:] = q
            meas.qd[:] = rng.uniform(-0.2, 0.2, n)
            meas.tau[:] = panda.gravity(q) + rng.uniform(-10.0, 10.0, n)
        else:
            for arr in (meas.q, meas.qd, meas.tau):
                arr[:] = adversarial(rng, n)
            if mode == "mixed":
                meas.q[:] = q
        good_time = good_time or mode == "plausible"
        if good_time:
            meas.t = t = t + DT
        else:
            meas.t = {"same": t, "back": t - DT, "nan": np.nan, "inf": np.inf, "-inf": -np.inf,
                      "late": t + 10 * DT}[bad_time]
            if np.isfinite(meas.t) and meas.t > t:  # an arriving sample's time counts, held or not
                t = meas.t
        meas.enabled = enabled
        meas.orientation = orientation
        stopped_before = controller.supervisor.stopped
        cmd = controller.step(meas)
        assert np.all(np.isfinite(cmd.q_ref)) and np.all(np.isfinite(cmd.qd_ref))
        assert np.all(cmd.q_ref >= panda.q_min) and np.all(cmd.q_ref <= panda.q_max)
        assert np.all(np.abs(cmd.qd_ref) <= panda.qd_max * (1 + 1e-12))
        assert isinstance(cmd.safety, Outcome)
        bad = not (np.isfinite(meas.q).all() and np.isfinite(meas.qd).all() and np.isfinite(meas.tau).all())
        if bad:
            assert not controller.supervisor.sample_ok and cmd.safety >= Outcome.HOLD
        elif mode == "plausible" and good_time and not stopped_before:
            assert controller.supervisor.sample_ok  # a plausible, timely sample is used
