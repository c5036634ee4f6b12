"""Train a shared flocking policy with Stable-Baselines3 PPO (CPU) on the PettingZoo env.

The standard stack, with no wrapper of one's own: ``zswarm.env.SwarmParallelEnv``
(``black_death=True``: a crashed UAV stays with zero observations until the episode ends,
as SuperSuit's vector env needs), SuperSuit's ``pettingzoo_env_to_vec_env_v1`` (each UAV is
one of the vector env's envs, all sharing one policy) and ``concat_vec_envs_v1``, then
``stable_baselines3.PPO``. Every auto-reset is a new flight (the env draws a fresh seed).
It trains over the process graph (one agent process per UAV) and in process, says how many
agent-steps per second each took (rollouts and updates together), then flies the policy
trained in process for a few steps and prints the order it keeps. Needs the ``rl`` extra and
``pip install supersuit stable-baselines3`` with a CPU torch
(``pip install --index-url https://download.pytorch.org/whl/cpu torch``). Writes
``OUT/train.csv`` (one row per variant) and ``OUT/ppo.zip`` (the in-process policy),
replaced on a rerun.

    python examples/train_ppo.py                                          # 3 UAVs, 3072 agent-steps each
    python examples/train_ppo.py --agents 3 --steps 192 --max-steps 32   # a quick look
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
    import supersuit as ss
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.utils import set_random_seed

    from zswarm.env import SwarmParallelEnv
except ImportError as e:  # what is missing, in one line
    print(f"error: {e} (pip install 'zswarm[rl]' supersuit stable-baselines3, and a CPU torch)", file=sys.stderr)
    sys.exit(2)


def vec_env(sc: Scenario, in_process: bool, max_steps: int):
    """The env as Stable-Baselines3 takes it: one vector-env entry per UAV."""
    env = SwarmParallelEnv(sc, in_process=in_process, max_steps=max_steps, black_death=True)
    return ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(env), 1, num_cpus=0, base_class="stable_baselines3")


def train(sc: Scenario, in_process: bool, steps: int, max_steps: int, seed: int) -> tuple[PPO, float]:
    """PPO for ``steps`` agent-steps; the model and its agent-steps per second."""
    venv = vec_env(sc, in_process, max_steps)
    n_steps = max(8, max_steps)  # one episode per rollout and UAV
    # PPO(seed=...) would call the vector env's seed(), which SuperSuit's ConcatVecEnv lacks: the
    # learner's randomness is seeded here, the flights' comes from the env (the scenario's seed)
    set_random_seed(seed)
    model = PPO("MlpPolicy", venv, n_steps=n_steps, batch_size=n_steps, n_epochs=4, device="cpu", verbose=0)
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps)
    rate = model.num_timesteps / (time.perf_counter() - t0)
    venv.close()
    return model, rate


def fly(model: PPO, sc: Scenario, steps: int, seed: int) -> tuple[float, float]:
    """The trained policy (deterministic) for ``steps`` steps in process: mean order and reward."""
    env = SwarmParallelEnv(sc, in_process=True, max_steps=steps)
    obs, _ = env.reset(seed=seed)
    orders, rewards = [], []
    while env.agents:
        actions = {a: model.predict(obs[a], deterministic=True)[0] for a in env.agents}
        obs, rew, _term, _trunc, infos = env.step(actions)
        orders.append(next(iter(infos.values()))["order"])
        rewards.append(np.mean(list(rew.values())))
    env.close()
    return float(np.nanmean(orders)), float(np.mean(rewards))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agents", type=int, default=3)
    ap.add_argument("--steps", type=int, default=3072, help="agent-steps of training per variant")
    ap.add_argument("--max-steps", type=int, default=128, help="steps per episode (then a new flight)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", type=Path, default=Path("runs/rl-ppo"))
    a = ap.parse_args()
    try:
        sc = Scenario.load(None, agents=a.agents, hover_s=1.0, seed=a.seed)
    except ValueError as e:  # zswarm.ScenarioError: bad input, in zswarm run's words
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
    torch.set_num_threads(1)  # the agents' processes share the cores
    rows = []
    model = None
    for label, in_process in (("process graph", False), ("in process", True)):
        model, rate = train(sc, in_process, a.steps, a.max_steps, a.seed)
        rows.append((label, a.agents, model.num_timesteps, round(rate, 1)))
        print(f"PPO {label}: {model.num_timesteps} agent-steps of {a.agents} UAVs at {rate:.1f} agent-steps/s")
    assert model is not None
    a.out.mkdir(parents=True, exist_ok=True)
    with open(a.out / "train.csv", "w", newline="") as f:
        csv.writer(f).writerows([("variant", "agents", "agent_steps", "agent_steps_per_s"), *rows])
    model.save(a.out / "ppo.zip")
    order, reward = fly(model, sc, a.max_steps, a.seed + 1000)
    print(f"order μ̄ under the policy trained in process, {a.max_steps} steps: {order:.3f}; mean reward {reward:.3f}")


if __name__ == "__main__":
    main()
