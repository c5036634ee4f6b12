"""The fidelity bench: every flown configuration beside the paper, and what each disputed
or assumed parameter does, in lockstep with every agent's brain in one process
(``launch/inprocess.py`` flies exactly what the process graph flies in lockstep).

    python bench/fidelity.py                        # 20 seeds per preset, 10 per sensitivity row (about 40 min on 2 cores)
    python bench/fidelity.py --seeds 4 --sweep-seeds 2   # a quick look

1. Presets (scenarios/*.toml): both experiments under every configuration the sources
   support, over ``--seeds`` seeds: ψ over the physical headings (μ̄) and over the headings
   of motion, the flock centre's speed, flights that ended at the arena border, split
   flocks, collisions.
2. Sensitivity: one disputed or assumed parameter changed per row, over the first
   ``--sweep-seeds`` seeds of the same preset (same seeds: the rows compare paired flights).

Writes the results block of docs/fidelity.md and of the README (between their
``fidelity`` markers), with provenance: commit, packages, machine, date, command.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "bench"))

from experiments import _commit, provenance  # noqa: E402  (the same provenance line as the other benches)

SCEN = ROOT / "scenarios"
PAPER = {"gnss": 0.9952, "uvdar": 0.8619}

#: (file, what it is); the first of each sensing is the default scenario
PRESETS = (
    ("desert-gnss", "the paper's text: heading held fixed, Table 2, until the border (default)"),
    ("desert-gnss-fixed", "the same, exactly Table 2's T = 160 s"),
    ("desert-gnss-equations", "the paper's equations: desired heading SLERPed and sent, Table 2"),
    ("desert-gnss-flown", "the GNSS flight days' code (f051910)"),
    ("desert-uvdar", "the paper's equations, Table 2 (default)"),
    ("desert-uvdar-flown", "the UVDAR flight days' code (b161e2a)"),
)

#: (preset, setting, value, why it is disputed or assumed)
SENSITIVITY = (
    ("desert-gnss", "flocking.d_lim", 10.8, "D_p: the code's λ·d_des, not Table 2's 7.2 m"),
    ("desert-gnss", "gnss.sigma", 0.1, "GNSS σ: assumed 0.3 m (RTK-capable receiver)"),
    ("desert-gnss", "gnss.tau", 2.0, "GNSS τ: assumed 10 s"),
    ("desert-gnss", "radio_hz", 5.0, "sharing rate: nimbro.yaml's 1 Hz"),
    ("desert-gnss", "tracker.response", "time_optimal", "tracker response: the earlier profile"),
    ("desert-gnss", "control_latency_s", 0.0, "control latency 0: in effect at the instant (zswarm before)"),
    ("desert-gnss", "control_latency_s", 0.02, "control latency: the flown pipeline's worst case (two 100 Hz timers)"),
    ("desert-gnss", "tracker.avoidance", False, "the MPC's collision avoidance off (zswarm before)"),
    ("desert-uvdar", "uvdar.range_model", "visible_leds", "UVDAR range error: the LED-geometry estimate (∝ d²)"),
    ("desert-uvdar", "uvdar.id_swap_rate", 0.01, "UVDAR ID swaps: the earlier assumed 1 % (no source)"),
    ("desert-uvdar", "uvdar.bias_range_rel", 0.05, "UVDAR persistent range bias: the earlier assumed 5 % (no source)"),
    ("desert-uvdar", "uvdar.false_rate_hz", 0.05, "UVDAR phantoms: the earlier assumed 0.05 /s (no source)"),
    ("desert-uvdar", "flocking.heading_law", "fixed", "heading mode: the paper's text and the UVDAR days' code"),
)


def fly(job: tuple) -> dict:
    """One flight in process (a worker process): the summary as a dict."""
    import msgspec

    from zswarm.config import Scenario
    from zswarm.launch.inprocess import run_inprocess

    preset, seed, changes = job
    sc = Scenario.load(SCEN / f"{preset}.toml", seed=seed, record=False, **changes)
    t0 = time.monotonic()
    _, s = run_inprocess(sc)
    out = msgspec.to_builtins(s)
    out["bench_wall_s"] = round(time.monotonic() - t0, 1)
    return out


def _stat(vals) -> str:
    a = np.array([np.nan if v is None else v for v in vals], dtype=float)
    a = a[~np.isnan(a)]
    if a.size == 0:
        return "n/a"
    return f"{a.mean():.3f} ± {a.std(ddof=1) if a.size > 1 else 0.0:.3f}"


def _cells(rows: list[dict]) -> list[str]:
    n = len(rows)
    return [
        _stat([r["order_steady_state"] for r in rows]),
        _stat([r.get("order_steady_state_motion") for r in rows]),
        _stat([r.get("order_steady_state_velocity") for r in rows]),
        _stat([r.get("centre_speed_mps") for r in rows]),
        _stat([r.get("centre_displacement_m") for r in rows]),
        f"{sum(r['ended_by'] == 'arena' for r in rows)}/{n}",
        f"{sum(r['groups_final'] > 1 for r in rows)}/{n}",
        str(sum(r["collisions"] for r in rows)),
        f"{sum(not r.get('order_valid', True) for r in rows)}/{n}",
    ]


HEAD = "| μ̄ physical | μ̄ motion | μ̄ velocity | centre speed [m/s] | centre moved [m] | border | split | collisions | no order |"


def tables(results: dict, seeds: int, sweep_seeds: int) -> str:
    lines = [
        f"### Presets ({seeds} seeds each, seeds 1–{seeds}; mean ± std over seeds)",
        "",
        "| preset | what it is | paper μ̄ " + HEAD,
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for preset, what in PRESETS:
        rows = results[(preset, None)]
        paper = PAPER["uvdar" if "uvdar" in preset else "gnss"]
        lines.append(f"| `{preset}` | {what} | {paper} | " + " | ".join(_cells(rows)) + " |")
    lines += [
        "",
        f"### Sensitivity ({sweep_seeds} seeds, seeds 1–{sweep_seeds}, the same seeds as the preset's row above it)",
        "",
        "| preset | setting | value | why " + HEAD,
        "|---|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    done = set()
    for preset, key, value, why in SENSITIVITY:
        if preset not in done:
            base = results[(preset, None)][:sweep_seeds]
            lines.append(f"| `{preset}` | (as the preset) | | | " + " | ".join(_cells(base)) + " |")
            done.add(preset)
        lines.append(f"| `{preset}` | `{key}` | {value} | {why} | " + " | ".join(_cells(results[(preset, (key, value))])) + " |")
    return "\n".join(lines) + "\n"


def _replace_block(path: Path, marker: str, text: str) -> None:
    src = path.read_text()
    begin, end = f"<!-- {marker}:begin -->", f"<!-- {marker}:end -->"
    if begin not in src or end not in src:
        raise SystemExit(f"{path} has no {begin} … {end} block")
    head, rest = src.split(begin, 1)
    _, tail = rest.split(end, 1)
    path.write_text(head + begin + "\n" + text + end + tail)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=20, help="seeds per preset (default 20)")
    ap.add_argument("--sweep-seeds", type=int, default=10, help="seeds per sensitivity row (default 10)")
    ap.add_argument("--jobs", type=int, default=2, help="flights at a time (default 2: one per core)")
    ap.add_argument("--no-write", action="store_true", help="print the tables, leave docs/fidelity.md and the README alone")
    args = ap.parse_args()
    if args.sweep_seeds > args.seeds:
        raise SystemExit("--sweep-seeds must not exceed --seeds (the rows pair with the preset's seeds)")
    jobs = [(p, s, {}) for p, _ in PRESETS for s in range(1, args.seeds + 1)]
    jobs += [(p, s, {k: v}) for p, k, v, _ in SENSITIVITY for s in range(1, args.sweep_seeds + 1)]
    results: dict = {}
    t0 = time.monotonic()
    ctx = __import__("multiprocessing").get_context("spawn")
    with cf.ProcessPoolExecutor(args.jobs, mp_context=ctx) as pool:
        futures = {pool.submit(fly, j): j for j in jobs}
        for k, fut in enumerate(cf.as_completed(futures), 1):
            preset, seed, changes = futures[fut]
            s = fut.result()
            key = (preset, next(iter(changes.items())) if changes else None)
            results.setdefault(key, []).append(s)
            print(
                f"[{k}/{len(jobs)} {time.monotonic() - t0:.0f} s] {preset} {changes or ''} seed {seed}: "
                f"μ̄ {s['order_steady_state']} motion {s.get('order_steady_state_motion')} ended {s['ended_by']}",
                flush=True,
            )
    for rows in results.values():
        rows.sort(key=lambda r: r["seed"])
    cmd = "python bench/fidelity.py" + (
        "" if (args.seeds, args.sweep_seeds) == (20, 10) else f" --seeds {args.seeds} --sweep-seeds {args.sweep_seeds}"
    )
    text = f"{provenance(cmd, {_commit()})}\n\n" + tables(results, args.seeds, args.sweep_seeds)
    print(text)
    if not args.no_write:
        _replace_block(ROOT / "docs" / "fidelity.md", "fidelity", text)
        _replace_block(ROOT / "README.md", "fidelity", text)


if __name__ == "__main__":
    main()
