"""The whole process graph: a real router, world and agents over real Zenoh sessions."""

import csv
import json
import os
import re
import signal
import subprocess
import sys
import time

import msgspec
import numpy as np
import pytest

from zswarm import records

from conftest import COARSE_TERRAIN, child_pids, cmdline, processes_mentioning, read_summary, wait_for, zswarm

pytestmark = pytest.mark.integration

#: the headline keys every summary.json has (a field with a default is omitted while it keeps it)
_REQUIRED_FIELDS = {f.name for f in msgspec.structs.fields(records.Summary) if f.required}
REQUIRED_KEYS = {k for k in records.HEADLINE_KEYS if k in _REQUIRED_FIELDS}
# measurements of the machine, not of the flight
WALL_CLOCK_KEYS = {
    "wall_time_s",
    "real_time_factor",
    "launcher_wall_time_s",
    "processes",
    "wall_breakdown_s",
    "world_max_rss_mb",
    "agent_max_rss_mb",
    "late_ticks",
    "reference_latency_p50_ms",
    "reference_latency_p99_ms",
    "world_cpu_s",
    "agent_cpu_s",
    "agent_pss_mb",
    "agent_uss_mb",
    "agent_instant_cpu_us",
    "startup_s",
    "provenance",  # who made the run, not what it flew
}
METRIC_COLUMNS = ["t", "order", "groups", "min_pair_distance", "mean_nn_distance", "speed", "min_clearance", "alive"]


def test_four_agents_flock_for_30_s_in_lockstep(run_dir):
    res = zswarm("run", "-n", 4, "--seed", 3, "--duration", 30, "--out", run_dir, "-q")
    assert res.returncode == 0, res.stderr + res.stdout
    s = read_summary(run_dir)
    assert REQUIRED_KEYS <= set(s)
    assert s["agents"] == 4 and s["mode"] == "3d" and s["pace"] == "lockstep" and s["sensing"] == "gnss"
    assert s["duration_s"] == 30 and s["flight_time_s"] == pytest.approx(30, abs=0.21)
    assert s["complete"] is True
    assert s["collisions"] == 0 and s["crashed_agents"] == []
    assert s["order_steady_state"] > 0.9 and s["groups_final"] == 1
    assert 2.0 < s["min_pair_distance_m"] < 7.2
    assert s["min_terrain_clearance_m"] > 1.5
    assert s["silent_agent_ticks"] == 0 and s["rejected_messages"] == 0
    # the default link: robotsim's distance loss (d / 80 m)², a few per cent at these ranges
    assert s["radio_sent"] > 0 and 0 < s["radio_loss_measured"] < 0.05
    lost = s["radio_sent"] - s["radio_delivered"] - s["radio_in_flight"]
    assert lost == round(s["radio_sent"] * s["radio_loss_measured"])
    assert s["radio_delay_p50_ms"] == 0 and s["radio_delay_p99_ms"] == 0
    # each UAV was its own OS process, and each left a log
    pids = s["processes"]
    assert set(pids) == {"router", "watch", "world", "zygote", "agent-0", "agent-1", "agent-2", "agent-3"}
    assert len(set(pids.values())) == 8  # one OS process each (agents forked from the fork server)
    assert s["agent_exit_codes"] == {f"agent-{i}": 0 for i in range(4)}
    # every control instant answered: none the world went on without (lockstep waits, so a
    # loaded machine makes no tick late); the latency is the world's wall clock's, not bounded here
    assert s["control_instants"] == 4 * s["ticks"]
    assert s["late_ticks"] == 0
    assert 0 < s["reference_latency_p50_ms"] <= s["reference_latency_p99_ms"]
    assert 0 < s["startup_s"] < s["launcher_wall_time_s"]
    assert set(s["agent_pss_mb"]) == set(s["agent_cpu_s"]) == {f"agent-{i}" for i in range(4)}
    assert all(0 < s["agent_uss_mb"][a] <= s["agent_pss_mb"][a] <= s["agent_max_rss_mb"][a] for a in s["agent_pss_mb"])
    for name in pids:
        assert (run_dir / "logs" / f"{name}.log").stat().st_size > 0
    # metrics.csv: one row per control tick, the documented columns first
    with open(run_dir / "metrics.csv") as f:
        rows = list(csv.reader(f))
    assert rows[0][:8] == METRIC_COLUMNS
    assert len(rows) - 1 == s["ticks"]
    assert float(rows[-1][0]) == pytest.approx(s["sim_time_s"])
    flock = [r for r in rows[1:] if r[8] == "flock"]
    assert len(flock) == 150  # 30 s at 5 Hz
    sc = (run_dir / "scenario.json").read_text()
    assert '"d_lim": 10.8' in sc and '"run_id"' in sc
    # who made the run: the world's provenance in the summary, the launcher's in scenario.json (which still loads)
    from zswarm import __version__
    from zswarm.config import from_json

    prov = s["provenance"]
    assert prov["zswarm"] == __version__ and prov["numpy"] == np.__version__ and prov["machine"]["cpu_count"] == os.cpu_count()
    assert json.loads(sc)["provenance"] == prov  # same code, same machine
    assert from_json(sc).agents == 4


#: every random model on: GNSS (default), wind (default), a lossy, jittery, bursty link
ALL_MODELS = ("--wifi-loss", 0.2, "--wifi-delay", 100, "--wifi-jitter", 30, "--wifi-burst", "0.05,0.3", "--wind", 3)


def test_same_seed_twice_gives_the_same_summary(tmp_path):
    summaries = []
    for k in range(2):
        out = tmp_path / f"run{k}"
        res = zswarm("run", "-n", 3, "--seed", 5, "--duration", 8, "--hover", 2, *ALL_MODELS, *COARSE_TERRAIN, "--out", out, "-q")
        assert res.returncode == 0, res.stderr
        summaries.append({k: v for k, v in read_summary(out).items() if k not in WALL_CLOCK_KEYS})
    assert summaries[0] == summaries[1]
    # the process graph flies exactly what the core flies with the brains in process
    from zswarm.config import from_json
    from zswarm.launch.inprocess import run_inprocess

    sc = from_json((tmp_path / "run0" / "scenario.json").read_bytes())
    inproc = tmp_path / "inprocess"
    inproc.mkdir()
    run_inprocess(sc, inproc)
    assert (inproc / "metrics.csv").read_text() == (tmp_path / "run0" / "metrics.csv").read_text()
    assert (inproc / "trajectory.csv").read_text() == (tmp_path / "run0" / "trajectory.csv").read_text()
    # and the seed matters (in process: the same flight as the process graph's, as just shown)
    _, other = run_inprocess(sc.replace(seed=6))
    assert other.min_pair_distance_m != summaries[0]["min_pair_distance_m"]
    assert other.radio_delivered != summaries[0]["radio_delivered"]


def test_2d_mode_holds_a_common_altitude(run_dir):
    res = zswarm(
        "run", "-n", 3, "--mode", "2d", "--duration", 10, "--hover", 2, "--d-des", 4, "--out", run_dir, "-q", *COARSE_TERRAIN
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    s = read_summary(run_dir)
    assert s["mode"] == "2d" and s["complete"]
    assert "min pair distance" in res.stdout
    t_flock = next(e["t"] for e in s["events"] if e["kind"] == "flocking_started")
    rows = list(csv.DictReader(open(run_dir / "trajectory.csv")))
    z = np.array(
        [
            [float(r["z"]) for r in rows if float(r["t"]) == t]
            for t in sorted({float(r["t"]) for r in rows if float(r["t"]) >= t_flock})
        ]
    )
    assert z.shape[0] >= 40 and z.shape[1] == 3
    # the paper's 2-D rule: each follows the highest neighbour, so the flock stays within
    # the dunes' relief of one altitude and never sinks below where flocking started
    assert (z.max(axis=1) - z.min(axis=1)).max() < 1.0
    assert z.min() > z[0].min() - 0.5


@pytest.fixture(scope="module")
def stalled_realtime_run(tmp_path_factory):
    """A real-time run whose world is stopped for 2 s mid-flight (SIGSTOP, as an overloaded
    machine would stall it): (summary, scenario.json, stdout, stderr)."""
    run_dir = tmp_path_factory.mktemp("behind") / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "zswarm.cli.main", "run", "-n", "2", "--pace", "realtime", "--duration", "8", "--hover", "1",
         "--no-record", "--out", str(run_dir), *COARSE_TERRAIN],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert wait_for(
            lambda: (run_dir / "metrics.csv").exists() and len((run_dir / "metrics.csv").read_text().splitlines()) > 15, 90
        )
        world = json.loads((run_dir / "scenario.json").read_text())  # the run is up; find the world's pid
        pid = next(p for p in processes_mentioning(str(run_dir)) if "world" in open(f"/proc/{p}/cmdline").read())
        os.kill(pid, signal.SIGSTOP)
        time.sleep(2.0)
        os.kill(pid, signal.SIGCONT)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    return read_summary(run_dir), world, out, err


def test_realtime_pace_reports_its_real_time_factor(stalled_realtime_run):
    """On the stalled run of the next test (a real-time run of its own took 15 s more)."""
    s, _, _, _ = stalled_realtime_run
    assert s["pace"] == "realtime" and s["complete"]
    # paced by the wall clock: never faster than real time (a loaded machine may be any slower)
    assert 0 < s["real_time_factor"] <= 1.05
    assert s["real_time_factor"] == pytest.approx(s["sim_time_s"] / s["wall_time_s"], abs=2e-3)
    assert s["wall_time_s"] >= s["sim_time_s"] * 0.95


def _survivors(run_dir) -> list[int]:
    """Processes of this run still alive: those naming its folder or its router endpoint."""
    endpoint = json.loads((run_dir / "scenario.json").read_text())["endpoint"]
    return sorted(set(processes_mentioning(str(run_dir)) + processes_mentioning(endpoint)))


def _start_run(run_dir, *extra):
    return subprocess.Popen(
        [sys.executable, "-m", "zswarm.cli.main", "run", "-n", "3", "--duration", "120", "--out", str(run_dir), *map(str, extra)]
        + list(COARSE_TERRAIN),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _wait_for_flight(run_dir, proc):
    assert wait_for(
        lambda: (run_dir / "metrics.csv").exists() and len((run_dir / "metrics.csv").read_text().splitlines()) > 20, 90
    ), proc.stderr.read() if proc.poll() is not None else "no metrics"


def test_world_death_is_reported_and_leaves_no_orphans(run_dir):
    proc = _start_run(run_dir, "-q")
    try:
        _wait_for_flight(run_dir, proc)
        world = [p for p in processes_mentioning(str(run_dir)) if "world" in open(f"/proc/{p}/cmdline").read().split("\0")]
        assert len(world) == 1
        os.kill(world[0], signal.SIGKILL)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1
    assert "world process died" in err and "signal 9" in err
    assert wait_for(lambda: _survivors(run_dir) == [], 15)
    # the metrics written before the crash are readable
    rows = list(csv.reader(open(run_dir / "metrics.csv")))
    assert rows[0][0] == "t" and len(rows) > 20
    # the summary says how it ended (from the world's last periodic record: tests/test_endings.py),
    # and the report says the run did not complete, quoting the world's log
    assert read_summary(run_dir)["ended_by"] == "world_died"
    res = zswarm("report", run_dir)
    assert res.returncode == 0, res.stderr
    md = (run_dir / "report.md").read_text()
    assert md.split("\n\n")[1].startswith("> **This run did not complete**: it ended by `world_died`")
    world_log = (run_dir / "logs" / "world.log").read_text().splitlines()
    assert "Last lines of logs/world.log" in md and world_log[-1] in md
    assert (run_dir / "order.png").exists() and (run_dir / "trajectories_xy.png").exists()


def test_sigterm_to_the_launcher_stops_every_child(run_dir):
    proc = _start_run(run_dir, "-q")
    try:
        _wait_for_flight(run_dir, proc)
        # the launcher, the world, the fork server and its 3 agents name the run folder (the router does not)
        assert len(processes_mentioning(str(run_dir))) == 1 + 1 + 1 + 3
        assert len(_survivors(run_dir)) == 1 + 1 + 1 + 3 + 1 + 1  # and the router and the watcher, by endpoint
        proc.send_signal(signal.SIGTERM)
        proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130
    assert wait_for(lambda: _survivors(run_dir) == [], 15)


def test_a_real_time_run_that_falls_behind_says_so(stalled_realtime_run):
    """The world stopped for 2 s mid-flight: the launcher warns while it runs, the summary
    says how far behind it fell."""
    s, world, out, err = stalled_realtime_run
    # behind by the 2 s it was stopped (a loaded machine may add to it, never more than the flight's wall time)
    assert world["pace"] == "realtime" and 1.5 <= s["realtime_behind_s"] <= s["wall_time_s"]
    assert "behind real time" in err  # said during the run, in the world's own numbers: never more than the summary says
    said = [float(m) for m in re.findall(r"the world is ([0-9.]+) s behind real time", err)]
    assert said and max(said) <= s["realtime_behind_s"] + 0.05, (said, s["realtime_behind_s"])  # (said to 0.1 s)
    assert "real time not kept" in out  # and in the summary


def test_the_summary_waits_for_every_one_of_fifty_agents(run_dir):
    """N = 50 on two cores: every agent's record is in the summary (the launcher waits for
    them with a grace that grows with N), none had to be stopped."""
    res = zswarm(
        "run", "-n", 50, "--duration", 2, "--hover", 1, "--no-record", "--out", run_dir, "-q", *COARSE_TERRAIN, timeout=600
    )
    assert res.returncode == 0, res.stderr[-3000:]
    s = read_summary(run_dir)
    assert s["complete"] and s["agents"] == 50
    assert s["agent_exit_codes"] == {f"agent-{i}": 0 for i in range(50)}
    assert len(s["agent_max_rss_mb"]) == len(s["agent_cpu_s"]) == 50
    assert "agents_stopped" not in s and "agent_records_missing" not in s


def test_an_agent_that_leaves_no_record_makes_the_run_incomplete(run_dir, tmp_path):
    """Agent 1 stops itself (SIGSTOP) at its first flocking instant: it can neither answer
    nor exit. The launcher waits, stops it (SIGKILL in the end), and the summary says whose
    record is missing: complete is false, the exit code 1."""
    law = tmp_path / "stopper.py"
    law.write_text(
        "import os, signal\n"
        "from zswarm.agent.controller import Command, Controller\n"
        "class Stopper(Controller):\n"
        "    def decide(self, obs):\n"
        "        if self.id == 1:\n"
        "            os.kill(os.getpid(), signal.SIGSTOP)\n"
        "        return Command.hold(obs)\n"
    )
    res = zswarm(
        "run", "-n", 3, "--pace", "realtime", "--duration", 3, "--hover", 1, "--no-record",
        "--controller", f"{law}:Stopper", "--out", run_dir, *COARSE_TERRAIN, timeout=300,
    )  # fmt: skip
    assert res.returncode == 1
    s = read_summary(run_dir)
    assert s["complete"] is False and s["agent_records_missing"] == [1] and s["agents_stopped"] == [1]
    assert s["agent_exit_codes"]["agent-1"] == -9 and s["agent_exit_codes"]["agent-0"] == 0
    assert "agent-1" not in s["agent_max_rss_mb"] and len(s["agent_max_rss_mb"]) == 2
    assert "no exit record from agents [1]" in res.stdout and "left no record" in res.stderr


def test_forked_agents_fly_what_execd_agents_fly(tmp_path):
    """--agents-start fork (the default) and exec: the same lockstep summary; forked agents
    are each in a process group of their own, and the fork server never holds a second
    thread (nothing of Zenoh's runtime is copied into a child)."""
    summaries = {}
    for mode in ("exec", "fork"):
        out = tmp_path / mode
        proc = subprocess.Popen(
            [sys.executable, "-m", "zswarm.cli.main", "run", "-n", "4", "--seed", "3", "--duration", "6", "--hover", "1",
             "--no-record", "--agents-start", mode, "--out", str(out), "-q", *COARSE_TERRAIN],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        if mode == "fork":
            log3 = out / "logs" / "agent-3.log"
            assert wait_for(lambda log3=log3: log3.exists() and "up (" in log3.read_text(), 120)
            # the fork server is this launcher's child (its forked agents, keeping its command line, are the server's)
            (z,) = [c for c in child_pids(proc.pid) if "zswarm.launch.zygote" in cmdline(c)]
            assert len(os.listdir(f"/proc/{z}/task")) == 1  # single-threaded while its children fly
            children = [int(c) for c in open(f"/proc/{z}/task/{z}/children").read().split()]
            assert len(children) == 4 and all(os.getpgid(c) == c for c in children)  # each its own group
            assert sorted(open(f"/proc/{c}/comm").read().strip() for c in children) == [f"agent-{i}" for i in range(4)]
        _, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, err
        summaries[mode] = read_summary(out)
    fork, exec_ = summaries["fork"], summaries["exec"]
    assert "zygote" in fork["processes"] and "zygote" not in exec_["processes"]
    flight = {k: v for k, v in fork.items() if k not in WALL_CLOCK_KEYS and k != "provenance"}
    assert flight == {k: v for k, v in exec_.items() if k not in WALL_CLOCK_KEYS and k != "provenance"}
