"""The start pose of a session must be clear of the obstacles.

A pose inside an obstacle is not a session the controller can start: the physics throws the
arm out of it (at metres per second), and an obstacle overlapping the fixed base can never be
left. So it is a scenario error, raised before anything runs, with both geometries:

* the simulated robot's own collision geometry (the base included, which the controller
  does not measure) must not touch any obstacle, nor come within ``clearance`` of one;
* the controller's link geometry (``geometry``: ``SafetyConfig.geometry``, the links' convex
  bodies by default, or their capsules) must not overlap any obstacle.

The capsules enclose the geometry with a margin, so they may start inside the clearance band
while the robot itself is clear of it: the contract's own example starts with a capsule 12 mm
from its pillar, the arm 72 mm. That start is safe (the obstacle rows only stop the approach,
they do not push the arm away), so it is allowed and reported as a note. The convex bodies
are the plant's own geometry (the hulls MuJoCo collides), so with them the second check
agrees with the first; it still holds where no simulated robot is given.
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from ..motion.distances import DistanceQuery

OVERLAP_TOLERANCE = 1e-4  # [m] a robot body and an obstacle that merely touch do not overlap


def check_start_pose(model, q0: np.ndarray, obstacles, clearance: float, robot=None, *,
                     geometry: str) -> list[str]:
    """Raise :class:`ConfigError` naming the obstacle, the link and the distance if the pose
    ``q0`` [rad] overlaps an obstacle (the controller's link ``geometry``, "convex" or
    "capsules", or the simulated robot's geometry, when ``robot`` is a SimRobot) or brings the
    robot's geometry within ``clearance`` [m] of one. Returns notes (one line each) for
    controller bodies that start inside the clearance band."""
    if not obstacles:
        return []
    q0 = np.asarray(q0, dtype=float)
    notes = []
    query = DistanceQuery(model, obstacles, witnesses=False, geometry=geometry)
    if query.k:
        distances = query.compute_at(q0).distance
        body, index = np.unravel_index(int(np.argmin(distances)), distances.shape)
        d = float(distances[body, index])
        kind = "capsule" if geometry == "capsules" else "convex geometry"
        what = f"link {query.body_link[body]}'s {kind}"
        if d < -OVERLAP_TOLERANCE:
            raise ConfigError(f"obstacles[{index}]", obstacles[index].to_dict(),
                              f"overlaps {what} by {-d * 1e3:.1f} mm at the start pose (robot.q0): move the "
                              "obstacle or the start pose")
        if d < clearance:
            notes.append(f"obstacles[{index}] is {d * 1e3:.1f} mm from {what} at the start pose, inside "
                         f"the clearance ({clearance:g} m); the controller only lets the arm move away from it")
    if robot is not None:
        for index, distance, body, fixed in robot.obstacle_clearances(q0):
            where = f"the robot's fixed base ({body})" if fixed else f"link {body}"
            if distance < -OVERLAP_TOLERANCE:
                raise ConfigError(f"obstacles[{index}]", obstacles[index].to_dict(),
                                  f"overlaps {where} by {-distance * 1e3:.1f} mm at the start pose: an "
                                  "obstacle must leave the robot free")
            if distance < clearance and not fixed:
                raise ConfigError(f"obstacles[{index}]", obstacles[index].to_dict(),
                                  f"is {distance * 1e3:.1f} mm from {where} at the start pose (robot.q0), "
                                  f"closer than controller.clearance = {clearance:g} m: move the obstacle or "
                                  "the start pose")
    return notes
