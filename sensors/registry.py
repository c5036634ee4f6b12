"""The registry of own-state sensors: the one list the frame, the observation, the env's
space and the scenario follow.

:data:`SENSORS` lists every sensor (:class:`~zswarm.sensors.sensor.Sensor` subclasses) in
frame order. From it:

* :func:`layout` — the sensor frame's record (``zswarm.wire.readings.Layout``): every
  declared "self" reading, in order; the frame carries one record of it, its decoder
  checks each reading's bounds;
* :func:`decode_frame` / :func:`frame` — a sensor frame decoded or built with it;
* :func:`build` — the models of a run (the world runs them: ``world/sensing.py``);
* :func:`check` — a scenario's ``[sensors.<name>]`` tables: each names a sensor here and
  decodes with its ``Params``; :func:`scenario_schema` — the scenario's JSON Schema with
  those tables spelled out.

The agent's ``Observation`` exposes every reading by name (``obs.reading("baro_altitude")``),
and the learning env's observation (``zswarm.env.spaces``) appends the readings that its
fixed part does not already carry. A new sensor: a module with its :class:`Sensor`
subclass, and one entry here.
"""

from __future__ import annotations

import difflib
from functools import lru_cache

from zswarm.config import Scenario, ScenarioError
from zswarm.sensors.barometer import Barometer
from zswarm.sensors.gnss import GnssSensor
from zswarm.sensors.rangefinder import Rangefinder
from zswarm.sensors.sensor import Sensor
from zswarm.wire.messages import FIX_VALID, Phase, SensorFrame, decode_sensors
from zswarm.wire.readings import Layout

__all__ = ["SENSORS", "build", "check", "decode_frame", "frame", "layout", "scenario_schema"]

#: Every own-state sensor, in the order of its readings in the sensor frame.
SENSORS: tuple[type[Sensor], ...] = (GnssSensor, Rangefinder, Barometer)


@lru_cache(maxsize=8)
def _layout(sensors: tuple[type[Sensor], ...]) -> Layout:
    return Layout([r for s in sensors for r in s.readings])


def layout() -> Layout:
    """The sensor frame's record for the sensors of :data:`SENSORS`."""
    return _layout(SENSORS)


def decode_frame(buf: bytes) -> SensorFrame:
    """A sensor frame with the registry's :func:`layout` (``DecodeError`` if it does not fit)."""
    return decode_sensors(buf, layout())


def frame(agent: int, tick: int, t: float, phase: Phase, flags: int = FIX_VALID, **readings) -> SensorFrame:
    """A sensor frame with ``readings`` by name (any not given: 0)."""
    return SensorFrame(agent, tick, t, phase, layout().pack(readings), flags)


def build(sc: Scenario) -> list[Sensor]:
    """The models of :data:`SENSORS` for scenario ``sc`` (its agents, its seed)."""
    check(sc)
    return [s(sc.agents, s.params_from(sc), sc.seed) for s in SENSORS]


def check(sc: Scenario) -> None:
    """ScenarioError (one line) unless every ``[sensors.<name>]`` table of ``sc`` names a
    sensor of the registry with no built-in section, and decodes with its ``Params``."""
    own = {s.name: s for s in SENSORS if s.section is None}
    for name in sc.sensors:
        if name not in own:
            close = difflib.get_close_matches(name, list(own), n=1)
            hint = f"did you mean '{close[0]}'? " if close else ""
            raise ScenarioError(f"unknown sensor 'sensors.{name}' ({hint}allowed: {', '.join(own) or 'none'})", f"sensors.{name}")
    for s in own.values():
        s.params_from(sc)


def scenario_schema() -> dict:
    """The scenario file's JSON Schema (``zswarm.config.schema``) with each ``[sensors.<name>]``
    table spelled out by its sensor's ``Params`` (its fields, defaults, units and ranges), and
    no other name allowed there: what ``zswarm schema`` prints and :func:`check` enforces."""
    import msgspec

    from zswarm.config import schema

    s = schema()
    own = [c for c in SENSORS if c.section is None and c.Params is not None]
    tables, components = msgspec.json.schema_components([c.Params for c in own], ref_template="#/$defs/{name}")
    s.setdefault("$defs", {}).update(components)
    prop = s["$defs"]["Scenario"]["properties"]["sensors"]
    prop.pop("additionalProperties", None)
    prop["properties"] = {c.name: t for c, t in zip(own, tables, strict=True)}
    prop["additionalProperties"] = False
    return s
