"""The scale benchmark keeps working: its smoke version (N = 9, a few seconds, no PyFlyt)."""

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parent.parent


def test_scale_bench_smoke(tmp_path):
    res = subprocess.run(
        [sys.executable, str(ROOT / "bench" / "scale.py"), "--ns", "9", "--reps", "1", "--duration", "2"]
        + ["--paces", "lockstep", "--no-pyflyt", "--no-write", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 0, res.stderr[-2000:] + res.stdout[-2000:]
    assert "| lockstep | 9 | 1 of 1 |" in res.stdout
    assert "PyFlyt (same window, same invocation): skipped (--no-pyflyt)." in res.stdout
    row = json.loads((tmp_path / "results.json").read_text())["results"]["lockstep:9"]
    assert row["row"]["late"] == 0 and row["row"]["rtf"] > 0 and row["row"]["startup_s"] > 0
    assert row["inprocess"]["sim_s"] == pytest.approx(row["row"]["sim_s"])  # the same flight, in process
    inst = row["row"]["instant"]  # where an agent's CPU goes per instant: every part measured, the law costs something
    assert all(inst[k] is not None and inst[k] >= 0 for k in inst) and inst["law"] > 0
    assert inst["process"] >= inst["law"] + inst["decode"]
    assert "| lockstep | 9 | " in res.stdout.split("Where an agent's CPU goes")[1]
    assert "N = 9 lockstep with `control_latency_s = 0`" in res.stdout  # the overlap's comparison ran
    # where the world's loop goes: its own work and waiting for the agents, summing to the loop
    limits = res.stdout.split("Where the world's flight loop goes")[1]
    assert "| lockstep | 9 | " in limits
    assert row["row"]["physics"] > 0 and row["row"]["waiting"] >= 0
    assert row["row"]["physics"] + row["row"]["waiting"] == pytest.approx(row["row"]["loop_s"], rel=0.05)
    assert row["inprocess"]["wall"]["physics_s"] > 0
    # every run flew the compiled world path (the bench's default where Numba is installed, as in CI),
    # the NumPy reference beside it; the world's own work per physics step measured on both
    flown = "numba" if importlib.util.find_spec("numba") else "numpy"
    assert row["row"]["kernels"] == [flown] and row["row"]["step_us"] > 0
    other = {"numba": "numpy", "numpy": "numba"}[flown]
    assert f"N = 9 lockstep with `ZSWARM_WORLD_KERNELS={other}`" in res.stdout or flown == "numpy"
    # issue 30's targets, each measured or saying it was not
    assert "| world own work per physics step at N = 9 ≤ 0.3 ms (in process) | " in res.stdout
    assert "| N = 300 real time: RTF ≥ 0.98 | not measured | no |" in res.stdout
