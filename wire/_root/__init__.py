"""zswarm: a distributed multi-process UAV swarm emulator over Eclipse Zenoh.

Sub-packages: ``zswarm.wire`` (wire protocol), ``zswarm.agent`` (one UAV's brain),
``zswarm.world`` (PyBullet world and flight stack), ``zswarm.sensors`` (pure sensor and
link models), ``zswarm.cli`` (the command line).
"""

__version__ = "0.1.0"
