"""Every file in examples/ runs, as its docstring's quick look says, and runs again into the
same --out (a new example is tested by being there: its docstring must carry a ``python
examples/NAME.py ARGS  # a quick look`` line); listen.py, which follows a run, listens to a
real short one; examples/README.md names every example."""

import json
import re
import subprocess
import sys
import time

import pytest

from zswarm.config import from_json

from conftest import ROOT_DIR, read_summary

#: examples that follow a run someone else started: each has a test of its own below
LISTENERS = {"listen.py"}
ALL_EXAMPLES = sorted((ROOT_DIR / "examples").glob("*.py"))
EXAMPLES = [p for p in ALL_EXAMPLES if p.name not in LISTENERS]
#: what an example leaves in its --out folder beyond the run itself
EXPECT = {"sweep.py": ["sweep.png", "sweep.csv"], "rl_random_policy.py": ["steps.csv"], "train_ppo.py": ["train.csv", "ppo.zip"]}
#: examples that need a learner CI does not install (torch): skipped, saying so, where it is absent
NEEDS = {"train_ppo.py": ("torch", "stable_baselines3", "supersuit")}


def _quick_args(path) -> list[str]:
    m = re.search(rf"python examples/{re.escape(path.name)} (.*?)\s+# a quick look", path.read_text())
    assert m is not None, f"{path.name}: its docstring needs a 'python examples/{path.name} ARGS  # a quick look' line"
    return m.group(1).split()


def test_there_are_examples():
    assert len(EXAMPLES) >= 2 and LISTENERS <= {p.name for p in ALL_EXAMPLES}


def test_the_examples_readme_names_every_example():
    text = (ROOT_DIR / "examples" / "README.md").read_text()
    missing = [p.name for p in ALL_EXAMPLES if f"`{p.name}`" not in text]
    assert not missing, f"examples/README.md does not name {missing}"


def _run_ids(out) -> dict[str, str]:
    """Each run folder under ``out`` (by its path) and the run id its scenario.json names."""
    return {str(p.parent.relative_to(out)): json.loads(p.read_text())["run_id"] for p in out.rglob("scenario.json")}


@pytest.mark.integration
@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.name)
def test_the_example_runs_and_reruns(tmp_path, path):
    for module in NEEDS.get(path.name, ()):
        pytest.importorskip(module, reason=f"{path.name} needs {module}: pip install supersuit stable-baselines3 and a CPU torch")
    out = tmp_path / "out"
    ids = []
    for attempt in ("first", "again"):  # a rerun into the same --out, as a user's second try
        r = subprocess.run(
            [sys.executable, str(path), *_quick_args(path), "--out", str(out)],
            capture_output=True, text=True, timeout=300, cwd=tmp_path,
        )  # fmt: skip
        assert r.returncode == 0, f"{attempt}: {r.stdout}{r.stderr}"
        assert "Traceback" not in r.stderr and "order μ̄" in r.stdout, f"{attempt}: {r.stderr}"
        for name in EXPECT.get(path.name, []):
            assert (out / name).stat().st_size > 0
        if (out / "summary.json").exists():
            s = read_summary(out)
            assert s["complete"] and s["controller_errors"] == 0
        if path.name == "custom_controller.py":
            assert read_summary(out)["controller"].endswith("custom_controller.py:Cohesion")
        ids.append(_run_ids(out))
    # the second run replaced each run folder of the first (a new run id in each, none left over)
    assert ids[0].keys() == ids[1].keys()
    assert all(ids[0][k] != ids[1][k] for k in ids[0])


@pytest.mark.integration
def test_listen_follows_a_real_run(tmp_path):
    """examples/listen.py on a real-time run's folder: a plain Zenoh session prints a line a
    second of the world's truth (every UAV flying, ψ, increasing ticks) and exits after
    --seconds; the run it listened to completes; a folder with no run is one line, exit 2."""
    listen = ROOT_DIR / "examples" / "listen.py"
    bad = subprocess.run([sys.executable, str(listen), str(tmp_path)], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and bad.stderr.startswith("error: ") and len(bad.stderr.splitlines()) == 1, bad.stderr
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "zswarm.cli.main", "run", str(ROOT_DIR / "scenarios" / "desert-gnss.toml"), "-n", "3"]
    cmd += ["--pace", "realtime", "--hover", "1", "--duration", "12", "--no-record", "-q", "--out", str(out)]
    run = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not ((out / "metrics.csv").exists() and len((out / "metrics.csv").read_text().splitlines()) > 1):
            assert run.poll() is None and time.monotonic() < deadline, "the run did not start flying"
            time.sleep(0.2)  # the world ticks: metrics.csv has a row
        r = subprocess.run([sys.executable, str(listen), str(out), "--seconds", "4"], capture_output=True, text=True, timeout=60)
        stdout, stderr = run.communicate(timeout=120)
    finally:
        if run.poll() is None:
            run.kill()
    sc = from_json((out / "scenario.json").read_bytes())
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stdout + r.stderr
    lines = r.stdout.splitlines()
    assert lines[0] == f"listening to zswarm/{sc.run_id}/truth at {sc.endpoint}"
    rows = [re.match(r"t=\s*([\d.]+) s  tick\s+(\d+)  (\d)/3 flying  ψ ([\d.]+)", x) for x in lines[1:-1]]
    assert len(rows) >= 3 and all(rows), lines
    ticks = [int(m.group(2)) for m in rows if m]
    assert ticks == sorted(set(ticks)) and all(m.group(3) == "3" for m in rows if m)
    assert all(0.0 <= float(m.group(4)) <= 1.0 for m in rows if m)
    assert lines[-1] == f"{len(rows)} lines"
    assert run.returncode == 0, stderr[-2000:]
    assert read_summary(out)["complete"]
