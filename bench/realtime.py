"""Real time against lockstep: the same seeds of desert-gnss flown both ways through the
real process graph (router, world, nine agent processes over Zenoh).

    python bench/realtime.py              # 10 seeds (about 20 minutes on 2 cores: two real-time runs at a time)
    python bench/realtime.py --seeds 2    # a quick look

A real-time run paces the world on the wall clock and takes whatever reference has
arrived; lockstep waits for every agent at every control instant. The difference of μ̄
between the two, seed by seed, is what the process timing costs the flight: over the
velocities' directions (how the flock moves) and over the physical headings (which, under the
default held heading, are the start alignment and agree by construction). Writes the
block between the ``fidelity-realtime`` markers of docs/fidelity.md, with provenance.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from zswarm.results.reader import read_summary_dict

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "bench"))

from experiments import _commit, provenance  # noqa: E402
from fidelity import _replace_block  # noqa: E402

SCENARIO = ROOT / "scenarios" / "desert-gnss.toml"


def fly(pace: str, seed: int, out: Path) -> dict:
    """One run through the process graph; its summary."""
    folder = out / f"{pace}-s{seed}"
    r = subprocess.run(
        [sys.executable, "-m", "zswarm.cli.main", "run", str(SCENARIO), "--seed", str(seed), "--pace", pace,
         "--no-record", "-q", "--out", str(folder)],
        capture_output=True, text=True,
    )  # fmt: skip
    if r.returncode != 0:
        raise SystemExit(f"{pace} seed {seed}: exit {r.returncode}: {r.stderr[-500:]}")
    return read_summary_dict(folder / "summary.json")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=10, help="seeds 1..K (default 10)")
    args = ap.parse_args()
    out = Path(tempfile.mkdtemp(prefix="zswarm-realtime-"))
    seeds = range(1, args.seeds + 1)
    lock = {s: fly("lockstep", s, out) for s in seeds}  # a lockstep run takes both cores
    with cf.ThreadPoolExecutor(2) as pool:  # a real-time run takes well under a core
        rt = dict(zip(seeds, pool.map(lambda s: fly("realtime", s, out), seeds)))
    rows = [
        "| seed | μ̄ lockstep | μ̄ real time | Δμ̄ | μ̄ velocity lockstep | μ̄ velocity real time | Δμ̄ velocity "
        "| late ticks | reference latency p99 [ms] | real-time factor |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    deltas: dict[str, list[float]] = {"order_steady_state": [], "order_steady_state_velocity": []}

    def delta(key: str, s: int) -> str:
        a, b = lock[s].get(key), rt[s].get(key)
        if a is None or b is None:
            return f"| {a} | {b} | n/a "
        deltas[key].append(b - a)
        return f"| {a} | {b} | {b - a:+.4f} "

    for s in seeds:
        rows.append(
            f"| {s} "
            + delta("order_steady_state", s)
            + delta("order_steady_state_velocity", s)
            + f"| {rt[s].get('late_ticks')} | {rt[s].get('reference_latency_p99_ms')} | {rt[s].get('real_time_factor')} |"
        )

    def mean_std(key: str) -> str:
        d = np.array(deltas[key])
        return f"{d.mean():+.4f} ± {d.std(ddof=1) if d.size > 1 else 0.0:.4f} over {d.size} seeds" if d.size else "n/a"

    lines = [
        provenance(f"python bench/realtime.py --seeds {args.seeds}", {_commit()}),
        "",
        f"Δμ̄ (real time − lockstep), mean ± std: over the velocities (how the flock moves) "
        f"**{mean_std('order_steady_state_velocity')}**; over the physical headings {mean_std('order_steady_state')} "
        "(desert-gnss, nine UAVs, the process graph; under the held heading the physical ψ is the start alignment).",
        "",
        *rows,
    ]
    text = "\n".join(lines) + "\n"
    print(text)
    _replace_block(ROOT / "docs" / "fidelity.md", "fidelity-realtime", text)


if __name__ == "__main__":
    main()
