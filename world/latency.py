"""Sensor-to-reference latency and late ticks.

At each agent's control instant the world publishes its sensor frame; the agent's
reference for that instant comes back some wall time later. The node notes both ends
here: the latency percentiles are on the world's wall clock, in both paces.

A **late tick** is a control instant whose UAV flew on without its reference:

- real time: the reference arrived more than ``deadline_s`` (wall clock) after its frame,
  or never (the UAV flies on its previous reference meanwhile);
- lockstep: the world waits for every reference, so wall time never makes one late (a
  loaded machine only makes the run slower); lateness is counted in simulated time: an
  instant is late when the world stopped waiting for it without its reference (its
  tick timeout passed, or its agent was gone), :meth:`ReplyClock.unanswered`.
"""

from __future__ import annotations

from array import array

import numpy as np


class ReplyClock:
    """Frame-sent and reference-received times per (agent, tick) [s, monotonic]."""

    def __init__(self, deadline_s: float, lockstep: bool = False):
        self.deadline_s = deadline_s
        self.lockstep = lockstep  # late in sim time (unanswered), never by the wall clock
        self._sent: dict[tuple[int, int], float] = {}
        self._latency = array("d")  # [s], one per answered instant
        self.instants = 0  # control instants whose frame went out
        self.late = 0

    def sent(self, agent: int, tick: int, t: float) -> None:
        self._sent[(agent, tick)] = t
        self.instants += 1

    def received(self, agent: int, tick: int, t: float) -> None:
        """A reference for (agent, tick) arrived at ``t``; a second one, or an unknown one, is ignored."""
        t_sent = self._sent.pop((agent, tick), None)
        if t_sent is None:
            return
        lat = t - t_sent
        self._latency.append(lat)
        if lat > self.deadline_s and not self.lockstep:
            self.late += 1

    def unanswered(self, agent: int, tick: int) -> None:
        """lockstep: the world stopped waiting for (agent, tick) without its reference (the
        tick timeout, or the agent gone): a late tick (an answer after it is not counted)."""
        if self._sent.pop((agent, tick), None) is not None:
            self.late += 1

    def expire(self, now: float) -> None:
        """Instants still unanswered well past their deadline are late (their answer, if it
        ever comes, is not counted twice)."""
        if len(self._sent) < 64:
            return
        cutoff = now - 2 * self.deadline_s - 1.0
        old = [k for k, t in self._sent.items() if t < cutoff]
        for k in old:
            del self._sent[k]
        self.late += len(old)

    def stats(self, now: float) -> dict:
        """``late_ticks``, ``control_instants``, ``reference_latency_p50_ms``,
        ``reference_latency_p99_ms``, at wall time ``now`` (the end of the run)."""
        lat = np.frombuffer(self._latency, dtype=float) if len(self._latency) else None
        late = self.late
        if not self.lockstep:  # never answered (lockstep: counted as the world gave up on each)
            late += sum(1 for t in self._sent.values() if now - t > self.deadline_s)
        return {
            "late_ticks": late,
            "control_instants": self.instants,
            "reference_latency_p50_ms": None if lat is None else round(float(np.percentile(lat, 50)) * 1e3, 3),
            "reference_latency_p99_ms": None if lat is None else round(float(np.percentile(lat, 99)) * 1e3, 3),
        }
