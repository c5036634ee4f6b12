"""Rewards for :class:`~zswarm.env.parallel.SwarmParallelEnv`: pure functions of the true state.

A reward is any callable ``reward(state: RewardState) -> np.ndarray`` (one float per UAV);
:func:`flocking_reward` is the default. Units: metres, seconds, radians.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from zswarm.geometry import atan2
from zswarm.world.metrics import order, pair_distances


@dataclass(frozen=True)
class RewardState:
    """The swarm after a control tick, ground truth, world frame.

    positions (n, 3) [m]; velocities (n, 3) [m/s]; flying (n,) bool (neither crashed nor
    landed); crashed_now (n,) bool: crashed during this tick; d_des: desired spacing [m];
    d_lim: the law's perception limit [m] (who counts as a neighbour); dt: the tick [s]."""

    positions: np.ndarray
    velocities: np.ndarray
    flying: np.ndarray
    crashed_now: np.ndarray
    d_des: float
    d_lim: float
    dt: float


def flocking_reward(state: RewardState, w_order: float = 1.0, w_spacing: float = 0.5, collision: float = 10.0) -> np.ndarray:
    """Per UAV: ``w_order``·ψ (the order of the flying UAVs' horizontal velocity directions,
    shared) − ``w_spacing``·mean over its neighbours within d_lim of ((d − d_des)/d_des)²,
    − ``w_spacing`` when it has none (alone), − ``collision`` for a UAV that crashed this tick.
    UAVs that no longer fly get 0 (besides the crash penalty)."""
    fly = np.asarray(state.flying, dtype=bool)
    v = np.asarray(state.velocities, dtype=float)[fly]
    psi = order(atan2(v[:, 1], v[:, 0])) if fly.sum() >= 2 else 0.0
    d = pair_distances(state.positions)
    d[~fly, :] = np.inf
    d[:, ~fly] = np.inf
    near = d < state.d_lim
    err = np.where(near, ((d - state.d_des) / state.d_des) ** 2, 0.0)
    count = near.sum(axis=1)
    spacing = np.where(count > 0, err.sum(axis=1) / np.maximum(count, 1), 1.0)
    r = np.where(fly, w_order * psi - w_spacing * spacing, 0.0)
    return r - collision * np.asarray(state.crashed_now, dtype=float)
