"""Procedural desert terrain: a seeded heightfield of dunes, and exact height look-ups.

The heightfield is a square grid of ``n × n`` samples ``heights[row, col]`` [m] at
``resolution`` [m], centred on the world origin: sample (row, col) sits at
x = (col − (n−1)/2)·resolution, y = (row − (n−1)/2)·resolution. :func:`height_at`
interpolates on the same two triangles per cell that Bullet's heightfield collides with,
so it matches a downward ray cast.
"""

from __future__ import annotations

import hashlib
import math
import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np


def _sin(a: np.ndarray) -> np.ndarray:
    """sin elementwise from the C library: np.sin picks its kernel per CPU, and the
    terrain must be the same bits on every machine."""
    return np.fromiter(map(math.sin, a.ravel().tolist()), float, a.size).reshape(a.shape)


@dataclass(frozen=True)
class Terrain:
    """heights: (n, n) [m], >= 0; resolution: sample spacing [m]."""

    heights: np.ndarray
    resolution: float

    @property
    def size(self) -> int:
        return self.heights.shape[0]

    @property
    def extent_m(self) -> float:
        """Side length of the terrain [m]."""
        return (self.size - 1) * self.resolution

    @property
    def max_height(self) -> float:
        return float(self.heights.max())


#: where computed heightfields are kept between processes: ``ZSWARM_CACHE_DIR``, else
#: ``$XDG_CACHE_HOME/zswarm``, else ``~/.cache/zswarm``
ENV_CACHE = "ZSWARM_CACHE_DIR"


def _cache_file(seed: int, extent_m: float, resolution: float, max_height: float) -> Path | None:
    """The cache file of these dunes: named by a hash of the arguments, this module's source
    and numpy's version (what the heights depend on), so any change computes them afresh."""
    root = os.environ.get(ENV_CACHE) or os.path.join(os.environ.get("XDG_CACHE_HOME") or "~/.cache", "zswarm")
    try:
        src = Path(__file__).read_bytes()
    except OSError:
        return None
    key = hashlib.sha256(repr((seed, extent_m, resolution, max_height, np.__version__)).encode() + src).hexdigest()
    return Path(root).expanduser() / f"dunes-{key[:32]}.npy"


@lru_cache(maxsize=4)
def generate_dunes(seed: int, extent_m: float = 400.0, resolution: float = 1.0, max_height: float = 2.5) -> Terrain:
    """A seeded field of dunes: ridges of a few wavelengths (15–80 m) with random
    orientations and phases, shaped asymmetrically like wind-blown dunes, plus small
    ripples; rescaled to [0, max_height] [m]. ``max_height`` 0 gives flat ground.

    The heights take ≈ 1 s to compute at the default 1 m (four million ``math.sin``, for the
    same bits on every CPU), so they are kept: in the process (the learning env's episodes)
    and in a cache file (:func:`_cache_file`; the same bits, read back exactly; a file that
    cannot be read or written is computed afresh). Their array is read-only."""
    if extent_m <= 0 or resolution <= 0 or resolution > extent_m:
        raise ValueError("terrain extent and resolution must be > 0")
    if max_height < 0:
        raise ValueError("dune height must be >= 0")
    n = int(round(extent_m / resolution)) + 1
    path = _cache_file(seed, extent_m, resolution, max_height)
    z = _cached(path, n)
    if z is None:
        z = _dunes(seed, n, resolution, max_height)
        _store(path, z)
    z.flags.writeable = False
    return Terrain(heights=z, resolution=float(resolution))


def _cached(path: Path | None, n: int) -> np.ndarray | None:
    """The heights in ``path``, or None (no file, unreadable, or not an (n, n) finite array)."""
    if path is None or not path.is_file():
        return None
    try:
        z = np.load(path, allow_pickle=False)
    except (OSError, ValueError):
        return None
    ok = z.shape == (n, n) and z.dtype == np.float64 and bool(np.isfinite(z).all()) and float(z.min()) >= 0
    return np.array(z) if ok else None


def _store(path: Path | None, z: np.ndarray) -> None:
    """Keep ``z`` in ``path`` (written beside it, then renamed: a reader never sees half a file);
    a cache that cannot be written (a read-only root file system) is left out."""
    if path is None:
        return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
        with open(tmp, "wb") as f:
            np.save(f, z, allow_pickle=False)
        os.replace(tmp, path)
    except OSError:
        return


def _dunes(seed: int, n: int, resolution: float, max_height: float) -> np.ndarray:
    """The heights [m] of :func:`generate_dunes`, computed."""
    rng = np.random.default_rng(seed)
    coords = (np.arange(n) - (n - 1) / 2) * resolution
    x, y = np.meshgrid(coords, coords)  # x varies along columns, y along rows
    z = np.zeros((n, n))
    wind = rng.uniform(0, 2 * np.pi)  # dunes line up across a prevailing wind
    for wavelength in (80.0, 45.0, 28.0, 15.0):
        for _ in range(2):
            ang = wind + rng.normal(0, 0.35)
            phase = rng.uniform(0, 2 * np.pi)
            c, si = math.cos(ang), math.sin(ang)
            s = (x * c + y * si) * (2 * np.pi / wavelength) + phase
            # crest line meanders; a skewed profile gives a gentle windward and a steep lee side
            s += 0.6 * _sin((-x * si + y * c) * 2 * np.pi / (3.1 * wavelength) + phase)
            ridge = _sin(s) + 0.35 * _sin(2 * s + 0.7)
            z += (wavelength / 80.0) ** 0.7 * rng.uniform(0.6, 1.0) * ridge
    z += 0.04 * rng.standard_normal((n, n))  # ripples
    z -= z.min()
    top = z.max()
    return z * (max_height / top) if top > 0 and max_height > 0 else np.zeros_like(z)


_heights_kernel: dict = {}


def _compiled_heights():
    """The compiled look-up when ZSWARM_WORLD_KERNELS asks for the compiled path, else None
    (remembered per value of the variable; world/kernels.py is imported only for "numba")."""
    value = os.environ.get("ZSWARM_WORLD_KERNELS")
    if value not in _heights_kernel:
        from zswarm.world import kernels

        _heights_kernel[value] = kernels.compiled("heights") if kernels.chosen_path() == "numba" else None
    return _heights_kernel[value]


def height_at(terrain: Terrain, xy) -> np.ndarray:
    """Terrain height [m] under world points ``xy`` (m, 2) [m]; 0 outside the field.

    Bullet splits each cell (r, c)-(r+1, c+1) along the anti-diagonal from (r, c+1) to
    (r+1, c); this interpolates on those two triangles (checked against ray casts).
    """
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    kernel = _compiled_heights()
    if kernel is not None:  # the same bits, compiled (world/kernels.py heights_at)
        out = np.empty(xy.shape[0])
        kernel(terrain.heights, float(terrain.resolution), np.ascontiguousarray(xy), out)
        return out
    h = terrain.heights
    n = terrain.size
    half = (n - 1) / 2
    fc = xy[:, 0] / terrain.resolution + half
    fr = xy[:, 1] / terrain.resolution + half
    inside = (fc >= 0) & (fc <= n - 1) & (fr >= 0) & (fr <= n - 1)
    c0 = np.clip(np.floor(fc).astype(int), 0, n - 2)
    r0 = np.clip(np.floor(fr).astype(int), 0, n - 2)
    u = np.clip(fc - c0, 0, 1)  # along columns
    v = np.clip(fr - r0, 0, 1)  # along rows
    h00 = h[r0, c0]
    h01 = h[r0, c0 + 1]
    h10 = h[r0 + 1, c0]
    h11 = h[r0 + 1, c0 + 1]
    z = np.where(
        u + v <= 1.0,
        h00 + u * (h01 - h00) + v * (h10 - h00),
        h11 + (1.0 - u) * (h10 - h11) + (1.0 - v) * (h01 - h11),
    )
    return np.where(inside, z, 0.0)
