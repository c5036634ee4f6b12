"""Barometric altitude (an MS5611-class barometer, as on the Pixhawk of the MRS UAV system).

The reading is the UAV's altitude above the world's datum (z = 0), as a barometer set to
the datum's pressure reads it: true altitude + a slow error + white noise.

* **white noise** σ = ``noise_m`` (0.1 m): the MS5611-01BA03 datasheet's resolution at its
  finest oversampling (OSR 4096) is 0.012 mbar = 1.2 Pa, ≈ 0.10 m at sea-level air
  density (∂p/∂h = ρg ≈ 12.0 Pa/m); PX4's simulated barometer
  (``src/modules/simulation/sensor_baro_sim/SensorBaroSim.cpp``) injects 1 Pa RMS,
  ≈ 0.08 m;
* **slow error** (weather, temperature, the airframe's pressure field): a first-order
  Gauss–Markov (Ornstein–Uhlenbeck) process per UAV, stationary σ = ``bias_sigma_m``
  (3.5 m: PX4's default ``EKF2_BARO_NOISE``, the barometric height error its EKF2 assumes),
  correlation time ``bias_tau_s`` (300 s, assumed: the scale of weather and thermal
  drift; PX4's SensorBaroSim drifts 0.1 Pa/s ≈ 0.5 m a minute), drawn from its stationary
  distribution at the start, as a receiver that has been on a while;
* **range**: the MS5611's 10–1200 mbar, −1450 m … 25 919 m under the ISA troposphere
  formula; a reading beyond it is the limit (the sensor saturates).

It is refreshed once per control tick (5 Hz) and read at each agent's control instant.
It draws from its own seed stream only: the other sensors' draws, and the flights, are
those without it. The built-in laws do not use it; a controller reads it as
``obs.reading("baro_altitude")``. Units: m, s.
"""

from __future__ import annotations

from typing import Annotated

import numpy as np
from msgspec import Meta

from zswarm import seeds
from zswarm.config.section import _Section
from zswarm.sensors.gnss import ou_step
from zswarm.sensors.sensor import GroundTruth, Sensor
from zswarm.wire.readings import Reading

__all__ = ["Barometer", "BarometerParams"]

#: the altitudes of the MS5611's 10 … 1200 mbar under the ISA troposphere formula [m]
ALTITUDE_RANGE_M = (-1450.0, 25919.0)


class BarometerParams(_Section, frozen=True, kw_only=True):
    """Barometric altitude ([sensors.barometer]): MS5611-class barometer."""

    noise_m: Annotated[
        float, Meta(ge=0, le=100, description="white noise σ of a reading [m] (MS5611 resolution 0.012 mbar ≈ 0.1 m)")
    ] = 0.1
    bias_sigma_m: Annotated[
        float, Meta(ge=0, le=1000, description="stationary σ of the slow error [m] (PX4 EKF2_BARO_NOISE default: 3.5 m)")
    ] = 3.5
    bias_tau_s: Annotated[float, Meta(gt=0, description="correlation time of the slow error [s] (assumed)")] = 300.0


class Barometer(Sensor):
    """Each UAV's barometric altitude; ``bias`` (n,) [m] is the slow error now."""

    name = "barometer"
    Params = BarometerParams
    stream = seeds.BAROMETER
    readings = (Reading("baro_altitude", "m", *ALTITUDE_RANGE_M, what="barometric altitude above the world's datum (z = 0)"),)

    def __init__(self, n: int, params: BarometerParams, seed: int):
        super().__init__(n, params, seed)
        self.bias = self.rng.standard_normal(n) * params.bias_sigma_m

    def advance(self, tick: int, dt: float) -> None:
        if tick > 0:
            self.bias = ou_step(self.bias, dt, self.p.bias_sigma_m, self.p.bias_tau_s, self.rng)

    def read(self, idx: np.ndarray, truth: GroundTruth) -> dict[str, np.ndarray]:
        z = truth.position[:, 2] + self.bias[idx] + self.p.noise_m * self.rng.standard_normal(len(idx))
        return {"baro_altitude": np.clip(z, *ALTITUDE_RANGE_M)}
