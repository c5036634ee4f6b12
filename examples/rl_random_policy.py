"""A random policy on the PettingZoo env: every UAV's command at every control instant.

``zswarm.env.SwarmParallelEnv`` (the ``rl`` extra: ``pip install -e '.[rl]'``) steps the
flight one control tick (0.2 s) at a time; each UAV's action is a position step (forward,
left, up) [m] and a heading step [rad] within what its tracker flies in a tick. Writes the
mean reward and the order of each step to ``OUT/steps.csv``.

    python examples/rl_random_policy.py                         # 9 UAVs, 100 steps
    python examples/rl_random_policy.py --agents 3 --steps 30   # a quick look
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import numpy as np

from zswarm import Scenario
from zswarm.env import SwarmParallelEnv


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agents", type=int, default=9)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", type=Path, default=Path("runs/rl-random"))
    a = ap.parse_args()
    env = SwarmParallelEnv(Scenario.load(None, agents=a.agents, hover_s=1.0), in_process=True)
    obs, _ = env.reset(seed=a.seed)
    rng = np.random.default_rng(a.seed)
    rows, t0 = [], time.perf_counter()
    for k in range(a.steps):
        actions = {u: rng.uniform(env.action_space(u).low, env.action_space(u).high) for u in env.agents}
        obs, rewards, terminated, truncated, infos = env.step(actions)
        info = next(iter(infos.values()), {})
        rows.append((k, info.get("t"), float(np.mean(list(rewards.values()))), info.get("order")))
        if not env.agents:
            break
    steps_per_s = len(rows) / (time.perf_counter() - t0)
    env.close()
    a.out.mkdir(parents=True, exist_ok=True)
    with open(a.out / "steps.csv", "w", newline="") as f:
        csv.writer(f).writerows([("step", "t", "mean_reward", "order"), *rows])
    print(f"{len(rows)} steps of {a.agents} UAVs at {steps_per_s:.1f} steps/s (in process)")
    print(f"order μ̄ over the steps: {np.mean([r[3] for r in rows]):.3f}; mean reward {np.mean([r[2] for r in rows]):.3f}")


if __name__ == "__main__":
    main()
