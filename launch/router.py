"""The Zenoh router process: a Python session in router mode on explicit endpoints,
optionally linked to other routers (a mesh, one router per host).

With ``exit_after_run`` it leaves once that run is over — the world's token was seen and
then no world and no agent token is left for ``RUN_OVER_S`` — so that a compose swarm or
a Kubernetes Job finishes instead of keeping a router up forever.
"""

from __future__ import annotations

import signal
import sys
import threading
import time

import zenoh

from zswarm.heartbeat import Heartbeat
from zswarm.wire import keys
from zswarm.wire.session import Endpoints, endpoint_list, router_config

#: how long a run must have no world and no agent token before an exit_after_run router leaves [s]
RUN_OVER_S = 5.0


class _RunTokens:
    """The liveliness tokens of one run, as this router sees them."""

    def __init__(self) -> None:
        self.alive: set[str] = set()
        self.world_seen = False
        self.empty_since: float | None = None
        self._lock = threading.Lock()

    def on_sample(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        with self._lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self.alive.add(key)
                token = keys.alive_of(key)
                self.world_seen = self.world_seen or (token is not None and token[0] == "world")
            else:
                self.alive.discard(key)
            self.empty_since = time.monotonic() if not self.alive else None

    def over(self) -> bool:
        with self._lock:
            return self.world_seen and self.empty_since is not None and time.monotonic() - self.empty_since >= RUN_OVER_S


def main(listen: Endpoints, connect: Endpoints = (), auth_file: str | None = None, exit_after_run: str | None = None) -> int:
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    with zenoh.open(router_config(listen, connect, auth_file)) as session, Heartbeat.from_env():
        links = f", linked to {', '.join(endpoint_list(connect))}" if endpoint_list(connect) else ""
        auth = ", with authentication and access control" if auth_file else ""
        print(f"zswarm router listening on {', '.join(endpoint_list(listen))}{links}{auth}", flush=True)
        tokens = sub = None
        if exit_after_run:
            tokens = _RunTokens()
            sub = session.liveliness().declare_subscriber(keys.alive_any(exit_after_run), tokens.on_sample, history=True)
            print(f"zswarm router: leaving once run {exit_after_run} is over", flush=True)
        while not stop.wait(0.5):
            if tokens is not None and tokens.over():
                print(f"zswarm router: run {exit_after_run} is over (no world, no agent for {RUN_OVER_S:.0f} s)", flush=True)
                break
        if sub is not None:
            sub.undeclare()
    print("zswarm router stopped", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2:]))
