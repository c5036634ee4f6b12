"""``python -m zswarm.agent``: one UAV's agent process, as ``zswarm agent`` (same options).

The launcher starts agents this way: without click and the scenario-tree CLI, an agent
process imports ≈ 0.1 s less and holds ≈ 5 MB less (bench/RESULTS.md), which is what
hundreds of them on a few cores need.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line and exit 2, as every zswarm command
        sys.stderr.write(f"zswarm agent: error: {message}\n")
        sys.exit(2)


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    ap = _Parser(prog="python -m zswarm.agent", description="Run one UAV's agent process.")
    ap.add_argument("--id", dest="agent_id", type=int, required=True, help="this UAV's id, 0..N-1")
    ap.add_argument("--scenario", dest="scenario_path", type=Path, required=True, help="resolved scenario.json")
    ap.add_argument("--connect", required=True, help="router endpoint, e.g. tcp/127.0.0.1:7447")
    ap.add_argument("--record", dest="record_path", type=Path, default=None, help="write an exit record here")
    a = ap.parse_args(argv)
    if a.agent_id < 0:
        ap.error(f"--id: {a.agent_id} is not a valid id (0 or more)")
    if not a.scenario_path.is_file():
        ap.error(f"--scenario: {a.scenario_path} does not exist")
    return a


if __name__ == "__main__":
    args = parse()
    from zswarm.agent.node import main

    sys.exit(main(args.agent_id, args.scenario_path, args.connect, args.record_path))
