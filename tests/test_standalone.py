"""Processes that stand alone: a router, a world and agents started by hand (as containers
or hosts start them) from environment variables, the agents with only a run id, an id and
an endpoint, fetching the scenario from the world."""

import json
import os
import subprocess
import sys
import time

import pytest

from zswarm.launch.processes import free_port

from conftest import read_summary, wait_for, zswarm

pytestmark = pytest.mark.integration

PY = [sys.executable, "-m", "zswarm.cli.main"]


def _start(args, env, log):
    return subprocess.Popen(PY + args, env=env, stdout=open(log, "w"), stderr=subprocess.STDOUT)


def test_router_world_and_agents_started_by_hand_from_the_environment(tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    sc_path = tmp_path / "scenario.json"
    res = zswarm(
        "scenario", "-n", 3, "--duration", 6, "--hover", 1, "--no-record", "--run", "byhand1", "-o", sc_path,
        "--set", "lockstep.startup_timeout_s=600",
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert json.loads(sc_path.read_text())["run_id"] == "byhand1"
    env = {**os.environ, "ZSWARM_CONNECT": endpoint, "ZSWARM_RUN": "byhand1"}
    procs = []
    try:
        procs.append(_start(["router", "--listen", endpoint], env, tmp_path / "router.log"))
        out = tmp_path / "run"
        # two agents first, with no scenario at hand: they wait for the world to serve it
        beat = tmp_path / "agent-1.heartbeat"
        agents = [
            _start(["agent"], {**env, "ZSWARM_AGENT_ID": "0"}, tmp_path / "agent-0.log"),
            _start(["agent"], {**env, "ZSWARM_AGENT_ID": "1", "ZSWARM_HEARTBEAT": str(beat)}, tmp_path / "agent-1.log"),
        ]
        procs += agents
        # its heartbeat says it waits for its world (the probe takes that as healthy)
        assert wait_for(lambda: beat.is_file() and beat.read_text() == "waiting for world\n", 60)
        world = _start(["world", "--scenario", str(sc_path), "--out", str(out)], env, tmp_path / "world.log")
        procs.append(world)
        # the world comes up and waits for agent 2, not started yet: nothing races the flight's end
        assert wait_for(lambda: zswarm("health", "--role", "world", "--timeout", 10, env=env).returncode == 0, 180)
        assert wait_for(lambda: zswarm("health", "--id", 1, "--timeout", 10, env=env).returncode == 0, 120)
        # the agent's heartbeat says so once its world is there (the file is rewritten every 2 s)
        assert wait_for(lambda: beat.is_file() and beat.read_text() == "flying\n", 60)
        late = _start(["agent"], {**env, "ZSWARM_AGENT_ID": "2"}, tmp_path / "agent-2.log")
        agents.append(late)
        procs.append(late)
        assert zswarm("health", "--id", 7, "--timeout", 0.5, env=env).returncode == 1  # no such agent
        assert world.wait(timeout=180) == 0, (tmp_path / "world.log").read_text()[-2000:]
        for a in agents:
            assert a.wait(timeout=30) == 0
    finally:
        for p in procs:
            if p.poll() is None:
                p.terminate()
                try:
                    p.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    p.kill()
    s = read_summary(out)
    assert s["complete"] and s["silent_agent_ticks"] == 0 and s["late_ticks"] == 0
    for i in range(3):
        log = (tmp_path / f"agent-{i}.log").read_text()
        assert "asking the world of run byhand1 for the scenario" in log
        assert f"agent {i} up" in log


def test_an_agent_with_no_world_to_ask_gives_up_with_exit_3(tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = _start(["router", "--listen", endpoint], dict(os.environ), tmp_path / "router.log")
    try:
        res = zswarm("agent", "--id", 0, "--run", "nobody", "--connect", endpoint, "--scenario-timeout", 1.5, timeout=60)
        assert res.returncode == 3
        assert "no world of run nobody served its scenario within 2 s" in res.stdout
        bad = zswarm("agent", "--connect", endpoint, "--id", 0)  # neither a scenario nor a run id
        assert bad.returncode == 2 and bad.stderr.strip().startswith("zswarm: error:") and len(bad.stderr.splitlines()) == 1
    finally:
        router.terminate()
        router.wait(timeout=10)


def _probe(path) -> bool:
    """The images' health check (a shell test of the heartbeat file's age), run for real."""
    from zswarm.heartbeat import probe_command

    return subprocess.run(["sh", "-c", probe_command(str(path))]).returncode == 0


def test_an_agent_waiting_for_its_world_is_healthy_until_its_wait_ends(tmp_path):
    """The heartbeat starts with the process, before it has a scenario: against a router
    with no world, the agent says "waiting for world" and the probe passes within seconds;
    it stays healthy through its wait (--scenario-timeout, short here), then exits 3 and the
    probe fails (the file is gone). A Job's startupProbe need not cover the wait."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    beat = tmp_path / "heartbeat"
    router = _start(["router", "--listen", endpoint], dict(os.environ), tmp_path / "router.log")
    env = {**os.environ, "ZSWARM_HEARTBEAT": str(beat)}
    t0 = time.monotonic()
    args = ["agent", "--id", "0", "--run", "nobody", "--connect", endpoint, "--scenario-timeout", "8"]
    agent = _start(args, env, tmp_path / "agent.log")
    try:
        assert wait_for(lambda: beat.is_file() and _probe(beat), 10), (tmp_path / "agent.log").read_text()
        up = time.monotonic() - t0
        assert beat.read_text() == "waiting for world\n" and up < 10
        time.sleep(5.0)  # later in its wait: still beating
        assert agent.poll() is None and _probe(beat) and beat.read_text() == "waiting for world\n"
        assert agent.wait(timeout=30) == 3
        assert not beat.exists() and not _probe(beat)
        assert "no world of run nobody served its scenario within 8 s" in (tmp_path / "agent.log").read_text()
    finally:
        for p in (agent, router):
            if p.poll() is None:
                p.terminate()
                p.wait(timeout=10)


def test_a_process_waiting_for_a_router_that_is_not_there_ends_on_sigterm(tmp_path):
    """Opening a session waits for its router inside Zenoh, where Python signal handlers do
    not run: SIGTERM must still end the process (it did not: an agent of a run whose router
    died first waited for it for ever)."""
    import signal

    endpoint = f"tcp/127.0.0.1:{free_port()}"  # nobody listens
    for args in (
        ["agent", "--id", "0", "--run", "nobody", "--connect", endpoint],
        ["watch", "--run", "nobody", "--connect", endpoint],
    ):
        p = subprocess.Popen(PY + args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(2.0)
        assert p.poll() is None  # still waiting for its router
        p.send_signal(signal.SIGTERM)
        try:
            assert p.wait(timeout=5) == -signal.SIGTERM, args
        except subprocess.TimeoutExpired:
            p.kill()
            raise AssertionError(f"{args[0]} ignored SIGTERM while waiting for its router") from None
