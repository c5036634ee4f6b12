"""A parameter sweep from Python: the headline order μ̄ (ψ of the velocities) against the desired distance d_des.

Each point is a real run (router, world, one process per UAV), as ``zswarm run`` starts
it, in ``OUT/d_des-V/``; the figure goes to ``OUT/sweep.png`` and the numbers to
``OUT/sweep.csv``. Run it again and it replaces them (``overwrite=True``: only folders
that a run left are replaced).

    python examples/sweep.py                       # 9 UAVs, 60 s of flocking, 4 values
    python examples/sweep.py --agents 3 --duration 5 --values 4,8   # a quick look
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import zswarm


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(Path(__file__).resolve().parent.parent / "scenarios" / "desert-gnss.toml"))
    ap.add_argument("--agents", type=int, default=9)
    ap.add_argument("--duration", type=float, default=60.0, help="flocking time per run [s]")
    ap.add_argument("--values", default="4,6,8,10", help="d_des values [m], comma-separated")
    ap.add_argument("--out", type=Path, default=Path("runs/sweep-d_des"))
    args = ap.parse_args()

    try:
        values = [float(v) for v in args.values.split(",")]
    except ValueError:
        ap.error(f"--values: expected numbers like 4,6,8, got {args.values!r}")
    try:  # the figure's, before anything flies
        import matplotlib  # noqa: F401
    except ImportError as e:
        print(f"error: sweep.png needs matplotlib ({e}): pip install 'zswarm[report]'", file=sys.stderr)
        sys.exit(2)
    try:
        rows = sweep(zswarm.Scenario.load(args.scenario), args.agents, args.duration, values, args.out)
    except zswarm.ScenarioError as e:  # bad input, as zswarm run says it (exit 2 there too)
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
    except zswarm.RunError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(e.exit_code)
    plot(rows, args.out)


def sweep(sc: zswarm.Scenario, agents: int, duration: float, values: list[float], out: Path) -> list[tuple]:
    """One run per d_des value in ``out/d_des-V`` (a rerun replaces it); the rows, and ``out/sweep.csv``."""
    base = sc.replace(agents=agents, duration_s=duration, record=False)
    rows = []
    for d_des in values:
        res = zswarm.run(base.replace(flocking={"d_des": d_des}), out=out / f"d_des-{d_des:g}", overwrite=True, quiet=True)
        m = res.metrics
        s = res.summary
        rows.append((d_des, s["order_steady_state_moving"], s["min_pair_distance_m"], s["flocked"], m["t"], m["order_moving"]))
        print(f"d_des {d_des:5.1f} m: order μ̄ {rows[-1][1]:.4f}, min pair distance {rows[-1][2]:.2f} m; {s['flocking_verdict']}")

    with open(out / "sweep.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["d_des_m", "order_steady_state_moving", "min_pair_distance_m", "flocked"])
        w.writerows(r[:4] for r in rows)
    return rows


def plot(rows: list[tuple], out: Path) -> None:
    """``out/sweep.png``: ψ(t) per value, and μ̄ against d_des."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.8))
    for d_des, _, _, _, t, order in rows:
        ax1.plot(t, order, label=f"d_des = {d_des:g} m")
    ax1.set(xlabel="sim time [s]", ylabel="order ψ of the velocities", ylim=(0, 1.02), title="order over time")
    ax1.legend(fontsize=8)
    ax2.plot([r[0] for r in rows], [r[1] for r in rows], "o-")
    ax2.set(xlabel="d_des [m]", ylabel="order μ̄ of the velocities", ylim=(0, 1.02), title="steady-state order")
    fig.tight_layout()
    fig.savefig(out / "sweep.png", dpi=120)
    print(f"wrote {out / 'sweep.png'} and {out / 'sweep.csv'}")


if __name__ == "__main__":
    main()
