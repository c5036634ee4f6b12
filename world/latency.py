"""Sensor-to-reference latency and late ticks, on the world's wall clock.

At each agent's control instant the world publishes its sensor frame; the agent's
reference for that instant comes back some wall time later. The node notes both ends
here. A control instant whose reference arrives more than ``deadline_s`` after its frame,
or never, is a **late tick** (in real time the UAV then flies on its previous reference;
in lockstep the world waited for it, up to the tick timeout).
"""

from __future__ import annotations

from array import array

import numpy as np


class ReplyClock:
    """Frame-sent and reference-received times per (agent, tick) [s, monotonic]."""

    def __init__(self, deadline_s: float):
        self.deadline_s = deadline_s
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
        if lat > self.deadline_s:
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
        late = self.late + sum(1 for t in self._sent.values() if now - t > self.deadline_s)  # never answered
        return {
            "late_ticks": late,
            "control_instants": self.instants,
            "reference_latency_p50_ms": None if lat is None else round(float(np.percentile(lat, 50)) * 1e3, 3),
            "reference_latency_p99_ms": None if lat is None else round(float(np.percentile(lat, 99)) * 1e3, 3),
        }
