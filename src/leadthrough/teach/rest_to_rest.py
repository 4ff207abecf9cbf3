"""Time-optimal, jerk-limited joint moves (ruckig), all joints in sync: from rest to rest, or
from rest to a moving state (joining a trajectory in motion)."""

from __future__ import annotations

import numpy as np

from ..errors import LeadThroughError


def rest_to_rest(q0, q1, v_max, a_max, j_max):
    """ruckig's trajectory from rest at ``q0`` to rest at ``q1`` [rad] within ``v_max``
    [rad/s], ``a_max`` [rad/s^2] and ``j_max`` [rad/s^3] per joint (``.duration`` [s],
    ``.at_time(t)`` -> position, velocity, acceleration)."""
    n = len(q0)
    return rest_to_state(q0, q1, np.zeros(n), np.zeros(n), v_max, a_max, j_max)


def rest_to_state(q0, q1, qd1, qdd1, v_max, a_max, j_max):
    """ruckig's trajectory from rest at ``q0`` [rad] to the state ``q1`` [rad], ``qd1``
    [rad/s], ``qdd1`` [rad/s^2] (a trajectory's, to join it in motion) within ``v_max``,
    ``a_max``, ``j_max`` per joint. Raises LeadThroughError when ruckig finds none (a target
    faster than ``v_max``, or accelerating so that no jerk-limited approach stays within it)."""
    from ruckig import InputParameter, Result, Ruckig, Trajectory

    n = len(q0)
    inp = InputParameter(n)
    inp.current_position = [float(v) for v in q0]
    inp.current_velocity = [0.0] * n
    inp.current_acceleration = [0.0] * n
    inp.target_position = [float(v) for v in q1]
    inp.target_velocity = [float(v) for v in qd1]
    inp.target_acceleration = [float(v) for v in qdd1]
    inp.max_velocity = [float(v) for v in np.asarray(v_max)]
    inp.max_acceleration = [float(v) for v in np.asarray(a_max)]
    inp.max_jerk = [float(v) for v in np.asarray(j_max)]
    traj = Trajectory(n)
    try:
        result = Ruckig(n).calculate(inp, traj)
    except RuntimeError as exc:  # ruckig throws on an invalid input (a target beyond the limits)
        raise LeadThroughError(f"ruckig could not compute the trajectory ({exc})") from None
    if result not in (Result.Working, Result.Finished):
        raise LeadThroughError(f"ruckig could not compute the trajectory ({result})")
    return traj


def peaks(traj, samples: int = 200) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(lowest q [rad], highest q [rad], peak |qd| [rad/s], peak |qdd| [rad/s^2]) per joint of
    a ruckig trajectory: positions exact (ruckig's extrema), the derivatives on ``samples``
    evenly spaced times and both ends."""
    extrema = traj.position_extrema
    lo = np.array([e.min for e in extrema])
    hi = np.array([e.max for e in extrema])
    n = lo.size
    qd_peak, qdd_peak = np.zeros(n), np.zeros(n)
    for t in np.linspace(0.0, traj.duration, samples + 1):
        _, qd, qdd = traj.at_time(float(t))
        np.maximum(qd_peak, np.abs(qd), out=qd_peak)
        np.maximum(qdd_peak, np.abs(qdd), out=qdd_peak)
    return lo, hi, qd_peak, qdd_peak
