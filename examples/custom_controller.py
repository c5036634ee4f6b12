"""Your own flocking law in one file, flown by every agent process.

``Cohesion`` below is a plain three-rule law (fly on, keep away from neighbours closer
than d_des, close up on the centroid of those in sight). The agents import this file by
its path, so everything outside the class stays under ``if __name__ == "__main__"``.
The same from the command line::

    zswarm run scenarios/desert-gnss.toml --controller examples/custom_controller.py:Cohesion \
        --set controller.params.gain=0.3

    python examples/custom_controller.py --agents 3 --duration 5     # a quick look
"""

from __future__ import annotations

import numpy as np

from zswarm.agent.controller import Command, Controller, Observation


class Cohesion(Controller):
    """Forward at ``speed`` [m per control tick], apart below ``d_des`` [m], together above it."""

    def decide(self, obs: Observation) -> Command:
        speed, d_des, gain = self.params.get("speed", 0.3), self.params.get("d_des", 6.0), self.params.get("gain", 0.2)
        step = np.array([speed, 0.0, 0.0])  # heading frame: x forward
        if len(obs.neighbours):
            rel = obs.neighbours * np.array([1.0, 1.0, 0.0])  # stay in the plane
            dist = np.maximum(np.linalg.norm(rel, axis=1, keepdims=True), 1e-6)
            step += gain * np.sum(rel / dist * (dist - d_des), axis=0) / len(rel)
        world = np.array(
            [[np.cos(obs.heading), -np.sin(obs.heading), 0], [np.sin(obs.heading), np.cos(obs.heading), 0], [0, 0, 1]]
        )
        target = obs.position + world @ step
        target[2] += max(0.0, 2.0 - obs.height_above_ground)  # keep 2 m above the dunes
        return Command(target, obs.heading)


if __name__ == "__main__":
    import argparse
    import sys
    from pathlib import Path

    import zswarm

    ap = argparse.ArgumentParser(description="fly the Cohesion law on desert-gnss")
    ap.add_argument("--agents", type=int, default=9)
    ap.add_argument("--duration", type=float, default=60.0, help="flocking time [s]")
    ap.add_argument("--out", type=Path, default=None, help="run folder, replaced on a rerun  [default: a new one under runs/]")
    args = ap.parse_args()
    root = Path(__file__).resolve().parent.parent
    try:
        sc = zswarm.Scenario.load(root / "scenarios" / "desert-gnss.toml").replace(
            agents=args.agents,
            duration_s=args.duration,
            controller={"name": f"{Path(__file__).resolve()}:Cohesion", "params": {"gain": 0.3}},
        )
        # overwrite: a rerun with the same --out replaces the run there (never a folder that is not a run's)
        res = zswarm.run(sc, out=args.out, overwrite=True, quiet=True)
    except zswarm.ScenarioError as e:  # bad input, in zswarm run's words (exit 2 there too)
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
    except zswarm.RunError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(e.exit_code)
    s = res.summary
    print(
        f"Cohesion on {s['agents']} UAVs: order μ̄ {s['order_steady_state_moving']:.4f} (of the velocities), {s['groups_final']} group(s),"
    )
    print(s["flocking_verdict"])
    print(f"min pair distance {s['min_pair_distance_m']:.2f} m, controller errors {s['controller_errors']}; run in {res.out}")
