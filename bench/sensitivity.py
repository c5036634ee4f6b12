"""Sensitivity of the flock to its sensing: μ̄, subgroups and the closest pair over seeds.

    python bench/sensitivity.py [--seeds 5] [--out DIR] [--only gnss-sigma wifi-loss ...]

Every row is `zswarm run scenarios/desert-gnss.toml` (or desert-uvdar.toml) with one
setting changed, over the same seeds, through the real process graph. Prints a markdown
table (also written to DIR/sensitivity.md); copy it into the README.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
GNSS = ROOT / "scenarios" / "desert-gnss.toml"
UVDAR = ROOT / "scenarios" / "desert-uvdar.toml"

SWEEPS = [
    ("per-receiver GNSS σ [m]", GNSS, "--gnss-sigma", [0, 0.1, 0.3, 0.5, 1.0]),
    ("Wi-Fi loss", GNSS, "--wifi-loss", [0, 0.1, 0.3, 0.5]),
    ("Wi-Fi delay [ms]", GNSS, "--wifi-delay", [0, 100, 300, 1000]),
    ("UVDAR range-noise scale", UVDAR, "--uvdar-range-noise", [0, 1, 2, 4]),
    ("UVDAR max range [m]", UVDAR, "--uvdar-range", [8, 10, 15, 20]),
]


def run(scenario: Path, flag: str, value, seeds: int, out: Path) -> list[dict]:
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "zswarm.cli.main",
            "run",
            str(scenario),
            flag,
            str(value),
            "--seeds",
            str(seeds),
            "--out",
            str(out),
            "-q",
        ],
        capture_output=True,
        text=True,
    )
    if res.returncode not in (0, 1):
        raise SystemExit(f"{scenario.name} {flag} {value}: {res.stderr.strip()}")
    return [json.loads(p.read_text()) for p in sorted(out.glob("seed-*/summary.json"))]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--only", nargs="*", default=None, help="flags to sweep (e.g. --uvdar-range); default all")
    args = ap.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="zswarm-sensitivity-"))
    lines = [
        f"| setting | value | μ̄ mean ± std ({args.seeds} seeds) | μ̄ min | subgroups at end (mean, max) | min pair distance [m] (mean, min) | collisions |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for title, scenario, flag, values in SWEEPS:
        if args.only and flag.lstrip("-") not in [o.lstrip("-") for o in args.only]:
            continue
        for v in values:
            rows = run(scenario, flag, v, args.seeds, out / f"{flag.strip('-')}-{v}")
            mu = np.array([r["order_steady_state"] for r in rows], dtype=float)
            g = np.array([r["groups_final"] for r in rows], dtype=float)
            mp = np.array([r["min_pair_distance_m"] if r["min_pair_distance_m"] is not None else np.nan for r in rows])
            c = sum(r["collisions"] for r in rows)
            line = (
                f"| {title} | {v} | {mu.mean():.4f} ± {mu.std(ddof=1):.4f} | {mu.min():.4f} | "
                f"{g.mean():.1f}, {g.max():.0f} | {np.nanmean(mp):.2f}, {np.nanmin(mp):.2f} | {c} |"
            )
            lines.append(line)
            print(line, flush=True)
    text = "\n".join(lines) + "\n"
    (out / "sensitivity.md").write_text(text)
    print(f"\nwritten to {out / 'sensitivity.md'}")


if __name__ == "__main__":
    main()
