"""zswarm: a distributed multi-process UAV swarm emulator over Eclipse Zenoh.

This folder (``common/``) is the package root, ``zswarm``, and holds what every process
role shares and nothing else: the typed scenario tree (:mod:`zswarm.scenario`), the
records processes leave behind (:mod:`zswarm.records`) and small geometry helpers
(:mod:`zswarm.geometry`). Sub-packages: ``zswarm.wire`` (wire protocol),
``zswarm.agent`` (one UAV's brain), ``zswarm.world`` (PyBullet world and flight stack),
``zswarm.sensors`` (pure sensor and link models), ``zswarm.cli`` (the command line).
"""

__version__ = "0.1.0"
