"""UVDAR: mutual relative localisation of UAVs by blinking UV LEDs and fisheye cameras
(ctu-mrs/uvdar_core, Walter et al.), modelled from its geometry (DESIGN §5).

A neighbour is **detected** by an observer when
* it is within ``max_range`` (≈ 15 m),
* it lies in the field of view of one of the observer's cameras (fisheyes of ≈ 180°
  horizontally; the 752 × 480 px sensor at ≈ 240 px/rad gives ≈ 115° vertically),
* the observer is inside the 120° emission cone of the neighbour's LEDs (the LEDs face
  outward horizontally, so the elevation seen from the neighbour must be within ±60°),
* the line of sight is clear (the world ray-casts it: terrain and other UAVs occlude).

A detection is reported only after the neighbour has been seen for ``decode_s`` (≈ 0.3 s,
to decode its blink ID); a lost neighbour's last estimate is kept (moved with the
observer) until ``track_timeout_s`` (3 s) has passed.

**Noise** from pixel noise σ_px ≈ 2 px on f ≈ 240 px/rad: bearing σ = σ_px / f ≈ 0.5°
(azimuth and elevation); range from the apparent separation b of LEDs ≈ 0.49 m apart,
relative σ_r / d = σ_px·d / (f·b) (≈ 5 % at 3 m, 17 % at 10 m: absolute error ∝ d²).
When the LEDs' apparent separation falls below ``min_separation_px`` they blur into one:
bearing only, the range is a guess (d_guess) and the covariance is stretched along the
bearing.

Everything is in the observer's heading frame (x forward along its heading, z up);
numpy in, numpy out, seeded.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class UvdarParams:
    cameras_deg: tuple[float, ...] = (90.0, -90.0)  # camera yaw offsets from the heading [deg]
    hfov_deg: float = 180.0  # horizontal field of view of one camera [deg]
    vfov_deg: float = 115.0  # vertical field of view [deg]
    max_range: float = 15.0  # [m]
    led_cone_deg: float = 120.0  # full emission cone of the LEDs [deg]
    pixel_noise: float = 2.0  # σ [px]
    focal_px_per_rad: float = 240.0  # fisheye scale [px/rad]
    led_baseline: float = 0.49  # apparent LED separation used for range [m]
    min_separation_px: float = 3.0  # below this the LEDs blur into one blob [px]
    range_noise_scale: float = 1.0  # multiplies the geometric range noise (sensitivity studies)
    decode_s: float = 0.3  # visibility needed before a blink ID is decoded [s]
    track_timeout_s: float = 3.0  # a track unseen this long is dropped [s]
    rate_hz: float = 10.0  # output rate [Hz]
    d_guess: float = 6.0  # range assumed for bearing-only detections [m]

    @property
    def bearing_sigma(self) -> float:
        """Bearing noise σ [rad]."""
        return self.pixel_noise / self.focal_px_per_rad

    def range_sigma(self, d):
        """Range noise σ [m] at distance d [m]: σ_px·d² / (f·b)."""
        d = np.asarray(d, dtype=float)
        return self.range_noise_scale * self.pixel_noise * d * d / (self.focal_px_per_rad * self.led_baseline)


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def visible(positions: np.ndarray, headings: np.ndarray, line_of_sight: np.ndarray, params: UvdarParams,
            camera_ok: np.ndarray | None = None) -> np.ndarray:
    """(N, N) bool: observer i sees neighbour j (geometry, cones, FOV, range, occlusion).

    camera_ok: (N, cameras) bool, False for a failed camera (default: all working)."""
    x = np.asarray(positions, dtype=float)
    rel = x[None, :, :] - x[:, None, :]  # rel[i, j] = x_j − x_i, world axes
    d = np.linalg.norm(rel, axis=2)
    horiz = np.hypot(rel[..., 0], rel[..., 1])
    elev = np.arctan2(rel[..., 2], horiz)  # elevation of j seen from i
    az_world = np.arctan2(rel[..., 1], rel[..., 0])
    az_body = _wrap(az_world - np.asarray(headings)[:, None])
    in_fov = np.zeros_like(d, dtype=bool)
    for k, cam in enumerate(params.cameras_deg):
        off = _wrap(az_body - np.radians(cam))
        seen = (np.abs(off) <= np.radians(params.hfov_deg) / 2) & (np.abs(elev) <= np.radians(params.vfov_deg) / 2)
        if camera_ok is not None:
            seen &= np.asarray(camera_ok)[:, k][:, None]
        in_fov |= seen
    # the observer must be inside j's LED cone: elevation of i seen from j is −elev
    in_cone = np.abs(elev) <= np.radians(params.led_cone_deg) / 2
    ok = (d <= params.max_range) & in_fov & in_cone & np.asarray(line_of_sight, dtype=bool)
    np.fill_diagonal(ok, False)
    return ok


def measure(rel_body: np.ndarray, params: UvdarParams, rng: np.random.Generator):
    """Noisy relative positions and covariances for true relative positions (m, 3) [m].

    Returns (positions (m, 3) [m], covariances (m, 3, 3) [m²], bearing_only (m,) bool).
    """
    rel = np.asarray(rel_body, dtype=float).reshape(-1, 3)
    m = rel.shape[0]
    d = np.linalg.norm(rel, axis=1)
    az = np.arctan2(rel[:, 1], rel[:, 0])
    el = np.arctan2(rel[:, 2], np.hypot(rel[:, 0], rel[:, 1]))
    sb = params.bearing_sigma
    sep_px = params.focal_px_per_rad * params.led_baseline / np.maximum(d, 1e-6)
    bearing_only = sep_px < params.min_separation_px
    sr = params.range_sigma(d)
    az_m = az + sb * rng.standard_normal(m)
    el_m = el + sb * rng.standard_normal(m)
    d_m = np.where(bearing_only, params.d_guess, np.maximum(0.05, d + sr * rng.standard_normal(m)))
    sr_rep = np.where(bearing_only, params.max_range, sr)
    u = np.stack([np.cos(el_m) * np.cos(az_m), np.cos(el_m) * np.sin(az_m), np.sin(el_m)], axis=1)
    pos = u * d_m[:, None]
    # covariance: σ_r² along the bearing, (d·σ_b)² across it
    across = (d_m * sb) ** 2
    cov = across[:, None, None] * np.eye(3)[None] + (sr_rep**2 - across)[:, None, None] * np.einsum("mi,mj->mij", u, u)
    return pos, cov, bearing_only


class UvdarTracker:
    """Per-observer decode delay and track hold, over world-frame offsets."""

    def __init__(self, n: int, params: UvdarParams):
        self.p = params
        self.first_seen = np.full((n, n), np.nan)  # start of the current visible streak [s]
        self.last_seen = np.full((n, n), -np.inf)
        self.offset_world = np.zeros((n, n, 3))  # last measured offset, world axes [m]
        self.cov = np.zeros((n, n, 3, 3))
        self.decoded = np.zeros((n, n), dtype=bool)

    def update(self, t: float, vis: np.ndarray, offsets_world: np.ndarray, covs: np.ndarray) -> None:
        """vis (n, n); offsets_world/covs: measurements where vis is True (others ignored)."""
        new_streak = vis & np.isnan(self.first_seen)
        self.first_seen[new_streak] = t
        self.first_seen[~vis] = np.nan
        self.decoded |= vis & (t - self.first_seen >= self.p.decode_s - 1e-9)
        self.last_seen[vis] = t
        self.offset_world[vis] = offsets_world[vis]
        self.cov[vis] = covs[vis]
        dropped = (t - self.last_seen) > self.p.track_timeout_s
        self.decoded &= ~dropped

    def tracks(self, i: int, t: float):
        """(neighbour ids, world-axis offsets (m, 3), covariances, age [s]) of i's live tracks."""
        ids = np.nonzero(self.decoded[i])[0]
        return ids, self.offset_world[i, ids], self.cov[i, ids], t - self.last_seen[i, ids]
