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
of up to ``MAX_GAP`` samples is ridden through (the fit's resampling bridges it); a longer one
brakes every joint to rest within its acceleration limit, moves back to the interrupted
trajectory's start (rest to rest, within the excitation's own speed and acceleration
fractions) and re-runs that trajectory from the beginning with a fresh log, at most
``MAX_RERUNS`` times per trajectory. Each log handed to the fit is thus continuous (gaps of at
most ``MAX_GAP`` samples). Should every run of a trajectory be cut short, the longest one is
kept if it covered ``KEEP_FRACTION`` of the trajectory; otherwise the identification is
abandoned. The re-runs are reported (``excitation_reruns`` in validation.json).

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
from ..teach.rest_to_rest import rest_to_rest
from .identify import build_report, identify_from_logs, markdown_report, write_outputs

REST_BETWEEN = 1.0  # [s] at rest between the identification and the validation trajectory
MAX_GAP = 20  # [samples] missed in a row that the excitation rides through (the fit's resampling bridges them)
START_TOLERANCE = 0.01  # [rad] the robot may not have moved between reading its pose and starting
MAX_RERUNS = 3  # [-] re-runs of one trajectory after gaps longer than MAX_GAP
KEEP_FRACTION = 0.8  # [-] of its duration that a trajectory's longest run must cover when every run was cut short
SETTLE = 0.2  # [s] at rest at the trajectory's start before a re-run
RETURN_JERK_TIME = 0.1  # [s] the return's jerk limit is its acceleration limit / this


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

    A gap longer than ``MAX_GAP`` samples brakes to rest and re-runs the interrupted
    trajectory from its start (see the module docstring): ``reruns`` lists each one
    ({"t", "trajectory", "missed", "covered"}), ``kept`` the trajectories whose longest
    cut-short run was kept. On a supervisor stop, a robot that moved before the start, or
    re-runs exhausted, the player brakes to rest and records ``stop_cause``.
    """

    PLAY, BRAKE, RETURN = 0, 1, 2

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
        capacity = [int(math.ceil((traj.duration + 1.0) / dt)) + 8 for traj in trajectories]
        self.recorders = [LogRecorder(n, c) for c in capacity]   # the current run of each trajectory
        self._longest = [LogRecorder(n, c) for c in capacity]    # its longest run cut short
        self._return = None           # ruckig's rest-to-rest move to the target trajectory's start
        self.part = -1
        self.done = False
        self.stop_cause: str | None = None
        self.reruns: list[dict] = []
        self.kept: list[int] = []
        self._events = []
        self._phase = self.PLAY
        self._target = 0              # the trajectory that the return leads to
        self._return_t0 = 0.0
        self._runs = [0] * len(trajectories)
        self._return_gaps = 0         # gaps longer than MAX_GAP while returning to the current target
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
        self.reruns.clear()
        self.kept.clear()
        self._events.clear()
        self._runs = [0] * len(self.trajectories)
        self._return_gaps = 0
        for rec in self.recorders + self._longest:
            rec.count = 0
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
            if self._brake_only():
                self._begin_return(m.t)
        else:
            self._return_step(m)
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
        if self._phase == self.PLAY:
            j = self._unfinished(local_before)
            if j >= len(self.trajectories):
                return True  # all recorded: the robot rests at the centre until the end
            if local_before < self.starts[j] - 1e-9 and local_now < self.starts[j] - 1e-9:
                return True  # resting before trajectory j, which has not started yet
        elif self._phase == self.BRAKE:
            return False  # braking already: it goes on
        else:  # returning to the start: brake again, then a new return from where it stopped
            self._return_gaps += 1
            if self._return_gaps > MAX_RERUNS:
                self.stop_cause = (f"missed_samples: {self._return_gaps} gaps longer than MAX_GAP = {MAX_GAP} "
                                   f"samples while returning to trajectory {self._target}'s start "
                                   f"(MAX_RERUNS = {MAX_RERUNS})")
                return False
            self._events.append(Event.of(t, EventKind.MISSED_SAMPLES, outcome="brake_and_return",
                                         trajectory=self._target))
            self._phase = self.BRAKE
            return False
        missed = int(round((t - last) / self.dt)) - 1 if last is not None else -1
        rec = self.recorders[j]
        covered = self._covered(rec, j)
        longest = self._longest[j]
        if rec.count > longest.count:  # keep the longest run cut short (swap the buffers)
            self.recorders[j], self._longest[j] = longest, rec
        self.recorders[j].count = 0
        self._runs[j] += 1
        info = {"t": float(t), "trajectory": j, "missed": missed, "covered": covered}
        if self._runs[j] <= MAX_RERUNS:
            self.reruns.append(info)
            self._events.append(Event.of(t, EventKind.MISSED_SAMPLES, missed=missed, outcome="brake_and_rerun",
                                         trajectory=j, rerun=self._runs[j], covered=covered))
            self._target = j
        else:
            best = self._covered(self._longest[j], j)
            if best < KEEP_FRACTION:
                self.stop_cause = (f"missed_samples: {missed} samples missed in trajectory {j} on its "
                                   f"{self._runs[j]}th run (MAX_RERUNS = {MAX_RERUNS}); its longest run covered "
                                   f"{best:.0%}, KEEP_FRACTION = {KEEP_FRACTION:.0%}")
                return False
            self.recorders[j], self._longest[j] = self._longest[j], self.recorders[j]
            self.kept.append(j)
            self._events.append(Event.of(t, EventKind.MISSED_SAMPLES, missed=missed, outcome="brake_and_keep",
                                         trajectory=j, covered=best))
            self._target = j + 1
        self._phase = self.BRAKE
        return False

    def _unfinished(self, local: float) -> int:
        """The first trajectory not finished at schedule time ``local`` [s]."""
        for i, start in enumerate(self.starts):
            if local <= start + self.trajectories[i].duration:
                return i
        return len(self.trajectories)

    def _covered(self, rec: LogRecorder, j: int) -> float:
        if rec.count < 2:
            return 0.0
        return float((rec.t[rec.count - 1] - rec.t[0]) / self.trajectories[j].duration)

    def _begin_return(self, t: float) -> None:
        """At rest after braking: ruckig's time-optimal rest-to-rest move to the target
        trajectory's start, within the excitation's speed and acceleration fractions of the
        joint limits (jerk: acceleration / ``RETURN_JERK_TIME``)."""
        if self._target >= len(self.trajectories):
            self.done = True  # the last trajectory was kept: nothing left to play
            return
        traj = self.trajectories[self._target]
        cfg = traj.config
        a = cfg.acceleration_fraction * np.asarray(self.model.qdd_max)
        # every trajectory starts at rest at its centre
        self._return = rest_to_rest(self.command.q_ref, traj.center, cfg.speed_fraction * np.asarray(self.model.qd_max),
                                    a, a / RETURN_JERK_TIME)
        self._return_t0 = t
        self._phase = self.RETURN

    def _play(self, m: Measurement) -> None:
        self._reference(m.t - self._t0)
        if self.part >= 0:
            rec = self.recorders[self.part]
            if rec.count < len(rec.t):
                rec.append(m.t, m.q, m.qd, m.tau)

    def _return_step(self, m: Measurement) -> None:
        cmd, t, move = self.command, m.t, self._return
        self.part = -1
        local = t + self.dt - self._return_t0  # the reference at the end of the step
        q, qd, qdd = move.at_time(min(local, move.duration))
        cmd.q_ref[:] = q
        if local >= move.duration:
            cmd.qd_ref[:] = 0.0
            cmd.u[:] = 0.0
            if t - self._return_t0 >= move.duration + SETTLE:  # settled: re-run from the start
                self._t0 = t - self.starts[self._target]
                self.recorders[self._target].count = 0
                self._return_gaps = 0
                self._phase = self.PLAY
                self._play(m)
            return
        cmd.qd_ref[:] = qd
        cmd.u[:] = qdd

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
        """Each trajectory's log (its completed run, or the longest run kept); None if empty."""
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
    # no cycle budget: the player ends by itself (each trajectory runs at most 1 + MAX_RERUNS
    # times, each braking and return is bounded)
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
                                    f"nothing was identified (logs kept in {out}; re-runs: {len(player.reruns)})")
    delay = 0.0
    if isinstance(robot, SimRobot):  # the plant logs the torque of the last plant step with its state
        delay = 0.5 / robot.plant.config.rate_hz
    config = IdentificationConfig(method="friction+inertia")
    config = replace(config, filter=replace(config.filter, torque_delay=delay, max_gap=MAX_GAP + 5.0))
    run, variants = identify_from_logs(model, logs[0], logs[1], config, source="identification trajectory",
                                       validation_source="validation trajectory")
    source = {"kind": "robot", "driver": scenario.robot.driver, "scenario": scenario.name,
              "identification_log": str(out / "identification.csv"),
              "validation": str(out / "validation.csv") + " (another trajectory)",
              "identification_duration_s": trajectories[0].duration,
              "validation_duration_s": trajectories[1].duration, "rate_hz": rate,
              "missed_cycles": int(result.missed_cycles), "torque_delay_s": delay,
              # gaps longer than MAX_GAP samples: the trajectory was braked and re-run from its start
              "excitation_reruns": [dict(r, trajectory=("identification", "validation")[r["trajectory"]])
                                    for r in player.reruns],
              "excitation_kept_partial": [("identification", "validation")[j] for j in player.kept]}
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
