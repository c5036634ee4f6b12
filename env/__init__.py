"""``zswarm.env``: multi-agent learning over zswarm (the ``rl`` extra: pettingzoo, gymnasium).

``SwarmParallelEnv(scenario, in_process=True)``: a PettingZoo ParallelEnv, one agent per UAV
(:mod:`zswarm.env.parallel`); observations and actions as flat arrays
(:mod:`zswarm.env.spaces`); rewards (:mod:`zswarm.env.rewards`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from zswarm.env.parallel import SwarmParallelEnv

__all__ = ["SwarmParallelEnv"]


def __getattr__(name: str) -> Any:  # imported on first use: pettingzoo only when the env is
    if name == "SwarmParallelEnv":
        from zswarm.env.parallel import SwarmParallelEnv

        return SwarmParallelEnv
    raise AttributeError(f"module 'zswarm.env' has no attribute {name!r}")
