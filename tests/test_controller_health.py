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


class FailsEachItsOwnWay(Controller):
    # agent 0 raises, agent 1 answers NaN, agent 2 asks for a place 1 km away, agent 3
    # thinks for longer than the world waits

    def decide(self, obs):
        if self.id == 0:
            raise RuntimeError("broken law")
        if self.id == 1:
            return Command(np.array([math.nan, 0.0, 5.0]), 0.0)
        if self.id == 2:
            return Command(np.asarray(obs.position) + np.array([1000.0, 0.0, 0.0]), float(obs.heading))
        time.sleep(self.params.get("think_s", 1.0))
        return Command.hold(obs)


class OnceBroken(Controller):
    def decide(self, obs):
        if self.id == 0 and not hasattr(self, "failed"):
            self.failed = True
            raise RuntimeError("once")
        return Command.hold(obs)
"""


def _run(tmp_path, law: str, n: int, *extra):
    (tmp_path / "laws.py").write_text(textwrap.dedent(LAWS))
    out = tmp_path / law
    r = zswarm_cli(
        "run", "-n", str(n), "--duration", "4", "--hover", "1", "--no-record", "--out", str(out),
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
def test_a_controller_that_fails_every_instant_is_exit_4_and_says_so_first(tmp_path):
    """One run, each agent's law failing its own way at every flocking instant: each way is
    counted for its agent, and the run is exit 4 with the summary's first line saying so."""
    extra = ("--tick-timeout", "0.3", "--set", "controller.params.think_s=0.6")
    r, s = _run(tmp_path, "FailsEachItsOwnWay", 4, *extra)
    assert r.returncode == 4, r.stderr
    assert s["complete"] and s["controller_failed"] and s["failed_instant_share"] > 0.9
    instants = s["agent_flock_instants"]
    # 4 s at 5 Hz, each agent; the slow one's UAV is the failsafe's for a while (its instants then are not its law's)
    assert min(instants[:3]) >= 15 and instants[3] >= 5
    errors = s["agent_controller_errors"]
    assert errors["agent-0"] >= instants[0] - 1 and errors["agent-1"] >= instants[1] - 1  # raised; NaN
    assert s["agent_refused_references"][2] >= instants[2] - 1  # 1 km away: the gate refused it
    assert s["agent_missed_instants"][3] >= instants[3] - 2  # too slow: no reference by its next instant
    first = _first_line(r.stdout)
    assert first.startswith("error: the controller failed at") and "exit code 4" in first
    for what in ("raised or gave a non-finite command", "had their reference refused", "went without a reference"):
        assert what in first
    assert "Traceback" not in r.stderr


@pytest.mark.integration
def test_a_controller_that_fails_once_is_a_warning_in_the_first_lines(tmp_path):
    r, s = _run(tmp_path, "OnceBroken", 3)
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
