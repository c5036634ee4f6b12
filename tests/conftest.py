"""Helpers for tests that start real zswarm processes, the markers, and what a test may need.

Markers: every test is exactly one of ``unit`` (starts no process, flies at most a few
simulated seconds in process: ``python -m pytest -q -m unit``, about a minute) and
``integration`` (starts processes, or flies longer); ``containers`` ones are integration too.
A test not marked ``integration`` is ``unit``; one marked both is a collection error, and a
``unit`` test that starts a process fails (mark it ``integration``).

What a test needs beyond the Python packages (``require``): a tool or root it cannot do
without skips with one line naming it, unless ``ZSWARM_REQUIRE_TOOLS=1`` (``.ci/run``),
where that is a failure.

Every process a test starts carries ``ZSWARM_TEST_TAG`` in its environment (children
inherit it): :func:`processes_mentioning` sees only the current test's processes, never
another run's on the same machine."""

import importlib.util
import itertools
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

ROOT_DIR = Path(__file__).resolve().parent.parent

#: set to 1 (CI) and a test that lacks a tool or root fails instead of skipping
REQUIRE_TOOLS = "ZSWARM_REQUIRE_TOOLS"
#: the environment variable naming the test a process was started by
TAG = "ZSWARM_TEST_TAG"
_SESSION_TAG = f"{os.getpid()}-{uuid.uuid4().hex[:12]}"
os.environ[TAG] = _SESSION_TAG  # module- and session-scoped fixtures start their processes with this one
_test_number = itertools.count(1)

#: for a test that is not about the terrain: the same 400 m square of dunes sampled every 4 m
#: (101² heights) instead of every 1 m (401²). The world builds the fine one in seconds (its
#: heights one ``math.sin`` at a time, then Bullet's heightfield), most of a short run's start-up;
#: the coarse one in a tenth of a second. The extent, the arena and the reference gate are the same.
#: ``COARSE_TERRAIN`` as ``zswarm run`` flags, ``COARSE_TERRAIN_SET`` for ``Scenario.load``/``replace``.
COARSE_TERRAIN = ("--set", "terrain.resolution_m=4")
COARSE_TERRAIN_SET = {"terrain.resolution_m": 4.0}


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


def _ours(d: Path) -> bool:
    """Was process ``d`` (a /proc entry) started by the current test (or by a module-scoped fixture)?"""
    env = (d / "environ").read_bytes().split(b"\0")
    tag = os.environ.get(TAG, _SESSION_TAG)
    return f"{TAG}={tag}".encode() in env or f"{TAG}={_SESSION_TAG}".encode() in env


def processes_mentioning(token: str, *more: str) -> list[int]:
    """PIDs of live processes of the current test whose command line contains ``token``
    (and each of ``more``); zombies excluded, and processes of other tests or other runs
    on the machine (they do not carry this test's ``ZSWARM_TEST_TAG``)."""
    pids = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit() or int(d.name) == os.getpid():
            continue
        try:
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            state = (d / "stat").read_text().split(")")[-1].split()[0]
            if state == "Z" or not all(t in cmd for t in (token, *more)) or not _ours(d):
                continue
        except OSError:
            continue
        pids.append(int(d.name))
    return pids


def child_pids(pid: int) -> list[int]:
    """PIDs of the live children of process ``pid`` (their parent in /proc/<child>/stat)."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            out.append(int(d.name))
    return out


def cmdline(pid: int) -> list[str]:
    """Process ``pid``'s arguments ([] once it is gone)."""
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace").split("\0")[:-1]
    except OSError:
        return []


def wait_for(predicate, timeout: float, interval: float = 0.1) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(interval)
    return predicate()


def tool(name: str) -> str | None:
    """The command ``name`` on PATH or beside this interpreter (a venv's, not activated), or None."""
    return shutil.which(name) or shutil.which(name, path=os.path.dirname(sys.executable))


def require(
    why: str,
    *,
    tools: tuple[str, ...] = (),
    modules: tuple[str, ...] = (),
    root: bool = False,
    given: dict[str, bool] | None = None,
) -> None:
    """Skip the test in one line naming what is missing for ``why`` (a command on PATH, an
    importable module, root, or any of ``given``'s names whose value is False), or fail
    when ``ZSWARM_REQUIRE_TOOLS=1``."""
    missing = [t for t in tools if tool(t) is None]
    missing += [f"the Python module {m}" for m in modules if importlib.util.find_spec(m) is None]
    if root and os.geteuid() != 0:
        missing.append("root")
    missing += [name for name, ok in (given or {}).items() if not ok]
    if not missing:
        return
    msg = f"{why} needs {', '.join(missing)}"
    if os.environ.get(REQUIRE_TOOLS) == "1":
        pytest.fail(f"{msg} ({REQUIRE_TOOLS}=1: required here)", pytrace=False)
    pytest.skip(msg)


@pytest.fixture
def run_dir(tmp_path):
    return tmp_path / "run"


def wait_flocking(run_dir: Path, proc: subprocess.Popen, timeout: float = 90) -> None:
    """Wait until a run's metrics.csv shows the flocking phase (a run started with Popen)."""

    def flocking():
        p = Path(run_dir) / "metrics.csv"
        return p.exists() and ",flock," in p.read_text()

    assert wait_for(flocking, timeout), proc.stderr.read() if proc.poll() is not None and proc.stderr else "no flocking"


__all__ = ["zswarm", "read_summary", "processes_mentioning", "child_pids", "cmdline", "wait_for", "require", "tool", "signal"]


# -- markers ------------------------------------------------------------------------------


@pytest.hookimpl(tryfirst=True)  # before -m deselects: the marks given here count
def pytest_collection_modifyitems(config, items):
    """Every test is exactly one of ``unit`` and ``integration``: unmarked is ``unit``."""
    both = []
    for item in items:
        marks = {m.name for m in item.iter_markers()}
        if "unit" in marks and "integration" in marks:
            both.append(item.nodeid)
        elif "containers" in marks and "integration" not in marks:
            both.append(f"{item.nodeid} (containers without integration)")
        elif "integration" not in marks:
            item.add_marker(pytest.mark.unit)
    if both:
        raise pytest.UsageError("each test is one of unit and integration, these are not: " + ", ".join(both))


def pytest_sessionstart(session):
    # this process's provenance (git, once, cached) before any unit test runs, so that
    # none of them is the one to start git
    try:
        from zswarm.provenance import provenance
    except ImportError:  # zswarm not installed: collecting the tests says so
        return
    provenance()


@pytest.fixture(autouse=True)
def _one_test_one_tag(monkeypatch):
    """The processes this test starts carry a tag of their own (processes_mentioning)."""
    monkeypatch.setenv(TAG, f"{_SESSION_TAG}-{next(_test_number)}")


@pytest.fixture(autouse=True)
def _a_unit_test_starts_no_process(request, monkeypatch):
    if request.node.get_closest_marker("unit") is None:
        yield
        return
    started: list[str] = []

    def refuse(self, args, *a, **kw):
        started.append(repr(args))
        raise AssertionError(f"a unit test started a process ({args!r}): mark it integration")

    monkeypatch.setattr(subprocess.Popen, "_execute_child", refuse)
    yield
    call = getattr(request.node, "_zswarm_call_report", None)
    if started and call is not None and call.passed:  # it caught the refusal and passed all the same
        pytest.fail(f"this unit test started processes {started}: mark it @pytest.mark.integration", pytrace=False)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    if call.when == "call":
        item._zswarm_call_report = outcome.get_result()
