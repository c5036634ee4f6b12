"""Command-line contract: help, one-line errors with exit code 2."""

import subprocess
import sys

import pytest

from conftest import read_summary, zswarm

pytestmark = pytest.mark.integration


def test_help_lists_the_commands_and_flocking_options():
    res = zswarm("--help")
    assert res.returncode == 0
    for cmd in ("run", "world", "agent", "router"):
        assert cmd in res.stdout
    run_help = zswarm("run", "--help").stdout
    for opt in (
        "--agents",
        "--duration",
        "--seed",
        "--mode",
        "--pace",
        "--out",
        "--b-s",
        "--kappa1",
        "--kappa2",
        "--kappa3",
        "--alpha",
        "--epsilon",
        "--d-des",
        "--lambda",
        "--gamma",
        "--h-limit",
        "--d-lim",
    ):
        assert opt in run_help


@pytest.mark.parametrize(
    "args",
    [
        ["--id", "-1", "--scenario", "x.json", "--connect", "tcp/127.0.0.1:1"],
        ["--id", "2"],
        ["--id", "x", "--connect", "tcp/127.0.0.1:1"],
        ["--id", "2", "--connect", "tcp/127.0.0.1:1"],  # neither --scenario nor --run
    ],
)
def test_the_light_agent_entry_point_rejects_bad_input_in_one_line(args, tmp_path):
    import subprocess
    import sys

    res = subprocess.run([sys.executable, "-m", "zswarm.agent", *args], capture_output=True, text=True, cwd=tmp_path)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("zswarm: error:"), res.stderr


@pytest.mark.parametrize(
    "args",
    [
        ["run", "-n", "0"],
        ["run", "--duration", "-1"],
        ["run", "--bogus"],
        ["run", "--mode", "4d"],
        ["run", "--gamma", "1.5"],
        ["run", "--d-des", "-2"],
        ["run", "--seed", "x"],
        ["agent", "--id", "-1", "--connect", "tcp/127.0.0.1:1"],
    ],
)
def test_bad_input_is_one_line_and_exit_2(args, tmp_path):
    res = zswarm(*args, "--out", tmp_path / "never") if args[0] == "run" else zswarm(*args)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("zswarm: error:"), res.stderr
    assert "Traceback" not in res.stderr
    assert not (tmp_path / "never").exists()


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--wifi-loss", "1.5"], "--wifi-loss: expected float <= 1.0, got 1.5"),
        (["--wifi-partition", "0,1|1,2"], "two groups"),
        (["--set", "wifi.los=0.2"], "did you mean 'loss'"),
        (["--set", "wifi.loss=lots"], "--set wifi.loss: wifi.loss: expected float, got 'lots'"),
        (["--set", "nonsense"], "section.key=VALUE"),
        (["--gamma", "1.5"], "--gamma"),
    ],
)
def test_bad_flags_name_the_flag(args, needle, tmp_path):
    res = zswarm("run", "-n", 3, *args, "--out", tmp_path / "never")
    assert res.returncode == 2 and needle in res.stderr and len(res.stderr.strip().splitlines()) == 1, res.stderr


def test_a_scenario_file_that_is_not_utf8_is_one_line_exit_2(tmp_path):
    f = tmp_path / "bin.toml"
    f.write_bytes(b"\xff\xfe\x00")
    res = zswarm("run", f, "--out", tmp_path / "never")
    assert res.returncode == 2 and "not UTF-8" in res.stderr and "Traceback" not in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_schema_command_prints_the_json_schema(tmp_path):
    import json

    res = zswarm("schema")
    assert res.returncode == 0
    s = json.loads(res.stdout)
    assert s["title"] == "zswarm scenario" and "Scenario" in s["$defs"]
    assert s["$defs"]["WifiParams"]["properties"]["loss"]["maximum"] == 1
    assert zswarm("schema", "-o", tmp_path / "s.json").returncode == 0
    assert json.loads((tmp_path / "s.json").read_text()) == s


def test_set_reaches_scenario_json(tmp_path):
    import json

    out = tmp_path / "run"
    res = zswarm(
        "run",
        "-n",
        3,
        "--duration",
        5,
        "--hover",
        1,
        "--set",
        "wifi.loss=0.2",
        "--set",
        "uvdar.max_range=10",
        "--set",
        "flocking.lambda=2",
        "--out",
        out,
        "-q",
    )
    assert res.returncode == 0, res.stderr
    sc = json.loads((out / "scenario.json").read_text())
    assert sc["wifi"]["loss"] == 0.2 and sc["uvdar"]["max_range"] == 10 and sc["flocking"]["lam"] == 2
    assert sc["flocking"]["d_lim"] == 12.0
    s = json.loads((out / "summary.json").read_text())
    assert 0.1 < s["radio_loss_measured"] < 0.35  # the loss took effect
    # every agent left its exit record, and the launcher read them
    assert set(s["agent_max_rss_mb"]) == {"agent-0", "agent-1", "agent-2"}
    assert s["rejected_by_process"] == {"world": 0, "agent-0": 0, "agent-1": 0, "agent-2": 0}


def test_a_fault_after_the_end_of_the_run_is_refused_or_reported(tmp_path):
    r = zswarm("run", "-n", "3", "--duration", "160", "--fault", "t=300 kill agent=2", "--out", str(tmp_path / "never"))
    assert r.returncode == 2 and "would never happen" in r.stderr and "t=200 s" in r.stderr
    assert "Traceback" not in r.stderr and not (tmp_path / "never").exists()
    # possible in principle (a slow take-off), but this run ends first: done, and said so
    out = tmp_path / "late"
    r = zswarm(
        "run",
        "-n",
        "2",
        "--duration",
        "2",
        "--hover",
        "1",
        "--no-record",
        "-q",
        "--out",
        str(out),
        "--fault",
        "t=30 kill agent=1",
    )
    assert r.returncode == 0, r.stderr
    assert "before 1 scripted fault(s): t=30 kill agent=1" in r.stderr
    s = read_summary(out)
    assert s["faults_not_done"] == ["t=30 kill agent=1"] and s["agent_exit_codes"]["agent-1"] == 0


def _progress_on_a_terminal(args: list[str], columns: int) -> str:
    """What `zswarm ARGS` shows on a pseudo-terminal ``columns`` wide (escape codes removed)."""
    import fcntl
    import os
    import re
    import struct
    import subprocess
    import sys
    import termios

    master, slave = os.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, columns, 0, 0))
    proc = subprocess.Popen([sys.executable, "-m", "zswarm.cli.main", *args], stdin=slave, stdout=slave, stderr=slave)
    os.close(slave)
    chunks = []
    while True:
        try:
            data = os.read(master, 65536)
        except OSError:  # EIO: the terminal's other end is closed
            break
        if not data:
            break
        chunks.append(data)
    os.close(master)
    assert proc.wait(timeout=120) == 0
    return re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", b"".join(chunks).decode(errors="replace"))


def test_progress_bar_on_a_terminal_fits_80_columns_and_says_what_ends_the_run(tmp_path):
    out = tmp_path / "run"
    text = _progress_on_a_terminal(["run", "-n", "2", "--duration", "6", "--hover", "1", "--no-record", "--out", str(out)], 120)
    bars = [p for line in text.split("\n") for p in line.split("\r") if p.startswith("sim ")]
    assert bars and max(len(b) for b in bars) <= 80
    # a border can end the run before its longest time: no share, no time left, the rule instead
    assert all("until the border or " in b and "%" not in b and " left" not in b for b in bars), bars
    rtf = read_summary(out)["real_time_factor"]
    assert f"x{rtf:.1f}" in bars[-1]  # the last figure is the summary's


def _progress_lines(r) -> list[str]:
    assert r.returncode == 0, r.stderr
    assert "\r" not in r.stdout and "\r" not in r.stderr
    return [line for line in r.stdout.splitlines() if line.startswith("progress")]


def _sim(line: str) -> float:
    return float(line.split("sim ")[1].split()[0])


def test_progress_off_a_terminal_is_a_line_every_10_percent_of_the_longest_time(tmp_path):
    out = tmp_path / "run"
    lines = _progress_lines(zswarm("run", "-n", "2", "--duration", "6", "--hover", "1", "--no-record", "--out", str(out)))
    s = read_summary(out)
    # every row of metrics.csv is read (not only the last at each poll): each 10 % gets its line,
    # then the end's, which says how the run ended; with a border, no share and no time left
    assert len(lines) == 10 and all(line.startswith("progress: sim ") for line in lines[:-1]), lines
    assert all("until the border or " in line and " left" not in line and "%" not in line for line in lines), lines
    assert lines[-1].startswith("progress done: ") and "the longest time flown" in lines[-1], lines[-1]
    sim = [_sim(line) for line in lines]
    assert sim == sorted(sim) and sim[-1] == s["sim_time_s"]
    assert f"x{s['real_time_factor']:.1f} real time" in lines[-1]


def test_progress_without_a_border_shows_the_share_and_the_time_left(tmp_path):
    out = tmp_path / "run"
    r = zswarm(
        "run", "-n", "2", "--duration", "6", "--hover", "1", "--no-record", "--set", "arena.polygon_m=[]", "--out", str(out)
    )
    lines = _progress_lines(r)
    assert [int(line.split()[1]) for line in lines[:-1]] == list(range(10, 100, 10)), lines
    assert all(" of " in line and "until the border" not in line for line in lines), lines
    assert lines[-1].startswith("progress done: ") and _sim(lines[-1]) == read_summary(out)["sim_time_s"]


def test_a_closed_stdout_does_not_stop_the_run(tmp_path):
    out = tmp_path / "run"
    cmd = f"{sys.executable} -m zswarm.cli.main run -n 2 --duration 4 --hover 1 --no-record --out {out} | head -n 1"
    r = subprocess.run(["bash", "-c", f"set -o pipefail; {cmd}"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr  # the launcher's own exit code, through pipefail
    assert len(r.stdout.splitlines()) == 1
    s = read_summary(out)
    assert s["complete"] and (out / "metrics.csv").stat().st_size > 0 and (out / "trajectory.csv").exists()
