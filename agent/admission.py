"""What an agent admits from the bus: each decoded input checked against the run and the
frames it has taken.

The decoder (``zswarm.wire.messages``) checks a message on its own. Without ``--auth``
anybody on the bus can publish on an agent's keys, and Zenoh does not tell a subscriber
who published a sample, so an agent checks that what it hears is consistent with the run
(ids within it, sim times within its clock) and with the last frame it took, and refuses
the rest, counted by kind (``<input>_<why>``: ``sensors_time``, ``radio_sender``…):

- ``time``: a sim time that is not its tick's (tick k covers [k·dt, (k+1)·dt)), or a radio
  fix or UVDAR measurement newer than the message carrying it;
- ``position``: a fix off the terrain (by more than 50 m) or beyond 1 km up;
- ``replay``: a frame the agent has already received (the same one, byte for byte, among
  its last :data:`SEEN_FRAMES`), or another for the tick of the last one taken;
- ``stale``: a frame older than the last one taken;
- ``tick``: a frame further ahead of the last one than the world could have come in the
  wall time since (:data:`AHEAD_TICKS` + :data:`MAX_TICKS_PER_S` per second), or a
  delivery further than that from the last frame;
- ``phase``: a phase the world does not move to from the last one's (take-off → hover ⇄
  flock → crashed → done);
- ``sender``: a neighbour id outside the run's 0 … n−1 (a table is never larger than n);
- ``done``: an end-of-run frame while the world is still there (see below).

A forged frame that passes (a consistent one, with the next tick) must not shut the real
ones out: a refused frame (other than a replay) is held, and the next frame that follows it
by one tick is taken whatever the last one was (two consecutive new frames re-base the
guard; one message cannot, nor can replayed ones).
So one message costs at most one control instant, and a world that jumped ahead (the
router was down for a minute) is followed after two frames.

An end-of-run frame (phase DONE) ends the agent only once the world's liveliness token is
gone (the world withdraws it before it sends them): the agent node waits for that.

Pure: no Zenoh; the wall clock is passed in.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from zswarm.wire.messages import Detections, Phase, RadioDelivery, RadioPacket, SensorFrame

#: A frame may be this many ticks ahead of the last one taken at once [ticks] ...
AHEAD_TICKS = 3
#: ... and this many more per second of wall time since [ticks/s] (a lockstep world of a
#: few UAVs runs some 50 ticks a second here; four times that is no real world).
MAX_TICKS_PER_S = 200.0
#: A fix may lie this far beyond the terrain's edge [m], within these heights [m] (the world's gate's bounds).
EDGE_MARGIN_M, MIN_Z_M, MAX_Z_M = 50.0, -10.0, 1000.0
#: Direct radio: another agent's fix may be this much newer than our own last frame [s]
#: (its instant falls later in the tick, or the next tick has started for it).
DIRECT_AHEAD_S = 1.0
#: How many of the latest frames received an agent remembers, to know a replay [frames].
SEEN_FRAMES = 64
#: Sim times are float64 from the same tick count: this covers rounding only [s].
EPS_S = 1e-6

#: The order the world moves an agent through: hover and flock alternate (a failsafe-flown
#: UAV is told it hovers, and flocks again when its agent gets it back); crashed is for good.
_RANK = {Phase.TAKEOFF: 0, Phase.HOVER: 1, Phase.FLOCK: 1, Phase.CRASHED: 2, Phase.DONE: 3}


def time_fits_tick(tick: int, t: float, dt: float) -> bool:
    """Whether sim time ``t`` [s] falls within tick ``tick`` of ``dt`` [s] (or is its end)."""
    return tick * dt - EPS_S <= t <= (tick + 1) * dt + EPS_S


class FrameGuard:
    """Agent-side admission for a run of ``n`` agents, ticks of ``dt`` [s], terrain of ``extent_m`` [m]."""

    def __init__(self, n: int, dt: float, extent_m: float):
        self.n, self.dt = n, dt
        self._half = extent_m / 2 + EDGE_MARGIN_M
        self.last: SensorFrame | None = None  # the last frame taken
        self._last_wall = 0.0  # when it was taken [s, monotonic]
        self._held: SensorFrame | None = None  # the last frame refused for its order: it may start a re-base
        self._seen: deque[SensorFrame] = deque(maxlen=SEEN_FRAMES)  # the latest frames received (replays)
        self._seen_set: set[SensorFrame] = set()

    def _in_bounds(self, p) -> bool:
        return abs(p[0]) <= self._half and abs(p[1]) <= self._half and MIN_Z_M <= p[2] <= MAX_Z_M

    def _allowed_ahead(self, wall: float) -> float:
        return AHEAD_TICKS + MAX_TICKS_PER_S * max(0.0, wall - self._last_wall)

    def frame(self, f: SensorFrame, wall: float) -> str | None:
        """Why sensor frame ``f``, received at wall time ``wall`` [s], is refused, or None.
        An end-of-run frame is checked but does not become the last frame (it is not
        taken until the world is gone)."""
        if not time_fits_tick(f.tick, f.t, self.dt):
            return "time"
        if not self._in_bounds(f.position):
            return "position"
        if f in self._seen_set:
            return "replay"
        if len(self._seen) == SEEN_FRAMES:
            self._seen_set.discard(self._seen[0])
        self._seen.append(f)
        self._seen_set.add(f)
        last = self.last
        if last is None:
            why = None
        elif f.tick < last.tick:
            why = "stale"
        elif f.phase == Phase.DONE:
            return None  # the node confirms it with the world's token
        elif f.tick == last.tick:
            why = "replay"
        elif f.tick - last.tick > self._allowed_ahead(wall):
            why = "tick"
        elif _RANK[f.phase] < _RANK[last.phase]:
            why = "phase"
        else:
            why = None
        if why is not None:
            held, self._held = self._held, f
            if held is None or f.tick != held.tick + 1 or _RANK[f.phase] < _RANK[held.phase] or f.phase == Phase.DONE:
                return why
        if f.phase != Phase.DONE:
            self.last, self._last_wall, self._held = f, wall, None
        return None

    def _near(self, tick: int, wall: float) -> bool:
        """Whether an input for ``tick`` fits the last frame taken (deliveries come just before their frame)."""
        last = self.last
        return last is None or -self._allowed_ahead(wall) <= tick - last.tick <= self._allowed_ahead(wall)

    def _batch(self, tick: int, t: float, ids: np.ndarray, times: np.ndarray, wall: float) -> str | None:
        """What a delivery and UVDAR tracks share: their tick's time, near the last frame,
        neighbour ids within the run, no fix or measurement newer than the message."""
        if not time_fits_tick(tick, t, self.dt):
            return "time"
        if not self._near(tick, wall):
            return "tick"
        if len(ids) and int(ids.max()) >= self.n:
            return "sender"
        if len(times) and float(times.max()) > t + EPS_S:
            return "time"
        return None

    def delivery(self, d: RadioDelivery, wall: float) -> str | None:
        """Why the world's radio delivery ``d`` is refused, or None."""
        rx = d.packets
        why = self._batch(d.tick, d.t, rx["sender"], rx["t"], wall)
        if why is None and len(rx):
            p = rx["position"]
            if not (np.abs(p[:, :2]).max() <= self._half and MIN_Z_M <= p[:, 2].min() and p[:, 2].max() <= MAX_Z_M):
                return "position"
        return why

    def detections(self, d: Detections, wall: float) -> str | None:
        """Why the world's UVDAR tracks ``d`` are refused, or None."""
        return self._batch(d.tick, d.t, d.tracks["id"], d.tracks["t"], wall)

    def direct(self, pkt: RadioPacket) -> str | None:
        """Why another agent's packet, heard directly (direct radio), is refused, or None."""
        if not 0 <= pkt.sender < self.n:
            return "sender"
        if not time_fits_tick(pkt.tick, pkt.t, self.dt):
            return "time"
        if self.last is not None and pkt.t > self.last.t + DIRECT_AHEAD_S:
            return "time"
        if not self._in_bounds(pkt.position):
            return "position"
        return None
