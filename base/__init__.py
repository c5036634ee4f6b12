"""zswarm: a distributed multi-process UAV swarm emulator over Eclipse Zenoh.

This folder (``base/``) is the package root, ``zswarm``: what every layer stands on (the
records processes leave behind, :mod:`zswarm.records`; geometry, palette, provenance) and
the public façade. Sub-packages, bottom up: ``zswarm.wire`` (the wire protocol),
``zswarm.config`` (the scenario tree), ``zswarm.sensors`` (pure models), ``zswarm.world``
(the world process) and ``zswarm.agent`` (one UAV), ``zswarm.results`` (reading a run),
``zswarm.launch`` (starting one), ``zswarm.compose`` (deployment files), ``zswarm.cli``
(the command line). docs/design.md §1 draws them.

The façade's names (``zswarm.run``, ``zswarm.Scenario``, ``zswarm.Controller``, …) are
imported on first use, so that an agent process importing ``zswarm`` pays nothing for them::

    import zswarm
    sc = zswarm.Scenario.load("scenarios/desert-gnss.toml").replace(agents=4, duration_s=20)
    res = zswarm.run(sc, out="runs/try1", overwrite=True, quiet=True)  # a rerun replaces runs/try1
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

try:  # one place for the version: pyproject.toml, read back from the installed metadata
    from importlib.metadata import PackageNotFoundError, version

    __version__ = version("zswarm")
except PackageNotFoundError:  # imported from a bare copy of the source, not installed
    __version__ = "0+unknown"

#: name -> module of what ``zswarm.<name>`` gives, imported on first use (PEP 562)
_LAZY = {
    "Scenario": "zswarm.config",
    "ScenarioError": "zswarm.config",
    "run": "zswarm.launch.api",
    "run_seeds": "zswarm.launch.api",
    "Result": "zswarm.launch.api",
    "SeedsResult": "zswarm.launch.api",
    "RunError": "zswarm.launch.api",
    "read_metrics": "zswarm.results.reader",
    "Controller": "zswarm.agent.controller",
    "Observation": "zswarm.agent.controller",
    "Command": "zswarm.agent.controller",
}

__all__ = [
    "Command",
    "Controller",
    "Observation",
    "Result",
    "RunError",
    "Scenario",
    "ScenarioError",
    "SeedsResult",
    "__version__",
    "read_metrics",
    "run",
    "run_seeds",
]

if TYPE_CHECKING:
    from zswarm.agent.controller import Command, Controller, Observation
    from zswarm.config import Scenario, ScenarioError
    from zswarm.launch.api import Result, RunError, SeedsResult, run, run_seeds
    from zswarm.results.reader import read_metrics


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'zswarm' has no attribute {name!r}")
