"""The compose swarm in real containers (podman + podman-compose): images built from this
working tree, `up` to the report, `down` to nothing, and faults done to containers.

Slow (minutes: a base image, three image builds, two flights), so not part of the default
run: ``.ci/run`` runs it as its own step (``python -m pytest -m containers -s
tests/test_containers.py``). Where no container runtime can start it skips with one line
naming the step that failed — unless ``ZSWARM_REQUIRE_CONTAINERS=1`` (CI on this kind of
machine), where that is a failure. Step times and image sizes are printed (``-s``)."""

from __future__ import annotations

import json
import os
import re
import subprocess
import time
from pathlib import Path

import pytest

from conftest import ROOT_DIR, wait_for, zswarm

pytestmark = [pytest.mark.containers, pytest.mark.integration]  # never in the fast set either

CACHE = Path(os.environ.get("ZSWARM_CONTAINER_CACHE", "/var/cache/zswarm-ci"))
IMAGES = ("agent", "world", "report")
TIMES: dict[str, float] = {}


def _say(text: str) -> None:
    print(f"[containers] {text}", flush=True)


def _timed(name: str, fn):
    t0 = time.monotonic()
    out = fn()
    TIMES[name] = round(time.monotonic() - t0, 1)
    _say(f"{name}: {TIMES[name]} s")
    return out


def _no_runtime(step: str, detail: str):
    msg = f"no container runtime here: {step} failed: {detail}"
    if os.environ.get("ZSWARM_REQUIRE_CONTAINERS") == "1":
        pytest.fail(msg)
    pytest.skip(msg)


@pytest.fixture(scope="module")
def podman() -> dict[str, str]:
    """The environment podman and podman-compose run with, once images are built."""
    setup = ROOT_DIR / "compose" / "container-setup.sh"
    venv = CACHE / "compose-venv"
    r = _timed(
        "setup (packages, base image, podman-compose)",
        lambda: subprocess.run(
            ["bash", str(setup), "--cache-dir", str(CACHE), "--compose-venv", str(venv)],
            capture_output=True,
            text=True,
            timeout=1800,
        ),  # fmt: skip
    )
    if r.returncode != 0:
        step = re.search(r"FAILED in step '([^']+)'", r.stderr)
        _no_runtime(f"container-setup.sh step {step.group(1) if step else '?'}", (r.stderr.strip().splitlines() or ["?"])[-1])
    env = dict(os.environ)
    for name, value in re.findall(r"^export (\w+)=(.*)$", r.stdout, re.M):
        env[name] = value.strip("'\"")
    env["PATH"] = f"{venv / 'bin'}:{env['PATH']}"
    for target in IMAGES:
        b = _timed(
            f"build {target} image",
            lambda target=target: subprocess.run(
                [
                    "podman",
                    "build",
                    "--pull=never",
                    "--network=host",
                    "-q",
                    "-f",
                    "compose/Dockerfile",
                    "--target",
                    target,
                    "-t",
                    f"zswarm-{target}:latest",
                    ".",
                ],
                cwd=ROOT_DIR,
                env=env,
                capture_output=True,
                text=True,
                timeout=1800,
            ),  # fmt: skip
        )
        if b.returncode != 0:
            pytest.fail(f"podman build --target {target} failed: {b.stderr[-3000:]}")
    sizes = {}
    for target in IMAGES:
        out = subprocess.run(
            ["podman", "image", "inspect", "-f", "{{.Size}}", f"zswarm-{target}:latest"],
            env=env, capture_output=True, text=True, check=True,
        )  # fmt: skip
        sizes[target] = round(int(out.stdout.strip()) / 1e6)
    _say("image sizes [MB]: " + ", ".join(f"{k} {v}" for k, v in sizes.items()))
    env["ZSWARM_TEST_IMAGE_SIZES"] = json.dumps(sizes)
    return env


def _compose(folder: Path, run: str, *args) -> Path:
    out = folder / "compose.yaml"
    r = zswarm("compose", *args, "--run", run, "-o", out, "--context", os.path.relpath(ROOT_DIR, folder), cwd=ROOT_DIR)
    assert r.returncode == 0, r.stderr
    return out


def _pc(env, file: Path, *args, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run(
        ["podman-compose", "-f", str(file), *args], cwd=file.parent, env=env, capture_output=True, text=True, timeout=timeout
    )


def _project(run: str) -> str:
    return f"zswarm-{run}".lower()


def _containers(env, run: str) -> dict[str, dict]:
    """Every container of the run's project: service name -> {exit code, restarts, state}."""
    r = subprocess.run(
        ["podman", "ps", "-a", "--filter", f"label=io.podman.compose.project={_project(run)}", "--format", "json"],
        env=env, capture_output=True, text=True, check=True,
    )  # fmt: skip
    out = {}
    for c in json.loads(r.stdout or "[]"):
        name = c["Names"][0] if isinstance(c["Names"], list) else c["Names"]
        info = json.loads(subprocess.run(["podman", "inspect", name], env=env, capture_output=True, text=True).stdout)[0]
        out[c["Labels"]["com.docker.compose.service"]] = {
            "name": name,
            "exit_code": info["State"]["ExitCode"],
            "running": info["State"]["Running"],
            "restarts": info.get("RestartCount", 0),
            "pid": info["State"]["Pid"],
        }
    return out


def _leftovers(env, run: str) -> list[str]:
    label = f"label=io.podman.compose.project={_project(run)}"
    left = []
    for kind in (["ps", "-a"], ["network", "ls"], ["volume", "ls"], ["pod", "ps"]):
        r = subprocess.run(["podman", *kind, "--filter", label, "-q"], env=env, capture_output=True, text=True)
        left += [f"{kind[0]} {line}" for line in r.stdout.split()]
    return left


def _save_logs(env, run: str, folder: Path) -> None:
    """Every container's log into FOLDER/container-logs/ (kept when a test fails)."""
    (folder / "container-logs").mkdir(exist_ok=True)
    for service, c in _containers(env, run).items():
        r = subprocess.run(["podman", "logs", c["name"]], env=env, capture_output=True, text=True)
        (folder / "container-logs" / f"{service}.log").write_text(r.stdout + r.stderr)


def _summary(folder: Path, run: str) -> dict:
    return json.loads((folder / "runs" / run / "summary.json").read_text())


def test_a_compose_swarm_flies_to_its_report_in_containers_and_down_leaves_nothing(podman, tmp_path):
    from zswarm.config import from_json
    from zswarm.launch.inprocess import run_inprocess
    from zswarm.results.report import figure_names

    run = "ci3"
    file = _compose(tmp_path, run, "-n", 3, "--duration", 15, "--set", "hover_s=2")
    try:
        up = _timed(
            "up to the report (3 UAVs, 15 s of flocking)", lambda: _pc(podman, file, "up", "--abort-on-container-failure")
        )
        assert up.returncode == 0, up.stdout[-4000:] + up.stderr[-2000:]
        state = _containers(podman, run)
        assert set(state) == {"router", "world", "report", "agent-0", "agent-1", "agent-2"}
        assert {k: v["exit_code"] for k, v in state.items()} == dict.fromkeys(state, 0)
        folder = tmp_path / "runs" / run
        s = _summary(tmp_path, run)
        assert s["agents"] == 3 and s["complete"] and s["collisions"] == 0 and s["crashed_agents"] == []
        assert (folder / "scenario.json").exists() and (folder / "logs" / "world.log").exists()
        assert (folder / "recording.rrd").stat().st_size > 0  # rerun in the world image
        assert (folder / "report.md").exists() and all((folder / f).stat().st_size > 0 for f in figure_names())
        # lockstep: the containers flew what the world core flies in process, digit for digit
        _, ref = run_inprocess(from_json((tmp_path / "scenario.json").read_bytes()))
        assert (s["order_steady_state"], s["collisions"], s["groups_final"]) == (
            ref.order_steady_state,
            ref.collisions,
            ref.groups_final,
        )
    finally:
        _save_logs(podman, run, tmp_path)
        down = _timed("down", lambda: _pc(podman, file, "down", "-t", "5"))
    assert down.returncode == 0, down.stderr[-2000:]
    assert _leftovers(podman, run) == []


def test_faults_done_to_containers(podman, tmp_path):
    """Mid-flight, realtime: `podman kill` of agent 1's container (a stop, so no restart):
    UAV 1 fails safe (hovers, lands) and the run completes; agent 2's process crashes
    (SIGKILL from the host): `restart: on-failure` brings it back and it flies again."""
    run = "ci3f"
    file = _compose(tmp_path, run, "-n", 3, "--pace", "realtime", "--duration", 40, "--set", "hover_s=2", "--no-record")
    metrics = tmp_path / "runs" / run / "metrics.csv"
    try:
        up = _pc(podman, file, "up", "-d")
        assert up.returncode == 0, up.stderr[-2000:]

        def flocking_for(seconds: float) -> bool:
            if not metrics.exists():
                return False
            rows = [r.split(",") for r in metrics.read_text().splitlines()]
            phase = rows[0].index("phase")
            flock = [float(r[0]) for r in rows[1:] if len(r) == len(rows[0]) and r[phase] == "flock"]
            return bool(flock) and flock[-1] - flock[0] >= seconds

        assert wait_for(lambda: flocking_for(5.0), 240), "the swarm never flocked"
        state = _containers(podman, run)
        subprocess.run(["podman", "kill", state["agent-1"]["name"]], env=podman, check=True, capture_output=True)
        os.kill(state["agent-2"]["pid"], 9)  # the container's init: the container exits 137, a crash
        assert wait_for(lambda: _containers(podman, run)["agent-2"]["restarts"] >= 1, 60), "agent-2 was not restarted"
        report = _containers(podman, run)["report"]["name"]
        rc = subprocess.run(["podman", "wait", report], env=podman, capture_output=True, text=True, timeout=600)
        assert rc.stdout.strip() == "0", rc.stdout + rc.stderr
        state = _containers(podman, run)
        s = _summary(tmp_path, run)
        assert s["complete"] and s["collisions"] == 0 and s["crashed_agents"] == []
        assert state["agent-1"]["exit_code"] == 137 and state["agent-1"]["restarts"] == 0  # killed: stays down
        assert 1 in s["landed_agents"] and s["control_final"]["1"] != "agent"  # its UAV failed safe
        log2 = subprocess.run(["podman", "logs", state["agent-2"]["name"]], env=podman, capture_output=True, text=True)
        assert state["agent-2"]["restarts"] >= 1  # brought back by restart: on-failure
        if s["control_final"]["2"] != "agent" and "no router at tcp/router:7447" in log2.stdout + log2.stderr:
            # seen in ~2 of 20 restarts here (podman 4.3.1, netavark 1.4): the restarted container
            # cannot reach the router that the others still reach, from any new session either
            pytest.xfail("the restarted agent-2 container could not reach the router (podman/netavark here); see its log")
        assert s["control_final"]["2"] == "agent", (  # back, and flying its UAV
            [e for e in s["events"] if "agent 2" in e["detail"]],
            (log2.stdout + log2.stderr)[-3000:],
        )
        events = " ".join(e["detail"] for e in s["events"])
        assert "agent 1" in events
    finally:
        _save_logs(podman, run, tmp_path)
        down = _pc(podman, file, "down", "-t", "5")
    assert down.returncode == 0, down.stderr[-2000:]
    assert _leftovers(podman, run) == []
    _say("times [s]: " + json.dumps(TIMES))
