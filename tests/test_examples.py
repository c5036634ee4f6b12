"""Every file in examples/ runs, as its docstring's quick look says, and runs again into the
same --out (a new example is tested by being there: its docstring must carry a ``python
examples/NAME.py ARGS  # a quick look`` line)."""

import json
import re
import subprocess
import sys

import pytest

from conftest import ROOT_DIR, read_summary

pytestmark = pytest.mark.integration

EXAMPLES = sorted((ROOT_DIR / "examples").glob("*.py"))
#: what an example leaves in its --out folder beyond the run itself
EXPECT = {"sweep.py": ["sweep.png", "sweep.csv"], "rl_random_policy.py": ["steps.csv"], "train_ppo.py": ["train.csv", "ppo.zip"]}
#: examples that need a learner CI does not install (torch): skipped, saying so, where it is absent
NEEDS = {"train_ppo.py": ("torch", "stable_baselines3", "supersuit")}


def _quick_args(path) -> list[str]:
    m = re.search(rf"python examples/{re.escape(path.name)} (.*?)\s+# a quick look", path.read_text())
    assert m is not None, f"{path.name}: its docstring needs a 'python examples/{path.name} ARGS  # a quick look' line"
    return m.group(1).split()


def test_there_are_examples():
    assert len(EXAMPLES) >= 2


def _run_ids(out) -> dict[str, str]:
    """Each run folder under ``out`` (by its path) and the run id its scenario.json names."""
    return {str(p.parent.relative_to(out)): json.loads(p.read_text())["run_id"] for p in out.rglob("scenario.json")}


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
