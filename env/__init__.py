"""``zswarm.env``: multi-agent learning over zswarm (the ``rl`` extra: pettingzoo, gymnasium).

A PettingZoo ParallelEnv, one agent per UAV (:mod:`zswarm.env.parallel`); observations and
actions as flat arrays (:mod:`zswarm.env.spaces`); rewards (:mod:`zswarm.env.rewards`).
By default it flies the process graph, as ``zswarm run`` does (a router, the world, one
agent process per UAV)::

    import zswarm
    from zswarm.env import SwarmParallelEnv

    env = SwarmParallelEnv(zswarm.Scenario.load(None, agents=4, hover_s=1.0))
    obs, infos = env.reset(seed=1)
    actions = {u: env.action_space(u).sample() for u in env.agents}
    obs, rewards, terminated, truncated, infos = env.step(actions)
    env.close()

``SwarmParallelEnv(sc, in_process=True)`` puts the world core and every brain in this
process instead (faster, no Zenoh): the same episode for the same seed and actions.
Without the extra, ``from zswarm.env import SwarmParallelEnv`` raises an ImportError that
names it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from zswarm.env.parallel import SwarmParallelEnv

__all__ = ["SwarmParallelEnv"]


def __getattr__(name: str) -> Any:  # imported on first use: pettingzoo only when the env is
    if name == "SwarmParallelEnv":
        for module in ("gymnasium", "pettingzoo"):  # the rl extra's, named before anything else imports
            try:
                __import__(module)
            except ImportError as e:
                raise ImportError(f"zswarm.env needs {module} ({e}): pip install 'zswarm[rl]'", name=module) from None
        from zswarm.env.parallel import SwarmParallelEnv

        return SwarmParallelEnv
    raise AttributeError(f"module 'zswarm.env' has no attribute {name!r}")
