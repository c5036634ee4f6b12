"""What a policy sees and does, as flat arrays: pure functions, numpy in, numpy out.

Observation of one UAV (``float32``, length ``OWN + K·PER_NEIGHBOUR``), from the
:class:`~zswarm.agent.controller.Observation` its controller would get at the same instant:

====================  =====  ==============================================================
slice                 size   what
====================  =====  ==============================================================
0:3                   3      own position [m], world frame (its GNSS fix)
3:6                   3      own velocity [m/s], world frame (its GNSS fix)
6:8                   2      cos, sin of its heading
8                     1      height above ground [m] (its rangefinder)
9 + 8k : 9 + 8k + 3   3      neighbour k's position relative to it, heading frame (x forward, y left, z up) [m]
9 + 8k + 3 : +6       3      neighbour k's velocity [m/s], world frame (0 where unknown: UVDAR)
9 + 8k + 6            1      age of what it knows of neighbour k [s]
9 + 8k + 7            1      mask: 1 for a neighbour, 0 for padding
====================  =====  ==============================================================

Neighbours are the K nearest the UAV knows of, nearest first; the rest is zeros.

Action of one UAV (``float32``, 4): a position step (forward, left, up) [m] in its heading
frame and a heading step [rad], each at most the step at which the tracker's response
reaches its speed limits (:func:`action_limits`); the reference is the UAV's own position
plus the step, as a law's is (the paper's B_s = 0.3 m per tick flies at ≈ 0.3 m/s).
"""

from __future__ import annotations

import math

import numpy as np

from zswarm.agent.controller import Command, Observation
from zswarm.config import Scenario
from zswarm.geometry import heading_to_world

OWN = 9
PER_NEIGHBOUR = 8


def observation_size(k: int) -> int:
    return OWN + PER_NEIGHBOUR * k


def flatten(obs: Observation, k: int) -> np.ndarray:
    """``obs`` as the flat float32 vector above, with at most ``k`` neighbours."""
    out = np.zeros(observation_size(k), dtype=np.float32)
    out[0:3] = obs.position
    out[3:6] = obs.velocity
    out[6] = math.cos(obs.heading)
    out[7] = math.sin(obs.heading)
    out[8] = obs.height_above_ground
    rel = np.asarray(obs.neighbours, dtype=float).reshape(-1, 3)
    if len(rel) and k:
        order = np.argsort((rel * rel).sum(axis=1), kind="stable")[:k]
        vel = np.nan_to_num(np.asarray(obs.neighbour_velocities, dtype=float).reshape(-1, 3)[order])
        age = np.asarray(obs.neighbour_ages, dtype=float).reshape(-1)[order]
        rows = np.column_stack([rel[order], vel, age, np.ones(len(order))])
        out[OWN : OWN + rows.size] = rows.ravel()
    return out


def action_limits(sc: Scenario) -> np.ndarray:
    """(4,) the largest step: forward, left, up [m], heading [rad] — the distance at which the
    tracker's response (velocity = gain × distance to the reference) reaches its speed limits,
    so that a step re-sent each tick can fly the UAV at any speed the tracker allows."""
    tr = sc.tracker
    g, gh = tr.position_gain_per_s, tr.heading_gain_per_s
    return np.array([tr.speed_mps / g, tr.speed_mps / g, tr.vertical_speed_mps / g, tr.heading_rate_radps / gh])


def command(obs: Observation, action: np.ndarray, limits: np.ndarray) -> Command:
    """The flight-stack reference for ``action`` (clipped to ``limits``) from ``obs``."""
    a = np.clip(np.nan_to_num(np.asarray(action, dtype=float).reshape(4)), -limits, limits)
    step = heading_to_world(a[None, :3], obs.heading)[0]
    return Command(np.asarray(obs.position, dtype=float) + step, float(obs.heading + a[3]))
