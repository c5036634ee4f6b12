"""A random policy on the PettingZoo env: every UAV's command at every control instant.

``zswarm.env.SwarmParallelEnv`` (the ``rl`` extra: ``pip install -e '.[rl]'``) steps the
flight one control tick (0.2 s) at a time; each UAV's action is a position step (forward,
left, up) [m] and a heading step [rad] within what its tracker can fly. It runs the policy
over the process graph (one agent process per UAV) and in process, and says how many steps
per second each took (and agent-steps: steps × UAVs); the mean reward and the order of each step go to ``OUT/steps.csv``
(replaced on a rerun).

    python examples/rl_random_policy.py                         # 9 UAVs, 100 steps, both variants
    python examples/rl_random_policy.py --agents 3 --steps 30   # a quick look
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

import numpy as np

from zswarm import Scenario

try:
    from zswarm.env import SwarmParallelEnv
except ImportError as e:  # the rl extra, named in one line
    print(f"error: {e}", file=sys.stderr)
    sys.exit(2)


def episode(sc: Scenario, in_process: bool, steps: int, seed: int) -> tuple[list[tuple], float]:
    """``steps`` random steps; the rows (step, t, mean reward, order) and steps per second."""
    env = SwarmParallelEnv(sc, in_process=in_process)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    rows, t0 = [], time.perf_counter()
    for k in range(steps):
        actions = {u: rng.uniform(env.action_space(u).low, env.action_space(u).high) for u in env.agents}
        _obs, rewards, _terminated, _truncated, infos = env.step(actions)
        info = next(iter(infos.values()), {})
        rows.append((k, info.get("t"), float(np.mean(list(rewards.values()))), info.get("order")))
        if not env.agents:
            break
    rate = len(rows) / (time.perf_counter() - t0)
    env.close()
    return rows, rate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agents", type=int, default=9)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", type=Path, default=Path("runs/rl-random"))
    a = ap.parse_args()
    try:
        sc = Scenario.load(None, agents=a.agents, hover_s=1.0)
    except ValueError as e:  # zswarm.ScenarioError: bad input, in zswarm run's words
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
    rows, rate = episode(sc, False, a.steps, a.seed)
    same, rate_in = episode(sc, True, a.steps, a.seed)
    print(
        f"{len(rows)} steps of {a.agents} UAVs: {rate:.1f} steps/s ({rate * a.agents:.0f} agent-steps/s) over the process graph, "
        f"{rate_in:.1f} ({rate_in * a.agents:.0f}) in process"
    )
    print(f"the two variants flew the same episode: {rows == same}")
    a.out.mkdir(parents=True, exist_ok=True)
    with open(a.out / "steps.csv", "w", newline="") as f:
        csv.writer(f).writerows([("step", "t", "mean_reward", "order"), *rows])
    print(f"order μ̄ over the steps: {np.mean([r[3] for r in rows]):.3f}; mean reward {np.mean([r[2] for r in rows]):.3f}")


if __name__ == "__main__":
    main()
