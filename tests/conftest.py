"""Helpers for tests that start real zswarm processes."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT_DIR = Path(__file__).resolve().parent.parent


def zswarm(*args, timeout=300, **kw) -> subprocess.CompletedProcess:
    """Run the real CLI in a child process."""
    return subprocess.run(
        [sys.executable, "-m", "zswarm.cli.main", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        **kw,
    )


def read_summary(run_dir: Path) -> dict:
    return json.loads((Path(run_dir) / "summary.json").read_text())


def processes_mentioning(token: str) -> list[int]:
    """PIDs of live processes whose command line contains ``token`` (zombies excluded)."""
    pids = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit() or int(d.name) == os.getpid():
            continue
        try:
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            state = (d / "stat").read_text().split(")")[-1].split()[0]
        except OSError:
            continue
        if token in cmd and state != "Z":
            pids.append(int(d.name))
    return pids


def wait_for(predicate, timeout: float, interval: float = 0.1) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(interval)
    return predicate()


@pytest.fixture
def run_dir(tmp_path):
    return tmp_path / "run"


__all__ = ["zswarm", "read_summary", "processes_mentioning", "wait_for", "signal"]


def wait_flocking(run_dir: Path, proc: subprocess.Popen, timeout: float = 90) -> None:
    """Wait until a run's metrics.csv shows the flocking phase (a run started with Popen)."""

    def flocking():
        p = Path(run_dir) / "metrics.csv"
        return p.exists() and ",flock," in p.read_text()

    assert wait_for(flocking, timeout), proc.stderr.read() if proc.poll() is not None and proc.stderr else "no flocking"
