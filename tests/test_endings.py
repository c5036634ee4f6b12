"""Every way a run ends leaves a summary.json that says how (issue 29, item 3).

Real runs: `zswarm run` as a subprocess (a router, the world, two agents), stopped
mid-flight by a signal, by the death of one of its processes, by a full disk (a small
tmpfs mounted for the test), or killed outright; then the run folder is read back.
"""

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import COARSE_TERRAIN, processes_mentioning, read_summary, require, wait_flocking, wait_for, zswarm

# real runs, all but the last few (records.write on a full tmpfs, the bad --out): started processes
pytestmark = pytest.mark.integration

#: two agents, lockstep, a flight far longer than any test waits: it ends only the way the test ends it
#: (on the coarse terrain: no ending is about the terrain, and the world starts in a tenth of the time)
RUN = ["run", "-n", "2", "--duration", "300", "--hover", "1", "--no-record", *COARSE_TERRAIN]


def _default_sigint() -> None:
    # a suite started in the background inherits SIGINT ignored: give the run a terminal's default
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start(run_dir: Path, *extra: str, env: dict | None = None) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "zswarm.cli.main", *RUN, "--out", str(run_dir), *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_default_sigint,
        env=env,
    )


def _survivors(run_dir: Path) -> list[int]:
    endpoint = json.loads((run_dir / "scenario.json").read_text())["endpoint"]
    return sorted(set(processes_mentioning(str(run_dir)) + processes_mentioning(endpoint)))


def _pid_of(run_dir: Path, role: str) -> int:
    endpoint = json.loads((run_dir / "scenario.json").read_text())["endpoint"]
    pids = [
        p
        for p in set(processes_mentioning(str(run_dir)) + processes_mentioning(endpoint))
        if role in Path(f"/proc/{p}/cmdline").read_bytes().decode(errors="replace").split("\0")
    ]
    assert len(pids) == 1, (role, pids)
    return pids[0]


def _no_traceback(*texts: str) -> None:
    for text in texts:
        assert "Traceback" not in text and "Error:" not in text.replace("error:", ""), text[-3000:]


def _last_progress(out: str) -> str:
    lines = [line for line in out.splitlines() if line.startswith("progress")]
    assert lines, out[-2000:]
    return lines[-1]


def _flown(run_dir: Path) -> float:
    """The sim time of metrics.csv's last complete row [s]."""
    rows = [r for r in (run_dir / "metrics.csv").read_text().splitlines()[1:] if r]
    return float(rows[-1].split(",")[0])


def _stopped_by_a_signal(run_dir: Path, sig: int, ended_by: str) -> None:
    proc = _start(run_dir)
    try:
        wait_flocking(run_dir, proc)
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    _no_traceback(out, err)
    name = "SIGINT" if sig == signal.SIGINT else "SIGTERM"
    assert f"({name}): stopping every process" in err and err.count("stopping every process") == 1, err
    s = read_summary(run_dir)
    assert s["complete"] is False and s["ended_by"] == ended_by, s["ended_by"]
    assert name in s["ended_detail"]
    # everything flown is in it: the world's final record (it was stopped, not killed) and each agent's
    assert s["sim_time_s"] == pytest.approx(_flown(run_dir), abs=0.21) and s["sim_time_s"] > 5.0
    assert s["agent_exit_codes"] == {"agent-0": 0, "agent-1": 0} and "agent_records_missing" not in s
    assert set(s["agent_max_rss_mb"]) == {"agent-0", "agent-1"}
    # the progress ends on where the flight got to and why, not on 100 %
    last = _last_progress(out)
    assert f"ended by {ended_by}" in last and "100 %" not in last, last
    assert f"ended by {ended_by}" in out  # the summary is shown
    assert wait_for(lambda: _survivors(run_dir) == [], 15)
    assert not list(run_dir.rglob("*.tmp"))


def test_sigint_mid_flight_leaves_a_summary_that_says_interrupted(run_dir):
    _stopped_by_a_signal(run_dir, signal.SIGINT, "interrupted")


def test_sigterm_mid_flight_leaves_a_summary_that_says_terminated(run_dir):
    _stopped_by_a_signal(run_dir, signal.SIGTERM, "terminated")


def test_sigint_during_start_up_leaves_a_summary_of_nothing_flown(run_dir):
    proc = _start(run_dir, "-q")
    try:
        assert wait_for(lambda: (run_dir / "scenario.json").exists(), 30)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130 and "interrupted (SIGINT)" in err, err
    _no_traceback(out, err)
    s = read_summary(run_dir)
    assert s["ended_by"] == "interrupted" and s["complete"] is False and s["flight_time_s"] == 0.0
    assert wait_for(lambda: _survivors(run_dir) == [], 15)


def test_a_router_that_dies_mid_flight_leaves_a_summary(run_dir):
    proc = _start(run_dir)
    try:
        wait_flocking(run_dir, proc)
        os.kill(_pid_of(run_dir, "router"), signal.SIGKILL)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1, err
    _no_traceback(out, err)
    assert "router died" in err
    s = read_summary(run_dir)
    assert s["complete"] is False and s["ended_by"] == "router_died" and "exit code -9" in s["ended_detail"]
    assert s["sim_time_s"] > 5.0 and s["ticks"] > 25
    assert "ended by router_died" in _last_progress(out)
    assert wait_for(lambda: _survivors(run_dir) == [], 15)


def test_a_world_killed_hard_leaves_a_summary_from_its_last_periodic_record(run_dir):
    """SIGKILL gives the world no chance to write its record at the end: what it flew up to
    its last periodic record (every 2 s of wall time) is in the summary."""
    record = run_dir / "logs" / "world.record.json"

    def record_in_flight() -> bool:  # a periodic record from well into the flocking
        try:
            r = json.loads(record.read_text())
        except (OSError, ValueError):
            return False
        return r["ended_by"] == "in_flight" and r["flight_time_s"] > 2.0

    proc = _start(run_dir)
    try:
        wait_flocking(run_dir, proc)
        assert wait_for(record_in_flight, 30)
        last = json.loads(record.read_text())
        assert last["complete"] is False
        os.kill(_pid_of(run_dir, "world"), signal.SIGKILL)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1, err
    _no_traceback(out, err)
    assert "world process died (killed by signal 9)" in err
    s = read_summary(run_dir)
    assert s["complete"] is False and s["ended_by"] == "world_died"
    assert "killed by signal 9" in s["ended_detail"]
    # the record it left is at most one period old: at least what that record held
    assert s["sim_time_s"] >= last["sim_time_s"] and s["ticks"] >= last["ticks"] > 10
    assert s["order_steady_state_moving"] is not None and s["flight_time_s"] > 2.0
    assert s["agent_exit_codes"] == {"agent-0": 0, "agent-1": 0}  # stopped with the run, records kept
    assert "ended by world_died" in _last_progress(out)
    assert wait_for(lambda: _survivors(run_dir) == [], 15)
    # the report reads it as a run that did not complete, and says how it ended
    res = zswarm("report", run_dir)
    assert res.returncode == 0, res.stderr
    assert "it ended by `world_died`" in (run_dir / "report.md").read_text()


def test_a_killed_launcher_leaves_what_zswarm_report_rebuilds_the_summary_from(run_dir):
    proc = _start(run_dir, "-q")
    try:
        wait_flocking(run_dir, proc)
        proc.kill()  # SIGKILL: no summary; its children get their parent-death signal
        proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert wait_for(lambda: _survivors(run_dir) == [], 20)
    assert not (run_dir / "summary.json").exists()
    world = json.loads((run_dir / "logs" / "world.record.json").read_text())
    assert world["ended_by"] == "stopped"  # the world's own last word: SIGTERM from the parent-death signal
    res = zswarm("report", run_dir)
    assert res.returncode == 0, res.stderr
    _no_traceback(res.stdout, res.stderr)
    assert "rebuilt" in res.stderr and "launcher_died" in res.stderr
    s = read_summary(run_dir)
    assert s["complete"] is False and s["ended_by"] == "launcher_died" and "rebuilt by zswarm report" in s["ended_detail"]
    assert s["sim_time_s"] == world["sim_time_s"] and s["sim_time_s"] > 5.0
    # the agents' records are merged in as the launcher would have
    assert s["agent_exit_codes"] == {"agent-0": 0, "agent-1": 0}
    assert set(s["rejected_by_process"]) == {"world", "agent-0", "agent-1"}
    assert "it ended by `launcher_died`" in (run_dir / "report.md").read_text()


def test_zswarm_report_does_not_rebuild_the_summary_of_a_run_still_going(run_dir):
    proc = _start(run_dir, "-q")
    try:
        wait_flocking(run_dir, proc)
        res = zswarm("report", run_dir)
        assert res.returncode == 0, res.stderr
        assert "still going" in res.stderr and not (run_dir / "summary.json").exists()
        proc.send_signal(signal.SIGTERM)
        proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert read_summary(run_dir)["ended_by"] == "terminated"


@pytest.fixture
def small_disk(tmp_path):
    """A 96 kB tmpfs: a run fills it within seconds of flight."""
    require("a small tmpfs (mount)", tools=("mount", "umount"), root=True)
    mnt = tmp_path / "disk"
    mnt.mkdir()
    res = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=96k", "tmpfs", str(mnt)], capture_output=True, text=True)
    assert res.returncode == 0, f"mounting a tmpfs needs root: {res.stderr}"
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=True)


def test_a_full_disk_is_one_line_and_the_summary_on_the_terminal(small_disk):
    run_dir = small_disk / "run"
    proc = _start(run_dir)
    try:
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1, err
    _no_traceback(out, err)
    assert "is full" in err and re.search(r"could not write \S+summary\.json: No space left on device", err), err
    assert all(len(line) < 300 for line in err.splitlines())
    # the summary that could not be written is on stdout, whole
    text = out[out.index("\n{\n") + 1 :]
    s = json.loads(text)
    assert s["complete"] is False and s["ended_by"] == "disk_full" and s["sim_time_s"] > 5.0
    last = _last_progress(out)
    assert "ended by disk_full" in last and "100 %" not in last
    assert not (run_dir / "summary.json").exists() and not list(run_dir.rglob("*.tmp"))
    # the world said why in its log, and left no traceback there either
    log = (run_dir / "logs" / "world.log").read_text()
    assert "is full" in log and "Traceback" not in log
    assert wait_for(lambda: _survivors(run_dir) == [], 15)


def test_a_record_that_does_not_fit_leaves_the_old_one_and_no_tmp(small_disk):
    from zswarm import records
    from zswarm.config import Scenario
    from zswarm.launch.launcher import empty_summary

    path = small_disk / "summary.json"
    summary = empty_summary(Scenario().replace(agents=3))
    records.write(path, summary)
    before = path.read_bytes()
    filler = small_disk / "filler"
    with open(filler, "wb", buffering=0) as f:  # the disk, full
        try:
            while True:
                f.write(b"\0" * 4096)
        except OSError:
            pass
    with pytest.raises(OSError) as e:
        records.write(path, summary)
    assert e.value.errno == 28
    assert path.read_bytes() == before and not list(small_disk.glob("*.tmp"))


def test_an_unwritable_out_is_one_line_exit_2(tmp_path):
    for out in ("/proc/x", "/proc/self/x/y"):
        res = zswarm(*RUN, "--out", out, timeout=60)
        assert res.returncode == 2, res.stderr
        assert len(res.stderr.strip().splitlines()) == 1 and "Traceback" not in res.stderr, res.stderr
        assert res.stderr.startswith("zswarm: error: --out") and "cannot make the run folder" in res.stderr


def _viewer_pids(port: str) -> list[int]:
    return processes_mentioning(f"--web-viewer-port {port}")


def _start_viewing(run_dir: Path, *extra: str) -> tuple[subprocess.Popen, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}  # the web viewer, on 127.0.0.1
    proc = _start(run_dir, "--view", *extra, env=env)
    assert proc.stdout is not None
    line = proc.stdout.readline()
    m = re.match(r"live view: http://127\.0\.0\.1:(\d+)/", line)
    assert m, line + (proc.stderr.read() if proc.poll() is not None and proc.stderr else "")
    assert wait_for(lambda: _viewer_pids(m.group(1)), 20)
    return proc, m.group(1)


def test_sigterm_after_a_viewed_run_stops_the_viewer(run_dir):
    proc, port = _start_viewing(run_dir, "--duration", "2")
    try:
        assert proc.stdout is not None
        while "the viewer keeps running" not in (line := proc.stdout.readline()):
            assert line, "the run ended without waiting for its viewer"
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err  # the run had completed; SIGTERM only closed the viewer
    assert read_summary(run_dir)["complete"] is True
    assert wait_for(lambda: _viewer_pids(port) == [], 15), _viewer_pids(port)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_a_viewed_run_stopped_mid_flight_takes_its_viewer_with_it(run_dir, sig):
    proc, port = _start_viewing(run_dir)
    try:
        wait_flocking(run_dir, proc)
        proc.send_signal(sig)
        proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == (130 if sig == signal.SIGTERM else -signal.SIGKILL)
    assert wait_for(lambda: _viewer_pids(port) == [], 15), _viewer_pids(port)
    assert wait_for(lambda: _survivors(run_dir) == [], 15)
    time.sleep(0.1)
