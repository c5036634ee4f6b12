"""A liveness file that costs nothing to probe: the process touches it while it is healthy.

A container health check or a Kubernetes probe that starts a Python interpreter and a Zenoh
session every 10 s costs each agent more CPU than its law (and, under load, can itself
fail and kill the agent). Instead the process (router, world, agent) touches a file every
``PERIOD_S`` seconds while it is healthy — its Zenoh session linked to a router and its
liveliness token declared — and the probe is a shell test of the file's age
(:func:`probe_command`: ``sh``, ``date`` and ``stat``, no interpreter). The file is named by
``ZSWARM_HEARTBEAT`` (the images set it); unset, nothing is written.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable
from pathlib import Path

#: environment variable naming the heartbeat file
ENV = "ZSWARM_HEARTBEAT"
#: how often a healthy process touches it [s]
PERIOD_S = 2.0
#: how old the file may be for the probe to pass [s]: several periods, so one slow beat is no failure
MAX_AGE_S = 15


def probe_command(path: str, max_age_s: int = MAX_AGE_S) -> str:
    """The shell test a probe runs: exit 0 when ``path`` was touched within ``max_age_s``."""
    return f'test "$(( $(date +%s) - $(stat -c %Y {path} 2>/dev/null || echo 0) ))" -lt {max_age_s}'


class Heartbeat:
    """Touches ``path`` every ``PERIOD_S`` while ``healthy()`` is true (a daemon thread).

    Use as a context manager around the healthy part of the process; the file is removed
    on exit, so a probe fails at once once the process is done."""

    def __init__(self, path: str | Path | None, healthy: Callable[[], bool] = lambda: True):
        self.path = Path(path) if path else None
        self.healthy = healthy
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    @classmethod
    def from_env(cls, healthy: Callable[[], bool] = lambda: True) -> Heartbeat:
        return cls(os.environ.get(ENV) or None, healthy)

    def beat(self) -> None:
        """Touch the file now if healthy (never raises: a full disk must not stop a flight)."""
        if self.path is None:
            return
        try:
            if self.healthy():
                self.path.touch()
        except Exception:
            pass

    def _run(self) -> None:
        while not self._stop.wait(PERIOD_S):
            self.beat()

    def __enter__(self) -> Heartbeat:
        if self.path is not None:
            self.beat()
            self._thread = threading.Thread(target=self._run, name="heartbeat", daemon=True)
            self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=PERIOD_S + 1)
        if self.path is not None:
            self.path.unlink(missing_ok=True)
