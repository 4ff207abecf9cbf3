"""ExcitationPlayer (``leadthrough identify --scenario``) against a scripted measurement stream:
an ideal robot that is where the previous command put it, with gaps injected in its samples
(a non-real-time host: docs/identification.md measured 100 ms stalls of a VM's vCPU)."""

from __future__ import annotations

import numpy as np
import pytest

from leadthrough.apps.identify_robot import KEEP_FRACTION, MAX_GAP, MAX_RERUNS, REST_BETWEEN, ExcitationPlayer
from leadthrough.controller.command import Measurement
from leadthrough.estimation import ExcitationConfig, FourierExcitation
from leadthrough.events import EventKind

DT = 1e-3  # [s]


def trajectories(model):
    cfg = ExcitationConfig(fast_duration=1.0, slow_duration=0.4, seed=3)
    return [FourierExcitation(model, cfg), FourierExcitation(model, cfg.validation())]


def play(model, gaps, max_steps=200_000):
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


def once(at_fraction, skip, trajectory=0):
    """A gap of ``skip`` samples once the given trajectory is ``at_fraction`` through."""
    state = {"done": False}

    def gaps(k, t, player):
        start = player.starts[trajectory] + player._t0
        if not state["done"] and player.part == trajectory and t - start >= at_fraction * player.trajectories[trajectory].duration:
            state["done"] = True
            return skip
        return 0
    return gaps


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
    assert player.stop_cause is None and player.reruns == [] and player.kept == []
    logs = player.logs()
    assert all(continuous(log, traj) for log, traj in zip(logs, player.trajectories))
    check_limits(panda, player, refs)


def test_a_long_gap_brakes_and_reruns_the_trajectory_from_its_start(panda):
    skip = 5 * MAX_GAP  # 100 ms at 1 kHz: what the CI's VM does
    player, times, refs, events = play(panda, once(0.5, skip))
    assert player.stop_cause is None, player.stop_cause  # main: "missed_samples", nothing identified
    assert len(player.reruns) == 1
    rerun = player.reruns[0]
    assert rerun["trajectory"] == 0 and rerun["missed"] == skip
    assert 0.45 <= rerun["covered"] <= 0.55
    ev = [e for e in events if e.kind == EventKind.MISSED_SAMPLES and e.info.get("outcome") == "brake_and_rerun"]
    assert len(ev) == 1 and ev[0].info["trajectory"] == 0 and ev[0].info["rerun"] == 1
    logs = player.logs()
    # both logs are complete and continuous: the identification log is the re-run's only
    assert all(continuous(log, traj) for log, traj in zip(logs, player.trajectories))
    assert logs[0].t[0] > rerun["t"]
    # the re-run started from rest at the centre, like the first run
    i0 = int(np.searchsorted(times, logs[0].t[0]))
    assert np.abs(refs[i0 - 1][1]).max() == 0.0
    assert np.abs(refs[i0 - 1][0] - player.trajectories[0].center).max() < 1e-9
    check_limits(panda, player, refs)
    # the schedule went on: validation after the rest
    assert logs[1].t[0] - logs[0].t[-1] == pytest.approx(REST_BETWEEN, abs=3 * DT)


def test_a_gap_at_rest_between_the_trajectories_changes_nothing(panda):
    def gaps(k, t, player):
        end0 = player._t0 + player.starts[0] + player.trajectories[0].duration
        return 5 * MAX_GAP if abs(t - (end0 + 0.3)) < 0.5 * DT else 0
    player, _, refs, _ = play(panda, gaps)
    assert player.stop_cause is None and player.reruns == []
    check_limits(panda, player, refs)


def test_reruns_are_bounded_and_the_longest_run_is_kept_when_it_covered_enough(panda):
    late = KEEP_FRACTION + 0.5 * (1 - KEEP_FRACTION)

    def every_run(fraction):
        cut = set()

        def gaps(k, t, player):
            start = player.starts[0] + player._t0
            key = round(start, 6)
            if player.part == 0 and key not in cut and t - start >= fraction * player.trajectories[0].duration:
                cut.add(key)
                return 5 * MAX_GAP
            return 0
        return gaps

    player, _, refs, events = play(panda, every_run(late))
    assert player.stop_cause is None
    assert len(player.reruns) == MAX_RERUNS and player.kept == [0]
    assert [e.info["outcome"] for e in events if e.info.get("outcome", "").startswith("brake_and")] == \
        ["brake_and_rerun"] * MAX_RERUNS + ["brake_and_keep"]
    log = player.logs()[0]
    assert np.diff(log.t).max() <= (MAX_GAP + 1) * DT + 1e-9  # continuous: one run only
    assert (log.t[-1] - log.t[0]) / player.trajectories[0].duration == pytest.approx(late, abs=0.01)
    check_limits(panda, player, refs)

    player, _, refs, _ = play(panda, every_run(0.5))
    assert player.stop_cause is not None and "MAX_RERUNS" in player.stop_cause, player.stop_cause
    assert len(player.reruns) == MAX_RERUNS and player.kept == []
    assert np.abs(refs[-1][1]).max() == 0.0  # braked to rest
    check_limits(panda, player, refs)


def test_a_gap_while_returning_to_the_start_brakes_and_returns_again(panda):
    cut = once(0.5, 5 * MAX_GAP)
    state = {"returning": 0, "done": False}

    def gaps(k, t, player):
        if player._phase == ExcitationPlayer.RETURN and not state["done"]:
            state["returning"] += 1
            if state["returning"] == 50:  # well inside the return
                state["done"] = True
                return 5 * MAX_GAP
        return cut(k, t, player)

    player, _, refs, events = play(panda, gaps)
    assert state["done"] and player.stop_cause is None, player.stop_cause
    assert len(player.reruns) == 1  # the return's gap costs no re-run of the trajectory
    assert [e.info["outcome"] for e in events if e.info.get("outcome", "").startswith("brake_and")] == \
        ["brake_and_rerun", "brake_and_return"]
    assert all(continuous(log, traj) for log, traj in zip(player.logs(), player.trajectories))
    check_limits(panda, player, refs)
