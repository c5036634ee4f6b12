"""Are two sets of flights the same bits? For a change that must not change any flight (the
sensor registry, a refactor): fly a set before it, fly it again after, compare.

    python bench/same_bits.py fly OUT_BEFORE                 # desert-gnss, desert-uvdar × seeds 1, 2
    git checkout <after> && python bench/same_bits.py fly OUT_AFTER
    python bench/same_bits.py compare OUT_BEFORE OUT_AFTER   # exit 0: the same bits

``fly`` runs ``zswarm run scenarios/<preset>.toml --seed S --duration D --no-record --pace
lockstep -q --out OUT/<preset>-<S>`` for each preset and seed (``--presets``, ``--seeds``,
``--duration``: 20 s by default). ``compare`` holds trajectory.csv and metrics.csv to be
equal byte for byte and summary.json key by key, except what the machine measures rather
than the flight decides (wall and CPU time, memory, process ids, latencies in wall time,
whether the checkout was dirty): :data:`MEASURED`. It prints one line per run and what
differs.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

from zswarm.results.reader import read_summary, summary_dict

ROOT = Path(__file__).resolve().parent.parent
#: summary keys (or their first part, before a dot) that the machine measures, not the flight
MEASURED = (
    "agent_cpu_s",
    "agent_instant_cpu_us",
    "agent_max_rss_mb",
    "agent_pss_mb",
    "agent_uss_mb",
    "launcher_wall_time_s",
    "processes",
    "provenance",
    "real_time_factor",
    "reference_latency_p50_ms",
    "reference_latency_p99_ms",
    "startup_s",
    "wall_breakdown_s",
    "wall_time_s",
    "world_cpu_s",
    # the per-step path is how the world computed, not what it flew: the paths fly the same bits
    "world_kernels",
    "world_max_rss_mb",
)
FILES = ("trajectory.csv", "metrics.csv")


def _flat(x, prefix: str = "") -> dict:
    if isinstance(x, dict):
        out = {}
        for k, v in x.items():
            out.update(_flat(v, f"{prefix}{k}."))
        return out
    return {prefix.rstrip("."): x}


def compare_run(a: Path, b: Path) -> list[str]:
    """What differs between run folders ``a`` and ``b`` (empty: the same flight)."""
    wrong = [f"{name} differs" for name in FILES if (a / name).read_bytes() != (b / name).read_bytes()]
    sa, sb = (_flat(summary_dict(read_summary(d / "summary.json"))) for d in (a, b))
    for key in sorted(set(sa) | set(sb)):
        if key.split(".")[0] in MEASURED:
            continue
        if sa.get(key) != sb.get(key):
            wrong.append(f"summary {key}: {sa.get(key)!r} != {sb.get(key)!r}")
    return wrong


def fly(out: Path, presets: list[str], seeds: list[int], duration: float) -> int:
    out.mkdir(parents=True, exist_ok=True)
    for p in presets:
        for s in seeds:
            cmd = [
                sys.executable, "-m", "zswarm.cli.main", "run", str(ROOT / "scenarios" / f"{p}.toml"), "--seed", str(s),
                "--duration", str(duration), "--no-record", "--pace", "lockstep", "-q", "--out", str(out / f"{p}-{s}"),
            ]  # fmt: skip
            rc = subprocess.run(cmd).returncode
            print(f"{p} seed {s}: exit {rc}")
            if rc != 0:
                return rc
    return 0


def compare(a: Path, b: Path) -> int:
    runs = sorted(d.name for d in a.iterdir() if (d / "summary.json").exists())
    if not runs:
        print(f"{a}: no runs", file=sys.stderr)
        return 2
    bad = 0
    for name in runs:
        wrong = ["missing"] if not (b / name / "summary.json").exists() else compare_run(a / name, b / name)
        print(f"{name}: " + ("the same bits" if not wrong else "; ".join(wrong)))
        bad += bool(wrong)
    return 1 if bad else 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    f = sub.add_parser("fly", help="fly the set into OUT")
    f.add_argument("out", type=Path)
    f.add_argument("--presets", default="desert-gnss,desert-uvdar")
    f.add_argument("--seeds", default="1,2")
    f.add_argument("--duration", type=float, default=20.0)
    c = sub.add_parser("compare", help="compare two sets")
    c.add_argument("a", type=Path)
    c.add_argument("b", type=Path)
    args = ap.parse_args(argv)
    if args.cmd == "fly":
        return fly(args.out, args.presets.split(","), [int(s) for s in args.seeds.split(",")], args.duration)
    return compare(args.a, args.b)


if __name__ == "__main__":
    sys.exit(main())
