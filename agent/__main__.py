"""``python -m zswarm.agent`` (and ``zswarm agent``, the same options): one UAV's agent process.

An agent stands alone: every option has an environment variable (``ZSWARM_AGENT_ID``,
``ZSWARM_RUN``, ``ZSWARM_CONNECT``, ``ZSWARM_LISTEN``), the id may come from a Kubernetes
Indexed Job's ``JOB_COMPLETION_INDEX`` or from a host name ending in an ordinal
(``agent-7`` → 7), and
without ``--scenario`` it fetches the resolved scenario from the world of its run over
Zenoh. The launcher starts agents this way: without click and the scenario-tree CLI an
agent process imports ≈ 0.1 s less and holds ≈ 5 MB less.
"""

from __future__ import annotations

import argparse
import os
import socket
import sys
from pathlib import Path

from zswarm.wire.session import (
    ENV_AGENT_ID,
    ENV_CONNECT,
    ENV_LISTEN,
    ENV_RADIO_CONNECT,
    ENV_RUN,
    agent_id_from_hostname,
    endpoint_list,
)

EXIT_BAD_INPUT = 2
#: set by Kubernetes in every pod of an Indexed Job (0 … completions − 1)
ENV_JOB_INDEX = "JOB_COMPLETION_INDEX"


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line and exit 2, as every zswarm command
        sys.stderr.write(f"zswarm: error: {message}\n")
        sys.exit(EXIT_BAD_INPUT)


def parser() -> argparse.ArgumentParser:
    ap = _Parser(
        prog="zswarm agent",
        description="Run one UAV's agent process: sensors in, flocking reference out.",
        epilog="Every option also comes from its environment variable; the id from a host name ending in -<n>.",
    )
    ap.add_argument(
        "--id",
        dest="agent_id",
        default=None,
        help=f"this UAV's id, 0..N-1 (env {ENV_AGENT_ID}, else {ENV_JOB_INDEX}, else the host name's ordinal)",
    )
    ap.add_argument(
        "--scenario", dest="scenario_path", type=Path, default=None, help="resolved scenario.json (default: ask the world)"
    )
    ap.add_argument("--run", dest="run_id", default=None, help=f"run id, needed without --scenario (env {ENV_RUN})")
    ap.add_argument(
        "--connect",
        action="append",
        default=None,
        help=f"router endpoint, repeatable, e.g. tcp/127.0.0.1:7447 (env {ENV_CONNECT})",
    )
    ap.add_argument("--listen", action="append", default=None, help=f"also listen here, as a peer (env {ENV_LISTEN})")
    ap.add_argument(
        "--radio-connect",
        action="append",
        default=None,
        help=f"direct radio (comms = direct) on a session of its own to these endpoints, e.g. udp/10.0.0.1:7448 (env {ENV_RADIO_CONNECT})",
    )
    ap.add_argument("--record", dest="record_path", type=Path, default=None, help="write an exit record (JSON) here")
    ap.add_argument(
        "--scenario-timeout", type=float, default=120.0, help="how long to wait for the world's scenario [s] (default 120)"
    )
    return ap


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    ap = parser()
    a = ap.parse_args(argv)
    env = os.environ
    raw_id = a.agent_id if a.agent_id is not None else env.get(ENV_AGENT_ID)
    if raw_id is None:  # a pod of a Kubernetes Indexed Job: its completion index is its id
        raw_id = env.get(ENV_JOB_INDEX)
    if raw_id is None:
        from_host = agent_id_from_hostname(socket.gethostname())
        if from_host is None:
            ap.error(f"no agent id: give --id, set {ENV_AGENT_ID}, or run on a host named like agent-7")
        raw_id = str(from_host)
    if not str(raw_id).isdigit():
        ap.error(f"--id: {raw_id!r} is not a valid id (0 or more)")
    a.agent_id = int(raw_id)
    a.connect = endpoint_list(a.connect if a.connect is not None else env.get(ENV_CONNECT))
    if not a.connect:
        ap.error(f"no router endpoint: give --connect or set {ENV_CONNECT}")
    a.listen = endpoint_list(a.listen if a.listen is not None else env.get(ENV_LISTEN))
    a.run_id = a.run_id if a.run_id is not None else env.get(ENV_RUN)
    a.radio_connect = endpoint_list(a.radio_connect if a.radio_connect is not None else env.get(ENV_RADIO_CONNECT))
    if a.scenario_path is not None and not a.scenario_path.is_file():
        ap.error(f"--scenario: {a.scenario_path} does not exist")
    if a.scenario_path is None and not a.run_id:
        ap.error(f"without --scenario the agent needs its run id: give --run or set {ENV_RUN}")
    if a.scenario_timeout <= 0:
        ap.error("--scenario-timeout: must be > 0")
    return a


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    from zswarm.agent.node import main as agent_main

    return agent_main(
        args.agent_id,
        args.scenario_path,
        args.connect,
        args.record_path,
        run_id=args.run_id,
        listen=args.listen,
        scenario_timeout=args.scenario_timeout,
        radio_connect=args.radio_connect,
    )


if __name__ == "__main__":
    sys.exit(main())
