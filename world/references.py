"""The reference gate: what the flight stack does with an agent's reference.

A reference counts only while its agent flies the UAV (flocking, not crashed, no
failsafe, a valid fix). It must lie over the terrain and below 1 km, else it is garbage
and rejected (counted), and at least :data:`MIN_CLEARANCE_M` above the ground under it
(a reference into the dunes would fly the UAV into them: refused, counted apart). The flight stack flies in the GNSS frame: a fix off by e puts the
UAV off by −e. Above the safety area's ceiling the reference is capped (counted), as
MRS's safety area does.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from zswarm.wire.messages import Reference

#: References may lie this far beyond the terrain's edge [m] and within these heights [m].
EDGE_MARGIN_M, MIN_Z_M, MAX_Z_M = 50.0, -10.0, 1000.0
#: A reference's goal must be at least this high above the terrain under it [m]: half a
#: metre is about twice the airframe's height, below which a goal is a landing, not flight
#: (landings are the failsafe's, never an agent's).
MIN_CLEARANCE_M = 0.5


class ReferenceGate:
    """``ground``: the terrain height [m] under world points (m, 2) [m] (None: no floor check)."""

    def __init__(self, terrain_extent_m: float, ceiling_z: float, ground: Callable[[np.ndarray], np.ndarray] | None = None):
        self.half = terrain_extent_m / 2 + EDGE_MARGIN_M  # [m]
        self.ceiling_z = ceiling_z  # [m], world frame
        self.ground = ground
        self.rejected = 0  # decoded but out of bounds
        self.below_terrain = 0  # a goal under MIN_CLEARANCE_M above the ground
        self.clamped = 0  # above the safety area's ceiling

    def in_bounds(self, ref: Reference) -> bool:
        x, y, z = ref.position
        return abs(x) <= self.half and abs(y) <= self.half and MIN_Z_M <= z <= MAX_Z_M

    def target(self, ref: Reference, gnss_error: np.ndarray) -> np.ndarray | None:
        """The flight-stack goal [m] for ``ref`` given the sender's fix error [m]; None if rejected."""
        if not self.in_bounds(ref):
            self.rejected += 1
            return None
        target = np.asarray(ref.position, dtype=float) - gnss_error
        if self.ground is not None and target[2] < float(self.ground(target[None, :2])[0]) + MIN_CLEARANCE_M:
            self.below_terrain += 1
            return None
        if target[2] > self.ceiling_z:
            # the law's altitude integrator can run away (a neighbour right below pushes
            # hard); the flight stack caps the reference
            target[2] = self.ceiling_z
            self.clamped += 1
        return target
