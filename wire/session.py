"""Zenoh session set-up: explicit endpoints, multicast scouting off, short lease.

Every zswarm process opens its session through these functions so that two runs on one
machine never discover each other and a frozen process is noticed within the lease.
"""

from __future__ import annotations

import json

import zenoh

#: Transport lease [ms]: a frozen (SIGSTOP) process drops its liveliness tokens after this.
LEASE_MS = 2000


def _base_config(mode: str) -> zenoh.Config:
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    conf.insert_json5("transport/link/tx/lease", str(LEASE_MS))
    return conf


def router_config(listen: str) -> zenoh.Config:
    """A router listening on ``listen`` (e.g. ``tcp/127.0.0.1:7447``) only."""
    conf = _base_config("router")
    conf.insert_json5("listen/endpoints", json.dumps([listen]))
    # hundreds of clients on a few busy cores: Zenoh's defaults (100 handshakes pending,
    # each given 10 s) refuse or time out the late ones while the first are still importing
    conf.insert_json5("transport/unicast/accept_pending", "2000")
    conf.insert_json5("transport/unicast/accept_timeout", "60000")
    return conf


def client_config(connect: str) -> zenoh.Config:
    """A client of the router at ``connect``; it waits for the router and re-links after a restart."""
    conf = _base_config("client")
    conf.insert_json5("connect/endpoints", json.dumps([connect]))
    conf.insert_json5("connect/timeout_ms", "-1")
    return conf


def open_client(connect: str) -> zenoh.Session:
    """Open a client session. Use it as a context manager so it is always closed."""
    return zenoh.open(client_config(connect))
