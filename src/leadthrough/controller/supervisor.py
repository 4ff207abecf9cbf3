"""Safety supervisor: checks every measurement and every result of the control cycle.

Hand guiding is physical contact with a person (ISO 10218-1: enabling device, reduced speed,
protective stop). Each check has one documented outcome; ``step()`` never raises:

=========================  =========================================  =======================
check                      trigger                                    outcome
=========================  =========================================  =======================
non_finite                 NaN/Inf in q, qd or tau                    hold (sample ignored);
                                                                      protective stop after
                                                                      ``bad_sample_limit``
out_of_range               q outside its limits by > tolerance,       protective stop
                           |qd| > 1.5 qd_max or |tau| > 1.5 tau_max
stale                      time not advancing                          hold; protective stop
                                                                      after bad_sample_limit
missed_samples             time advanced by > 1.5 periods             brake; observer re-armed
                                                                      (a late sample that is
                                                                      bad too: brake until a
                                                                      good one)
jump                       |q_k - q_{k-1}| larger than any motion     hold; protective stop
                           within the velocity limit allows           after bad_sample_limit
excessive_wrench           |estimated force| > max_force or            protective stop
                           |moment| > max_moment (a collision)
qp_fallback                the motion QP was relaxed or braked        event only (the QP
                                                                      stage already brakes)
joint_near_limit           a joint within ``limit_warning`` of a       event (once per entry)
                           position limit
enable_released_moving     enabling device released while moving      event; the state machine
                                                                      brakes along the axis
orientation_toggled_moving orientation flag changed while moving      event; Stop: brakes
deadline_overrun           a cycle took longer than ``deadline``       event; brake after
                                                                      ``overrun_limit`` in a row
=========================  =========================================  =======================

*hold*: the sample is not used: the cycle runs on the last good sample and sees no push
(the admittance starts to slow down, the state machine and the references go on), and the
observer keeps its state; a fault lasting ``bad_sample_limit`` cycles becomes a protective
stop. *brake*: brake to rest within the acceleration limits, then
continue. *protective stop*: brake to rest and stay at rest until :meth:`reset` (in scenarios:
the enabling device released and pressed again once the robot is at rest).

This module is the specification: ``backend = "native"`` runs the same checks in C++
(``src/native/supervisor.cpp`` behind ``controller/native.py``, NativeSupervisor), checked in
lockstep against it (tests/test_native_supervisor.py).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from .. import _checks
from ..events import Event, EventKind


# the info "reason" of a rows_unavailable event (the controller's note)
ROWS_UNAVAILABLE_REASON = "the obstacle rows could not be built at non-finite references"


class Outcome(enum.IntEnum):
    """What the supervisor asks of the cycle (higher wins)."""

    CONTINUE = 0
    HOLD = 1
    BRAKE = 2
    PROTECTIVE_STOP = 3


@dataclass(frozen=True)
class SupervisorConfig:
    """Thresholds of the checks (units in brackets).

    max_force [N], max_moment [N m]: an estimate above these is a collision, not a push.
    position_tolerance [rad]: how far outside its limits a measured joint may read.
    limit_warning [rad]: distance to a position limit that raises joint_near_limit.
    bad_sample_limit [cycles]: consecutive held samples before a protective stop.
    jump_slack [rad]: allowance on top of qd_max * elapsed time for a measured step in q.
    deadline [s]: compute budget of one cycle (None: the control period).
    overrun_limit [cycles]: consecutive overruns before braking.
    """

    max_force: float = 60.0
    max_moment: float = 10.0
    position_tolerance: float = 0.02
    limit_warning: float = 0.05
    bad_sample_limit: int = 5
    jump_slack: float = 0.01
    deadline: float | None = None
    overrun_limit: int = 3

    def __post_init__(self):
        for name in ("max_force", "max_moment", "position_tolerance", "limit_warning", "jump_slack"):
            _checks.positive(f"supervisor.{name}", getattr(self, name))
        _checks.integer("supervisor.bad_sample_limit", self.bad_sample_limit, 1)
        _checks.integer("supervisor.overrun_limit", self.overrun_limit, 1)
        if self.deadline is not None:
            _checks.positive("supervisor.deadline", self.deadline)


class Supervisor:
    """Runs the checks; keeps the last good sample and the protective-stop latch."""

    def __init__(self, model, dt: float, config: SupervisorConfig | None = None):
        self.config = config or SupervisorConfig()
        self.dt = dt
        self.deadline = self.config.deadline or dt
        self.q_min = np.asarray(model.q_min) - self.config.position_tolerance
        self.q_max = np.asarray(model.q_max) + self.config.position_tolerance
        self.warn_min = np.asarray(model.q_min) + self.config.limit_warning
        self.warn_max = np.asarray(model.q_max) - self.config.limit_warning
        self.qd_limit = 1.5 * np.asarray(model.qd_max)
        self.qd_max = np.asarray(model.qd_max)
        self.tau_limit = 1.5 * np.asarray(model.tau_max)
        self.joint_names = model.joint_names
        n = model.n
        self._n = n
        self._shape = (n,)
        lo, hi = self.q_min, self.q_max
        finite = np.isfinite(lo) & np.isfinite(hi)
        lo_f, hi_f = np.where(finite, lo, 0.0), np.where(finite, hi, 0.0)  # continuous joints: no range
        self._q_center = 0.5 * (lo_f + hi_f)
        self._half_range = np.concatenate([np.where(finite, 0.5 * (hi_f - lo_f), np.inf), self.qd_limit,
                                           self.tau_limit])
        self._warning = self.config.limit_warning + self.config.position_tolerance
        self._jump_rate = 1.5 * self.qd_max
        self._buf = np.zeros(3 * n)
        self._tmp2 = np.zeros(n)
        self._last_q = np.zeros(n)
        self._tmp = np.zeros(n)
        self._near = np.zeros(n, dtype=bool)
        self.events: list[Event] = []
        self.reset(None)

    def reset(self, q: np.ndarray | None, t: float | None = None) -> None:
        """Clear every latch (the explicit reset of a protective stop)."""
        self.stopped = False
        self.stop_cause = None
        self.bad_samples = 0
        self.overruns = 0
        self._missed = False  # samples were missed and no good sample has come since
        self._last_t = t
        self._good_t = t
        self.sample_ok = True
        self._has_last = q is not None
        if q is not None:
            self._last_q[:] = q
        self._near[:] = False

    # -- before the blocks ------------------------------------------------------------------
    def check_measurement(self, m) -> Outcome:
        """The outcome for this sample; ``sample_ok`` says whether the sample may be used."""
        self.sample_ok = False
        t = m.t
        q, qd, tau = m.q, m.qd, m.tau
        if not self._well_formed(t, q, qd, tau):
            t = t if isinstance(t, (int, float)) and not isinstance(t, bool) else math.nan
            return self._bad(t, "malformed")
        if self._last_t is not None and t <= self._last_t:
            return self._bad(t, "stale", last_t=self._last_t)
        # late: checked before the sample itself, so that a late sample that is also bad (a
        # jump, a NaN) still brakes, and the references restart from the next good one
        if self._has_last and self._last_t is not None and math.isfinite(t) and t - self._last_t > 1.5 * self.dt:
            self._event(t, "missed_samples", missed=int(round(min((t - self._last_t) / self.dt, 1e12))) - 1)
            self._missed = True
        # fast path: one buffer of |signal - centre| - half range over q, qd and tau; all
        # <= 0 means finite and in range (NaN and inf make the max fail the test)
        n = self._n
        buf = self._buf
        np.subtract(q, self._q_center, out=buf[:n])
        buf[n:2 * n] = qd
        buf[2 * n:] = tau
        np.abs(buf, out=buf)
        buf -= self._half_range
        if not (buf.max() <= 0.0 and math.isfinite(t)):
            if not (np.isfinite(q).all() and np.isfinite(qd).all() and np.isfinite(tau).all()
                    and math.isfinite(t)):
                outcome = self._bad(t, "non_finite", signals=[name for name, x in (("q", q), ("qd", qd), ("tau", tau))
                                                              if not np.all(np.isfinite(x))])
                self._arrived(t)
                return outcome
            self._arrived(t)
            return self.stop(t, "out_of_range", joint=self._first_bad(q, qd, tau))
        outcome = Outcome.CONTINUE
        if self._has_last:
            step = self._tmp
            np.subtract(q, self._last_q, out=step)
            np.abs(step, out=step)
            np.multiply(self._jump_rate, self._since_good(t), out=self._tmp2)
            self._tmp2 += self.config.jump_slack
            if not (step <= self._tmp2).all():
                j = int(np.argmax(step - self._tmp2))
                outcome = self._bad(t, "jump", joint=self.joint_names[j], step=float(step[j]))
                self._arrived(t)
                return outcome
        if self._missed:
            self._missed = False
            outcome = Outcome.BRAKE
        self.sample_ok = True
        self.bad_samples = 0
        self._last_t = t
        self._good_t = t
        self._last_q[:] = q
        self._has_last = True
        # near a position limit: |q - centre| > half range - warning margin (buf[:n] holds
        # |q - centre| - half range already)
        if buf[:n].max() > -self._warning:
            self._limits(t, q)
        else:
            self._near[:] = False
        return Outcome.PROTECTIVE_STOP if self.stopped else outcome

    def _well_formed(self, t, q, qd, tau) -> bool:
        """Time a real number, q, qd, tau real arrays of shape (n,)."""
        if isinstance(t, bool) or not isinstance(t, (int, float, np.floating, np.integer)):
            return False
        shape = self._shape
        for x in (q, qd, tau):
            if not isinstance(x, np.ndarray) or x.shape != shape or x.dtype.kind not in "fiu":
                return False
        return True

    def check_wrench(self, t: float, wrench: np.ndarray) -> Outcome:
        force = math.sqrt(float(wrench[0] ** 2 + wrench[1] ** 2 + wrench[2] ** 2))
        moment = math.sqrt(float(wrench[3] ** 2 + wrench[4] ** 2 + wrench[5] ** 2))
        if not (force <= self.config.max_force and moment <= self.config.max_moment):  # NaN too
            return self.stop(t, "excessive_wrench", force=force, moment=moment)
        return Outcome.PROTECTIVE_STOP if self.stopped else Outcome.CONTINUE

    # -- after the blocks -------------------------------------------------------------------
    def check_cycle(self, t: float, cycle_time: float) -> Outcome:
        if cycle_time > self.deadline:
            self.overruns += 1
            self._event(t, "deadline_overrun", cycle_time=cycle_time, deadline=self.deadline,
                        consecutive=self.overruns)
            if self.overruns >= self.config.overrun_limit:
                return Outcome.BRAKE
        else:
            self.overruns = 0
        return Outcome.CONTINUE

    def note(self, t: float, kind: str, **info) -> None:
        """An event raised by the controller itself (QP fallback, flag changes...)."""
        self._event(t, kind, **info)

    def stop(self, t: float, cause: str, **info) -> Outcome:
        if not self.stopped:
            self.stopped = True
            self.stop_cause = cause
            self._event(t, cause, outcome="protective_stop", **info)
        return Outcome.PROTECTIVE_STOP

    # -- helpers ------------------------------------------------------------------------------
    def _since_good(self, t: float) -> float:
        # capped so an absurd time stamp cannot overflow the allowed-step product
        return min(t - self._good_t, 1e6) if self._good_t is not None else self.dt

    def _arrived(self, t: float) -> None:
        """A held sample still arrived on time: it is not a missed one (q stays the last good)."""
        if math.isfinite(t) and (self._last_t is None or t > self._last_t):
            self._last_t = t

    def _bad(self, t, cause: str, **info) -> Outcome:
        self.bad_samples += 1
        if self.bad_samples == 1:
            self._event(t, cause, outcome="hold", **info)
        if self.bad_samples >= self.config.bad_sample_limit:
            return self.stop(t, cause, consecutive=self.bad_samples)
        if self.stopped:
            return Outcome.PROTECTIVE_STOP
        return Outcome.BRAKE if self._missed else Outcome.HOLD

    def _limits(self, t, q) -> None:
        near = (q < self.warn_min) | (q > self.warn_max)
        if near.any():
            new = near & ~self._near
            for j in np.flatnonzero(new):
                self._event(t, "joint_near_limit", joint=self.joint_names[j], q=float(q[j]))
        self._near[:] = near

    def _first_bad(self, q, qd, tau) -> str:
        bad = (q < self.q_min) | (q > self.q_max) | (np.abs(qd) > self.qd_limit) | (np.abs(tau) > self.tau_limit)
        return self.joint_names[int(np.argmax(bad))]

    def _event(self, t, kind: str, **info) -> None:
        if not math.isfinite(t):  # a non-finite time stamp: date the event by the last good one
            t = self._last_t if self._last_t is not None else 0.0
        self.events.append(Event.of(t, EventKind(kind), **info))

    def pop_events(self) -> list[Event]:
        events, self.events = self.events, []
        return events
