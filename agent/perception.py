"""From what the radio delivered to neighbour positions in the focal body frame.

Pure numpy. The body frame here is the heading-rotated frame of docs/design.md §4: x forward
along the heading η, y to the left, z up; world differences are rotated by −η.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from zswarm.geometry import world_to_heading

#: Neighbour data older than this [s] is dropped (docs/design.md §4).
MAX_AGE_S = 2.0


def to_body_frame(own_position, own_heading: float, positions) -> np.ndarray:
    """Rotate world-frame positions (m, 3) [m] into the focal UAV's heading frame [m]."""
    rel = np.asarray(positions, dtype=float).reshape(-1, 3) - np.asarray(own_position, dtype=float)
    return world_to_heading(rel, own_heading)


class Heard(NamedTuple):
    """The neighbours heard recently, by id: ids (m,), world positions (m, 3) [m],
    velocities (m, 3) [m/s], heights above ground (m,) [m], ages (m,) [s]."""

    ids: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    heights: np.ndarray
    ages: np.ndarray


class NeighbourTable:
    """The latest state heard from each neighbour (sample and hold), with its fix time [s]."""

    def __init__(self, own_id: int):
        self.own_id = own_id
        self._latest: dict[int, tuple[float, np.ndarray, float, np.ndarray]] = {}  # id -> (t, position, height, velocity)

    def update(self, rx: np.ndarray) -> None:
        """Take a structured array of received packets (``zswarm.wire.messages.RX_DTYPE``)."""
        for rec in rx:
            sender = int(rec["sender"])
            if sender == self.own_id:
                continue  # a packet claiming to be from us is not a neighbour
            t = float(rec["t"])
            old = self._latest.get(sender)
            if old is None or t >= old[0]:
                self._latest[sender] = (
                    t,
                    np.array(rec["position"], dtype=float),
                    float(rec["height"]),
                    np.array(rec["velocity"], dtype=float),
                )

    def fresh(self, now: float, max_age: float = MAX_AGE_S) -> Heard:
        """The neighbours heard within ``max_age`` [s] of ``now`` [s], by id."""
        rows = [(sid, p, h, v, now - t) for sid, (t, p, h, v) in sorted(self._latest.items()) if now - t <= max_age]
        return Heard(
            np.array([r[0] for r in rows], dtype=int),
            np.array([r[1] for r in rows], dtype=float).reshape(-1, 3),
            np.array([r[3] for r in rows], dtype=float).reshape(-1, 3),
            np.array([r[2] for r in rows], dtype=float),
            np.array([r[4] for r in rows], dtype=float),
        )

    def positions(self, now: float, max_age: float = MAX_AGE_S) -> np.ndarray:
        """World positions (m, 3) [m] of neighbours heard within ``max_age`` of ``now``, by id."""
        return self.fresh(now, max_age)[1]
