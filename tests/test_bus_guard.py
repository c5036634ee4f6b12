"""The bus keeps its guard through every fault (issue 29, item 1): a restarted router
authenticates as the first one did, a flood of idle connections cannot keep an
authenticated process out for long, and what ``--tls`` alone leaves open is what the docs say."""

import json
import os
import subprocess
import sys

import pytest
import zenoh

from zswarm.wire.session import client_config

from conftest import read_summary, wait_flocking, wait_for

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


def test_restarted_router_authenticates_and_the_swarm_flies_on(tmp_path):
    """zswarm run --auth --tls, router killed and restarted: the new router refuses a client
    with no credentials, a wrong password or no CA, as the first did; every process re-links
    over it and no UAV lands. On main the restarted router had no --auth-config: a stranger
    got a session, the processes presenting credentials were refused and every UAV landed."""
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
