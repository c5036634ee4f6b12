"""Fly a seeded lockstep run in process and save its ground truth at full precision.

    python tests/tools/fly_bits.py SCENARIO.toml OUT_DIR [--agents 9] [--duration 20] [--hover 10]

OUT_DIR gets metrics.csv and trajectory.csv (the world's own files), truth.npz (every
tick's true positions, velocities, headings and body rates, float64, bit for bit) and
summary.json (the run's summary without its wall-clock fields). Run it under different
environments (NPY_DISABLE_CPU_FEATURES, OPENBLAS_CORETYPE) and compare the folders:
tests/test_cpu_independence.py does.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import msgspec
import numpy as np

#: summary fields measured on the wall clock or of the process, not of the flight (and the
#: per-step path the world computed it with, which the compiled and NumPy paths fly alike)
WALL_FIELDS = ("wall_time_s", "real_time_factor", "wall_breakdown_s", "world_max_rss_mb", "world_kernels")


def fly(scenario: Path, out: Path, agents: int, duration_s: float, hover_s: float) -> None:
    from zswarm.config import Scenario
    from zswarm.launch.inprocess import run_inprocess

    sc = Scenario.load(scenario, agents=agents, duration_s=duration_s, hover_s=hover_s, record=False)
    rows: dict[str, list[np.ndarray]] = {"t": [], "position": [], "velocity": [], "heading": [], "omega": []}

    def on_tick(core, link, row):
        st = core.swarm.state
        rows["t"].append(np.array(core.t))
        rows["position"].append(st.position.copy())
        rows["velocity"].append(st.velocity.copy())
        rows["heading"].append(st.heading.copy())
        rows["omega"].append(core.swarm._omega_world.copy())

    out.mkdir(parents=True, exist_ok=True)
    _, summary = run_inprocess(sc, out, on_tick=on_tick)
    np.savez(out / "truth.npz", **{k: np.stack(v) for k, v in rows.items()})
    s = {k: v for k, v in msgspec.to_builtins(summary).items() if k not in WALL_FIELDS}
    (out / "summary.json").write_text(json.dumps(s, indent=1, sort_keys=True))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--agents", type=int, default=9)
    ap.add_argument("--duration", type=float, default=20.0, help="flocking time [s]")
    ap.add_argument("--hover", type=float, default=10.0, help="hover before flocking [s]")
    a = ap.parse_args()
    fly(a.scenario, a.out, a.agents, a.duration, a.hover)


if __name__ == "__main__":
    main()
