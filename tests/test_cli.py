"""Command-line contract: help, one-line errors with exit code 2."""

import pytest

from conftest import zswarm


def test_help_lists_the_commands_and_flocking_options():
    res = zswarm("--help")
    assert res.returncode == 0
    for cmd in ("run", "world", "agent", "router"):
        assert cmd in res.stdout
    run_help = zswarm("run", "--help").stdout
    for opt in ("--agents", "--duration", "--seed", "--mode", "--pace", "--out", "--b-s", "--kappa1", "--kappa2",
                "--kappa3", "--alpha", "--epsilon", "--d-des", "--lambda", "--gamma", "--h-limit", "--d-lim"):
        assert opt in run_help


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
