"""The base of every own-state sensor: what it declares and how the world runs it.

A sensor is one class (PyFlyt style: one small base class per component). It declares

* ``name``: its name, and its settings' section: a built-in section of the scenario
  (``section = "gnss"``: ``sc.gnss``) or, for any other sensor, ``[sensors.<name>]`` in a
  scenario file, decoded with its own ``Params`` struct (a ``config`` section: defaults,
  ranges, descriptions with units);
* ``readings``: each value it reports (:class:`~zswarm.wire.readings.Reading`: name, unit,
  bounds, shape, dtype, self or neighbours). The registry (:mod:`~zswarm.sensors.registry`)
  builds the sensor frame's record from them, the agent's ``Observation`` exposes them by
  name and the learning env's observation space flattens them;
* ``stream``: its seed-stream tag: it draws only from ``default_rng([seed, stream])``, so
  adding or removing a sensor leaves every other sensor's draws, and so every flight,
  unchanged;

and implements :meth:`Sensor.advance` (once per control tick) and :meth:`Sensor.read` (the
agents whose control instant it is, from the ground truth the world hands it).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import msgspec
import numpy as np

from zswarm.config import Scenario, ScenarioError
from zswarm.wire.readings import Reading

__all__ = ["GroundTruth", "Sensor"]


@dataclass(frozen=True)
class GroundTruth:
    """What is true of the UAVs being read now (row k: the k-th of them), world frame:
    ``position`` (m, 3) [m], ``velocity`` (m, 3) [m/s], ``heading`` (m,) [rad];
    ``range_down(max_range)``: the true range straight down to the terrain (m,) [m] (the
    world ray-casts it), at most ``max_range``."""

    position: np.ndarray
    velocity: np.ndarray
    heading: np.ndarray
    range_down: Callable[[float], np.ndarray]


class Sensor:
    """Base of a sensor model; a subclass sets the class attributes and implements
    :meth:`read` (and :meth:`advance` if it has state that moves with time)."""

    name: ClassVar[str]
    readings: ClassVar[tuple[Reading, ...]]
    stream: ClassVar[int]
    #: a built-in section of the scenario (``sc.<section>``); None: ``[sensors.<name>]``
    section: ClassVar[str | None] = None
    #: the struct of its settings when ``section`` is None (a ``zswarm.config`` section)
    Params: ClassVar[type | None] = None

    def __init__(self, n: int, params: Any, seed: int):
        self.n = n
        self.p = params
        self.rng = np.random.default_rng([seed, self.stream])

    @classmethod
    def params_from(cls, sc: Scenario) -> Any:
        """Its settings in scenario ``sc``: ``sc.<section>``, or ``[sensors.<name>]`` decoded
        strictly by ``Params`` (ScenarioError, one line naming the key)."""
        if cls.section is not None:
            return getattr(sc, cls.section)
        assert cls.Params is not None, f"sensor {cls.name}: no section and no Params"
        table = sc.sensors.get(cls.name, {})
        try:
            return msgspec.convert(table, cls.Params, strict=True)
        except msgspec.ValidationError as e:
            raise ScenarioError(f"sensors.{cls.name}: {e}", f"sensors.{cls.name}") from None

    def advance(self, tick: int, dt: float) -> None:
        """Control tick ``tick`` starts, ``dt`` [s] after the last: move any state with time.
        Default: nothing."""

    def read(self, idx: np.ndarray, truth: GroundTruth) -> Mapping[str, np.ndarray]:
        """The readings of UAVs ``idx`` (rows of ``truth``) now: one array per declared
        reading, (m, *shape), within its declared bounds."""
        raise NotImplementedError
