"""Downward rangefinder (Garmin Lidar-Lite v3): true range + centimetre noise, 40 m max.

Datasheet: range 40 m, accuracy ±2.5 cm beyond 1 m; σ = 2 cm here. A reading beyond
the maximum range is reported as the maximum range (no return).
"""

from __future__ import annotations

import numpy as np

from zswarm.config import RangefinderParams

__all__ = ["RangefinderParams", "measure"]


def measure(true_range: np.ndarray, params: RangefinderParams, rng: np.random.Generator) -> np.ndarray:
    """Readings [m] for true ranges [m]; never negative, capped at the maximum range."""
    r = np.asarray(true_range, dtype=float)
    noisy = r + params.sigma * rng.standard_normal(r.shape)
    return np.where(r >= params.max_range, params.max_range, np.clip(noisy, 0.0, params.max_range))
