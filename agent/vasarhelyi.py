"""The flocking law of Vásárhelyi et al. (2018) as a :class:`~zswarm.agent.controller.Controller`.

G. Vásárhelyi, Cs. Virágh, G. Somorjai, T. Nepusz, A. E. Eiben, T. Vicsek, "Optimized
flocking of autonomous drones in confined environments", *Science Robotics* 3(20),
eaat3536 (2018). A velocity law for real drones that share GNSS positions and velocities
by radio, as here: the desired velocity is the sum of

- self-propulsion: ``v_flock`` along the UAV's own velocity (its heading while it hovers);
- short-range repulsion: ``p_rep · (r0_rep − r)`` away from each neighbour closer than ``r0_rep``;
- velocity alignment ("friction"): towards each neighbour's velocity, by ``C_frict`` of
  the part of the velocity difference above a braking curve ``D(r − r0_frict, a_frict, p_frict)``
  (close neighbours must match velocities, far ones may differ);
- walls: virtual "shill" agents on the arena's border moving inwards at ``v_shill``, with
  the same braking-curve rule (``r0_shill``, ``a_shill``, ``p_shill``): only with an arena;

cut to ``v_max``, in the horizontal plane. There is no attraction term: the walls keep
the flock together (in the paper, the arena; here, ``[arena] polygon_m``).

Parameters: the evolutionary-optimised set for a flocking speed of 4 m/s, as SwarmLab
(E. Soria, F. Schiano, D. Floreano, "SwarmLab: a MATLAB drone swarm simulator", IROS 2020,
``param_vasarhelyi.m``) carries it: ``p_rep`` 0.03 1/s, ``r0_frict`` 85.3 m, ``C_frict``
0.05, ``v_frict`` 0.63 m/s, ``p_frict`` 3.2 1/s, ``a_frict`` 4.16 m/s², ``r0_shill`` 0.3 m,
``v_shill`` 13.6 m/s, ``p_shill`` 3.55 1/s, ``a_shill`` 3.02 m/s², with ``r0_rep`` =
``d_ref`` = 25 m. The UAVs here flock at d_des = 6 m and 1 m/s (the tracker's limit), so
the set is *scaled* to r0_rep = ``[flocking] d_des`` and v_flock = the tracker's speed:
lengths by k = r0_rep / 25 m, speeds by s = v_flock / 4 m/s (times by k/s), i.e.
distances × k, speeds × s, gains (1/s) × s/k, accelerations × s²/k — the same law,
smaller and slower (:func:`scaled`). Taking p_rep = 0.03 1/s unscaled with r0_rep = 6 m
made the repulsion 4× too weak for the spacing: UAVs came within 0.3 m and collided.

The velocity becomes a position reference ``lookahead_s`` ahead (the tracker brakes to
stop at its reference: a reference 0.2 s ahead would never let it reach cruise speed),
heading along the velocity; altitude held, pushed up to ``h_limit`` above the ground as
the seed paper's law does. Units: metres, seconds, radians.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from zswarm.agent.controller import Command, Controller, ControllerError, Observation

if TYPE_CHECKING:
    from zswarm.config import Scenario

#: The flocking speed the published parameters were optimised for [m/s].
V_PAPER = 4.0
#: The repulsion range the published set goes with [m] (SwarmLab: r0_rep = d_ref = 25 m).
R0_REP_PAPER = 25.0

#: The published parameters at V_PAPER (see the module docstring): speeds [m/s], gains
#: [1/s], accelerations [m/s²], distances [m].
PAPER = {
    "p_rep": 0.03,
    "r0_frict": 85.3,
    "c_frict": 0.05,
    "v_frict": 0.63,
    "p_frict": 3.2,
    "a_frict": 4.16,
    "r0_shill": 0.3,
    "v_shill": 13.6,
    "p_shill": 3.55,
    "a_shill": 3.02,
}
_SPEEDS, _GAINS, _ACCELS = ("v_frict", "v_shill"), ("p_rep", "p_frict", "p_shill"), ("a_frict", "a_shill")
_DISTANCES = ("r0_frict", "r0_shill")


def braking(r, a: float, p: float):
    """The braking curve D(r, a, p) [m/s]: the speed from which a UAV braking at ``a``
    [m/s²] (linear with gain ``p`` [1/s] near the end) stops within ``r`` [m]; 0 for r ≤ 0."""
    r = np.asarray(r, dtype=float)
    linear = r * p
    smooth = np.sqrt(np.maximum(2.0 * a * r - a * a / (p * p), 0.0))
    return np.where(r <= 0.0, 0.0, np.where(linear < a / p, linear, smooth))


def scaled(v_flock: float, r0_rep: float = R0_REP_PAPER) -> dict[str, float]:
    """The published parameters carried from (V_PAPER, R0_REP_PAPER) to a flock that flies
    at ``v_flock`` [m/s] with repulsion range ``r0_rep`` [m]: the same law, smaller and slower.

    Lengths scale by k = r0_rep / 25 m, speeds by s = v_flock / 4 m/s, so times by k/s:
    distances × k, speeds × s, gains [1/s] × s/k, accelerations [m/s²] × s²/k."""
    s, k = v_flock / V_PAPER, r0_rep / R0_REP_PAPER
    out = dict(PAPER)
    for key in _DISTANCES:
        out[key] *= k
    for key in _SPEEDS:
        out[key] *= s
    for key in _GAINS:
        out[key] *= s / k
    for key in _ACCELS:
        out[key] *= s * s / k
    return out


def wall_velocity(position, velocity, polygon, r0: float, v_shill: float, a: float, p: float) -> np.ndarray:
    """Σ over the arena's edges of the shill-agent term (2,) [m/s] for a UAV at ``position``
    (2,) [m] with ``velocity`` (2,) [m/s]; ``polygon`` (k, 2) [m] corners in either order."""
    poly = np.asarray(polygon, dtype=float).reshape(-1, 2)
    if len(poly) < 3:
        return np.zeros(2)
    a_pts, b_pts = poly, np.roll(poly, -1, axis=0)
    ccw = np.sum(a_pts[:, 0] * b_pts[:, 1] - b_pts[:, 0] * a_pts[:, 1]) > 0
    edge = b_pts - a_pts
    length = np.maximum(np.hypot(edge[:, 0], edge[:, 1]), 1e-9)
    inward = np.stack([-edge[:, 1], edge[:, 0]], axis=1) / length[:, None]
    if not ccw:
        inward = -inward
    s = np.clip(np.sum((position - a_pts) * edge, axis=1) / length**2, 0.0, 1.0)
    nearest = a_pts + s[:, None] * edge
    dist = np.hypot(*(nearest - position).T)
    dv = v_shill * inward - velocity
    dv_norm = np.hypot(dv[:, 0], dv[:, 1])
    over = dv_norm - braking(dist - r0, a, p)
    use = (over > 0) & (dv_norm > 1e-9)
    return np.sum((over[use] / dv_norm[use])[:, None] * dv[use], axis=0) if np.any(use) else np.zeros(2)


def desired_velocity(obs: Observation, prm: Mapping[str, Any], polygon=()) -> np.ndarray:
    """The law's desired horizontal velocity (2,) [m/s] for ``obs`` with parameters ``prm``
    (the keys of :data:`PAPER`, scaled, plus ``v_flock``, ``v_max``, ``r0_rep``)."""
    v_i = np.asarray(obs.velocity, dtype=float)[:2]
    speed = float(np.hypot(*v_i))
    along = v_i / speed if speed > 0.1 else np.array([math.cos(obs.heading), math.sin(obs.heading)])
    v = prm["v_flock"] * along
    rel = obs.neighbours_world()[:, :2]  # neighbour − self, world axes [m]
    r = np.hypot(rel[:, 0], rel[:, 1])
    near = (r < prm["r0_rep"]) & (r > 1e-6)
    if np.any(near):
        v = v - np.sum((prm["p_rep"] * (prm["r0_rep"] - r[near]) / r[near])[:, None] * rel[near], axis=0)
    v_j = np.asarray(obs.neighbour_velocities, dtype=float).reshape(-1, 3)[:, :2]
    dv = v_j - v_i
    dv_norm = np.hypot(dv[:, 0], dv[:, 1])
    v_allowed = np.maximum(prm["v_frict"], braking(r - prm["r0_frict"], prm["a_frict"], prm["p_frict"]))
    align = np.isfinite(dv_norm) & (dv_norm > v_allowed) & (r > 1e-6)
    if np.any(align):
        v = v + np.sum((prm["c_frict"] * (dv_norm[align] - v_allowed[align]) / dv_norm[align])[:, None] * dv[align], axis=0)
    if len(polygon):
        pos = np.asarray(obs.position, dtype=float)[:2]
        v = v + wall_velocity(pos, v_i, polygon, prm["r0_shill"], prm["v_shill"], prm["a_shill"], prm["p_shill"])
    norm = float(np.hypot(*v))
    return v * (prm["v_max"] / norm) if norm > prm["v_max"] else v


class Vasarhelyi(Controller):
    """Vásárhelyi et al. (Science Robotics 2018), see the module docstring.

    Parameters (``[controller.params]``, all optional): ``v_flock`` [m/s] (default: the
    tracker's speed limit), ``v_max`` [m/s] (default: v_flock), ``r0_rep`` [m] (default:
    ``flocking.d_des``; with v_flock it sets the scaling of the published set), ``h_limit`` [m] (default: ``flocking.h_limit``), ``lookahead_s``
    [s] (2), ``arena`` (corners [m], default ``[arena] polygon_m``), and any key of
    :data:`PAPER` to override its scaled value.
    """

    def __init__(self, agent_id: int, params: Mapping[str, Any] | None = None) -> None:
        super().__init__(agent_id, params)
        prm = dict(self.params)
        known = {"v_flock", "v_max", "r0_rep", "h_limit", "lookahead_s", "arena", *PAPER}
        unknown = sorted(set(prm) - known)
        if unknown:
            raise ControllerError(f"Vasarhelyi: unknown parameter(s) {', '.join(unknown)} (allowed: {', '.join(sorted(known))})")
        v_flock = float(prm.pop("v_flock", 1.0))
        r0_rep = float(prm.pop("r0_rep", 6.0))
        if not (v_flock > 0 and r0_rep > 0):
            raise ControllerError(f"Vasarhelyi: v_flock and r0_rep must be > 0, got {v_flock}, {r0_rep}")
        self.prm: dict[str, float] = {**scaled(v_flock, r0_rep), "v_flock": v_flock, "v_max": v_flock, "r0_rep": r0_rep}
        self.h_limit = float(prm.pop("h_limit", 2.0))
        self.lookahead_s = float(prm.pop("lookahead_s", 2.0))
        self.arena = np.asarray(prm.pop("arena", ()), dtype=float).reshape(-1, 2)
        self.prm.update({k: float(v) for k, v in prm.items()})

    @classmethod
    def from_scenario(cls, agent_id: int, sc: Scenario) -> Vasarhelyi:
        base = {
            "v_flock": sc.tracker.speed_mps,
            "r0_rep": sc.flocking.d_des,
            "h_limit": sc.flocking.h_limit,
            "arena": [list(c) for c in sc.arena.polygon_m],
        }
        return cls(agent_id, {**base, **sc.controller.params})

    def decide(self, obs: Observation) -> Command:
        v = desired_velocity(obs, self.prm, self.arena)
        pos = np.asarray(obs.position, dtype=float)
        z = pos[2] + max(0.0, self.h_limit - obs.height_above_ground)
        target = np.array([pos[0] + v[0] * self.lookahead_s, pos[1] + v[1] * self.lookahead_s, z])
        heading = math.atan2(v[1], v[0]) if np.hypot(*v) > 0.05 else obs.heading
        return Command(target, heading)
