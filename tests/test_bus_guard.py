"""The bus keeps its guard through every fault (issue 29, item 1): a restarted router
authenticates as the first one did, a flood of idle connections cannot keep an
authenticated process out for long, and what ``--tls`` alone leaves open is what the docs say."""

import json
import os
import selectors
import socket
import ssl
import subprocess
import sys
import threading
import time

import pytest
import zenoh

from zswarm.launch import auth
from zswarm.launch.processes import free_port
from zswarm.wire.session import ACCEPT_PENDING, ACCEPT_TIMEOUT_MS, client_config

from conftest import read_summary, require, wait_flocking, wait_for

pytestmark = pytest.mark.integration

_CLIENT_ENV = ("ZSWARM_USER", "ZSWARM_PASSWORD", "ZSWARM_TLS_CA", "ZSWARM_TLS_CERT", "ZSWARM_TLS_KEY")


def _open(endpoint: str, timeout_ms: int = 1500, **env: str) -> zenoh.Session:
    """A session as a process with exactly ``env`` among zswarm's credential and TLS variables would open it."""
    saved = dict(os.environ)
    try:
        for k in _CLIENT_ENV:
            os.environ.pop(k, None)
        os.environ.update(env)
        conf = client_config(endpoint, connect_timeout_ms=timeout_ms)
    finally:
        os.environ.clear()
        os.environ.update(saved)
    return zenoh.open(conf)


def _refused(endpoint: str, **env: str) -> bool:
    try:
        _open(endpoint, **env).close()
    except zenoh.ZError:
        return True
    return False


def _router(tmp_path, endpoint: str, *args: str, env: dict | None = None) -> subprocess.Popen:
    """A real ``zswarm router`` on ``endpoint``, up (its port open)."""
    port = int(endpoint.rsplit(":", 1)[1].split("#")[0])
    proc = subprocess.Popen(
        [sys.executable, "-m", "zswarm.cli.main", "router", "--listen", endpoint, *args],
        stdout=open(tmp_path / f"router-{port}.log", "w"),
        stderr=subprocess.STDOUT,
        env={**os.environ, **(env or {})},
    )

    def up():
        with socket.socket() as s:
            return proc.poll() is None and s.connect_ex(("127.0.0.1", port)) == 0

    assert wait_for(up, 20), (tmp_path / f"router-{port}.log").read_text()
    return proc


def test_restarted_router_authenticates_and_the_swarm_flies_on(tmp_path):
    """zswarm run --auth --tls, router killed and restarted: the new router refuses a client
    with no credentials, a wrong password or no CA, as the first did; every process re-links
    over it and no UAV lands. On main the restarted router had no --auth-config: a stranger
    got a session, the processes presenting credentials were refused and every UAV landed."""
    require("a throw-away CA and router certificate (--tls)", tools=("openssl",))
    run_dir = tmp_path / "run"
    n = 2
    proc = subprocess.Popen(
        [sys.executable, "-m", "zswarm.cli.main", "run", "-n", str(n), "--pace", "realtime", "--duration", "14"]
        + ["--hover", "1", "--no-record", "--auth", "--tls", "--fault", "t=8 router-restart down=2", "--out", str(run_dir), "-q"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        wait_flocking(run_dir, proc)
        endpoint = json.loads((run_dir / "scenario.json").read_text())["endpoint"]
        users = dict(line.split(":", 1) for line in (run_dir / "auth" / "users.txt").read_text().split())
        ca = str(run_dir / "auth" / "tls" / "ca.pem")
        router_log = run_dir / "logs" / "router.log"
        assert wait_for(lambda: router_log.read_text().count("listening on") == 2, 30), router_log.read_text()
        # the second router: a process with credentials gets in (so the refusals below are the guard, not a router that is down)
        with _open(endpoint, 5000, ZSWARM_USER="watch", ZSWARM_PASSWORD=users["watch"], ZSWARM_TLS_CA=ca):
            pass
        assert _refused(endpoint, ZSWARM_TLS_CA=ca)  # no credentials
        assert _refused(endpoint, ZSWARM_USER="agent-1", ZSWARM_PASSWORD="not-the-password", ZSWARM_TLS_CA=ca)
        assert _refused(endpoint, ZSWARM_USER="agent-1", ZSWARM_PASSWORD=users["agent-1"])  # no CA: the router is not trusted
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    assert "--tls without --auth" not in err  # the warning is for --tls alone
    # both routers started with authentication and access control, on the TLS endpoint
    starts = [line for line in router_log.read_text().splitlines() if "listening on" in line]
    assert len(starts) == 2 and all("with authentication and access control" in s and "tls/" in s for s in starts), starts
    s = read_summary(run_dir)
    assert s["complete"] and len(s["processes"]["router"]) == 2
    restarted = next(e["t"] for e in s["events"] if e["kind"] == "fault" and "router restarted" in e["detail"])
    # every agent re-linked over the new router and flew its UAV again, well before the world's
    # 5 s silence deadline (0.4-1.2 s measured, most of it the new router's own start); none landed
    for i in range(n):
        resumed = [e["t"] for e in s["events"] if e["kind"] == "agent_resumed" and e["detail"].startswith(f"agent {i}:")]
        assert resumed and restarted <= resumed[-1] <= restarted + 2.5, (i, restarted, resumed)
    assert not [e for e in s["events"] if e["kind"] == "failsafe_land"]
    assert s["flying_final"] == n and s["crashed_agents"] == []
    assert s["agent_exit_codes"] == {f"agent-{i}": 0 for i in range(n)}
    # the key files: the router's key for its owner only, the CA's key gone once it had signed
    tls = run_dir / "auth" / "tls"
    assert (os.stat(tls / "router.key").st_mode & 0o777) == 0o600
    assert not (tls / "ca.key").exists()
    assert (os.stat(tls).st_mode & 0o777) == 0o700 and (os.stat(run_dir / "auth").st_mode & 0o777) == 0o700


def test_a_flood_of_idle_connections_does_not_keep_an_authenticated_client_out(tmp_path):
    """More idle TCP connections than the router's handshake bound (ACCEPT_PENDING), held
    open: the router closes those beyond the bound at once and the rest after
    ACCEPT_TIMEOUT_MS, and an authenticated client that started to connect during the flood
    has its session seconds later. With the 2000 / 60 s the router had before, 2,100 such
    connections kept that client out for 69 s."""
    creds = auth.make(tmp_path / "auth", "r1", 1)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = _router(tmp_path, endpoint, "--auth-config", str(tmp_path / "auth" / "router.json"))
    port = int(endpoint.rsplit(":", 1)[1])
    socks: list[socket.socket] = []
    try:
        t0 = time.monotonic()
        for _ in range(ACCEPT_PENDING + 150):
            socks.append(socket.create_connection(("127.0.0.1", port), timeout=5))
        closed_at: list[float] = []

        def watch():  # when the router closes each idle connection [s from the flood's start]
            sel = selectors.DefaultSelector()
            for s in socks:
                sel.register(s, selectors.EVENT_READ)
            while len(closed_at) < len(socks) and time.monotonic() - t0 < 60:
                for key, _ in sel.select(timeout=0.5):
                    closed_at.append(time.monotonic() - t0)
                    sel.unregister(key.fileobj)

        watcher = threading.Thread(target=watch, daemon=True)
        watcher.start()
        t1 = time.monotonic()
        with _open(endpoint, 30000, **creds["agent-0"]):
            waited = time.monotonic() - t1
        # the bound is in force: the connections beyond it were closed before any handshake could
        # time out (ACCEPT_TIMEOUT_MS after the flood began at the earliest), not held for it
        assert len([t for t in closed_at if t < ACCEPT_TIMEOUT_MS / 1000]) >= 100, sorted(closed_at)[:10]
        # ACCEPT_TIMEOUT_MS (3 s) for the held ones, the router's accepting them one by one (a few ms
        # each: ~220 a second here), a retry (RETRY, 0.5 s): seconds here, not the minute (69 s) it was.
        # The bound is generous, half that minute: a loaded machine accepts slower, the claim is not speed
        assert waited < 30.0, waited
        watcher.join(timeout=45)
        assert len(closed_at) == len(socks) and max(closed_at) < 45.0, (len(closed_at), closed_at[-1:])
        assert _refused(endpoint)  # and a stranger is still refused
    finally:
        for s in socks:
            s.close()
        router.terminate()
        router.wait(timeout=10)


def test_tls_alone_authenticates_no_client(tmp_path):
    """What docs/usage.md says of --tls without --auth: the router asks no client for
    anything, so a process with neither credentials nor the CA gets a session through a
    TLS proxy that checks nothing (the CA file protects the clients from a false router,
    never the router from a client). With --auth the same proxy gets nothing."""
    require("a throw-away CA and router certificate (--tls)", tools=("openssl",))
    tls_env = auth.make_tls(tmp_path / "tls")
    creds = auth.make(tmp_path / "auth", "r1", 1)
    ctx = ssl.create_default_context()
    ctx.check_hostname, ctx.verify_mode = False, ssl.CERT_NONE  # trusts any certificate: needs no CA file

    def proxy_to(port: int) -> int:
        """A local TCP port that forwards to the TLS router on ``port``, verifying nothing."""
        lst = socket.create_server(("127.0.0.1", 0))

        def pipe(a, b):
            try:
                while data := a.recv(65536):
                    b.sendall(data)
            except OSError:
                pass
            finally:
                a.close()
                b.close()

        def serve():
            while True:
                client, _ = lst.accept()
                upstream = ctx.wrap_socket(socket.create_connection(("127.0.0.1", port)), server_hostname="localhost")
                threading.Thread(target=pipe, args=(client, upstream), daemon=True).start()
                threading.Thread(target=pipe, args=(upstream, client), daemon=True).start()

        threading.Thread(target=serve, daemon=True).start()
        return lst.getsockname()[1]

    for with_auth in (False, True):
        port = free_port()
        args = ["--auth-config", str(tmp_path / "auth" / "router.json")] if with_auth else []
        router = _router(tmp_path, f"tls/localhost:{port}", *args, env=tls_env)
        try:
            stranger = f"tcp/127.0.0.1:{proxy_to(port)}"  # no credentials, no CA
            if with_auth:
                assert _refused(stranger)
                with _open(stranger, 5000, **creds["agent-0"]):  # the proxy itself works
                    pass
            else:
                with _open(stranger, 5000) as s:
                    assert list(s.info.routers_zid())  # a session with the router
        finally:
            router.terminate()
            router.wait(timeout=10)
