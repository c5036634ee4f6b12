"""zswarm: a distributed multi-process UAV swarm emulator over Eclipse Zenoh.

This folder (``common/``) is the package root, ``zswarm``, and holds what every process
role shares and nothing else: the typed scenario tree (:mod:`zswarm.scenario`), the
records processes leave behind (:mod:`zswarm.records`) and small geometry helpers
(:mod:`zswarm.geometry`). Sub-packages: ``zswarm.wire`` (wire protocol),
``zswarm.agent`` (one UAV's brain), ``zswarm.world`` (PyBullet world and flight stack),
``zswarm.sensors`` (pure sensor and link models), ``zswarm.cli`` (the command line).

The Python API (:mod:`zswarm.cli.api`, what ``zswarm run`` itself calls) is here too,
imported on first use so that an agent process importing ``zswarm`` pays nothing for it::

    import zswarm
    sc = zswarm.Scenario.load("scenarios/desert-gnss.toml").replace(agents=4, duration_s=20)
    res = zswarm.run(sc, out="runs/try1", quiet=True)
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

#: name -> module of what ``zswarm.<name>`` gives, imported on first use (PEP 562)
_LAZY = {
    "Scenario": "zswarm.scenario",
    "ScenarioError": "zswarm.scenario",
    "run": "zswarm.cli.api",
    "run_seeds": "zswarm.cli.api",
    "Result": "zswarm.cli.api",
    "SeedsResult": "zswarm.cli.api",
    "RunError": "zswarm.cli.api",
    "read_metrics": "zswarm.cli.api",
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
    from zswarm.cli.api import Result, RunError, SeedsResult, read_metrics, run, run_seeds
    from zswarm.scenario import Scenario, ScenarioError


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'zswarm' has no attribute {name!r}")
