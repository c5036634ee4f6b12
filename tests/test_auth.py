"""zswarm run --auth: the router authenticates every session, and each process may use
only its own keys."""

import json
import os
import subprocess
import sys
import time

import pytest
import zenoh

from zswarm.wire.messages import Reference
from zswarm.wire.session import client_config

from conftest import COARSE_TERRAIN, read_summary, require, wait_flocking

pytestmark = pytest.mark.integration


def _session(endpoint, user=None, password=None):
    env = dict(os.environ)
    try:
        for k in ("ZSWARM_USER", "ZSWARM_PASSWORD"):
            os.environ.pop(k, None)
        if user:
            os.environ["ZSWARM_USER"], os.environ["ZSWARM_PASSWORD"] = user, password
        conf = client_config(endpoint)
    finally:
        os.environ.clear()
        os.environ.update(env)
    conf.insert_json5("connect/timeout_ms", "2000")
    return zenoh.open(conf)


def _start_run(run_dir, n: int, duration: float, *flags: str) -> subprocess.Popen:
    """A short real-time ``zswarm run`` with ``flags``, left running."""
    return subprocess.Popen(
        [sys.executable, "-m", "zswarm.cli.main", "run", "-n", str(n), "--pace", "realtime", "--duration", str(duration)]
        + ["--hover", "1", "--no-record", *COARSE_TERRAIN, *flags, "--out", str(run_dir), "-q"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def test_auth_keeps_strangers_out_and_agents_to_their_own_keys(tmp_path):
    run_dir = tmp_path / "run"
    proc = _start_run(run_dir, 4, 12, "--auth")
    try:
        wait_flocking(run_dir, proc)
        sc = json.loads((run_dir / "scenario.json").read_text())
        run, endpoint = sc["run_id"], sc["endpoint"]
        users = dict(line.split(":", 1) for line in (run_dir / "auth" / "users.txt").read_text().split())
        assert set(users) == {"world", "watch", "agent-0", "agent-1", "agent-2", "agent-3"}
        assert (os.stat(run_dir / "auth" / "users.txt").st_mode & 0o777) == 0o600
        # no credentials, or a wrong password: no session at all
        for user, password in ((None, None), ("agent-3", "not-the-password")):
            with pytest.raises(zenoh.ZError):
                _session(endpoint, user, password)
        # agent 3's credentials: its own reference key works (a bad payload there is rejected
        # by the world, counted), agent 1's keys and the world's do not reach anyone
        with _session(endpoint, "agent-3", users["agent-3"]) as s:
            bad = Reference(1, 1, 1.0, (9.0e4, 0.0, 5.0), 0.0).encode()  # would fly UAV 1 out of the world
            for _ in range(20):
                s.put(f"zswarm/{run}/agent/1/reference", bad)  # posing as agent 1
                s.put(f"zswarm/{run}/agent/1/sensors", b"\x00garbage")  # posing as the world
                s.put(f"zswarm/{run}/agent/3/reference", b"\x00garbage")  # its own key: allowed
            time.sleep(1.0)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    s = read_summary(run_dir)
    assert s["complete"] and s["silent_agent_ticks"] == 0
    assert s["rejected_by_process"]["world"] == 20  # the 20 on agent 3's own key, nothing else
    assert s["rejected_by_kind"].get("reference_out_of_bounds", 0) == 0  # the posing references never arrived
    assert s["rejected_by_process"]["agent-1"] == 0  # nor the posing sensor frames


def test_tls_endpoints_with_a_generated_certificate(tmp_path):
    """zswarm run --tls: a throw-away CA signs the router's certificate; every process
    connects over tls/ trusting that CA; a client that does not trust it gets no session."""
    require("a throw-away CA and router certificate (--tls)", tools=("openssl",))
    run_dir = tmp_path / "run"
    proc = _start_run(run_dir, 2, 6, "--tls")
    try:
        wait_flocking(run_dir, proc)
        endpoint = json.loads((run_dir / "scenario.json").read_text())["endpoint"]
        assert endpoint.startswith("tls/localhost:")
        with pytest.raises(zenoh.ZError):
            _session(endpoint)  # no CA: the router's certificate is not trusted
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    s = read_summary(run_dir)
    assert s["complete"] and s["silent_agent_ticks"] == 0
