"""Plant robot–obstacle distances measured exactly whenever they could matter, cheaply otherwise.

Measuring every robot geom against every obstacle in MuJoCo each cycle costs more than the
controller. No point of the arm moves faster than ``link_speed_bound`` [m/s], so an obstacle
whose distance d was measured at t0 is at least d - v (t - t0) away at t: it is re-measured
only once that bound drops below ``exact_below`` [m]. The smallest distance reported is
therefore exact whenever the true one is below ``exact_below``; above it, the report is the
last exact value (stale, but then nothing is near).
"""

from __future__ import annotations

import math

import numpy as np

from .plant import Plant

EXACT_BELOW = 0.15  # [m] distances are re-measured whenever they could be below this
FAR_DISTANCE = 100.0  # [m] MuJoCo's distmax: distances are exact up to this


class DistanceSchedule:
    """``measure(t)`` -> smallest robot–obstacle distance [m] (``nan`` without obstacles)."""

    def __init__(self, plant: Plant, link_speed_bound: float, exact_below: float = EXACT_BELOW):
        if not (math.isfinite(link_speed_bound) and link_speed_bound > 0.0):
            raise ValueError(f"link_speed_bound = {link_speed_bound!r} m/s: must be a positive number")
        self.plant = plant
        self.link_speed_bound = float(link_speed_bound)
        self.exact_below = float(exact_below)
        k = len(plant.obstacles)
        self.last = np.full(k, -np.inf)
        self.when = np.zeros(k)
        self._due = np.ones(k, dtype=bool)

    def measure(self, t: float) -> float:
        """Smallest distance [m] at plant time ``t`` [s]."""
        if not self.plant.obstacles:
            return math.nan
        np.less(self.last - self.link_speed_bound * (t - self.when), self.exact_below, out=self._due)
        if self._due.any():
            distances = self.plant.obstacle_distances(distmax=FAR_DISTANCE)
            self.last[self._due] = distances[self._due]
            self.when[self._due] = t
        return float(self.last.min())
