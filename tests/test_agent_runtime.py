"""An agent's Zenoh runtime: one thread (``ZENOH_RUNTIME``, set by the agent unless the user
set it), and no shared-memory transport in any zswarm session (nothing uses it, and its
hand-off task woke every process ten times a second). Real processes: a router and agents
waiting for a world, their threads read from /proc."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from zswarm.launch.processes import free_port
from zswarm.wire.session import ONE_THREAD_RUNTIME, ZENOH_RUNTIME_ENV, client_config, one_runtime_thread, router_config

from conftest import wait_for

PY = [sys.executable, "-m", "zswarm.cli.main"]
#: the test process's ZENOH_RUNTIME before these tests (unset, unless the user set it)
_AT_IMPORT = os.environ.get(ZENOH_RUNTIME_ENV)
#: Zenoh names its runtime threads <runtime>-<n>: app, acc, net, tx, rx
ZENOH_THREADS = ("app-", "acc-", "net-", "tx-", "rx-")


def _zenoh_threads(pid: int) -> list[str]:
    names = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            names.append((task / "comm").read_text().strip())
        except OSError:
            continue  # a thread that ended meanwhile
    return sorted(n for n in names if n.startswith(ZENOH_THREADS))


def test_no_session_negotiates_shared_memory():
    for conf in (client_config("tcp/127.0.0.1:7447"), client_config("tcp/127.0.0.1:7447", listen="tcp/127.0.0.1:0")):
        assert conf.get_json("transport/shared_memory/enabled") == "false"
    assert router_config("tcp/127.0.0.1:7447").get_json("transport/shared_memory/enabled") == "false"


def test_one_runtime_thread_keeps_a_users_choice(monkeypatch):
    # setenv first, so that monkeypatch takes the variable away again at the end: a
    # ZENOH_RUNTIME left in pytest's environment put every later test's router and world
    # on one Zenoh thread (the agents' setting), which stalled under a blocking burst
    monkeypatch.setenv(ZENOH_RUNTIME_ENV, "")
    monkeypatch.delenv(ZENOH_RUNTIME_ENV)
    assert one_runtime_thread() and os.environ[ZENOH_RUNTIME_ENV] == ONE_THREAD_RUNTIME
    assert not one_runtime_thread()  # set already: left as it is
    monkeypatch.setenv(ZENOH_RUNTIME_ENV, "(rx: (worker_threads: 3))")
    assert not one_runtime_thread() and os.environ[ZENOH_RUNTIME_ENV] == "(rx: (worker_threads: 3))"


def test_no_zenoh_runtime_is_left_in_the_test_process():
    """Runs after the test above: its setting did not outlive it (every process a later test
    starts inherits this environment)."""
    assert os.environ.get(ZENOH_RUNTIME_ENV) == _AT_IMPORT


@pytest.mark.integration
def test_an_agent_runs_zenoh_on_one_thread_unless_told_otherwise(tmp_path):
    """An agent with a session open (asking a router for a world that is not there) has
    Zenoh's runtime on one worker thread (``app-0``; tokio may add a short-lived blocking
    thread, named as its runtime: ``app-1``): no rx, tx, net or acc thread. Given its own
    ``ZENOH_RUNTIME``, it keeps it (Zenoh's five runtimes, rx on two threads)."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    base = {k: v for k, v in os.environ.items() if k != ZENOH_RUNTIME_ENV}
    router = subprocess.Popen(
        PY + ["router", "--listen", endpoint], env=base, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT
    )
    args = PY + ["agent", "--run", "nobody", "--connect", endpoint, "--scenario-timeout", "30"]
    users = "(rx: (worker_threads: 2))"
    agents = [
        subprocess.Popen(args + ["--id", "0"], env=base, stdout=open(tmp_path / "a0.log", "w"), stderr=subprocess.STDOUT),
        subprocess.Popen(
            args + ["--id", "1"],
            env={**base, ZENOH_RUNTIME_ENV: users},
            stdout=open(tmp_path / "a1.log", "w"),
            stderr=subprocess.STDOUT,
        ),
    ]
    try:
        # the session is open once the agent asks for its scenario (it says so in its log)
        for i in range(2):
            assert wait_for(lambda i=i: "asking the world" in (tmp_path / f"a{i}.log").read_text(), 60)
        assert wait_for(lambda: any(n.startswith("app-") for n in _zenoh_threads(agents[0].pid)), 20)
        assert wait_for(lambda: {n.split("-")[0] for n in _zenoh_threads(agents[1].pid)} >= {"app", "rx", "tx"}, 20)
        one = _zenoh_threads(agents[0].pid)
        assert one and all(n.startswith("app-") for n in one), one
        theirs = _zenoh_threads(agents[1].pid)
        assert sum(n.startswith("rx-") for n in theirs) == 2, theirs
        assert all(a.poll() is None for a in agents)
    finally:
        for p in (*agents, router):
            if p.poll() is None:
                p.terminate()
                p.wait(timeout=10)


@pytest.mark.integration
def test_the_fork_server_decodes_a_scenario_before_it_forks():
    """What each forked agent's first scenario decode would build (the sections' bounds,
    cached per class) is built in the fork server, by :func:`warm`, with no thread started."""
    import subprocess as sp

    code = (
        "import os\n"
        "from zswarm.launch import zygote\n"
        "from zswarm.config import section\n"
        "before = len(os.listdir('/proc/self/task'))\n"
        "assert not section._LIMITS\n"
        "zygote.warm()\n"
        "assert len(section._LIMITS) > 10, len(section._LIMITS)\n"
        "assert len(os.listdir('/proc/self/task')) == before\n"
    )
    res = sp.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
