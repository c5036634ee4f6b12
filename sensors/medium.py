"""The radio medium, stepped inside the world's tick loop (as an ns-3 co-simulation would).

Agents transmit; the world hands each transmission to :meth:`Medium.transmit` with the
true positions, and at each tick :meth:`Medium.deliver` returns, per receiver, what
arrived by then. Payloads are opaque to the medium. Working in sim time keeps lockstep
runs deterministic whatever the delay.

This is the ideal link (no loss; a fixed delay, 0 by default): the impaired Wi-Fi model
extends it.
"""

from __future__ import annotations

import heapq
import itertools
from collections import defaultdict
from typing import Any

import numpy as np


class Medium:
    """Broadcast medium for ``n`` radios. delay: fixed latency [s] >= 0."""

    def __init__(self, n: int, delay: float = 0.0):
        if delay < 0:
            raise ValueError("delay must be >= 0")
        self.n = n
        self.delay = float(delay)
        self._queue: list[tuple[float, int, int, Any]] = []
        self._seq = itertools.count()  # keeps delivery order stable for equal times
        self.sent = 0  # receptions attempted (one per sender-receiver pair)
        self.delivered = 0

    def transmit(self, sender: int, payload: Any, t: float, positions: np.ndarray) -> None:
        """Broadcast ``payload`` from ``sender`` at sim time ``t`` [s]; positions (n, 3) [m]."""
        for receiver in range(self.n):
            if receiver == sender:
                continue
            self.sent += 1
            heapq.heappush(self._queue, (t + self.delay, next(self._seq), receiver, payload))

    def deliver(self, t: float) -> dict[int, list]:
        """Everything due by sim time ``t`` [s], per receiver, in arrival order."""
        out: dict[int, list] = defaultdict(list)
        while self._queue and self._queue[0][0] <= t + 1e-9:
            _, _, receiver, payload = heapq.heappop(self._queue)
            out[receiver].append(payload)
            self.delivered += 1
        return out
