"""GNSS position and heading error: a random walk pulled back to the truth.

As robotsim does, each error component is an Ornstein–Uhlenbeck process: stationary
standard deviation σ, correlation time τ. It is split (docs/design.md §5) into

* a common-mode part shared by every receiver in the area (atmosphere, ephemeris,
  satellite clocks): σ ≈ 1.5 m (the paper's figure), slow (τ = 300 s, the order of the
  correlation times GNSS/INS filters assume for pseudorange errors);
* an independent per-receiver part (multipath, receiver noise): tens of centimetres for
  standalone receivers, centimetres with RTK. Only this part reaches the relative
  positions the law uses. τ = 10 s (assumed: multipath decorrelates in seconds on a moving
  platform).

Vertical errors are ``vertical_ratio`` times the horizontal ones (VDOP > HDOP). The
heading gets white noise of ``heading_sigma_deg``. Units: m, s, degrees as named.
Everything is seeded.

:class:`GnssSensor` is its registry entry: the fix (position, velocity) and the heading in
the sensor frame.
"""

from __future__ import annotations

import math

import numpy as np

from zswarm import seeds
from zswarm.config import GnssParams
from zswarm.geometry import wrap_angle
from zswarm.sensors.sensor import GroundTruth, Sensor
from zswarm.wire.messages import MAX_ABS_POSITION_M, MAX_ABS_VELOCITY
from zswarm.wire.readings import Reading

__all__ = ["GnssParams", "Gnss", "GnssSensor", "ou_step"]


def ou_step(x: np.ndarray, dt: float, sigma: float, tau: float, rng: np.random.Generator) -> np.ndarray:
    """Exact OU update over ``dt``: keeps a stationary x ~ N(0, σ²) stationary."""
    a = math.exp(-dt / tau)  # not np.exp: it picks a kernel per CPU
    return a * x + sigma * math.sqrt(1.0 - a * a) * rng.standard_normal(x.shape)


class Gnss:
    """Errors of ``n`` receivers; :meth:`step` advances them by ``dt`` and returns them."""

    def __init__(self, n: int, params: GnssParams, seed: int):
        self.p = params
        self.rng = np.random.default_rng([seed, seeds.GNSS])
        scale = np.array([1.0, 1.0, params.vertical_ratio])
        self._scale = scale
        # start from the stationary distribution, as a receiver that has been on a while
        self.common = self.rng.standard_normal(3) * params.common_sigma
        self.independent = self.rng.standard_normal((n, 3)) * params.sigma

    @property
    def error(self) -> np.ndarray:
        """Current position errors (n, 3) [m]: measured = true + error."""
        return (self.common[None, :] + self.independent) * self._scale

    def step(self, dt: float) -> np.ndarray:
        p = self.p
        self.common = ou_step(self.common, dt, p.common_sigma, p.common_tau, self.rng)
        self.independent = ou_step(self.independent, dt, p.sigma, p.tau, self.rng)
        return self.error

    def heading_noise(self, m: int | None = None) -> np.ndarray:
        """Heading errors [rad] for one fix of ``m`` receivers (default: all n)."""
        return np.radians(self.p.heading_sigma_deg) * self.rng.standard_normal(self.independent.shape[0] if m is None else m)


class GnssSensor(Sensor):
    """The GNSS receiver as the sensor frame carries it: the fix it holds (refreshed each
    control tick, 5 Hz) and a fresh heading. ``jump`` (n, 3) [m]: a fault's offset of the
    fix (the world's ``gnss_jump``); ``error``: the error of the fix held now."""

    name = "gnss"
    section = "gnss"
    stream = seeds.GNSS
    readings = (
        Reading("position", "m", -MAX_ABS_POSITION_M, MAX_ABS_POSITION_M, (3,), what="own GNSS fix, world frame"),
        Reading("velocity", "m/s", -MAX_ABS_VELOCITY, MAX_ABS_VELOCITY, (3,), what="own velocity, world frame"),
        Reading("heading", "rad", -1.0e3, 1.0e3, what="heading, 0 = east, counter-clockwise"),
    )

    def __init__(self, n: int, params: GnssParams, seed: int):
        super().__init__(n, params, seed)
        self.gnss = Gnss(n, params, seed)  # its own generator, on this stream
        self.error = self.gnss.error  # (n, 3) [m]: fix = truth + error
        self.jump = np.zeros((n, 3))  # fault: fix offset [m]

    def advance(self, tick: int, dt: float) -> None:
        """The receivers' errors at control tick ``tick``: they refresh every ``dt`` [s] (5 Hz, robotsim)."""
        self.error = (self.gnss.step(dt) if tick > 0 else self.gnss.error) + self.jump

    def read(self, idx: np.ndarray, truth: GroundTruth) -> dict[str, np.ndarray]:
        return {
            "position": truth.position + self.error[idx],
            "velocity": truth.velocity,
            "heading": wrap_angle(truth.heading + self.gnss.heading_noise(len(idx))),
        }
