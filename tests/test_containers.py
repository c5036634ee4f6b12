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

from zswarm.compose.deploy import RESOURCES, RESTARTS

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
    dangling = _dangling(env)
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
    # what the builds left untagged (the previous images of these tags, the source and wheel
    # stages): removed, so that a build leaves no dangling image behind (it left one of each per run)
    ours = sorted(_dangling(env) - dangling)
    if ours:
        subprocess.run(["podman", "rmi", *ours], env=env, capture_output=True, text=True)
    left = _dangling(env) - dangling
    assert not left, f"the image builds left dangling images: {sorted(left)}"
    _say(f"dangling images the builds left and this test removed: {len(ours)}")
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


def _dangling(env) -> set[str]:
    """The ids of the untagged images no other image builds on (``podman images -f dangling=true``)."""
    r = subprocess.run(
        ["podman", "images", "-f", "dangling=true", "-q", "--no-trunc"], env=env, capture_output=True, text=True, check=True
    )
    return set(r.stdout.split())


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


def _memory_limit(env, container: str) -> int:
    r = subprocess.run(
        ["podman", "inspect", "-f", "{{.HostConfig.Memory}}", container], env=env, capture_output=True, text=True, check=True
    )
    return int(r.stdout.strip())


def _bytes(quantity: str) -> int:
    """A Kubernetes memory quantity (160Mi, 1Gi) in bytes."""
    return int(quantity[:-2]) * {"Mi": 2**20, "Gi": 2**30}[quantity[-2:]]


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


def _flocking_for(metrics: Path, seconds: float) -> bool:
    """Has the swarm whose world writes ``metrics`` flocked for ``seconds`` [s of sim time]?"""
    if not metrics.exists():
        return False
    rows = [r.split(",") for r in metrics.read_text().splitlines()]
    phase = rows[0].index("phase")
    flock = [float(r[0]) for r in rows[1:] if len(r) == len(rows[0]) and r[phase] == "flock"]
    return bool(flock) and flock[-1] - flock[0] >= seconds


def _log(env, container: str) -> str:
    r = subprocess.run(["podman", "logs", container], env=env, capture_output=True, text=True)
    return r.stdout + r.stderr


def _up_attached(env, file: Path, *args) -> subprocess.Popen:
    """``podman-compose up`` in the foreground, as a user runs it (its output in up.log beside the file)."""
    return subprocess.Popen(
        ["podman-compose", "-f", str(file), "up", *args],
        cwd=file.parent, env=env, stdout=open(file.parent / "up.log", "w"), stderr=subprocess.STDOUT,
    )  # fmt: skip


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
        # the report came after the world's summary (its own wait: docs/deploy.md says why not depends_on)
        assert (folder / "report.md").stat().st_mtime >= (folder / "summary.json").stat().st_mtime
        # every container ran under the memory limit the compose file gives its service
        limits = {k: _memory_limit(podman, v["name"]) for k, v in state.items()}
        assert limits == {k: _bytes(RESOURCES[k.split("-")[0]]["limits"]["memory"]) for k in state}, limits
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
    """Mid-flight, realtime, under the documented ``podman-compose up`` that keeps a run
    going: `podman kill` of agent 1's container (a stop, so no restart): UAV 1 fails safe
    (hovers, lands) and the run completes; agent 2's process crashes (SIGKILL from the
    host): `restart: on-failure` brings it back and it flies again. `up` returns 0 at the
    run's end, and the report's exit code (`podman wait`) is 0."""
    run = "ci3f"
    file = _compose(tmp_path, run, "-n", 3, "--pace", "realtime", "--duration", 40, "--set", "hover_s=2", "--no-record")
    metrics = tmp_path / "runs" / run / "metrics.csv"
    up = _up_attached(podman, file)
    try:
        assert wait_for(lambda: _flocking_for(metrics, 5.0), 240), "the swarm never flocked"
        state = _containers(podman, run)
        subprocess.run(["podman", "kill", state["agent-1"]["name"]], env=podman, check=True, capture_output=True)
        os.kill(state["agent-2"]["pid"], 9)  # the container's init: the container exits 137, a crash
        assert wait_for(lambda: _containers(podman, run)["agent-2"]["restarts"] >= 1, 60), "agent-2 was not restarted"
        report = _containers(podman, run)["report"]["name"]
        rc = subprocess.run(["podman", "wait", report], env=podman, capture_output=True, text=True, timeout=600)
        assert rc.stdout.strip() == "0", rc.stdout + rc.stderr
        assert up.wait(timeout=120) == 0, (tmp_path / "up.log").read_text()[-3000:]  # the run went on to its end
        state = _containers(podman, run)
        s = _summary(tmp_path, run)
        assert s["complete"] and s["collisions"] == 0 and s["crashed_agents"] == []
        assert state["agent-1"]["exit_code"] == 137 and state["agent-1"]["restarts"] == 0  # killed: stays down
        assert 1 in s["landed_agents"] and s["control_final"]["1"] != "agent"  # its UAV failed safe
        log2 = _log(podman, state["agent-2"]["name"])
        assert state["agent-2"]["restarts"] >= 1  # brought back by restart: on-failure
        if s["control_final"]["2"] != "agent" and "no router at tcp/router:7447" in log2:
            # seen in ~2 of 20 restarts here (podman 4.3.1, netavark 1.4): the restarted container
            # cannot reach the router that the others still reach, from any new session either
            pytest.xfail("the restarted agent-2 container could not reach the router (podman/netavark here); see its log")
        assert s["control_final"]["2"] == "agent", (  # back, and flying its UAV
            [e for e in s["events"] if "agent 2" in e["detail"]],
            log2[-3000:],
        )
        events = " ".join(e["detail"] for e in s["events"])
        assert "agent 1" in events
    finally:
        if up.poll() is None:
            up.terminate()
            up.wait(timeout=60)
        _save_logs(podman, run, tmp_path)
        down = _pc(podman, file, "down", "-t", "5")
    assert down.returncode == 0, down.stderr[-2000:]
    assert _leftovers(podman, run) == []
    _say("times [s]: " + json.dumps(TIMES))


def test_abort_on_container_failure_stops_the_run_when_an_agent_container_dies(podman, tmp_path):
    """The documented command that stops a run at the first container that fails:
    ``podman-compose up --abort-on-container-failure``. `podman kill` of one agent's
    container mid-flight: `up` returns that container's code (137) within seconds, the
    world stops (its summary: not complete, ended by `stopped`) and is not flown again."""
    run = "ci2a"
    file = _compose(tmp_path, run, "-n", 2, "--pace", "realtime", "--duration", 60, "--set", "hover_s=2", "--no-record")
    folder = tmp_path / "runs" / run
    up = _up_attached(podman, file, "--abort-on-container-failure")
    try:
        assert wait_for(lambda: _flocking_for(folder / "metrics.csv", 3.0), 240), "the swarm never flocked"
        subprocess.run(
            ["podman", "kill", _containers(podman, run)["agent-1"]["name"]], env=podman, check=True, capture_output=True
        )
        t_kill = time.monotonic()
        rc = up.wait(timeout=120)
        TIMES["abort: agent-1 killed to up's return"] = t_up = round(time.monotonic() - t_kill, 1)
        _say(f"abort: up returned {rc} {t_up} s after the kill")
        assert rc == 137, (tmp_path / "up.log").read_text()[-3000:]
        assert wait_for(lambda: not any(c["running"] for c in _containers(podman, run).values()), 60)
        s = _summary(tmp_path, run)
        assert not s["complete"] and s["ended_by"] == "stopped" and s["sim_time_s"] < 60
        assert (folder / "logs" / "world.log").read_text().count("agents alive; starting") == 1  # flown once
    finally:
        if up.poll() is None:
            up.terminate()
            up.wait(timeout=60)
        _save_logs(podman, run, tmp_path)
        down = _pc(podman, file, "down", "-t", "5")
    assert down.returncode == 0, down.stderr[-2000:]
    assert _leftovers(podman, run) == []


def _world_fault_run(podman, tmp_path, run: str, fault, settled=lambda world: not world["running"]) -> tuple[dict, float]:
    """Fly 2 UAVs (realtime, `up -d`), do ``fault(state)`` to the world mid-flight, and
    wait for the report container: (the containers' state once ``settled(world's state)``,
    seconds from the fault to the report's exit). Asserts the report exits 4 and the
    agents 4 (their first exit)."""
    file = _compose(tmp_path, run, "-n", 2, "--pace", "realtime", "--duration", 60, "--set", "hover_s=2", "--no-record")
    folder = tmp_path / "runs" / run
    try:
        up = _pc(podman, file, "up", "-d")
        assert up.returncode == 0, up.stderr[-2000:]
        assert wait_for(lambda: _flocking_for(folder / "metrics.csv", 3.0), 240), "the swarm never flocked"
        state = _containers(podman, run)
        fault(state)
        t_fault = time.monotonic()
        rc = subprocess.run(["podman", "wait", state["report"]["name"]], env=podman, capture_output=True, text=True, timeout=600)
        t_report = round(time.monotonic() - t_fault, 1)
        assert rc.stdout.strip() == "4", (rc.stdout, _log(podman, state["report"]["name"])[-3000:])
        # each agent, its world gone for 10 s, exits 4 (then restart: on-failure starts it again, to no world)
        for i in range(2):
            assert wait_for(lambda i=i: "exiting (exit code 4)" in _log(podman, state[f"agent-{i}"]["name"]), 60), i
        # no summary of its own: the report rebuilt one from the world's last periodic record
        summary = json.loads((folder / "summary.json").read_text())
        assert summary["ended_by"] == "world_died" and summary["complete"] is False, summary["ended_by"]
        assert wait_for(lambda: settled(_containers(podman, run)["world"]), 120), _containers(podman, run)["world"]
        return _containers(podman, run), t_report
    finally:
        _save_logs(podman, run, tmp_path)
        down = _pc(podman, file, "down", "-t", "5")
        assert down.returncode == 0, down.stderr[-2000:]
        assert _leftovers(podman, run) == []


def test_a_crashed_world_restarted_by_compose_is_not_flown_twice(podman, tmp_path):
    """The world's process killed from the host (a crash, exit 137): `restart: on-failure`
    starts it again; it finds the run flown in its folder and refuses (exit 5, one log
    line; before: it flew the run again from t = 0 and its summary said complete). The
    report exits 4 within seconds and says the world crashed."""
    run = "ci2c"
    folder = tmp_path / "runs" / run
    state, t_report = _world_fault_run(
        podman,
        tmp_path,
        run,
        lambda st: os.kill(st["world"]["pid"], 9),
        settled=lambda world: not world["running"] and world["restarts"] >= RESTARTS,  # its restarts spent
    )
    TIMES["world crash to the report's exit"] = t_report
    _say(f"world crash: the report exited 4 after {t_report} s; world restarts {state['world']['restarts']}")
    assert t_report < 30
    assert state["world"]["exit_code"] == 5 and state["world"]["restarts"] == RESTARTS  # each restart refused
    log = (folder / "logs" / "world.log").read_text()
    assert log.count("agents alive; starting") == 1 and "refusing to fly run ci2c a second time" in log
    refusal = json.loads((folder / "logs" / "world.refused.json").read_text())
    assert refusal["crashed"] and refusal["exit_code"] == 5
    md = (folder / "report.md").read_text()
    assert "> **This run did not complete**: it ended by `world_died`" in md and "**The world crashed** at t = " in md


def test_a_killed_world_ends_its_run_in_seconds(podman, tmp_path):
    """`podman kill` of the world's container (a stop: no restart): the report, watching
    the world's liveliness token, exits 4 within seconds of the agents (exit 4; before:
    agents and router exited 0 and the report waited its whole --wait 3600)."""
    run = "ci2k"
    folder = tmp_path / "runs" / run

    def kill(st):
        subprocess.run(["podman", "kill", st["world"]["name"]], env=podman, check=True, capture_output=True)

    state, t_report = _world_fault_run(podman, tmp_path, run, kill)
    TIMES["world kill to the report's exit"] = t_report
    _say(f"world killed: the report exited 4 after {t_report} s")
    assert t_report < 30 and state["world"]["restarts"] == 0
    md = (folder / "report.md").read_text()
    assert "> **This run did not complete**: it ended by `world_died`" in md and "**The world was lost**" in md
    _say("times [s]: " + json.dumps(TIMES))
