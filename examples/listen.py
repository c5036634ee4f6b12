"""Listen to a running swarm from a plain Zenoh session: the world's ground truth, a line a second.

Nothing of zswarm's process graph is needed to follow a run: its keys are documented
(docs/design.md §2). This opens a plain ``zenoh`` session with an explicit configuration
(client mode, multicast scouting off, connected to the run's router), subscribes to the
world's truth, ``zswarm/<run>/truth`` (:func:`zswarm.wire.keys.truth`), and decodes each
sample with :func:`zswarm.wire.messages.decode_truth`: every UAV's true pose, twist and
flying flag, and the tick's order ψ. The world publishes it only while someone listens.
The subscriber keeps the latest sample only (a ring of one): once a second it prints that.

Start a run in real time (a lockstep run may be over before you look), then listen::

    zswarm run scenarios/desert-gnss.toml --pace realtime --out runs/live
    python examples/listen.py runs/live                  # until Ctrl-C
    python examples/listen.py runs/live --seconds 5      # five lines, then exit

The run folder's scenario.json names the run id and the router endpoint; ``--run ID
--connect tcp/HOST:PORT`` name them instead (a run on another machine). A run started with
``--auth`` admits no session without credentials, and this example has none. Exit code 0
once it printed a line, 1 if no truth came, 2 for bad input.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
import zenoh

from zswarm.config import ScenarioError, from_json
from zswarm.wire import keys
from zswarm.wire.messages import DecodeError, decode_truth


def where(args: argparse.Namespace) -> tuple[str, str]:
    """The run id and the router endpoint: from the flags, else from RUN_DIR/scenario.json.
    ValueError (one line) when they are not there."""
    run, endpoint = args.run, args.connect
    if args.run_dir is not None and (run is None or endpoint is None):
        path = args.run_dir / "scenario.json"
        try:
            sc = from_json(path.read_bytes())
        except OSError as e:
            raise ValueError(f"{path}: {e.strerror}") from None
        except ScenarioError as e:
            raise ValueError(f"{path}: {e}") from None
        run, endpoint = run or sc.run_id, endpoint or sc.endpoint
    if not run or not endpoint:
        raise ValueError("give a run folder, or both --run and --connect")
    return keys.check_run_id(run), endpoint


def line(truth) -> str:
    s = truth.states
    flying = s["flying"].astype(bool)
    speed = np.linalg.norm(s["velocity"][flying], axis=1).mean() if flying.any() else 0.0
    centre = s["position"].mean(axis=0) if len(s) else np.zeros(3)
    order = "ψ   -  " if math.isnan(truth.order) else f"ψ {truth.order:.3f}"
    return (
        f"t={truth.t:7.1f} s  tick {truth.tick:5d}  {int(flying.sum())}/{len(s)} flying  {order}  "
        f"mean speed {speed:4.2f} m/s  centre ({centre[0]:.1f}, {centre[1]:.1f}, {centre[2]:.1f}) m"
    )


def main() -> int:
    ap = argparse.ArgumentParser(description="print a running swarm's ground truth once a second, from a plain Zenoh session")
    ap.add_argument("run_dir", type=Path, nargs="?", help="the run's folder (its scenario.json names the run and the router)")
    ap.add_argument("--run", help="the run id  [default: RUN_DIR/scenario.json's]")
    ap.add_argument("--connect", help="the run's router endpoint, e.g. tcp/127.0.0.1:7447  [default: RUN_DIR/scenario.json's]")
    ap.add_argument("--seconds", type=float, default=None, help="stop after this long [s]  [default: until Ctrl-C]")
    args = ap.parse_args()
    try:
        run, endpoint = where(args)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2

    # the configuration in full, as zenoh-python's examples spell it: no scouting, one router
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("client"))
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/timeout_ms", "10000")  # a router that is not there: an error, not a wait for ever
    zenoh.init_log_from_env_or("error")

    printed, t_end = 0, None if args.seconds is None else time.monotonic() + args.seconds
    print(f"listening to {keys.truth(run)} at {endpoint}", flush=True)
    try:
        with (
            zenoh.open(conf) as session,
            session.declare_subscriber(keys.truth(run), zenoh.handlers.RingChannel(1)) as sub,
        ):
            last_tick = None
            while t_end is None or time.monotonic() < t_end:
                time.sleep(1.0 if t_end is None else max(0.0, min(1.0, t_end - time.monotonic())))
                sample = sub.try_recv()
                if sample is None:
                    continue
                try:
                    truth = decode_truth(sample.payload.to_bytes())
                except DecodeError as e:  # never trust a payload: say so and go on
                    print(f"dropped a truth sample: {e}", flush=True)
                    continue
                if truth.tick != last_tick:
                    print(line(truth), flush=True)
                    printed, last_tick = printed + 1, truth.tick
    except KeyboardInterrupt:
        pass
    except zenoh.ZError as e:
        print(f"error: cannot listen at {endpoint}: {str(e).partition(' at ')[0]}", file=sys.stderr)
        return 1
    if not printed:
        print(f"no truth of run {run} came from {endpoint} (is the run flying?)", file=sys.stderr)
        return 1
    print(f"{printed} lines", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
