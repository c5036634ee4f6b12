"""Zenoh session set-up: explicit endpoints, multicast scouting off, short lease.

Every zswarm process opens its session through these functions so that two runs on one
machine never discover each other and a frozen process is noticed within the lease.
"""

from __future__ import annotations

import json
import os
import re
import signal
import threading
from collections.abc import Sequence

import zenoh

#: Transport lease [ms]: a frozen (SIGSTOP) process drops its liveliness tokens after this.
LEASE_MS = 2000


def _base_config(mode: str, lease_ms: int = LEASE_MS) -> zenoh.Config:
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    conf.insert_json5("transport/link/tx/lease", str(lease_ms))
    # no shared memory: zswarm never allocates a Zenoh SHM buffer, and a transport that
    # negotiates SHM (Zenoh 1.10's default) starts a hand-off task that wakes the process's
    # net thread every 100 ms, for nothing: perf on an agent at N = 100 put 19 % of the
    # process's CPU on that thread; without it an agent instant cost ~25 % less CPU
    conf.insert_json5("transport/shared_memory/enabled", "false")
    return conf


Endpoints = str | Sequence[str]

#: Zenoh's runtime threads, read by Zenoh once per process, at its first session (RON)
ZENOH_RUNTIME_ENV = "ZENOH_RUNTIME"
#: An agent's: one worker thread for all five of Zenoh's runtimes (by default app, acc,
#: net and tx have one each and rx two: six threads that wake each other per message). An
#: agent's session carries a few small messages per control instant; its callbacks run in
#: a Python thread of their own (zenoh-python's default), never on this one.
ONE_THREAD_RUNTIME = (
    "(app: (worker_threads: 1), rx: (handover: app), tx: (handover: app), acc: (handover: app), net: (handover: app))"
)


def one_runtime_thread() -> bool:
    """Before this process's first Zenoh session: Zenoh's runtime on one thread
    (:data:`ONE_THREAD_RUNTIME`), unless ``ZENOH_RUNTIME`` is set already (the user's
    choice is kept). True if it set it."""
    if os.environ.get(ZENOH_RUNTIME_ENV):
        return False
    os.environ[ZENOH_RUNTIME_ENV] = ONE_THREAD_RUNTIME
    return True


#: Environment variables every zswarm process reads when its flag is not given.
ENV_CONNECT, ENV_LISTEN, ENV_RUN, ENV_AGENT_ID = "ZSWARM_CONNECT", "ZSWARM_LISTEN", "ZSWARM_RUN", "ZSWARM_AGENT_ID"
ENV_RADIO_CONNECT = "ZSWARM_RADIO_CONNECT"
ENV_USER, ENV_PASSWORD = "ZSWARM_USER", "ZSWARM_PASSWORD"
#: TLS: the CA a client trusts; the router's certificate and key
ENV_TLS_CA, ENV_TLS_CERT, ENV_TLS_KEY = "ZSWARM_TLS_CA", "ZSWARM_TLS_CERT", "ZSWARM_TLS_KEY"


#: A router's bound on handshakes in progress, and the time each may take [ms]. Anyone who
#: can reach the port can open TCP connections and say nothing: each holds a handshake slot,
#: and while every slot is held the router closes each new link at once, an authenticated
#: one too. So a slot is held 3 s at most: a session opens in 4 ms (median; 33 ms at most)
#: on these two cores with 100 agents flying, and a handshake that runs out is retried
#: (RETRY), not lost. The router accepts and drops links one by one (~220 a second here),
#: so a one-shot flood of K connections keeps a client out for about 3 s + K / 220 s: the
#: smaller the bound, the sooner it drains. 256 is above every burst zswarm makes itself
#: (the launcher starts a few agents per core at a time; after a router restart every
#: process re-links at once, and beyond 256 they retry within RETRY's half second) and,
#: with the sessions, below the usual 1024 open-file limit, so a flood meets this bound
#: (closed at once) before the process's limit (accept failing). Measured on loopback: 2,100
#: idle connections kept an authenticated client out 69 s with the 2000 / 60 s of before,
#: 6.1-6.3 s with these; 406 of them 3.2 s (tests/test_bus_guard.py). Neither stops a flood
#: that is kept up (256 new connections every 3 s): Zenoh has no per-source limit; a
#: firewall in front of the router must (docs/usage.md).
ACCEPT_PENDING = 256
ACCEPT_TIMEOUT_MS = 3000
#: A ``tls/`` listener's time for the TLS handshake, before the one above [ms] (Zenoh's 10 s)
TLS_HANDSHAKE_TIMEOUT_MS = 3000

#: How a client retries a router that is not (or no longer) there [ms]: first after 250 ms,
#: doubling to at most 500 ms (Zenoh's ``connect/retry``)
RETRY = {"period_init_ms": 250, "period_max_ms": 500, "period_increase_factor": 2}


def endpoint_list(value: Endpoints | None) -> list[str]:
    """Endpoints from a flag or an environment variable: one string may hold several,
    separated by commas or whitespace (``tcp/10.0.0.1:7447,tcp/10.0.0.2:7447``)."""
    if value is None:
        return []
    items = [value] if isinstance(value, str) else list(value)
    return [e for item in items for e in re.split(r"[,\s]+", item.strip()) if e]


def agent_id_from_hostname(hostname: str) -> int | None:
    """The ordinal a host name ends in, as a StatefulSet names its pods (``agent-7`` → 7;
    ``swarm-agent-12.zswarm.svc`` → 12); None when it ends in none."""
    m = re.search(r"-(\d{1,6})$", hostname.split(".")[0])
    return int(m.group(1)) if m else None


def router_config(listen: Endpoints, connect: Endpoints = (), auth_file: str | None = None) -> zenoh.Config:
    """A router listening on ``listen`` (e.g. ``tcp/127.0.0.1:7447``) only, and linked to
    the routers at ``connect`` (a mesh: one router per host), retrying until they are up.
    ``auth_file``: a JSON file with Zenoh's ``transport/auth`` and ``access_control``
    sections (``zswarm run --auth`` writes one)."""
    conf = _base_config("router")
    if os.environ.get(ENV_TLS_CERT) and os.environ.get(ENV_TLS_KEY):  # for tls/ listen endpoints
        conf.insert_json5("transport/link/tls/listen_certificate", json.dumps(os.environ[ENV_TLS_CERT]))
        conf.insert_json5("transport/link/tls/listen_private_key", json.dumps(os.environ[ENV_TLS_KEY]))
    if os.environ.get(ENV_TLS_CA):  # and for tls/ links to other routers
        conf.insert_json5("transport/link/tls/root_ca_certificate", json.dumps(os.environ[ENV_TLS_CA]))
    if auth_file:
        extra = json.loads(open(auth_file).read())
        conf.insert_json5("transport/auth", json.dumps(extra["transport"]["auth"]))
        conf.insert_json5("access_control", json.dumps(extra["access_control"]))
    conf.insert_json5("listen/endpoints", json.dumps([_bounded_tls(e) for e in endpoint_list(listen)]))
    if endpoint_list(connect):
        conf.insert_json5("connect/endpoints", json.dumps(endpoint_list(connect)))
        conf.insert_json5("connect/timeout_ms", "-1")
        conf.insert_json5("connect/exit_on_failure", "false")
    conf.insert_json5("transport/unicast/accept_pending", str(ACCEPT_PENDING))
    conf.insert_json5("transport/unicast/accept_timeout", str(ACCEPT_TIMEOUT_MS))
    return conf


def _bounded_tls(endpoint: str) -> str:
    """A ``tls/`` listen endpoint with TLS_HANDSHAKE_TIMEOUT_MS (unless it sets its own);
    other endpoints as they are."""
    if not endpoint.startswith("tls/") or "tls_handshake_timeout_ms" in endpoint:
        return endpoint
    return f"{endpoint}{';' if '#' in endpoint else '#'}tls_handshake_timeout_ms={TLS_HANDSHAKE_TIMEOUT_MS}"


def client_config(
    connect: Endpoints, listen: Endpoints = (), lease_ms: int = LEASE_MS, connect_timeout_ms: int = -1
) -> zenoh.Config:
    """A client of the router(s) at ``connect``; it waits for them (``connect_timeout_ms``,
    −1: without end) and re-links after a restart. With ``listen`` endpoints it is a peer
    that others may connect to as well."""
    conf = _base_config("peer" if endpoint_list(listen) else "client", lease_ms)
    conf.insert_json5("connect/endpoints", json.dumps(endpoint_list(connect)))
    if os.environ.get(ENV_TLS_CA):  # tls/ endpoints: the CA that signed the router's certificate
        conf.insert_json5("transport/link/tls/root_ca_certificate", json.dumps(os.environ[ENV_TLS_CA]))
    # credentials for a router that authenticates (zswarm run --auth sets them per process)
    user, password = os.environ.get(ENV_USER), os.environ.get(ENV_PASSWORD)
    if user and password:
        conf.insert_json5("transport/auth/usrpwd/user", json.dumps(user))
        conf.insert_json5("transport/auth/usrpwd/password", json.dumps(password))
    conf.insert_json5("connect/timeout_ms", str(connect_timeout_ms))
    # re-link within half a second of a router's return: Zenoh's default retry (1 s doubling
    # to 4 s) re-linked 3.6-3.8 s after a restart, so a 3 s outage outlasted the world's
    # 5 s silence deadline and every UAV landed; a refused TCP connect to a router that
    # is down costs microseconds, so trying twice a second costs nothing
    conf.insert_json5("connect/retry", json.dumps(RETRY))
    if endpoint_list(listen):
        conf.insert_json5("listen/endpoints", json.dumps(endpoint_list(listen)))
    return conf


def open_client(
    connect: Endpoints, listen: Endpoints = (), lease_ms: int = LEASE_MS, connect_timeout_ms: int = -1
) -> zenoh.Session:
    """Open a client session. Use it as a context manager so it is always closed.

    Opening waits for a router without end (``connect/timeout_ms`` −1), inside Zenoh,
    where no Python signal handler runs: a SIGTERM (the launcher stopping, or its death)
    would be noted and never acted on, and the process would wait for a router that is
    gone, for ever. So while it opens, SIGTERM and SIGINT do what they do by default
    (end the process: there is nothing to close yet); the process's own handlers are back
    once the session is open."""
    if threading.current_thread() is not threading.main_thread():
        return zenoh.open(client_config(connect, listen, lease_ms, connect_timeout_ms))
    held = {sig: signal.signal(sig, signal.SIG_DFL) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        return zenoh.open(client_config(connect, listen, lease_ms, connect_timeout_ms))
    finally:
        for sig, handler in held.items():
            signal.signal(sig, handler)
