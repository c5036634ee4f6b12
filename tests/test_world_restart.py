"""A world on its own never flies a run twice into one folder, and a run that loses its
world ends in seconds with non-zero codes: real router, world, agents and report processes,
started by hand as containers start them (restart: on-failure is played by starting the
world again with the same arguments)."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from zswarm import records
from zswarm.agent.node import EXIT_WORLD_LOST, WORLD_GRACE_S
from zswarm.launch.processes import free_port
from zswarm.results.wait import WORLD_LOST_S
from zswarm.world.node import EXIT_ALREADY_FLOWN

from conftest import COARSE_TERRAIN, read_summary, wait_for, zswarm

pytestmark = pytest.mark.integration

PY = [sys.executable, "-m", "zswarm.cli.main"]


def _start(args, env, log):
    return subprocess.Popen(PY + args, env=env, stdout=open(log, "w"), stderr=subprocess.STDOUT, text=True)


def _stop(procs):
    for p in procs:
        if p.poll() is None:
            p.terminate()
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()


def _rows(path):
    return len(path.read_text().splitlines()) - 1 if path.exists() else 0


def _swarm(tmp_path, run, n, *flags):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    sc_path = tmp_path / "scenario.json"
    # not about the terrain: the coarse one (the world and each report build it)
    res = zswarm("scenario", "-n", n, "--hover", 1, "--no-record", "--run", run, *COARSE_TERRAIN, *flags, "-o", sc_path)
    assert res.returncode == 0, res.stderr
    env = {**os.environ, "ZSWARM_CONNECT": endpoint, "ZSWARM_RUN": run}
    world_args = ["world", "--scenario", str(sc_path), "--out", str(tmp_path / "run")]
    return env, world_args


def test_a_crashed_world_is_not_flown_again_and_its_agents_and_report_end_in_seconds(tmp_path):
    """kill -9 of the world mid-flight: its agents exit 4 and the report waiting beside it
    (watching the world's token) exits 4 within seconds, from what the run left; the world
    started again into the folder refuses (exit 5, one log line, a record), touching
    nothing, and the report says the world crashed and was not flown twice."""
    env, world_args = _swarm(tmp_path, "crash1", 2, "--duration", 600)
    out = tmp_path / "run"
    procs = [_start(["router", "--listen", env["ZSWARM_CONNECT"]], env, tmp_path / "router.log")]
    try:
        agents = [_start(["agent"], {**env, "ZSWARM_AGENT_ID": str(i)}, tmp_path / f"agent-{i}.log") for i in range(2)]
        world = _start(world_args, env, tmp_path / "world.out")
        out.mkdir(exist_ok=True)
        report = _start(["report", str(out), "--wait", "600"], env, tmp_path / "report.log")  # env: --connect, --run
        procs += [*agents, world, report]
        assert wait_for(lambda: _rows(out / "metrics.csv") > 20, 120), (tmp_path / "world.out").read_text()[-2000:]
        assert json.loads((out / records.WORLD_STARTED).read_text())["run"] == "crash1"
        os.kill(world.pid, signal.SIGKILL)
        t_kill = time.monotonic()
        assert report.wait(timeout=60) == 4, (tmp_path / "report.log").read_text()
        t_report = time.monotonic() - t_kill
        codes = [a.wait(timeout=60) for a in agents]
        t_agents = time.monotonic() - t_kill
    finally:
        _stop(procs)
    assert codes == [EXIT_WORLD_LOST] * 2
    # never before their grace, and then within seconds (generous: a loaded machine is slower; they wait 60 s)
    assert WORLD_GRACE_S <= t_agents < WORLD_GRACE_S + 30 and WORLD_LOST_S <= t_report < WORLD_LOST_S + 30, (t_agents, t_report)
    assert "world gone for 10 s; exiting (exit code 4)" in (tmp_path / "agent-0.log").read_text()
    said = (tmp_path / "report.log").read_text()
    assert "zswarm: error:" in said and "the world of run crash1 was lost" in said and "Traceback" not in said
    md = (out / "report.md").read_text()
    # the report rebuilt summary.json from the world's last periodic record: it says how the run ended
    assert "> **This run did not complete**: it ended by `world_died`" in md and "**The world was lost**" in md
    assert json.loads((out / "summary.json").read_text())["ended_by"] == "world_died"

    # restart: on-failure, played by hand: the same world, the same folder
    flown = ("metrics.csv", "trajectory.csv", "scenario.json", "summary.json", records.WORLD_STARTED)
    before = {f: (out / f).read_bytes() for f in flown}
    again = subprocess.run(PY + world_args, env=env, capture_output=True, text=True, timeout=60)
    assert again.returncode == EXIT_ALREADY_FLOWN, again.stdout + again.stderr
    assert "world built" not in again.stdout  # it refuses at once: no world built (its log says so, not a clock)
    errors = [ln for ln in again.stdout.splitlines() if " ERROR " in ln]
    assert len(errors) == 1 and "refusing to fly run crash1 a second time" in errors[0] and "Traceback" not in again.stdout
    assert (
        "ended without a summary" in errors[0] and "died" in errors[0] and errors[0] in (out / "logs" / "world.log").read_text()
    )
    assert {f: (out / f).read_bytes() for f in before} == before  # nothing of the first flight overwritten
    refusal = records.read_refusal(out / records.WORLD_REFUSED)
    assert refusal is not None and refusal.crashed and refusal.exit_code == EXIT_ALREADY_FLOWN and refusal.run == "crash1"
    assert refusal.flown_until_s is not None and refusal.flown_until_s > 4.0
    # the report, waiting or not, says so; waiting, it ends at once, exit 4
    waited = zswarm("report", out, "--wait", 30, timeout=60)
    assert waited.returncode == 4 and "refusing to fly run crash1" in waited.stderr, waited.stderr
    plain = zswarm("report", out)
    assert plain.returncode == 0, plain.stderr
    md = (out / "report.md").read_text()
    assert f"**The world crashed** at t = {refusal.flown_until_s:g} s" in md and "refused to fly the run a second time" in md


def test_a_world_flies_a_run_once_and_report_wait_takes_its_summary_whenever_written(tmp_path):
    """An earlier start that never ticked does not stop the world (its marker alone is no
    flight); once the run is flown, `report --wait` takes its complete summary however old,
    and a world started again refuses (exit 5) and leaves the summary as it was."""
    env, world_args = _swarm(tmp_path, "once1", 2, "--duration", 4)
    out = tmp_path / "run"
    (out / "logs").mkdir(parents=True)
    (out / records.WORLD_STARTED).write_text(json.dumps({"run": "once1", "pid": 1, "host": "gone", "started_at": 0, "starts": 1}))
    procs = [_start(["router", "--listen", env["ZSWARM_CONNECT"]], env, tmp_path / "router.log")]
    try:
        agents = [_start(["agent"], {**env, "ZSWARM_AGENT_ID": str(i)}, tmp_path / f"agent-{i}.log") for i in range(2)]
        world = _start(world_args, env, tmp_path / "world.out")
        procs += [*agents, world]
        assert world.wait(timeout=180) == 0, (tmp_path / "world.out").read_text()[-2000:]
        assert [a.wait(timeout=30) for a in agents] == [0, 0]
    finally:
        _stop(procs)
    log = (tmp_path / "world.out").read_text()
    assert "an earlier start of this world (pid 1, gone) never flew: flying the run now" in log
    assert json.loads((out / records.WORLD_STARTED).read_text())["starts"] == 2
    assert read_summary(out)["complete"]
    time.sleep(1.1)  # the summary is now older than any command started from here on
    # before: "the run did not finish within 3 s (no summary.json)", exit 1
    r = zswarm("report", out, "--wait", 3)
    assert r.returncode == 0 and r.stdout.strip().endswith("report.md"), r.stdout + r.stderr
    # a summary older than the folder's scenario.json is a previous flight's: not this run's
    t = (out / "summary.json").stat().st_mtime
    old = (out / "scenario.json").stat().st_mtime - 60
    os.utime(out / "summary.json", (old, old))
    r = zswarm("report", out, "--wait", 1.5)
    assert r.returncode == 1 and "did not finish within 1.5 s" in r.stderr
    os.utime(out / "summary.json", (t, t))
    summary = (out / "summary.json").read_bytes()
    again = subprocess.run(PY + world_args, env=env, capture_output=True, text=True, timeout=60)
    assert again.returncode == EXIT_ALREADY_FLOWN and "flew and left its summary" in again.stdout, again.stdout
    assert (out / "summary.json").read_bytes() == summary
    assert not records.read_refusal(out / records.WORLD_REFUSED).crashed
    r = zswarm("report", out, "--wait", 3)
    assert r.returncode == 0, r.stderr
    assert "**A world was started again** after this run's flight" in (out / "report.md").read_text()
