"""Downward rangefinder (Garmin Lidar-Lite v3): true range + centimetre noise, 40 m max.

Datasheet: range 40 m, accuracy ±2.5 cm beyond 1 m; σ = 2 cm here. A reading beyond
the maximum range is reported as the maximum range (no return).
:class:`Rangefinder` is its registry entry.
"""

from __future__ import annotations

import numpy as np

from zswarm import seeds
from zswarm.config import RangefinderParams
from zswarm.sensors.sensor import GroundTruth, Sensor
from zswarm.wire.messages import MAX_ABS_POSITION_M
from zswarm.wire.readings import Reading

__all__ = ["Rangefinder", "RangefinderParams", "measure"]


def measure(true_range: np.ndarray, params: RangefinderParams, rng: np.random.Generator) -> np.ndarray:
    """Readings [m] for true ranges [m]; never negative, capped at the maximum range."""
    r = np.asarray(true_range, dtype=float)
    noisy = r + params.sigma * rng.standard_normal(r.shape)
    return np.where(r >= params.max_range, params.max_range, np.clip(noisy, 0.0, params.max_range))


class Rangefinder(Sensor):
    """The downward rangefinder in the sensor frame: the height above the terrain below."""

    name = "rangefinder"
    section = "rangefinder"
    stream = seeds.RANGEFINDER
    readings = (Reading("height_above_ground", "m", 0.0, MAX_ABS_POSITION_M, what="downward rangefinder"),)

    def read(self, idx: np.ndarray, truth: GroundTruth) -> dict[str, np.ndarray]:
        return {"height_above_ground": measure(truth.range_down(self.p.max_range), self.p, self.rng)}
