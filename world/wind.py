"""Wind: a mean wind plus Dryden-like gusts, uniform over the swarm's few tens of metres.

Gusts are first-order Gauss–Markov (OU) processes per axis, with the low-altitude
Dryden model's intensities and length scales (MIL-F-8785C) at h ≈ 5 m: σ_u = σ_v ≈ 0.2·W,
σ_w ≈ 0.1·W, L_u = L_v ≈ 36 m, L_w ≈ 5 m, so τ = L / W. The default mean of 2.5 m/s
gusting to ≈ 3.3 m/s matches the paper's "wind up to 12 km/h". The airframe feels it
as drag on its air-relative velocity. Units: m/s, s, rad.
"""

from __future__ import annotations

import math

import numpy as np

from zswarm import seeds
from zswarm.config import WindParams

__all__ = ["WindParams", "Wind"]


class Wind:
    def __init__(self, params: WindParams, seed: int):
        self.p = params
        self.rng = np.random.default_rng([seed, seeds.WIND])
        d = math.radians(params.direction_deg) if params.direction_deg is not None else float(self.rng.uniform(-np.pi, np.pi))
        self.mean = params.speed * np.array([math.cos(d), math.sin(d), 0.0])  # math: the same bits on any CPU
        self.sigma = params.speed * params.gust_intensity * np.array([1.0, 1.0, 0.5])
        W = max(params.speed, 0.1)
        self.tau = np.array([params.length_scale / W] * 2 + [5.0 / W])
        self.gust = self.rng.standard_normal(3) * self.sigma

    def step(self, dt: float) -> np.ndarray:
        """Advance the gusts by ``dt`` [s]; returns the wind velocity (3,) [m/s]."""
        if self.p.speed <= 0:
            return np.zeros(3)
        a = np.array([math.exp(-dt / tau) for tau in self.tau.tolist()])  # not np.exp: it picks a kernel per CPU
        self.gust = a * self.gust + self.sigma * np.sqrt(1 - a * a) * self.rng.standard_normal(3)
        return self.mean + self.gust
