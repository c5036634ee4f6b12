"""The proximal-only Lennard-Jones flocking law of Amorim et al. (JINT 2024, Sec. 5).

Pure numpy, no I/O. The paper's ambiguities are resolved as in ``docs/design.md`` §4:
θ is the polar angle from +Z (π/2 in the horizontal plane), σ = d_des / 2^{1/α} so that
p(d_des) = 0, and the command is a position + heading reference sent at 5 Hz, as in the
authors' implementation (thulioguilherme/flocking_behavior).

Units: distances [m], angles [rad]. ``u`` and ``ω`` are displacements per control tick [m],
``v`` a heading increment per tick [rad].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from zswarm.geometry import wrap_angle
from zswarm.scenario import MODES, FlockingParams

__all__ = [
    "MODES",
    "MAX_STEP_M",
    "FlockingParams",
    "LawState",
    "wrap_angle",
    "lj_magnitude",
    "proximal_vector",
    "init_state",
    "smooth_heading",
    "reference_step",
]

#: Numerical guard [m per tick]: the LJ term diverges as d → 0 (at 0.1 m, p ≈ 10⁸), and a
#: single noisy detection would then ask for a step of 10⁸ m. The forward and vertical
#: steps are bounded here; a 25 m step already saturates the 1 m/s tracker, so the bound
#: changes nothing the UAV can do in a tick, and it keeps every reference finite and sane.
MAX_STEP_M = 25.0


def lj_magnitude(d, epsilon: float, alpha: float, d_des: float):
    """p_n(d) = −(4αε/d)·[2(σ/d)^{2α} − (σ/d)^α], σ = d_des/2^{1/α}.

    d [m], scalar or array, > 0. Negative below d_des (repulsion), zero at d_des,
    positive beyond (attraction). Returns a float for a scalar input, else an array.
    """
    d_arr = np.asarray(d, dtype=float)
    sigma = d_des / 2.0 ** (1.0 / alpha)
    s = (sigma / d_arr) ** alpha
    p = -(4.0 * alpha * epsilon / d_arr) * (2.0 * s * s - s)
    return float(p) if np.ndim(p) == 0 else p


def proximal_vector(rel, params: FlockingParams, mode: str = "3d") -> np.ndarray:
    """(p_x, p_y, p_z) from neighbour positions ``rel`` (m, 3) [m] in the focal body frame.

    Neighbours farther than ``params.d_lim`` (or at the focal UAV's own position) are
    ignored. In "2d" mode θ = π/2, distances are horizontal and p_z = 0.
    An empty array gives zeros.
    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    rel = np.asarray(rel, dtype=float).reshape(-1, 3)
    if rel.shape[0] == 0:
        return np.zeros(3)
    x, y, z = rel[:, 0], rel[:, 1], rel[:, 2]
    horizontal = np.hypot(x, y)
    d = horizontal if mode == "2d" else np.sqrt(horizontal**2 + z**2)
    keep = (d <= params.d_lim) & (d > 1e-6)
    if not np.any(keep):
        return np.zeros(3)
    x, y, z, d, horizontal = x[keep], y[keep], z[keep], d[keep], horizontal[keep]
    p = lj_magnitude(d, params.epsilon, params.alpha, params.d_des)
    phi = np.arctan2(y, x)
    theta = np.full_like(d, np.pi / 2) if mode == "2d" else np.arctan2(horizontal, z)
    sin_t = np.sin(theta)
    out = np.array(
        [
            np.sum(p * sin_t * np.cos(phi)),
            np.sum(p * sin_t * np.sin(phi)),
            0.0 if mode == "2d" else np.sum(p * np.cos(theta)),
        ]
    )
    return out


@dataclass(frozen=True)
class LawState:
    """What the law remembers between ticks: smoothed heading η_d [rad], altitude z_d [m]."""

    heading_d: float
    z_d: float


def init_state(position, heading: float) -> LawState:
    """State at the start of flocking: hold the current heading [rad] and altitude [m]."""
    return LawState(float(wrap_angle(heading)), float(position[2]))


def smooth_heading(heading_d: float, v: float, gamma: float) -> float:
    """SLERP of the desired heading: η_d + (1−γ)·wrap(η_des − η_d), η_des = η_d + v. [rad]"""
    return float(wrap_angle(heading_d + (1.0 - gamma) * wrap_angle(v)))


def reference_step(
    state: LawState,
    position,
    height_above_ground: float,
    p_vec,
    params: FlockingParams,
    mode: str = "3d",
    z_common: float | None = None,
):
    """One control tick of the law: returns (target position (3,) [m], heading [rad], new state).

    position: own position [m] (world frame); height_above_ground [m]; p_vec: the
    proximal vector from :func:`proximal_vector`. u = κ1·p_x + B_s is the forward step
    along the smoothed heading, v = κ2·p_y the heading increment, ω = κ3·p_z the altitude
    step (3D). h_push = max(0, h_limit − height) lifts the altitude reference. In 2D the
    altitude is held at ``z_common`` (default: the state's z_d) plus h_push.
    """
    position = np.asarray(position, dtype=float)
    px, py, pz = (float(c) for c in p_vec)
    u = float(np.clip(params.kappa1 * px + params.b_s, -MAX_STEP_M, MAX_STEP_M))
    v = params.kappa2 * py
    if not math.isfinite(v):
        v = 0.0
    omega = float(np.clip(params.kappa3 * pz, -MAX_STEP_M, MAX_STEP_M))
    heading_d = smooth_heading(state.heading_d, v, params.gamma)
    h_push = max(0.0, params.h_limit - float(height_above_ground))
    if mode == "2d":
        base = state.z_d if z_common is None else z_common
        z_d = base  # the held altitude does not ratchet up with h_push
        z_target = base + h_push
    else:
        ground = position[2] - float(height_above_ground)
        z_d = max(state.z_d + omega, ground + params.h_limit)
        z_target = z_d
    target = np.array([position[0] + u * math.cos(heading_d), position[1] + u * math.sin(heading_d), z_target])
    return target, heading_d, LawState(heading_d, z_d)
