"""The Wi-Fi medium, stepped inside the world's tick loop (as an ns-3 co-simulation would).

Agents transmit; the world hands each transmission to :meth:`Medium.transmit` with the
true positions, and at each tick :meth:`Medium.deliver` returns, per receiver, what has
arrived by then. Payloads are opaque to the medium. Working in sim time keeps lockstep
runs deterministic whatever the delay and loss.

Per sender–receiver pair and message (robotsim's link model, docs/design.md §5):

* delay = fixed + jitter, jitter ~ N(0, σ) clipped so the delay is never negative;
* loss: independent Bernoulli(p), plus distance-based loss (d / d_ref)² when d_ref > 0
  (robotsim: 80 m), plus a hard range cut-off (robotsim: 100 m); all combine as
  independent causes;
* optional bursty loss: a Gilbert–Elliott chain per link (good ↔ bad), stepped once per
  message, with its own loss probability in each state (as netem's ``gemodel``);
* optional partitions: groups of agents; nothing crosses between groups.

Every random draw comes from one seeded generator, in a fixed order. Receptions are
delivered in order of arrival time, then of transmission (and receiver id within one),
kept per transmission as arrays: a 300-radio swarm makes ~90,000 receptions a second.
"""

from __future__ import annotations

from collections import defaultdict
from typing import Any

import numpy as np

from zswarm import seeds
from zswarm.config import Burst, WifiParams

__all__ = ["Burst", "WifiParams", "Medium"]


class Medium:
    """Broadcast medium for ``n`` radios."""

    def __init__(self, n: int, params: WifiParams | None = None, seed: int = 0):
        self.n = n
        self.p = params or WifiParams()
        self.rng = np.random.default_rng([seed, seeds.MEDIUM])
        # in flight, one entry per transmission: (arrival times [s], receivers, delays [s], sequence numbers, payload)
        self._flight: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, Any]] = []
        self._in_flight = 0
        self._seq = 0  # receptions queued so far: keeps delivery order stable for equal times
        self._bad = np.zeros((n, n), dtype=bool)  # Gilbert–Elliott state per link
        self.set_partitions(self.p.partitions)
        self._degrade: tuple[float, float, int, float] | None = None  # loss, delay [s], agent, until [s]
        self.sent = 0  # receptions attempted (one per sender–receiver pair)
        self.delivered = 0
        self.delays: list[float] = []  # [s], of delivered messages

    def set_partitions(self, groups) -> None:
        """Split the radios into groups that cannot hear each other; () heals."""
        g = np.zeros(self.n, dtype=int)
        for k, members in enumerate(groups, start=1):
            for i in members:
                if 0 <= i < self.n:
                    g[i] = k
        self._group = g

    def degrade(self, loss: float, delay_ms: float, agent: int, until: float) -> None:
        """Extra loss and delay on the links of ``agent`` (every link if −1) until sim time ``until``."""
        self._degrade = (float(loss), float(delay_ms) / 1000.0, int(agent), float(until))

    def transmit(self, sender: int, payload: Any, t: float, positions: np.ndarray) -> None:
        """Broadcast ``payload`` from ``sender`` at sim time ``t`` [s]; positions (n, 3) [m] true."""
        p = self.p
        receivers = np.array([r for r in range(self.n) if r != sender], dtype=int)
        if receivers.size == 0:
            return
        self.sent += receivers.size
        m = receivers.size
        d = np.linalg.norm(positions[receivers] - positions[sender], axis=1)
        u = self.rng.random((m, 3))  # fixed draw order: Bernoulli, distance, burst
        lost = u[:, 0] < p.loss
        if p.distance_loss_ref_m > 0:
            lost |= u[:, 1] < np.minimum(1.0, (d / p.distance_loss_ref_m) ** 2)
        lost |= d > p.range_m
        lost |= self._group[receivers] != self._group[sender]
        if p.burst.enabled:
            bad = self._bad[sender, receivers]
            flip = self.rng.random(m)
            bad = np.where(bad, flip >= p.burst.p_exit, flip < p.burst.p_enter)
            self._bad[sender, receivers] = bad
            lost |= u[:, 2] < np.where(bad, p.burst.loss_bad, p.burst.loss_good)
        delay = np.full(m, p.delay_ms / 1000.0)
        if p.jitter_ms > 0:
            delay = np.maximum(0.0, delay + self.rng.normal(0.0, p.jitter_ms / 1000.0, m))
        if self._degrade is not None and t < self._degrade[3]:
            loss, extra, agent, _ = self._degrade
            hit = np.ones(m, dtype=bool) if agent < 0 or agent == sender else receivers == agent
            lost |= hit & (self.rng.random(m) < loss)
            delay = delay + np.where(hit, extra, 0.0)
        kept = ~lost
        if kept.any():
            dl = delay[kept]
            seq = np.arange(self._seq, self._seq + dl.size)
            self._flight.append((t + dl, receivers[kept], dl, seq, payload))
            self._seq += dl.size
            self._in_flight += dl.size

    def deliver(self, t: float) -> dict[int, list]:
        """Everything due by sim time ``t`` [s], per receiver, in arrival order."""
        out: dict[int, list] = defaultdict(list)
        due, payloads, still = [], [], []
        for arrival, receivers, dl, seq, payload in self._flight:
            now = arrival <= t + 1e-9
            if not now.any():
                still.append((arrival, receivers, dl, seq, payload))
                continue
            due.append((arrival[now], seq[now], receivers[now], dl[now], np.full(int(now.sum()), len(payloads))))
            payloads.append(payload)
            if not now.all():
                later = ~now
                still.append((arrival[later], receivers[later], dl[later], seq[later], payload))
        self._flight = still
        if not due:
            return out
        times, seqs, recv, delays, which = (np.concatenate(parts) for parts in zip(*due))
        order = np.lexsort((seqs, times))  # by arrival time, then as queued
        for r, k in zip(recv[order].tolist(), which[order].tolist()):
            out[r].append(payloads[k])
        self.delivered += order.size
        self._in_flight -= order.size
        self.delays.extend(delays[order].tolist())
        return out

    def stats(self) -> dict:
        """radio_sent, radio_delivered, radio_in_flight, radio_loss_measured, radio_delay_p50_ms, radio_delay_p99_ms."""
        lost = self.sent - self.delivered - self._in_flight
        d = np.array(self.delays) * 1000.0
        return {
            "radio_sent": self.sent,
            "radio_delivered": self.delivered,
            "radio_in_flight": self._in_flight,  # sent, not yet due when the run ended
            "radio_loss_measured": round(lost / self.sent, 6) if self.sent else None,
            "radio_delay_p50_ms": round(float(np.percentile(d, 50)), 3) if d.size else None,
            "radio_delay_p99_ms": round(float(np.percentile(d, 99)), 3) if d.size else None,
        }
