"""Small planar geometry shared by the world and the agents: angle wrapping and the yaw
rotation between the world frame and a UAV's heading frame.

The heading frame (docs/design.md §4) has x forward along the heading η, y to the left,
z up: a world vector is turned into it by rotating by −η about z. Pure numpy; angles in
radians, lengths in metres. Every caller in zswarm goes through these functions, so the
arithmetic (and therefore every rounding) is the same everywhere.
"""

from __future__ import annotations

import numpy as np


def wrap_angle(a):
    """Wrap an angle or array of angles [rad] to [-π, π)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def world_to_heading(vectors, heading) -> np.ndarray:
    """Rotate world-frame vectors (m, 3) by −heading [rad] into the heading frame.

    ``heading`` is a scalar or one angle per vector (m,)."""
    v = np.asarray(vectors, dtype=float).reshape(-1, 3)
    c, s = np.cos(heading), np.sin(heading)
    out = np.empty_like(v)
    out[:, 0] = c * v[:, 0] + s * v[:, 1]
    out[:, 1] = -s * v[:, 0] + c * v[:, 1]
    out[:, 2] = v[:, 2]
    return out


def heading_to_world(vectors, heading) -> np.ndarray:
    """Rotate heading-frame vectors (m, 3) by +heading [rad] back into world axes (the inverse of :func:`world_to_heading`)."""
    return world_to_heading(vectors, -np.asarray(heading, dtype=float))


def yaw_matrix(heading) -> np.ndarray:
    """Heading frame → world rotation about z: (3, 3) for a scalar, (m, 3, 3) for (m,) [rad]."""
    h = np.asarray(heading, dtype=float)
    c, s = np.cos(h), np.sin(h)
    R = np.zeros(h.shape + (3, 3))
    R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1], R[..., 2, 2] = c, -s, s, c, 1.0
    return R
