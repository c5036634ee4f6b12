"""The Zenoh router process: a Python session in router mode on explicit endpoints,
optionally linked to other routers (a mesh, one router per host)."""

from __future__ import annotations

import signal
import sys
import threading

import zenoh

from zswarm.wire.session import Endpoints, endpoint_list, router_config


def main(listen: Endpoints, connect: Endpoints = (), auth_file: str | None = None) -> int:
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    with zenoh.open(router_config(listen, connect, auth_file)):
        links = f", linked to {', '.join(endpoint_list(connect))}" if endpoint_list(connect) else ""
        auth = ", with authentication and access control" if auth_file else ""
        print(f"zswarm router listening on {', '.join(endpoint_list(listen))}{links}{auth}", flush=True)
        while not stop.wait(0.5):
            pass
    print("zswarm router stopped", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2:]))
