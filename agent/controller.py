"""The controller interface: what a flocking law sees at each control instant, and what it returns.

A controller is one UAV's law. The agent process builds one per UAV, with the UAV's id and
its parameters (``[controller.params]`` of the scenario), and calls :meth:`Controller.decide`
at each control instant while the swarm flocks (5 Hz by default). It sees only what that
UAV may know — :class:`Observation` — and returns a :class:`Command`, a position + heading
reference for the flight stack (as the authors' UAVs took from their flocking node)::

    import numpy as np
    from zswarm.agent.controller import Command, Controller, Observation

    class Centroid(Controller):
        '''Fly towards the centroid of the neighbours in sight, keeping the altitude.'''

        def decide(self, obs: Observation) -> Command:
            if len(obs.neighbours) == 0:
                return Command.hold(obs)
            step = self.params.get("gain", 0.2) * obs.neighbours_world().mean(axis=0)
            return Command(obs.position + step * np.array([1.0, 1.0, 0.0]), obs.heading)

Run it with ``zswarm run --controller path/to/file.py:Centroid`` (or ``module:Class``).
If ``decide`` raises or returns a non-finite command, the agent holds the UAV where it is,
logs the error once with its traceback, counts it (``controller_errors`` in the summary)
and goes on calling the controller at the next instant.

Units: metres, seconds, radians; world frame x east, y north, z up.
"""

from __future__ import annotations

import importlib
import importlib.util
import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from zswarm.geometry import heading_to_world

if TYPE_CHECKING:
    from zswarm.config import Scenario

__all__ = ["Command", "Controller", "ControllerError", "Observation", "build", "load"]

#: The built-in default: the paper's proximal Lennard-Jones law.
DEFAULT = "zswarm.agent.flocking:ProximalFlocking"
#: Every law that ships with zswarm (the template included): one conformance test flies each.
BUILT_INS = (DEFAULT, "zswarm.agent.vasarhelyi:Vasarhelyi", "zswarm.agent.controller_template:MyLaw")


class ControllerError(ValueError):
    """A controller that cannot be loaded or built (bad spec, import error, bad parameters)."""


@dataclass(frozen=True)
class Observation:
    """What one UAV knows at a control instant, and nothing more.

    Own state (from its GNSS receiver and downward rangefinder):
      ``agent`` its id; ``t`` sim time [s]; ``position`` (3,) [m] and ``velocity`` (3,)
      [m/s], world frame, from the GNSS fix; ``heading`` [rad] (0 = east, counter-clockwise);
      ``height_above_ground`` [m].
    Neighbours (from the radio with GNSS sensing; from the UVDAR tracks with UVDAR), one row
    each, sorted by id:
      ``neighbour_ids`` (m,); ``neighbours`` (m, 3) [m]: positions relative to the UAV in
      its heading frame (x forward along the heading, y to the left, z up);
      ``neighbour_velocities`` (m, 3) [m/s], world frame, as the neighbour last sent them
      (NaN with UVDAR: the camera measures none); ``neighbour_heights`` (m,) [m] above ground,
      as sent (NaN with UVDAR); ``neighbour_ages`` (m,) [s] since the neighbour's fix (GNSS)
      or its last detection (UVDAR).
    Context: ``sensing`` "gnss" or "uvdar"; ``mode`` "3d" or "2d"; ``dt`` [s] between
    control instants.
    Every own-state reading of the sensor frame, by name (``zswarm.sensors.registry``: the
    ones above and any other, such as ``baro_altitude`` [m]): ``readings`` (a mapping) and
    :meth:`reading`.
    """

    agent: int
    t: float
    position: np.ndarray
    velocity: np.ndarray
    heading: float
    height_above_ground: float
    neighbour_ids: np.ndarray
    neighbours: np.ndarray
    neighbour_velocities: np.ndarray
    neighbour_heights: np.ndarray
    neighbour_ages: np.ndarray
    sensing: str = "gnss"
    mode: str = "3d"
    dt: float = 0.2
    readings: Mapping[str, Any] = field(default_factory=dict)

    def reading(self, name: str) -> Any:
        """The own-state reading ``name`` of the sensor frame (its unit and bounds: the
        sensor's declaration in ``zswarm.sensors``): a float, or an array for a vector.
        KeyError naming the readings there are if there is none of that name."""
        if name not in self.readings:
            raise KeyError(f"no reading {name!r}: this observation has {sorted(self.readings)}")
        v = self.readings[name]
        return np.array(v, dtype=float) if isinstance(v, tuple) else v

    def neighbours_world(self) -> np.ndarray:
        """``neighbours`` rotated back into world axes (m, 3) [m], still relative to the UAV."""
        return heading_to_world(self.neighbours, self.heading)


@dataclass(frozen=True)
class Command:
    """A reference for the flight stack: go to ``position`` (3,) [m], world frame, with
    ``heading`` [rad]. The flight stack's tracker flies there within its speed limits
    (``[tracker]``: 1 m/s by default, as the authors flew)."""

    position: Any
    heading: float
    #: the heading [rad] the UAV moves along when that is not ``heading`` (a virtual
    #: heading, as the fixed-heading law keeps); None: the world takes the velocity's
    motion_heading: float | None = None

    @staticmethod
    def hold(obs: Observation) -> Command:
        """Stay where the UAV is, with its current heading."""
        return Command(np.array(obs.position, dtype=float), float(obs.heading))

    def finite(self) -> tuple[tuple[float, float, float], float]:
        """(position, heading) as plain floats; ValueError unless 3 finite coordinates and a finite heading."""
        p = np.asarray(self.position, dtype=float).reshape(-1)
        h = float(self.heading)
        if p.shape != (3,) or not (np.all(np.isfinite(p)) and math.isfinite(h)):
            raise ValueError(f"not a finite position + heading: position={self.position!r}, heading={self.heading!r}")
        return (float(p[0]), float(p[1]), float(p[2])), h


class Controller:
    """Base class of a flocking law. Subclass it and implement :meth:`decide`.

    ``agent_id``: the UAV's id; ``params``: its parameters (``[controller.params]`` of the
    scenario, ``--set controller.params.NAME=VALUE``), kept as ``self.params``.
    """

    def __init__(self, agent_id: int, params: Mapping[str, Any] | None = None) -> None:
        self.id = agent_id
        self.params = dict(params or {})

    def decide(self, obs: Observation) -> Command:
        """The reference for this control instant."""
        raise NotImplementedError

    def reset(self) -> None:
        """Flocking (re)starts (after take-off and hover, or after a failsafe): forget any
        state kept from before. The default does nothing."""

    @classmethod
    def from_scenario(cls, agent_id: int, sc: Scenario) -> Controller:
        """Build UAV ``agent_id``'s controller for scenario ``sc``: by default from
        ``[controller.params]`` alone. A built-in law may read more of the scenario."""
        return cls(agent_id, sc.controller.params)


def _split(spec: str) -> tuple[str, str]:
    where, sep, name = spec.rpartition(":")
    if not sep or not where or not name.isidentifier():
        raise ControllerError(f"controller {spec!r}: expected MODULE:CLASS or path/to/file.py:CLASS")
    return where, name


def _import_file(path: Path):
    if not path.is_file():
        raise ControllerError(f"controller file {path}: no such file")
    mod_name = f"zswarm_controller_{abs(hash(str(path.resolve())))}"
    if mod_name in sys.modules:
        return sys.modules[mod_name]
    spec = importlib.util.spec_from_file_location(mod_name, path)
    if spec is None or spec.loader is None:
        raise ControllerError(f"controller file {path}: not a Python file")
    module = importlib.util.module_from_spec(spec)
    sys.modules[mod_name] = module  # dataclasses and pickling look the module up by name
    try:
        spec.loader.exec_module(module)
    except Exception as e:
        del sys.modules[mod_name]
        raise ControllerError(f"controller file {path}: {type(e).__name__}: {e}") from None
    return module


def is_file_spec(spec: str) -> bool:
    """Whether ``spec`` names a file (``path/to/file.py:Class``) rather than a module."""
    where = spec.rpartition(":")[0]
    return where.endswith(".py") or "/" in where


def load(spec: str) -> type[Controller]:
    """The controller class named by ``spec``: ``package.module:Class`` (importable) or
    ``path/to/file.py:Class``. Raises :class:`ControllerError` with a one-line message."""
    where, name = _split(spec)
    if is_file_spec(spec):
        module = _import_file(Path(where))
    else:
        try:
            module = importlib.import_module(where)
        except Exception as e:
            raise ControllerError(f"controller {spec!r}: cannot import {where}: {type(e).__name__}: {e}") from None
    cls = getattr(module, name, None)
    if cls is None:
        raise ControllerError(f"controller {spec!r}: {where} has no {name}")
    if not (isinstance(cls, type) and callable(getattr(cls, "decide", None))):
        raise ControllerError(f"controller {spec!r}: {name} is not a class with a decide(obs) method")
    return cls


def build(agent_id: int, sc: Scenario) -> Controller:
    """UAV ``agent_id``'s controller for ``sc`` (``sc.controller.name``), ready to fly."""
    cls = load(sc.controller.name)
    try:
        if isinstance(cls, type) and issubclass(cls, Controller):
            return cls.from_scenario(agent_id, sc)
        return cls(agent_id, dict(sc.controller.params))  # duck-typed: any class with decide(obs)
    except ControllerError:
        raise
    except Exception as e:
        raise ControllerError(f"controller {sc.controller.name}: cannot build it: {type(e).__name__}: {e}") from None
