"""``leadthrough identify --scenario FILE``: identification on the scenario's robot, through its driver.

The excitation (the same Fourier trajectories as on the simulated plant, paper Sec. 4.1)
runs through the control loop with :class:`ExcitationPlayer` standing where the lead-through
controller stands: an identification trajectory, a rest, then a validation trajectory (other
seed and frequencies), both centred on the pose the robot stands in (read before anything
moves). Every sample is checked by the same :class:`~leadthrough.controller.Supervisor` as
when guiding; should it stop (or the robot fail), the player brakes every joint to rest and
the identification is abandoned (exit 1).

A host that is not real-time misses samples now and then (measured in docs/identification.md:
a virtual machine's vCPU is descheduled for 100 ms at a time while the robot streams on). A gap
of up to ``MAX_GAP`` samples is ridden through (the fit's resampling bridges it). A longer one
cuts the trajectory's log: every joint brakes to rest within its acceleration limit, then
ruckig's time-optimal move (within the excitation's own speed and acceleration fractions of the
joint limits) joins the trajectory *in motion* at its state (q, qd, qdd) ``RESUME_BACK`` before
the furthest it got, and the trajectory goes on from there into a new segment of the same log
(the brake and the join are not logged; the fit filters each segment on its own,
estimation/identification.py ``preprocess``). Where no join within the limits exists (nor up to
``RESUME_SEARCH`` earlier), the trajectory is re-run from its start with a fresh log, as before
segments (rest to rest, at most ``MAX_RERUNS`` times). A gap during a join brakes again and joins
again. At most ``MAX_RESUMES`` gaps per identification; one more abandons it (exit 1). The
resumes, the re-runs, each trajectory's segments and coverage are reported in validation.json
(``excitation_resumes``, ``excitation_reruns``, ``excitation_segments``, ``excitation_coverage``).

Writes ``identification.csv`` and ``validation.csv`` (t, q, qd, tau as measured),
``friction.toml``, ``inertia.toml``, ``validation.json`` and ``validation.md`` (paper Table 2
on the validation trajectory, and the load the identified model sees beyond the TCP frame:
a gripper missing from the URDF shows up there).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..controller.command import Command, Measurement, overall_status
from ..controller.supervisor import Outcome, Supervisor
from ..errors import LeadThroughError
from ..estimation.datalog import JointLog, LogRecorder
from ..estimation.excitation import ExcitationConfig, FourierExcitation
from ..estimation.identification import IdentificationConfig
from ..events import Event, EventKind
from ..io.files import write_text_atomic
from ..io.joint_log_csv import write_csv
from ..loop import ControlLoop, LoopObserver
from ..motion.braking_qp import brake_reference
from ..motion.stage import MotionStatus
from ..robot.model import RobotModel
from ..scenario.robot_setup import build_robot, clock_for, native_rate
from ..scenario.runner import build_model, initial_pose
from ..scenario.schema import Scenario
from ..sim.hand import ScriptedOperator
from ..sim.sim_robot import SimRobot
from ..teach.rest_to_rest import peaks, rest_to_rest, rest_to_state
from .identify import build_report, identify_from_logs, markdown_report, write_outputs

REST_BETWEEN = 1.0  # [s] at rest between the identification and the validation trajectory
MAX_GAP = 20  # [samples] missed in a row that the excitation rides through (the fit's resampling bridges them)
START_TOLERANCE = 0.01  # [rad] the robot may not have moved between reading its pose and starting
# [s] a trajectory is joined this long before the furthest it got: more than a segment too short to
# filter (2 x FilterConfig.trim + the Savitzky-Golay window = 0.53 s), so the trimmed segments overlap
RESUME_BACK = 0.6
RESUME_SEARCH = 1.0  # [s] how much further back a join is looked for when none within the limits exists
RESUME_STEP = 0.1  # [s] between the join times tried
MAX_RESUMES = 40  # [-] gaps longer than MAX_GAP (while a trajectory runs or is joined) per identification
SEGMENT_SEPARATION = 2 * MAX_GAP  # [samples] at least between two segments (the fit cuts at > MAX_GAP + 5)
MAX_RERUNS = 3  # [-] re-runs of one trajectory from its start, when no join within the limits exists
SETTLE = 0.2  # [s] at rest at the trajectory's start before a re-run
RETURN_JERK_TIME = 0.1  # [s] the join's jerk limit is its acceleration limit / this

class NotConfirmed(LeadThroughError):
    """The user did not let the robot move."""


class IdentificationAborted(LeadThroughError):
    """The excitation was stopped (supervisor, robot error, Ctrl-C); nothing was identified."""


@dataclass(frozen=True)
class RobotExcitation:
    """How hard and how long the robot is excited: ``fast``/``slow`` [s] of each trajectory's
    fast and slow part, ``speed_fraction`` of each joint's velocity limit, ``seed``."""

    fast: float = 10.0
    slow: float = 4.0
    speed_fraction: float = 0.5
    acceleration_fraction: float = 0.5
    seed: int = 0

    def config(self) -> ExcitationConfig:
        return ExcitationConfig(fast_duration=self.fast, slow_duration=self.slow, speed_fraction=self.speed_fraction,
                                acceleration_fraction=self.acceleration_fraction, seed=self.seed)


class ExcitationPlayer:
    """Plays trajectories one after another (``REST_BETWEEN`` apart) in the control loop.

    ``reset(q)`` must find the robot at the trajectories' centre; ``step(m)`` returns the
    reference at the end of the step (eqs. 28, 29), records which trajectory each sample
    belongs to (``part``: 0, 1, ... or -1 at rest or while re-positioning) and keeps each
    trajectory's samples in ``recorders`` (preallocated). ``done`` once the last one ended.

    A gap longer than ``MAX_GAP`` samples brakes to rest and resumes the interrupted
    trajectory a little before the cut (see the module docstring): ``resumes`` lists each
    ({"t", "trajectory", "missed", "during", "cut_at", "resume_at", "join_s"}), ``reruns`` the
    fallbacks that re-ran a trajectory from its start with a fresh log ({"t", "trajectory",
    "missed", "covered"}), ``segments[j]`` trajectory j's continuous segments [s, its own time].
    On a supervisor stop, a robot that moved before the start, or resumes or re-runs
    exhausted, the player brakes to rest and records ``stop_cause``.
    """

    PLAY, BRAKE, JOIN = 0, 1, 2

    def __init__(self, model: RobotModel, trajectories: list[FourierExcitation], dt: float, supervisor=None):
        self.model = model
        self.trajectories = trajectories
        self.dt = dt
        n = model.n
        self.supervisor = Supervisor(model, dt, supervisor)
        self.command = Command(q_ref=np.zeros(n), qd_ref=np.zeros(n), u=np.zeros(n))
        self.starts = []
        t = 0.0
        for traj in trajectories:
            self.starts.append(t)
            t += traj.duration + REST_BETWEEN
        self.total = t - REST_BETWEEN
        self._u_lo, self._u_hi = -np.asarray(model.qdd_max), np.asarray(model.qdd_max)
        # each trajectory sampled once on the robot's period (times, q, qd, qdd): the cycle
        # interpolates linearly instead of evaluating the Fourier series (0.25 ms a call,
        # 0.8 ms on a loaded host, most of the 1 ms period)
        self._tables = []
        for traj in trajectories:
            times = np.minimum(np.arange(int(math.ceil(traj.duration / dt - 1e-9)) + 1) * dt, traj.duration)
            self._tables.append((times, *traj.evaluate(times)))
        self._tmp = np.zeros(n)
        # each trajectory once, plus what every resume plays again
        replay = MAX_RESUMES * (RESUME_BACK + RESUME_SEARCH)
        capacity = [int(math.ceil((traj.duration + 1.0 + replay) / dt)) + 8 for traj in trajectories]
        self.recorders = [LogRecorder(n, c) for c in capacity]   # every segment of each trajectory
        self._join = None             # ruckig's move to the state the trajectory is joined at
        self.part = -1
        self.done = False
        self.stop_cause: str | None = None
        self.resumes: list[dict] = []
        self.reruns: list[dict] = []
        self.segments: list[list[list[float]]] = [[] for _ in trajectories]
        self._events = []
        self._phase = self.PLAY
        self._target = 0              # the trajectory that the join leads to
        self._resume_at = 0.0         # [s] in the target's own time
        self._settle = 0.0            # [s] at rest after the join (a re-run from the start)
        self._join_t0 = 0.0
        self._candidates: list[float] | None = None  # join times still to try
        self._runs = [0] * len(trajectories)
        self._new_segment = True
        self._segment_end = -math.inf  # [s] robot time of the last sample recorded
        self._t0 = 0.0
        self._last_t: float | None = None

    def reset(self, q: np.ndarray, qd: np.ndarray | None = None, t: float = 0.0) -> None:
        cmd = self.command
        cmd.q_ref[:] = q
        cmd.qd_ref[:] = 0.0
        cmd.u[:] = 0.0
        self.supervisor.reset(q)
        self.supervisor.pop_events()
        self._t0 = t
        self._last_t = None
        self.done = False
        self.stop_cause = None
        self.part = -1
        self._phase = self.PLAY
        self.resumes.clear()
        self.reruns.clear()
        self._events.clear()
        self._runs = [0] * len(self.trajectories)
        self._candidates = None
        self._new_segment = True
        self._segment_end = -math.inf
        for rec, spans in zip(self.recorders, self.segments):
            rec.count = 0
            spans.clear()
        center = self.trajectories[0].center
        moved = float(np.abs(np.asarray(q) - center).max())
        if moved > START_TOLERANCE:
            self.stop_cause = f"the robot moved by {moved:.3g} rad since its pose was read"

    def account_compute_time(self, t: float, seconds: float) -> None:
        # the trajectory is precomputed and the driver answers every robot sample from it: a
        # slow cycle costs a sample of the log, it does not change the motion (events only)
        self.supervisor.check_cycle(t, seconds)

    def pop_events(self):
        events = self.supervisor.pop_events()
        if self._events:
            events += self._events
            self._events = []
        return events

    def step(self, m: Measurement) -> Command:
        sup, cmd = self.supervisor, self.command
        last = self._last_t
        outcome = sup.check_measurement(m)
        if sup.sample_ok:
            self._last_t = m.t
        if outcome == Outcome.BRAKE and not sup.stopped and self.stop_cause is None:
            # only missed samples brake without stopping (controller/supervisor.py)
            if last is not None and m.t - last <= MAX_GAP * self.dt:
                outcome = Outcome.CONTINUE  # a few samples missed: the log has a short gap, the motion goes on
            elif self._long_gap(m.t, last):
                outcome = Outcome.CONTINUE  # at rest between trajectories: nothing moved, nothing recorded
        if outcome >= Outcome.BRAKE and sup.stopped and self.stop_cause is None:
            self.stop_cause = sup.stop_cause or "protective_stop"
        if self.stop_cause is not None:
            self.part = -1
            self._brake()
        elif self._phase == self.PLAY:
            self._play(m)
        elif self._phase == self.BRAKE:
            self.part = -1
            # at rest, and the next segment far enough from the last one for the fit to cut there
            if self._brake_only() and m.t - self._segment_end >= SEGMENT_SEPARATION * self.dt:
                self._begin_join(m.t)
        else:
            self._join_step(m)
        cmd.safety = outcome
        cmd.protective_stop = sup.stopped
        moving_on = self.stop_cause is None and self._phase == self.PLAY
        cmd.motion_status = MotionStatus.OPTIMAL if moving_on else MotionStatus.BRAKING
        cmd.status = overall_status(cmd.motion_status, outcome, sup.stopped)
        cmd.at_rest = not cmd.qd_ref.any()
        return cmd

    # -- a gap longer than MAX_GAP ------------------------------------------------------------
    def _long_gap(self, t: float, last: float | None) -> bool:
        """Decides what the gap ending at t [s] interrupted; returns True when it is harmless
        (at rest between trajectories, before the next one's start)."""
        local_before = (last if last is not None else t) - self._t0
        local_now = t - self._t0
        missed = int(round((t - last) / self.dt)) - 1 if last is not None else -1
        if self._phase == self.PLAY:
            j = self._unfinished(local_before)
            if j >= len(self.trajectories):
                return True  # all recorded: the robot rests at the centre until the end
            if local_before < self.starts[j] - 1e-9 and local_now < self.starts[j] - 1e-9:
                return True  # resting before trajectory j, which has not started yet
            during = "trajectory"
        elif self._phase == self.BRAKE:
            return False  # braking already: it goes on
        else:  # joining: brake again, then a new join from where it stopped
            j = self._target
            during = "join"
        if len(self.resumes) >= MAX_RESUMES:
            self.stop_cause = (f"missed_samples: {missed} samples missed in trajectory {j} ({during}) after "
                               f"{len(self.resumes)} resumes (MAX_RESUMES = {MAX_RESUMES}); "
                               f"{self.coverage(j):.0%} of it covered")
            return False
        cut = self._furthest(j)
        self.resumes.append({"t": float(t), "trajectory": j, "missed": missed, "during": during,
                             "cut_at": cut, "resume_at": None, "join_s": None})
        self._events.append(Event.of(t, EventKind.MISSED_SAMPLES, missed=missed, outcome="brake_and_resume",
                                     trajectory=j, during=during, cut_at=cut))
        self._target = j
        self._candidates = None
        self._new_segment = True
        self._phase = self.BRAKE
        return False

    def _unfinished(self, local: float) -> int:
        """The first trajectory not finished at schedule time ``local`` [s]."""
        for i, start in enumerate(self.starts):
            if local <= start + self.trajectories[i].duration:
                return i
        return len(self.trajectories)

    def _furthest(self, j: int) -> float:
        """[s] the latest time of trajectory j (its own) recorded so far."""
        return max((end for _, end in self.segments[j]), default=0.0)

    def coverage(self, j: int) -> float:
        """Fraction of trajectory j's duration that its segments cover (their union)."""
        covered, reach = 0.0, 0.0
        for a, b in sorted(self.segments[j]):
            a = max(a, reach)
            if b > a:
                covered += b - a
                reach = b
        return covered / self.trajectories[j].duration

    def _limits(self, traj: FourierExcitation):
        """The join's (velocity, acceleration, jerk) limits: the excitation's own fractions of
        the joint limits, jerk = acceleration / ``RETURN_JERK_TIME``."""
        cfg = traj.config
        a = cfg.acceleration_fraction * np.asarray(self.model.qdd_max)
        return cfg.speed_fraction * np.asarray(self.model.qd_max), a, a / RETURN_JERK_TIME

    def join_times(self, resume_at: float) -> list[float]:
        """[s] the times a join is tried at, in order: ``resume_at``, then every
        ``RESUME_STEP`` earlier, up to ``RESUME_SEARCH`` earlier (never before 0)."""
        times = []
        for back in np.arange(0.0, RESUME_SEARCH + 1e-9, RESUME_STEP):
            times.append(max(resume_at - back, 0.0))
            if times[-1] == 0.0:
                break
        return times

    def try_join(self, q0: np.ndarray, j: int, at: float):
        """At rest at ``q0``: ruckig's move joining trajectory j in motion at its own time
        ``at`` [s] (rounded to its table's row), within the limits (:meth:`_limits`) and the
        position limits; returns (move, time joined at [s]), or None if there is none."""
        v, a, jerk = self._limits(self.trajectories[j])
        times, Q, QD, QDD = self._tables[j]
        k = min(int(round(at / self.dt)), len(times) - 1)  # a table row: what the player plays next
        try:
            move = rest_to_state(q0, Q[k], QD[k], QDD[k], v, a, jerk)
        except LeadThroughError:
            return None
        q_lo, q_hi, qd_peak, qdd_peak = peaks(move)
        if (np.all(q_lo >= self.model.q_min) and np.all(q_hi <= self.model.q_max)
                and np.all(qd_peak <= v * (1 + 1e-6)) and np.all(qdd_peak <= a * (1 + 1e-6))):
            return move, float(times[k])
        return None

    def plan_join(self, q0: np.ndarray, j: int, resume_at: float):
        """The first join of :meth:`join_times` that :meth:`try_join` finds, or None."""
        for at in self.join_times(resume_at):
            planned = self.try_join(q0, j, at)
            if planned is not None:
                return planned
        return None

    def _begin_join(self, t: float) -> None:
        """At rest after braking: join the target trajectory ``RESUME_BACK`` before the
        furthest it got (one candidate time per cycle: a cycle stays short); should no join
        within the limits exist, re-run it from its start (rest to rest, a fresh log), at most
        ``MAX_RERUNS`` times per trajectory."""
        j = self._target
        if self._candidates is None:
            self._candidates = self.join_times(max(self._furthest(j) - RESUME_BACK, 0.0))
        q0 = self.command.q_ref.copy()
        planned = self.try_join(q0, j, self._candidates.pop(0)) if self._candidates else None
        if planned is None and self._candidates:
            return  # the next candidate in the next cycle, at rest
        self._candidates = None
        info = self.resumes[-1]
        self._settle = 0.0
        if planned is None:
            self._runs[j] += 1
            rerun = {"t": float(t), "trajectory": j, "missed": info["missed"], "covered": self.coverage(j)}
            if self._runs[j] > MAX_RERUNS:
                self.stop_cause = (f"missed_samples: no join of trajectory {j} within its limits and "
                                   f"{MAX_RERUNS} re-runs from its start done (MAX_RERUNS = {MAX_RERUNS})")
                return
            self.reruns.append(rerun)
            self._events.append(Event.of(t, EventKind.MISSED_SAMPLES, missed=info["missed"],
                                         outcome="brake_and_rerun", trajectory=j, rerun=self._runs[j],
                                         covered=rerun["covered"]))
            self.recorders[j].count = 0
            self.segments[j].clear()
            try:
                planned = (rest_to_rest(q0, self.trajectories[j].center, *self._limits(self.trajectories[j])), 0.0)
            except LeadThroughError as exc:  # step() never raises: brake and abandon
                self.stop_cause = f"missed_samples: no return to trajectory {j}'s start ({exc})"
                return
            self._settle = SETTLE
        self._join, self._resume_at = planned
        info["resume_at"], info["join_s"] = self._resume_at, float(self._join.duration)
        self._join_t0 = t
        self._phase = self.JOIN

    def _play(self, m: Measurement) -> None:
        self._reference(m.t - self._t0)
        if self.part >= 0:
            rec = self.recorders[self.part]
            if rec.count < len(rec.t):
                rec.append(m.t, m.q, m.qd, m.tau)
                local = m.t - self._t0 - self.starts[self.part]
                spans = self.segments[self.part]
                if self._new_segment or not spans:
                    spans.append([local, local])
                    self._new_segment = False
                spans[-1][1] = local
                self._segment_end = m.t

    def _join_step(self, m: Measurement) -> None:
        cmd, t, move = self.command, m.t, self._join
        self.part = -1
        local = t + self.dt - self._join_t0  # the reference at the end of the step
        end = move.duration + self._settle
        if local < move.duration:
            cmd.q_ref[:], cmd.qd_ref[:], cmd.u[:] = move.at_time(local)
            return
        if local < end:  # at rest at the trajectory's start before a re-run
            cmd.q_ref[:] = move.at_time(move.duration)[0]
            cmd.qd_ref[:] = 0.0
            cmd.u[:] = 0.0
            return
        # joined: the schedule goes on from the target's resume time
        self._t0 = self._join_t0 + end - (self.starts[self._target] + self._resume_at)
        self._new_segment = True
        self._phase = self.PLAY
        self._play(m)

    def _reference(self, t: float) -> None:
        cmd, dt = self.command, self.dt
        self.part = -1
        for i in range(len(self.trajectories) - 1, -1, -1):
            if t >= self.starts[i] - 1e-9:
                traj = self.trajectories[i]
                local = t - self.starts[i]
                if local <= traj.duration:
                    self.part = i
                end = min(max(local + dt, 0.0), traj.duration)  # the reference at the end of the step
                self._lookup(i, end)
                break
        if t >= self.total:
            cmd.qd_ref[:] = 0.0
            cmd.u[:] = 0.0
            self.done = True

    def _lookup(self, i: int, t: float) -> None:
        """Trajectory i's (q, qd, qdd) at local time t [s] into the command, linearly
        interpolated in its table (no allocation)."""
        times, Q, QD, QDD = self._tables[i]
        k = min(int(t / self.dt), len(times) - 2)
        if k < 0:
            k = 0
        span = times[k + 1] - times[k]
        f = (t - times[k]) / span if span > 0.0 else 0.0
        cmd, tmp = self.command, self._tmp
        for table, out in ((Q, cmd.q_ref), (QD, cmd.qd_ref), (QDD, cmd.u)):
            np.subtract(table[k + 1], table[k], out=tmp)
            tmp *= f
            np.add(table[k], tmp, out=out)

    def _brake_only(self) -> bool:
        cmd = self.command
        return bool(brake_reference(cmd.q_ref, cmd.qd_ref, cmd.u, self.dt, self._u_lo, self._u_hi))

    def _brake(self) -> None:
        if self._brake_only():
            self.done = True

    def logs(self) -> list[JointLog | None]:
        """Each trajectory's log, all its segments in time order (the fit cuts it at the gaps
        between them, at least ``SEGMENT_SEPARATION`` samples); None if empty."""
        return [rec.log() if rec.count >= 2 else None for rec in self.recorders]


class ExcitationRecorder(LoopObserver):
    """The player's logs (t, q, qd, tau as measured) once the loop ended (the player records)."""

    def __init__(self, player: ExcitationPlayer, n: int, rate_hz: float):
        self.player = player

    def logs(self) -> list[JointLog | None]:
        return self.player.logs()


def describe(scenario: Scenario, trajectories: list[FourierExcitation]) -> str:
    """What the robot is about to do (the confirmation prompt)."""
    r = scenario.robot
    where = {"franka": f"the Franka at {r.host}", "egm": f"the ABB robot streaming to UDP port {r.port}"}[r.driver]
    amp = np.max([t.peaks()["q"] for t in trajectories], axis=0)
    speed = np.max([t.peaks()["qd"] for t in trajectories], axis=0)
    total = sum(t.duration for t in trajectories) + REST_BETWEEN * (len(trajectories) - 1)
    return (f"identify: {where} will move for {total:.0f} s around its current pose: every joint at once, "
            f"up to {np.degrees(amp.max()):.0f} deg away and {speed.max():.2f} rad/s. Clear the workspace and keep "
            "the enabling device in hand.")


def run_identification(scenario: Scenario, out: Path, *, excitation: RobotExcitation | None = None,
                       confirm=None, progress: bool = False) -> tuple[list[Path], dict]:
    """Excite the scenario's robot through its driver, identify, validate, write the outputs.
    ``confirm(text) -> bool`` is asked before a real robot moves (None: do not ask)."""
    start = time.perf_counter()
    excitation = excitation or RobotExcitation()
    model = build_model(scenario)
    cfg = scenario.controller
    # a real robot is excited and logged at its own rate (every sample it streams); nobody pushes
    rate = native_rate(scenario)
    dt = 1.0 / rate
    robot = build_robot(scenario, model, hand=ScriptedOperator(()), rate_hz=rate, guard_tcp_speed=False)
    center = initial_pose(scenario, model) if isinstance(robot, SimRobot) else None
    try:
        if center is None:
            center = robot.peek()
        exc_cfg = excitation.config()
        trajectories = [FourierExcitation(model, exc_cfg, center=center),
                        FourierExcitation(model, exc_cfg.validation(), center=center)]
        if confirm is not None and scenario.robot.real and not confirm(describe(scenario, trajectories)):
            raise NotConfirmed("not confirmed: nothing moved (answer y, or pass --yes)")
    except BaseException:
        robot.stop()
        raise
    player = ExcitationPlayer(model, trajectories, dt, cfg.supervisor)
    recorder = ExcitationRecorder(player, model.n, rate)
    observers: list[LoopObserver] = [recorder]
    if progress:
        from ..scenario.runner import ProgressBar

        observers.append(ProgressBar(int(player.total * rate) + 1, f"{scenario.name}: excitation"))
    loop = ControlLoop(robot, player, clock_for(robot), observers)
    # no cycle budget: the player ends by itself (at most MAX_RESUMES gaps, each braking and
    # join is bounded, each trajectory runs at most 1 + MAX_RERUNS times)
    result = loop.run(None, should_stop=lambda: player.done)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    logs = recorder.logs()
    paths = []
    for name, log_ in zip(("identification", "validation"), logs):
        if log_ is not None:
            paths.append(write_csv(out / f"{name}.csv", log_, tuple(model.joint_names)))
    if result.status != "ok" or player.stop_cause is not None:
        why = result.error or player.stop_cause or result.status
        raise IdentificationAborted(f"the excitation stopped after {result.cycles} cycles: {why}; "
                                    f"nothing was identified (logs kept in {out}; resumes: {len(player.resumes)}, "
                                    f"re-runs: {len(player.reruns)})")
    delay = 0.0
    if isinstance(robot, SimRobot):  # the plant logs the torque of the last plant step with its state
        delay = 0.5 / robot.plant.config.rate_hz
    config = IdentificationConfig(method="friction+inertia")
    config = replace(config, filter=replace(config.filter, torque_delay=delay, max_gap=MAX_GAP + 5.0))
    run, variants = identify_from_logs(model, logs[0], logs[1], config, source="identification trajectory",
                                       validation_source="validation trajectory")
    names = ("identification", "validation")
    source = {"kind": "robot", "driver": scenario.robot.driver, "scenario": scenario.name,
              "identification_log": str(out / "identification.csv"),
              "validation": str(out / "validation.csv") + " (another trajectory)",
              "identification_duration_s": trajectories[0].duration,
              "validation_duration_s": trajectories[1].duration, "rate_hz": rate,
              "missed_cycles": int(result.missed_cycles), "torque_delay_s": delay,
              # no join within the limits after a gap longer than MAX_GAP: re-run from the start
              "excitation_reruns": [dict(r, trajectory=names[r["trajectory"]]) for r in player.reruns],
              "excitation_kept_partial": [],  # every trajectory is covered, or nothing is identified
              # gaps longer than MAX_GAP: braked, joined the trajectory RESUME_BACK before the cut
              "excitation_resumes": [dict(r, trajectory=names[r["trajectory"]]) for r in player.resumes],
              "excitation_segments": {names[j]: spans for j, spans in enumerate(player.segments)},
              "excitation_coverage": {names[j]: player.coverage(j) for j in range(len(trajectories))},
              "fit_segments": run.segments}
    report = build_report(model, run, "friction+inertia", source)
    report["payload"] = apparent_payload(model, run.results["friction+inertia"].model(model))
    report["wall_time_s"] = time.perf_counter() - start
    paths += write_outputs(out, model, run, report, "friction+inertia")
    md = out / "validation.md"
    write_text_atomic(md, markdown_report(report) + payload_markdown(report["payload"], model))
    return paths, report


def apparent_payload(nominal: RobotModel, identified: RobotModel, count: int = 200, seed: int = 0) -> dict:
    """The point load beyond the TCP frame that best explains G_identified - G_nominal [N m]:
    mass [kg] and centre of mass [m] in the TCP frame, by linear least squares over random
    configurations (the potential m g z of a point at p + R c is linear in m and m c)."""
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(nominal.q_min), nominal.q_min, -np.pi)
    hi = np.where(np.isfinite(nominal.q_max), nominal.q_max, np.pi)
    g = 9.81
    rows, rhs = [], []
    h = 1e-6
    for q in rng.uniform(lo, hi, (count, nominal.n)):
        diff = identified.gravity(q) - nominal.gravity(q)
        pose = nominal.tcp_pose(q)
        A = np.zeros((nominal.n, 4))
        for j in range(nominal.n):
            dq = np.zeros(nominal.n)
            dq[j] = h
            plus, minus = nominal.tcp_pose(q + dq), nominal.tcp_pose(q - dq)
            A[j, 0] = g * (plus.position[2] - minus.position[2]) / (2 * h)
            A[j, 1:] = g * (plus.rotation[2, :] - minus.rotation[2, :]) / (2 * h)
        del pose
        rows.append(A)
        rhs.append(diff)
    A, b = np.vstack(rows), np.concatenate(rhs)
    x, *_ = np.linalg.lstsq(A, b, rcond=None)
    mass = float(x[0])
    com = (x[1:] / mass).tolist() if abs(mass) > 1e-3 else [0.0, 0.0, 0.0]
    residual = float(np.sqrt(np.mean((A @ x - b) ** 2)))
    explained = float(np.sqrt(np.mean(b ** 2)))
    return {"mass_kg": mass, "com_m": com, "gravity_difference_rms_Nm": explained, "residual_rms_Nm": residual}


def payload_markdown(payload: dict, model: RobotModel) -> str:
    return "\n".join([
        "## Load beyond the TCP frame", "",
        f"The identified model's gravity differs from the URDF's by {payload['gravity_difference_rms_Nm']:.3f} N m "
        f"RMS; a point mass of **{payload['mass_kg']:.3f} kg** at {np.round(payload['com_m'], 3).tolist()} m in the "
        f"TCP frame (`{model.tcp_frame}`) explains it to {payload['residual_rms_Nm']:.3f} N m RMS (a gripper or tool that "
        "the URDF does not have shows up here).", ""])
