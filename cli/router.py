"""The Zenoh router process: a Python session in router mode on one explicit endpoint."""

from __future__ import annotations

import signal
import sys
import threading

import zenoh

from zswarm.wire.session import router_config


def main(listen: str) -> int:
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    with zenoh.open(router_config(listen)):
        print(f"zswarm router listening on {listen}", flush=True)
        while not stop.wait(0.5):
            pass
    print("zswarm router stopped", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
