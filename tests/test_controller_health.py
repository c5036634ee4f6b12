"""A controller that fails is not a success: real runs of laws that raise, answer NaN, ask
for a place 1 km away or think for seconds are exit code 4 with the summary's first line
saying so; one that fails once is a warning in the first lines; the counts are pure."""

import textwrap

import pytest

from zswarm.world.verdict import CONTROLLER_FAILED_MAX_SHARE, failed_share

from conftest import read_summary
from conftest import zswarm as zswarm_cli

LAWS = """
import math
import time

import numpy as np

from zswarm.agent.controller import Command, Controller


class Raises(Controller):
    def decide(self, obs):
        raise RuntimeError("broken law")


class NaN(Controller):
    def decide(self, obs):
        return Command(np.array([math.nan, 0.0, 5.0]), 0.0)


class FarAway(Controller):
    def decide(self, obs):
        return Command(np.asarray(obs.position) + np.array([1000.0, 0.0, 0.0]), float(obs.heading))


class Slow(Controller):
    def decide(self, obs):
        time.sleep(self.params.get("think_s", 1.0))
        return Command.hold(obs)


class OnceBroken(Controller):
    def decide(self, obs):
        if self.id == 0 and not hasattr(self, "failed"):
            self.failed = True
            raise RuntimeError("once")
        return Command.hold(obs)
"""


def _run(tmp_path, law: str, *extra):
    (tmp_path / "laws.py").write_text(textwrap.dedent(LAWS))
    out = tmp_path / law
    r = zswarm_cli(
        "run", "-n", "3", "--duration", "4", "--hover", "1", "--no-record", "--out", str(out),
        "--controller", f"laws:{law}", *extra, cwd=tmp_path,
    )  # fmt: skip
    return r, read_summary(out)


def _first_line(stdout: str) -> str:
    """The summary's first line (it opens with an empty line; its header follows what comes first)."""
    lines = stdout.splitlines()
    start = max(i for i, line in enumerate(lines) if not line.strip() and i < lines.index(_header(lines)))
    return lines[start + 1]


def _header(lines: list[str]) -> str:
    return next(line for line in lines if line.startswith("zswarm run summary"))


@pytest.mark.integration
@pytest.mark.parametrize(
    ("law", "extra", "what"),
    [
        ("Raises", (), "raised or gave a non-finite command"),
        ("NaN", (), "raised or gave a non-finite command"),
        ("FarAway", (), "had their reference refused"),
        ("Slow", ("--tick-timeout", "0.3", "--set", "controller.params.think_s=0.6"), "went without a reference"),
    ],
)
def test_a_controller_that_fails_every_instant_is_exit_4_and_says_so_first(tmp_path, law, extra, what):
    r, s = _run(tmp_path, law, *extra)
    assert r.returncode == 4, r.stderr
    assert s["complete"] and s["controller_failed"] and s["failed_instant_share"] > 0.9
    first = _first_line(r.stdout)
    assert first.startswith("error: the controller failed at") and what in first and "exit code 4" in first
    assert "Traceback" not in r.stderr


@pytest.mark.integration
def test_a_controller_that_fails_once_is_a_warning_in_the_first_lines(tmp_path):
    r, s = _run(tmp_path, "OnceBroken")
    assert r.returncode == 0, r.stderr
    assert s["controller_errors"] == 1 and not s["controller_failed"]
    assert 0 < s["failed_instant_share"] < CONTROLLER_FAILED_MAX_SHARE
    assert _first_line(r.stdout).startswith("warning: the controller failed at")


def test_the_failed_share_counts_each_instant_once():
    assert failed_share([0, 0], [0, 0], [0, 0], [0, 0]) is None
    assert failed_share([10, 0], [0, 0], [0, 0], [10, 10]) == 0.5
    # a held UAV's reference refused too is still one failed instant
    assert failed_share([10, 0], [0, 0], [10, 0], [10, 10]) == 0.5
    assert failed_share([1, 0], [1, 0], [0, 1], [20, 20]) == pytest.approx(3 / 40)
