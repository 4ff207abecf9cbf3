"""ExcitationPlayer (``leadthrough identify --scenario``) against a scripted measurement stream:
an ideal robot that is where the previous command put it, with gaps injected in its samples
(a non-real-time host: docs/identification.md measured 100 ms stalls of a VM's vCPU)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from leadthrough.apps import identify_robot
from leadthrough.apps.identify_robot import (MAX_GAP, MAX_RERUNS, MAX_RESUMES, REST_BETWEEN, RESUME_BACK,
                                             RESUME_SEARCH, SEGMENT_SEPARATION, ExcitationPlayer)
from leadthrough.controller.command import Measurement
from leadthrough.errors import LeadThroughError
from leadthrough.estimation import ExcitationConfig, FilterConfig, FourierExcitation
from leadthrough.estimation.identification import split_at_gaps
from leadthrough.events import EventKind
from leadthrough.motion.braking_qp import brake_reference

DT = 1e-3  # [s]
FIT_GAP = MAX_GAP + 5.0  # [periods] the fit's max_gap (run_identification)


def trajectories(model):
    cfg = ExcitationConfig(fast_duration=1.0, slow_duration=0.4, seed=3)
    return [FourierExcitation(model, cfg), FourierExcitation(model, cfg.validation())]


def play(model, gaps, max_steps=400_000):
    """Runs the player; ``gaps(k, t, player) -> samples to skip`` before sample k's time t.
    Returns (player, times, commands (q_ref, qd_ref, u) per step, events)."""
    trajs = trajectories(model)
    player = ExcitationPlayer(model, trajs, DT)
    m = Measurement.zeros(model.n)
    m.q[:] = trajs[0].center
    player.reset(m.q.copy(), t=0.0)
    t, q, qd = 0.0, m.q.copy(), np.zeros(model.n)
    times, refs, events = [], [], []
    for k in range(max_steps):
        if player.done:
            break
        skip = gaps(k, t, player) if k > 0 else 0
        t += DT * (1 + skip)
        m.t = t
        m.q[:] = q
        m.qd[:] = qd
        cmd = player.step(m)
        events += player.pop_events()
        times.append(t)
        refs.append((cmd.q_ref.copy(), cmd.qd_ref.copy(), cmd.u.copy()))
        q, qd = cmd.q_ref.copy(), cmd.qd_ref.copy()  # the ideal robot follows the reference
    assert player.done, "the player did not finish"
    return player, np.array(times), refs, events


def local_time(player, trajectory, t):
    return t - player._t0 - player.starts[trajectory]


def at_fractions(fractions, skip, trajectory=0):
    """A gap of ``skip`` samples each time the trajectory's own time first passes one of
    ``fractions`` of its duration (the fractions reached again after a resume do not cut again)."""
    pending = sorted(fractions)

    def gaps(k, t, player):
        if pending and player.part == trajectory and player._phase == ExcitationPlayer.PLAY:
            if local_time(player, trajectory, t) >= pending[0] * player.trajectories[trajectory].duration:
                pending.pop(0)
                return skip
        return 0
    return gaps


def once(at_fraction, skip, trajectory=0):
    return at_fractions([at_fraction], skip, trajectory)


def check_limits(model, player, refs):
    """Every commanded reference within the joint limits, the velocity within the excitation's
    speed fraction, the acceleration within qdd_max, and the velocity continuous (|dqd| <= qdd_max dt)."""
    frac = player.trajectories[0].config.speed_fraction
    q = np.array([r[0] for r in refs])
    qd = np.array([r[1] for r in refs])
    u = np.array([r[2] for r in refs])
    lo, hi = np.asarray(model.q_min), np.asarray(model.q_max)
    assert np.all(q >= lo) and np.all(q <= hi)
    assert np.all(np.abs(qd) <= frac * np.asarray(model.qd_max) * (1 + 1e-6))
    assert np.all(np.abs(u) <= np.asarray(model.qdd_max) * (1 + 1e-6))
    assert np.all(np.abs(np.diff(qd, axis=0)) <= np.asarray(model.qdd_max) * DT * (1 + 1e-3) + 1e-9)


def continuous(log, traj):
    steps = np.diff(log.t)
    return steps.max() <= (MAX_GAP + 1) * DT + 1e-9 and abs((log.t[-1] - log.t[0]) - traj.duration) <= 2 * DT


def test_a_short_gap_is_ridden_through(panda):
    player, _, refs, _ = play(panda, once(0.5, MAX_GAP - 1))
    assert player.stop_cause is None and player.resumes == [] and player.reruns == []
    logs = player.logs()
    assert all(continuous(log, traj) for log, traj in zip(logs, player.trajectories))
    check_limits(panda, player, refs)


def test_a_long_gap_brakes_and_joins_the_trajectory_in_motion_a_little_before_the_cut(panda):
    skip = 5 * MAX_GAP  # 100 ms at 1 kHz: what the CI's VM does
    player, times, refs, events = play(panda, once(0.3, skip))
    assert player.stop_cause is None, player.stop_cause  # before segments: re-run from the start
    assert player.reruns == [] and len(player.resumes) == 1
    resume = player.resumes[0]
    traj = player.trajectories[0]
    assert resume["trajectory"] == 0 and resume["missed"] == skip and resume["during"] == "trajectory"
    assert resume["cut_at"] == pytest.approx(0.3 * traj.duration, abs=2 * DT)
    # joined RESUME_BACK before the cut (or up to RESUME_SEARCH earlier), in motion
    assert resume["cut_at"] - RESUME_BACK - RESUME_SEARCH - DT <= resume["resume_at"] <= resume["cut_at"] - RESUME_BACK + DT
    _, qd_join, _ = traj.evaluate(resume["resume_at"])
    assert np.abs(qd_join).max() > 0.05
    ev = [e for e in events if e.kind == EventKind.MISSED_SAMPLES and e.info.get("outcome") == "brake_and_resume"]
    assert len(ev) == 1 and ev[0].info["trajectory"] == 0 and ev[0].info["missed"] == skip
    # two segments, together the whole trajectory; the log is cut between them for the fit
    spans = player.segments[0]
    assert len(spans) == 2 and spans[1][0] == pytest.approx(resume["resume_at"], abs=2 * DT)
    assert player.coverage(0) == pytest.approx(1.0, abs=2e-3)
    log = player.logs()[0]
    assert len(split_at_gaps(log, FIT_GAP)) == 2
    gap = int(np.argmax(np.diff(log.t)))
    assert log.t[gap + 1] - log.t[gap] >= (skip + SEGMENT_SEPARATION) * DT
    # where the new segment starts (resume_at), the reference is the trajectory's (q, qd, qdd)
    i0 = int(np.searchsorted(times, log.t[gap + 1]))
    at = times[i0] + DT - player._t0  # the reference's time, the trajectory's own
    assert resume["resume_at"] <= at <= resume["resume_at"] + DT + 1e-9
    for got, want in zip(refs[i0], traj.evaluate(at)):
        np.testing.assert_allclose(got, want, atol=1e-5)
    check_limits(panda, player, refs)  # the join too: within the limits, velocity continuous
    assert continuous(player.logs()[1], player.trajectories[1])
    # the schedule went on: validation after the rest
    assert player.logs()[1].t[0] - log.t[-1] == pytest.approx(REST_BETWEEN, abs=3 * DT)


def test_several_long_gaps_in_one_trajectory_keep_every_segment(panda):
    from leadthrough.estimation.identification import preprocess

    fractions = [0.15, 0.3, 0.45, 0.6, 0.8, 0.95]
    player, _, refs, events = play(panda, at_fractions(fractions, 5 * MAX_GAP))
    assert player.stop_cause is None, player.stop_cause
    assert len(player.resumes) == len(fractions) and player.reruns == []
    assert len(player.segments[0]) == len(fractions) + 1
    assert player.coverage(0) == pytest.approx(1.0, abs=2e-3)
    log = player.logs()[0]
    data = preprocess(log, FilterConfig(max_gap=FIT_GAP))
    assert len(data.segments) == len(fractions) + 1 and data.dropped == ()
    # each segment, trimmed, overlaps the next in the trajectory's own time: nothing is missing
    spans = sorted(player.segments[0])
    trim = FilterConfig().trim
    assert all(b[0] + trim < a[1] - trim for a, b in zip(spans, spans[1:]))
    check_limits(panda, player, refs)


def test_a_gap_during_a_join_brakes_and_joins_again(panda):
    cut = once(0.5, 5 * MAX_GAP)
    state = {"joining": 0, "done": False}

    def gaps(k, t, player):
        if player._phase == ExcitationPlayer.JOIN and not state["done"]:
            state["joining"] += 1
            if state["joining"] == 50:  # well inside the join
                state["done"] = True
                return 5 * MAX_GAP
        return cut(k, t, player)

    player, _, refs, events = play(panda, gaps)
    assert state["done"] and player.stop_cause is None, player.stop_cause
    assert [r["during"] for r in player.resumes] == ["trajectory", "join"] and player.reruns == []
    first, second = player.resumes
    assert second["cut_at"] == first["cut_at"] and second["resume_at"] == first["resume_at"]
    assert len(player.segments[0]) == 2 and player.coverage(0) == pytest.approx(1.0, abs=2e-3)
    check_limits(panda, player, refs)


def test_resumes_are_bounded(panda):
    """A gap every 0.3 s of the trajectory, less than RESUME_BACK: no progress, abandoned."""
    state = {"since": None}

    def gaps(k, t, player):
        if player._phase != ExcitationPlayer.PLAY or player.part != 0:
            state["since"] = None
            return 0
        state["since"] = t if state["since"] is None else state["since"]
        if t - state["since"] >= 0.3 and local_time(player, 0, t) > 2.0:
            state["since"] = None
            return 5 * MAX_GAP
        return 0

    player, _, refs, _ = play(panda, gaps)
    assert player.stop_cause is not None and f"MAX_RESUMES = {MAX_RESUMES}" in player.stop_cause, player.stop_cause
    assert len(player.resumes) == MAX_RESUMES
    assert np.abs(refs[-1][1]).max() == 0.0  # braked to rest
    check_limits(panda, player, refs)


def test_without_a_join_within_the_limits_the_trajectory_is_re_run_from_its_start(panda, monkeypatch):
    def no_join(*args, **kwargs):
        raise LeadThroughError("ruckig could not compute the trajectory (test)")

    monkeypatch.setattr(identify_robot, "rest_to_state", no_join)
    player, times, refs, events = play(panda, once(0.5, 5 * MAX_GAP))
    assert player.stop_cause is None, player.stop_cause
    assert len(player.reruns) == 1 and player.reruns[0]["covered"] == pytest.approx(0.5, abs=0.01)
    assert player.resumes[0]["resume_at"] == 0.0
    logs = player.logs()
    assert all(continuous(log, traj) for log, traj in zip(logs, player.trajectories))  # a fresh log
    i0 = int(np.searchsorted(times, logs[0].t[0]))
    assert np.abs(refs[i0 - 1][1]).max() == 0.0  # from rest at the centre, like the first run
    assert np.abs(refs[i0 - 1][0] - player.trajectories[0].center).max() < 1e-9
    check_limits(panda, player, refs)

    cut = set()

    def every_run(k, t, player):  # each run (a re-run starts a fresh log) cut half way
        if player.part == 0 and player._phase == ExcitationPlayer.PLAY and len(player.reruns) not in cut \
                and local_time(player, 0, t) >= 0.5 * player.trajectories[0].duration:
            cut.add(len(player.reruns))
            return 5 * MAX_GAP
        return 0

    player, _, refs, _ = play(panda, every_run)
    assert player.stop_cause is not None and f"MAX_RERUNS = {MAX_RERUNS}" in player.stop_cause, player.stop_cause
    assert len(player.reruns) == MAX_RERUNS
    assert np.abs(refs[-1][1]).max() == 0.0
    check_limits(panda, player, refs)


def test_a_gap_at_rest_between_the_trajectories_changes_nothing(panda):
    def gaps(k, t, player):
        end0 = player._t0 + player.starts[0] + player.trajectories[0].duration
        return 5 * MAX_GAP if abs(t - (end0 + 0.3)) < 0.5 * DT else 0
    player, _, refs, _ = play(panda, gaps)
    assert player.stop_cause is None and player.resumes == [] and player.reruns == []
    check_limits(panda, player, refs)


@pytest.fixture(scope="module")
def players(panda, ur5):
    """One trajectory each: the tests' Panda one, and a UR5 one as run by ``--excitation 4``."""
    cfg = ExcitationConfig(fast_duration=4.0, slow_duration=1.6, seed=11)
    return {"panda": ExcitationPlayer(panda, trajectories(panda)[:1], DT),
            "ur5": ExcitationPlayer(ur5, [FourierExcitation(ur5, cfg)], DT)}


@settings(max_examples=150, deadline=None)
@given(cut=st.floats(0.0, 1.0), missed=st.integers(MAX_GAP + 1, 300), robot=st.sampled_from(["panda", "ur5"]))
def test_the_join_respects_the_limits_wherever_the_trajectory_is_cut(cut, missed, robot, players):
    """Braked to rest from the trajectory's state just after a gap at a random time, the join
    reaches the trajectory's state at the resume time within the excitation's speed and
    acceleration fractions of the limits and inside the position limits. (Where none exists
    the player re-runs from the start; on these trajectories one always does: 400 of 400
    random cuts joined at the first time tried.)"""
    player = players[robot]
    model, traj = player.model, player.trajectories[0]
    cut_at = cut * traj.duration
    q, qd, qdd = (np.array(x) for x in traj.evaluate(min(cut_at + missed * DT, traj.duration)))
    lo, hi = -np.asarray(model.qdd_max), np.asarray(model.qdd_max)
    for _ in range(100_000):
        if brake_reference(q, qd, qdd, DT, lo, hi):
            break
    planned = player.plan_join(q, 0, max(cut_at - RESUME_BACK, 0.0))
    assert planned is not None
    move, at = planned
    assert max(cut_at - RESUME_BACK - RESUME_SEARCH, 0.0) - DT <= at <= max(cut_at - RESUME_BACK, 0.0) + DT
    v = traj.config.speed_fraction * np.asarray(model.qd_max)
    a = traj.config.acceleration_fraction * np.asarray(model.qdd_max)
    for s in np.linspace(0.0, move.duration, 400):
        qs, qds, qdds = (np.asarray(x) for x in move.at_time(s))
        assert np.all(np.abs(qds) <= v * (1 + 1e-6)) and np.all(np.abs(qdds) <= a * (1 + 1e-6))
        assert np.all(qs >= model.q_min) and np.all(qs <= model.q_max)
    start = [np.asarray(x) for x in move.at_time(0.0)]
    np.testing.assert_allclose(start[0], q, atol=1e-9)
    assert np.allclose(start[1], 0.0) and np.allclose(start[2], 0.0)
    end = [np.asarray(x) for x in move.at_time(move.duration)]
    for got, want in zip(end, traj.evaluate(at)):
        np.testing.assert_allclose(got, want, atol=1e-6)
