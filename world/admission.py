"""What the world admits from the agents: each decoded answer checked against the run.

The decoder (``zswarm.wire.messages``) checks a message on its own: layout, finite values,
magnitudes. This checks it against what the world sent: an agent answers a sensor frame,
so its reference (and, in its radio slot, its radio packet) must name a frame the world
sent it — its id within the run, that frame's tick and sim time exactly (the agent stamps
its answers with the frame's own) — and be its first answer to that frame. Anything else
is refused and counted by kind (``rejected_by_kind``: ``reference_<why>``, ``radio_<why>``):

- ``sender``: an id outside the run's 0 … n−1;
- ``tick``: a tick whose frame was never sent to this agent (a future one, say);
- ``late``: a frame older than :data:`ANSWER_WINDOW_TICKS`, or (lockstep) one the world
  stopped waiting for at its tick timeout;
- ``time``: the frame's tick, but not its sim time;
- ``replay``: a second answer to the same frame (the first one counts);
- ``position``: a radio packet placing its sender off the terrain or beyond 1 km up.

Pure: numpy state, no Zenoh, no clock.
"""

from __future__ import annotations

import numpy as np

from zswarm.wire.messages import RadioPacket, Reference

# a radio packet may place its sender as far beyond the terrain's edge, and within the
# heights, that a reference may go (the reference gate's bounds)
from zswarm.world.references import EDGE_MARGIN_M, MAX_Z_M, MIN_Z_M

#: How many of each agent's latest frames an answer may still answer [ticks] (1 s at 5 Hz):
#: in real time an answer that comes later than this is refused as ``late``.
ANSWER_WINDOW_TICKS = 5


class AnswerGuard:
    """The frames sent to each of ``n`` agents (the last :data:`ANSWER_WINDOW_TICKS`), and
    what each has answered; :meth:`admit` says why an answer is refused, or None."""

    def __init__(self, n: int, terrain_extent_m: float):
        self.n = n
        w = ANSWER_WINDOW_TICKS
        self._tick = np.full((n, w), -1, dtype=np.int64)  # ring of sent frames' ticks, by tick % w
        self._t = np.full((n, w), np.nan)  # ... and their sim times [s]
        self._newest = np.full(n, -1, dtype=np.int64)  # the newest tick sent to each agent
        self._answered = {"ref": np.full(n, -1, dtype=np.int64), "tx": np.full(n, -1, dtype=np.int64)}
        self._half = terrain_extent_m / 2 + EDGE_MARGIN_M

    def frame_sent(self, agent: int, tick: int, t: float) -> None:
        """The world sent agent ``agent`` its frame of ``tick`` at sim time ``t`` [s]."""
        slot = tick % ANSWER_WINDOW_TICKS
        self._tick[agent, slot], self._t[agent, slot] = tick, t
        self._newest[agent] = max(self._newest[agent], tick)

    def admit(self, kind: str, msg: Reference | RadioPacket, waiting_tick: int | None = None) -> str | None:
        """Why the answer ``msg`` (``kind`` "ref" or "tx") is refused, or None (it is then
        recorded as answered). ``waiting_tick``: lockstep, the tick the world waits for now
        (an answer to an earlier frame comes after the world gave up on it)."""
        i, k = msg.sender, msg.tick
        if not 0 <= i < self.n:
            return "sender"
        if k > self._newest[i]:
            return "tick"
        if k <= self._newest[i] - ANSWER_WINDOW_TICKS or (waiting_tick is not None and k < waiting_tick):
            return "late"
        slot = k % ANSWER_WINDOW_TICKS
        if self._tick[i, slot] != k:
            return "tick"
        if self._t[i, slot] != msg.t:
            return "time"
        answered = self._answered[kind]
        if k <= answered[i]:
            return "replay"
        if isinstance(msg, RadioPacket):
            x, y, z = msg.position
            if not (abs(x) <= self._half and abs(y) <= self._half and MIN_Z_M <= z <= MAX_Z_M):
                return "position"
        answered[i] = k
        return None
