"""The flight area: a convex or concave polygon in local metres; a UAV that reaches its
border ends the run, as in the paper's field experiments (Sec. 6: "the whole experiment
finishes if any individual reaches any of the area borders").
"""

from __future__ import annotations

import numpy as np

from zswarm.geometry import inside_polygon


class Arena:
    def __init__(self, polygon_m):
        self.poly = np.asarray(polygon_m, dtype=float).reshape(-1, 2)  # (k, 2) [m], world x (east), y (north)

    @property
    def enabled(self) -> bool:
        return len(self.poly) >= 3

    def inside(self, xy: np.ndarray) -> np.ndarray:
        """(n,) bool: is each point (n, 2) [m] strictly inside the polygon (even–odd rule)?"""
        return inside_polygon(xy, self.poly)

    def nearest_edge(self, xy) -> int:
        """Index k of the border edge (corner k → corner k+1) nearest to the point ``xy`` (2,) [m]."""
        p = np.asarray(xy, dtype=float).reshape(2)
        a, b = self.poly, np.roll(self.poly, -1, axis=0)
        ab = b - a
        s = np.clip(((p - a) * ab).sum(axis=1) / np.maximum((ab * ab).sum(axis=1), 1e-12), 0.0, 1.0)
        closest = a + s[:, None] * ab
        return int(np.argmin(((closest - p) ** 2).sum(axis=1)))


class Border:
    """The tick's border check: a flying UAV at or beyond the arena's border ends the run
    (while flocking), once; who reached it, when [s sim time] and which edge."""

    def __init__(self, arena: Arena):
        self.arena = arena
        self.exit_agents: list[int] = []
        self.exit_t: float | None = None  # when a UAV reached the border [s]
        self.exit_edge: int | None = None  # which edge (corner k → k+1) it reached

    def check(self, t: float, position: np.ndarray, flying: np.ndarray) -> list[int]:
        """The UAVs (``flying``: (n,) bool) at or beyond the border at ``t`` [s], positions (n, 3)
        [m]; the first time any are, they are kept as the run's exit (call it only while flocking
        and before the run ended)."""
        if not self.arena.enabled:
            return []
        out = ~self.arena.inside(position[:, :2]) & flying
        who = [int(i) for i in np.nonzero(out)[0]]
        if who:
            self.exit_agents = who
            self.exit_t = round(t, 6)
            self.exit_edge = self.arena.nearest_edge(position[who[0], :2])
        return who
