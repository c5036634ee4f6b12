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


#: Sender ids at or above this are not neighbours (the wire's bound on agent ids).
MAX_SENDER_ID = 1_000_000
#: A neighbour's fix may be this much newer than "now" and still count [s]: with direct
#: radio its instant may fall later in the tick than ours. Newer than that is not a fix.
MAX_AHEAD_S = 1.0


class NeighbourTable:
    """The latest state heard from each neighbour (sample and hold), with its fix time [s].

    Row i holds what was last heard from agent i (fix time −∞: never): taking a delivery
    and selecting the fresh rows are a few vectorised passes, whatever the swarm's size
    (a 300-UAV swarm hears hundreds of packets a second; a Python loop per packet and per
    instant was most of an agent's instant)."""

    def __init__(self, own_id: int, n: int | None = None):
        """``n``: the run's agent count; ids at or above it are not neighbours (the table
        never grows beyond n rows)."""
        self.own_id = own_id
        self.max_id = MAX_SENDER_ID if n is None else min(n, MAX_SENDER_ID)
        self._t = np.zeros(0)  # fix time of the packet held from each sender [s]
        self._pos = np.zeros((0, 3))  # [m]
        self._vel = np.zeros((0, 3))  # [m/s]
        self._h = np.zeros(0)  # height above ground [m]

    def _grow(self, n: int) -> None:
        m = n - len(self._t)
        self._t = np.concatenate([self._t, np.full(m, -np.inf)])
        self._pos = np.concatenate([self._pos, np.zeros((m, 3))])
        self._vel = np.concatenate([self._vel, np.zeros((m, 3))])
        self._h = np.concatenate([self._h, np.zeros(m)])

    def update(self, rx: np.ndarray) -> None:
        """Take a structured array of received packets (``zswarm.wire.messages.RX_DTYPE``).

        Per sender, as if taken one by one in order with a packet replacing the held one
        when it is at least as new: the last of its newest packets, if not older than the
        one held. A packet claiming to be from us is not a neighbour."""
        sender = rx["sender"]
        rx = rx[(sender != self.own_id) & (sender >= 0) & (sender < self.max_id)]
        if not len(rx):
            return
        # by sender, then time (lexsort is stable: then arrival): the last of each sender's run is its newest, last
        srt = rx[np.lexsort((rx["t"], rx["sender"]))]
        cand = srt[np.append(srt["sender"][1:] != srt["sender"][:-1], True)]
        rows = cand["sender"]
        if rows[-1] >= len(self._t):  # sorted: the last is the largest
            self._grow(int(rows[-1]) + 1)
        take = cand["t"] >= self._t[rows]
        rows, cand = rows[take], cand[take]
        self._t[rows] = cand["t"]
        self._pos[rows] = cand["position"]
        self._vel[rows] = cand["velocity"]
        self._h[rows] = cand["height"]

    def fresh(self, now: float, max_age: float = MAX_AGE_S) -> Heard:
        """The neighbours heard within ``max_age`` [s] of ``now`` [s], by id (a fix more than
        :data:`MAX_AHEAD_S` in the future is not fresh: it is no fix)."""
        age = now - self._t
        ids = np.nonzero((age <= max_age) & (age >= -MAX_AHEAD_S))[0]
        return Heard(ids, self._pos[ids], self._vel[ids], self._h[ids], age[ids])

    def positions(self, now: float, max_age: float = MAX_AGE_S) -> np.ndarray:
        """World positions (m, 3) [m] of neighbours heard within ``max_age`` of ``now``, by id."""
        return self.fresh(now, max_age)[1]
