"""``zswarm report RUN_DIR``: PNG figures like the paper's, and a report.md embedding them.

Reads the run folder only (scenario.json, summary.json, metrics.csv, trajectory.csv):
XY trajectories with heading marks, the flock over the terrain in 3D, order ψ(t) with
μ̄ marked, and nearest-neighbour / closest-pair distances over time. For a multi-seed
folder (seeds.csv), a plot of μ̄ per seed.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from zswarm.scenario import ScenarioError, from_json

FIGURES = ("trajectories_xy.png", "flock_3d.png", "order.png", "distances.png")


class ReportError(ValueError):
    pass


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _read_csv(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if len(rows) < 2:
        raise ReportError(f"{path}: no data rows")
    cols = {}
    for k, name in enumerate(rows[0]):
        vals = [r[k] if k < len(r) else "" for r in rows[1:]]
        try:
            cols[name] = np.array([float(v) if v not in ("", "nan") else np.nan for v in vals])
        except ValueError:
            cols[name] = np.array(vals)
    return cols


def write_report(run_dir: Path) -> Path:
    run_dir = Path(run_dir)
    if (run_dir / "seeds.csv").exists() and not (run_dir / "summary.json").exists():
        return _seeds_report(run_dir)
    for need in ("summary.json", "scenario.json", "metrics.csv", "trajectory.csv"):
        if not (run_dir / need).exists():
            raise ReportError(f"{run_dir}: no {need} (is this a zswarm run folder?)")
    s = json.loads((run_dir / "summary.json").read_text())
    try:
        sc = from_json((run_dir / "scenario.json").read_bytes())
    except ScenarioError as e:
        raise ReportError(f"{run_dir}: {e}") from None
    m = _read_csv(run_dir / "metrics.csv")
    tr = _read_csv(run_dir / "trajectory.csv")
    plt = _plt()
    n = sc.agents
    ids = tr["id"].astype(int)
    t_all = tr["t"]
    flock = m["phase"] == "flock"
    t0 = float(m["t"][flock][0]) if np.any(flock) else 0.0
    colors = plt.cm.tab10(np.arange(n) % 10)

    # XY trajectories with heading marks every 10 s (paper Fig. 9 style)
    fig, ax = plt.subplots(figsize=(8, 7), dpi=120)
    for i in range(n):
        sel = (ids == i) & (t_all >= t0)
        x, y, h, t = tr["x"][sel], tr["y"][sel], tr["heading"][sel], t_all[sel]
        ax.plot(x, y, color=colors[i], lw=1.2, label=f"UAV {i}")
        marks = np.nonzero(np.isclose(np.mod(t - t0, 10.0), 0.0, atol=0.09))[0]
        ax.quiver(x[marks], y[marks], np.cos(h[marks]), np.sin(h[marks]), color=colors[i], scale=25, width=0.004)
        if len(x):
            ax.plot(x[0], y[0], "o", color=colors[i], ms=4)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(f"Trajectories while flocking ({s['sensing']}, {s['mode']}, seed {s['seed']}); arrows: heading every 10 s")
    ax.legend(fontsize=7, ncol=3, loc="best")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(run_dir / FIGURES[0])
    plt.close(fig)

    # the flock over the terrain, in 3D
    from zswarm.world.terrain import generate_dunes

    ter = sc.terrain
    terrain = generate_dunes(ter.seed if ter.seed is not None else sc.seed, ter.extent_m, ter.resolution_m, ter.dune_height_m)
    sel = t_all >= t0
    lo = np.array([tr["x"][sel].min(), tr["y"][sel].min()]) - 10
    hi = np.array([tr["x"][sel].max(), tr["y"][sel].max()]) + 10
    coords = (np.arange(terrain.size) - (terrain.size - 1) / 2) * terrain.resolution
    cx = (coords >= lo[0]) & (coords <= hi[0])
    cy = (coords >= lo[1]) & (coords <= hi[1])
    X, Y = np.meshgrid(coords[cx], coords[cy])
    Z = terrain.heights[np.ix_(cy, cx)]
    fig = plt.figure(figsize=(9, 7), dpi=120)
    ax = fig.add_subplot(projection="3d")
    ax.plot_surface(X, Y, Z, cmap="copper", alpha=0.6, linewidth=0, rstride=2, cstride=2)
    for i in range(n):
        s_i = (ids == i) & sel
        ax.plot(tr["x"][s_i], tr["y"][s_i], tr["z"][s_i], color=colors[i], lw=1.0)
        if np.any(s_i):
            last = np.nonzero(s_i)[0][-1]
            ax.scatter(tr["x"][last], tr["y"][last], tr["z"][last], color=colors[i], s=20)  # pyright: ignore[reportArgumentType]
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title("The flock over the dunes (dots: final positions)")
    fig.tight_layout()
    fig.savefig(run_dir / FIGURES[1])
    plt.close(fig)

    # order ψ(t) with μ̄ over the last 100 s
    fig, ax = plt.subplots(figsize=(9, 4), dpi=120)
    tf = m["t"][flock] - t0
    ax.plot(tf, m["order"][flock], lw=1.2, label="ψ(t)")
    mu = s.get("order_steady_state")
    if mu is not None:
        t_end = tf[-1]
        ax.hlines(mu, max(0.0, t_end - 100.0), t_end, colors="C3", linestyles="--", label=f"μ̄ = {mu:.4f} (last 100 s)")
    ax.set_ylim(min(0.5, float(np.nanmin(m["order"][flock])) - 0.05) if np.any(flock) else 0, 1.01)
    ax.set_xlabel("time since flocking started [s]")
    ax.set_ylabel("order ψ")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(run_dir / FIGURES[2])
    plt.close(fig)

    # distances over time
    fig, ax = plt.subplots(figsize=(9, 4), dpi=120)
    ax.plot(tf, m["mean_nn_distance"][flock], lw=1.2, label="mean nearest-neighbour distance")
    ax.plot(tf, m["min_pair_distance"][flock], lw=1.2, label="closest pair")
    d_des = sc.flocking.d_des
    ax.axhline(d_des, color="k", ls=":", lw=1, label=f"d_des = {d_des} m")
    ax.set_xlabel("time since flocking started [s]")
    ax.set_ylabel("distance [m]")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(run_dir / FIGURES[3])
    plt.close(fig)

    keys = (
        "agents",
        "sensing",
        "mode",
        "pace",
        "duration_s",
        "seed",
        "order_steady_state",
        "order_final",
        "groups_final",
        "min_pair_distance_m",
        "collisions",
        "crashed_agents",
        "min_terrain_clearance_m",
        "radio_loss_measured",
        "wall_time_s",
        "real_time_factor",
    )
    lines = [
        f"# zswarm run {run_dir.name}",
        "",
        sc.description.strip(),
        "",
        "| metric | value |",
        "|---|---|",
        *[f"| {k} | {s.get(k)} |" for k in keys],
        "",
        "## Trajectories",
        "",
        f"![XY trajectories]({FIGURES[0]})",
        "",
        "## The flock over the terrain",
        "",
        f"![3D flock]({FIGURES[1]})",
        "",
        "## Order",
        "",
        f"![order]({FIGURES[2]})",
        "",
        "## Distances",
        "",
        f"![distances]({FIGURES[3]})",
        "",
    ]
    events = [e for e in s.get("events", []) if e["kind"] not in ("takeoff_complete", "flocking_started")]
    if events:
        lines += ["## Events", "", "| t [s] | event | detail |", "|---:|---|---|"]
        lines += [f"| {e['t']} | {e['kind']} | {e['detail']} |" for e in events]
    out = run_dir / "report.md"
    out.write_text("\n".join(lines) + "\n")
    return out


def _seeds_report(run_dir: Path) -> Path:
    rows = _read_csv(run_dir / "seeds.csv")
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 4), dpi=120)
    seeds = rows["seed"].astype(int)
    mu = rows["order_steady_state"]
    ax.bar([str(x) for x in seeds], mu, color="C0")
    ax.axhline(float(np.nanmean(mu)), color="C3", ls="--", label=f"mean μ̄ = {np.nanmean(mu):.4f}")
    ax.set_ylim(max(0.0, np.nanmin(mu) - 0.05), 1.0)
    ax.set_xlabel("seed")
    ax.set_ylabel("μ̄ (mean ψ, last 100 s)")
    ax.legend(loc="lower right")
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    fig.savefig(run_dir / "order_per_seed.png")
    plt.close(fig)
    table = (run_dir / "seeds.md").read_text() if (run_dir / "seeds.md").exists() else ""
    out = run_dir / "report.md"
    out.write_text(table + "\n![μ̄ per seed](order_per_seed.png)\n")
    return out
