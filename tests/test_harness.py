"""The test helpers themselves (tests/conftest.py): a test sees its own processes only."""

import os
import subprocess
import sys

import pytest

from conftest import TAG, child_pids, cmdline, processes_mentioning, wait_for


@pytest.mark.integration
def test_processes_mentioning_sees_this_tests_processes_and_no_other_runs():
    """Two identical command lines, one started as another run on the machine would be
    (another tag): only this test's is found; child_pids finds it as ours too."""
    code = "import time; time.sleep(60)  # zswarm-harness-probe"
    ours = subprocess.Popen([sys.executable, "-c", code])
    theirs = subprocess.Popen([sys.executable, "-c", code], env={**os.environ, TAG: "another-run"})
    try:
        assert wait_for(lambda: processes_mentioning("zswarm-harness-probe") == [ours.pid], 10), processes_mentioning(
            "zswarm-harness-probe"
        )
        assert processes_mentioning("zswarm-harness-probe", "time.sleep(60)") == [ours.pid]
        assert processes_mentioning("zswarm-harness-probe", "not in its command line") == []
        assert {ours.pid, theirs.pid} <= set(child_pids(os.getpid()))
        assert "zswarm-harness-probe" in cmdline(ours.pid)[-1]
    finally:
        for p in (ours, theirs):
            p.kill()
            p.wait()
    assert processes_mentioning("zswarm-harness-probe") == [] and cmdline(ours.pid) == []
