"""Command-line contract: help, one-line errors with exit code 2."""

import subprocess
import sys

import pytest

from conftest import COARSE_TERRAIN, ROOT_DIR, read_summary, zswarm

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
    assert s["$defs"]["Scenario"]["properties"]["sensors"]["properties"]["barometer"] == {"$ref": "#/$defs/BarometerParams"}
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
        *COARSE_TERRAIN,
        "--out",
        out,
        "-q",
    )
    assert res.returncode == 0, res.stderr
    sc = json.loads((out / "scenario.json").read_text())
    assert sc["wifi"]["loss"] == 0.2 and sc["uvdar"]["max_range"] == 10 and sc["flocking"]["lam"] == 2
    assert sc["terrain"]["resolution_m"] == 4.0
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
    run = ["run", "-n", "2", "--duration", "6", "--hover", "1", "--no-record", *COARSE_TERRAIN, "--out", str(out)]
    text = _progress_on_a_terminal(run, 120)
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
    lines = _progress_lines(
        zswarm("run", "-n", "2", "--duration", "6", "--hover", "1", "--no-record", *COARSE_TERRAIN, "--out", str(out))
    )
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
        "run", "-n", "2", "--duration", "6", "--hover", "1", "--no-record", "--set", "arena.polygon_m=[]", *COARSE_TERRAIN,
        "--out", str(out),
    )  # fmt: skip
    lines = _progress_lines(r)
    assert [int(line.split()[1]) for line in lines[:-1]] == list(range(10, 100, 10)), lines
    assert all(" of " in line and "until the border" not in line for line in lines), lines
    assert lines[-1].startswith("progress done: ") and _sim(lines[-1]) == read_summary(out)["sim_time_s"]


def test_a_closed_stdout_does_not_stop_the_run(tmp_path):
    out = tmp_path / "run"
    cmd = f"{sys.executable} -m zswarm.cli.main run -n 2 --duration 4 --hover 1 --no-record {' '.join(COARSE_TERRAIN)} --out {out} | head -n 1"
    r = subprocess.run(["bash", "-c", f"set -o pipefail; {cmd}"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr  # the launcher's own exit code, through pipefail
    assert len(r.stdout.splitlines()) == 1
    s = read_summary(out)
    assert s["complete"] and (out / "metrics.csv").stat().st_size > 0 and (out / "trajectory.csv").exists()


# --- run folders, scenario files, missing extras (issue 31) ------------------------------------

TINY = ["-n", "2", "--duration", "2", "--hover", "1", "--no-record", "-q", *COARSE_TERRAIN]


def _one_line_error(r) -> str:
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and lines[0].startswith("zswarm: error:"), r.stderr
    assert "Traceback" not in r.stderr
    return lines[0]


def test_a_run_folder_is_refused_again_and_replaced_with_overwrite(tmp_path):
    import json

    out = tmp_path / "run"
    assert zswarm("run", *TINY, "--out", out).returncode == 0
    first = json.loads((out / "scenario.json").read_text())["run_id"]
    line = _one_line_error(zswarm("run", *TINY, "--out", out))
    assert "exists and is not empty" in line and "--overwrite" in line
    r = zswarm("run", *TINY, "--seed", "2", "--out", out, "--overwrite")
    assert r.returncode == 0, r.stderr
    assert json.loads((out / "scenario.json").read_text())["run_id"] != first and read_summary(out)["seed"] == 2
    # a folder that holds no run is never emptied, with or without --overwrite
    notes = tmp_path / "notes"
    notes.mkdir()
    (notes / "todo.txt").write_text("mine")
    assert "not a zswarm run folder" in _one_line_error(zswarm("run", *TINY, "--out", notes, "--overwrite"))
    assert (notes / "todo.txt").read_text() == "mine"


def test_a_bad_value_in_the_file_is_refused_though_a_flag_replaces_it(tmp_path):
    f = tmp_path / "nine.toml"
    f.write_text('agents = "nine"\n')
    alone = _one_line_error(zswarm("run", f, "--out", tmp_path / "never"))
    assert alone == f"zswarm: error: {f}: agents: expected int, got 'nine'"
    assert _one_line_error(zswarm("run", f, "-n", "3", "--out", tmp_path / "never")) == alone
    assert not (tmp_path / "never").exists()


def test_zswarm_run_flies_the_scenario_json_zswarm_scenario_wrote(tmp_path):
    import json

    toml = ROOT_DIR / "scenarios" / "desert-gnss.toml"
    flags = ["-n", "2", "--duration", "2", "--hover", "1", "--no-record", "--seed", "3", *COARSE_TERRAIN]
    r = zswarm("scenario", toml, *flags, "--run", "abc", "-o", tmp_path / "x.json")
    assert r.returncode == 0, r.stderr
    for name, args in (("from-toml", [toml, *flags]), ("from-json", [tmp_path / "x.json"])):
        r = zswarm("run", *args, "-q", "--out", tmp_path / name)
        assert r.returncode == 0, r.stderr

    def settings(path):  # the tree without what is the run's own
        sc = json.loads(path.read_text())
        return {k: v for k, v in sc.items() if k not in ("run_id", "endpoint", "view_url", "provenance")}

    flown = settings(tmp_path / "from-json" / "scenario.json")
    assert flown == settings(tmp_path / "from-toml" / "scenario.json") == settings(tmp_path / "x.json")
    a, b = read_summary(tmp_path / "from-toml"), read_summary(tmp_path / "from-json")
    for key in (
        "agents",
        "seed",
        "sensing",
        "mode",
        "duration_s",
        "ticks",
        "sim_time_s",
        "order_steady_state",
        "min_pair_distance_m",
    ):
        assert a[key] == b[key], key  # lockstep: the same scenario flies the same flight
    # a flag over the JSON file: its derived values follow (the terrain's seed is the run's)
    r = zswarm("scenario", tmp_path / "x.json", "--seed", "7")
    assert r.returncode == 0 and json.loads(r.stdout)["terrain"]["seed"] == 7


def _hiding(tmp_path, *modules: str) -> dict:
    """An environment in which ``modules`` are not installed, for this process's children: a
    sitecustomize on PYTHONPATH whose import hook refuses them (as a missing package does)."""
    import os

    site = tmp_path / "hide"
    site.mkdir(exist_ok=True)
    (site / "sitecustomize.py").write_text(
        "import sys\n"
        f"HIDDEN = {set(modules)!r}\n"
        "class Hide:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.partition('.')[0] in HIDDEN:\n"
        "            raise ModuleNotFoundError(f'No module named {name!r}', name=name)\n"
        "sys.meta_path.insert(0, Hide())\n"
    )
    return {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(site), os.environ.get("PYTHONPATH")]))}


@pytest.mark.parametrize(
    "hidden, flag, extra",
    [
        ("matplotlib", "--report", "zswarm[report]"),
        ("rerun", "--view", "zswarm[viz]"),
        ("rosbags", "--ros2", "zswarm[ros2]"),
        ("xxhash", "--ros2", "zswarm[ros2]"),
    ],
)
def test_a_missing_extra_is_named_before_the_flight(tmp_path, hidden, flag, extra):
    import time

    out = tmp_path / "never"
    t0 = time.monotonic()
    r = zswarm("run", "-n", "2", "--duration", "30", "--out", out, flag, env=_hiding(tmp_path, hidden))
    line = _one_line_error(r)
    assert f"pip install '{extra}'" in line and hidden in line
    assert not out.exists() and time.monotonic() - t0 < 20  # nothing made, nothing flown (30 s of flight would be more)


def test_without_rerun_a_run_says_up_front_that_it_records_nothing(tmp_path):
    out = tmp_path / "run"
    r = zswarm(
        "run", "-n", "2", "--duration", "2", "--hover", "1", "-q", *COARSE_TERRAIN, "--out", out, env=_hiding(tmp_path, "rerun")
    )
    assert r.returncode == 0, r.stderr
    assert "warning: rerun-sdk is not installed: no recording.rrd (pip install 'zswarm[record]'" in r.stderr.splitlines()[0]
    assert read_summary(out)["complete"] and not (out / "recording.rrd").exists()
    r = zswarm("run", *TINY, "--out", tmp_path / "quiet", env=_hiding(tmp_path, "rerun"))
    assert r.returncode == 0 and "rerun" not in r.stderr  # --no-record: nothing to say


def test_zswarm_report_and_the_env_name_their_extra(tmp_path):
    r = zswarm("report", tmp_path, env=_hiding(tmp_path, "matplotlib"))
    assert "pip install 'zswarm[report]'" in _one_line_error(r)
    code = "from zswarm.env import SwarmParallelEnv"
    for hidden in ("pettingzoo", "gymnasium"):
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=_hiding(tmp_path, hidden))
        assert r.returncode == 1 and f"ImportError: zswarm.env needs {hidden}" in r.stderr and "zswarm[rl]" in r.stderr
    r = subprocess.run(
        [sys.executable, str(ROOT_DIR / "examples" / "rl_random_policy.py"), "--out", str(tmp_path / "rl")],
        capture_output=True, text=True, env=_hiding(tmp_path, "pettingzoo"),
    )  # fmt: skip
    assert r.returncode == 2 and r.stderr.strip().splitlines() == [
        "error: zswarm.env needs pettingzoo (No module named 'pettingzoo'): pip install 'zswarm[rl]'"
    ]
