"""Command-line contract: help, one-line errors with exit code 2."""

import pytest

from conftest import zswarm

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
