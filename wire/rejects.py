"""Counting what a node rejects: one log line per kind of rejection, rate-limited.

Shared by the world and the agents so both report hostile input the same way.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter


class Rejects:
    """Thread-safe counter of rejected messages by kind (safe to call from zenoh callbacks)."""

    def __init__(self, log: logging.Logger, every_s: float = 5.0):
        self.log = log
        self.every_s = every_s
        self.counts: Counter = Counter()
        self._lock = threading.Lock()
        self._last: dict[str, float] = {}

    def add(self, kind: str, why: str) -> None:
        with self._lock:
            self.counts[kind] += 1
            now = time.monotonic()
            if now - self._last.get(kind, -1e9) >= self.every_s:
                self._last[kind] = now
                self.log.warning("rejected %s message: %s (%d so far)", kind, why, self.counts[kind])

    @property
    def total(self) -> int:
        with self._lock:
            return sum(self.counts.values())
