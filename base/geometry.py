"""Small geometry shared by the world and the agents: angle wrapping, the yaw rotation
between the world frame and a UAV's heading frame, and the few trigonometric and 3 × 3
matrix operations the flight path needs, computed the same way on every CPU.

The heading frame (docs/design.md §4) has x forward along the heading η, y to the left,
z up: a world vector is turned into it by rotating by −η about z. Angles in radians,
lengths in metres. Every caller in zswarm goes through these functions, so the
arithmetic (and therefore every rounding) is the same everywhere.

Same bits on any machine: NumPy picks a SIMD kernel per CPU for its transcendental
ufuncs (``np.sin``, ``np.cos``, ``np.arctan2``, ``np.exp``, ``np.power``…: SVML on
AVX-512 CPUs), and ``@``/``np.matmul``/``np.dot``/``np.linalg`` call OpenBLAS, which
picks its kernels (FMA or not, another summation order) per CPU. Either makes a seeded
flight depend on the machine. So :func:`cos_sin` and :func:`atan2` call the C library
(``math``) one element at a time, and the matrix products below are written out as
elementwise products and sums in a fixed order (IEEE arithmetic, the same on any CPU).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def wrap_angle(a):
    """Wrap an angle or array of angles [rad] to [-π, π)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def cos_sin(angle) -> tuple[Any, Any]:
    """(cos, sin) of an angle [rad] (two floats) or of an array of angles (two arrays of its shape).

    From the C library element by element, never NumPy's CPU-dispatched ``np.cos``/``np.sin``."""
    if np.ndim(angle) == 0:
        a = float(angle)
        return math.cos(a), math.sin(a)
    a = np.asarray(angle, dtype=float)
    flat = a.ravel().tolist()
    c = np.fromiter(map(math.cos, flat), float, len(flat))
    s = np.fromiter(map(math.sin, flat), float, len(flat))
    return c.reshape(a.shape), s.reshape(a.shape)


def atan2(y, x) -> Any:
    """Elementwise atan2(y, x) [rad] of arrays (broadcast) or scalars (a float).

    From the C library element by element, never NumPy's CPU-dispatched ``np.arctan2``."""
    if np.ndim(y) == 0 and np.ndim(x) == 0:
        return math.atan2(float(y), float(x))
    yb, xb = np.asarray(y, dtype=float), np.asarray(x, dtype=float)
    if yb.shape != xb.shape:
        yb, xb = np.broadcast_arrays(yb, xb)
    return np.fromiter(map(math.atan2, yb.ravel().tolist(), xb.ravel().tolist()), float, yb.size).reshape(yb.shape)


def matvec(A, v) -> np.ndarray:
    """A·v for 3 × 3 matrices (..., 3, 3) and vectors (..., 3), broadcast; no BLAS.

    Each component is (a₀v₀ + a₁v₁) + a₂v₂, in that order."""
    P = np.asarray(A, dtype=float) * np.asarray(v, dtype=float)[..., None, :]
    return P[..., 0] + P[..., 1] + P[..., 2]


def matvec_t(A, v) -> np.ndarray:
    """Aᵀ·v for 3 × 3 matrices (..., 3, 3) and vectors (..., 3), broadcast; no BLAS."""
    P = np.asarray(A, dtype=float) * np.asarray(v, dtype=float)[..., :, None]
    return P[..., 0, :] + P[..., 1, :] + P[..., 2, :]


def matmul(A, B) -> np.ndarray:
    """A·B for 3 × 3 matrices (..., 3, 3), broadcast; no BLAS. Sums in a fixed order."""
    P = np.asarray(A, dtype=float)[..., :, :, None] * np.asarray(B, dtype=float)[..., None, :, :]
    return P[..., :, 0, :] + P[..., :, 1, :] + P[..., :, 2, :]


def matmul_t(A, B) -> np.ndarray:
    """Aᵀ·B for 3 × 3 matrices (..., 3, 3), broadcast; no BLAS. Sums in a fixed order."""
    P = np.asarray(A, dtype=float)[..., :, :, None] * np.asarray(B, dtype=float)[..., :, None, :]
    return P[..., 0, :, :] + P[..., 1, :, :] + P[..., 2, :, :]


def world_to_heading(vectors, heading) -> np.ndarray:
    """Rotate world-frame vectors (m, 3) by −heading [rad] into the heading frame.

    ``heading`` is a scalar or one angle per vector (m,)."""
    v = np.asarray(vectors, dtype=float).reshape(-1, 3)
    c, s = cos_sin(heading)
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
    c, s = cos_sin(h)
    R = np.zeros(h.shape + (3, 3))
    R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1], R[..., 2, 2] = c, -s, s, c, 1.0
    return R


def start_grid(n: int, spacing: float) -> np.ndarray:
    """(n, 2) [m]: a near-square grid of ``n`` points ``spacing`` apart, centred on the origin,
    row by row (the start layout before its jitter)."""
    cols = int(math.ceil(math.sqrt(n)))
    rows = int(math.ceil(n / cols))
    idx = np.arange(n)
    return np.stack([(idx % cols) - (cols - 1) / 2, (idx // cols) - (rows - 1) / 2], axis=1) * spacing


def inside_polygon(xy, polygon) -> np.ndarray:
    """(n,) bool: is each point (n, 2) [m] strictly inside the polygon (k, 2) (even–odd rule)?"""
    poly = np.asarray(polygon, dtype=float).reshape(-1, 2)
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    x, y = xy[:, 0:1], xy[:, 1:2]
    a, b = poly, np.roll(poly, -1, axis=0)
    crosses = (a[:, 1] > y) != (b[:, 1] > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_at = a[:, 0] + (y - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
    return (np.count_nonzero(crosses & (x < x_at), axis=1) % 2) == 1
