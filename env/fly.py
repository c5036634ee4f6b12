"""``python -m zswarm.env.fly SCENARIO.json RUN_DIR``: the process graph of one env episode.

The learning env (``SwarmParallelEnv(in_process=False)``) starts this as a process of its
own: ``zswarm run``'s launcher (router, world, one agent process per UAV) on the env's
scenario, into the empty RUN_DIR, quiet. Its exit code is the launcher's.
"""

from __future__ import annotations

import sys
from pathlib import Path

from zswarm.config import from_json
from zswarm.launch import api


def main(argv: list[str]) -> int:
    scenario, folder = Path(argv[0]), Path(argv[1])
    sc = api.prepare(from_json(scenario.read_bytes()))
    return api.run_in(sc, folder, quiet=True, show_summary=False)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
