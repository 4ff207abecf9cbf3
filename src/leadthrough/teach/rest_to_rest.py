"""A time-optimal, jerk-limited joint move from rest to rest (ruckig), all joints in sync."""

from __future__ import annotations

import numpy as np

from ..errors import LeadThroughError


def rest_to_rest(q0, q1, v_max, a_max, j_max):
    """ruckig's trajectory from rest at ``q0`` to rest at ``q1`` [rad] within ``v_max``
    [rad/s], ``a_max`` [rad/s^2] and ``j_max`` [rad/s^3] per joint (``.duration`` [s],
    ``.at_time(t)`` -> position, velocity, acceleration)."""
    from ruckig import InputParameter, Result, Ruckig, Trajectory

    n = len(q0)
    inp = InputParameter(n)
    inp.current_position = [float(v) for v in q0]
    inp.current_velocity = [0.0] * n
    inp.current_acceleration = [0.0] * n
    inp.target_position = [float(v) for v in q1]
    inp.target_velocity = [0.0] * n
    inp.target_acceleration = [0.0] * n
    inp.max_velocity = [float(v) for v in np.asarray(v_max)]
    inp.max_acceleration = [float(v) for v in np.asarray(a_max)]
    inp.max_jerk = [float(v) for v in np.asarray(j_max)]
    traj = Trajectory(n)
    result = Ruckig(n).calculate(inp, traj)
    if result not in (Result.Working, Result.Finished):
        raise LeadThroughError(f"ruckig could not compute the trajectory ({result})")
    return traj
