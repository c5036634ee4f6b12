"""UVDAR: mutual relative localisation of UAVs by blinking UV LEDs and fisheye cameras
(ctu-mrs/uvdar_core, Walter et al.), modelled from its geometry (docs/design.md §5).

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

**Persistent errors** (assumed; no published figures found): a relative range bias and a
bearing bias per observer, neighbour and visible LED pair, drawn once, so the error holds
while the geometry holds and changes when another pair of LEDs comes into view; and
**phantoms**, blobs (glints, reflections) decoded as some neighbour's ID at
``false_rate_hz`` per observer.

Everything is in the observer's heading frame (x forward along its heading, z up);
numpy in, numpy out, seeded. Angles go through ``math`` (:func:`zswarm.geometry.cos_sin`,
:func:`zswarm.geometry.atan2`), never NumPy's transcendental ufuncs, which pick their
kernels per CPU: a camera model must not make a flight depend on the machine.
"""

from __future__ import annotations

import math

import numpy as np

from zswarm.config import UvdarParams
from zswarm.geometry import atan2, cos_sin, wrap_angle

__all__ = [
    "UvdarParams",
    "bearing_sigma",
    "range_sigma",
    "visible",
    "visible_pair",
    "led_separation",
    "sim_range_sigma",
    "measure",
    "phantoms",
    "UvdarTracker",
]


def bearing_sigma(params: UvdarParams) -> float:
    """Bearing noise σ [rad]: pixel noise over the fisheye scale."""
    return params.pixel_noise / params.focal_px_per_rad


def range_sigma(params: UvdarParams, d, baseline=None):
    """Range noise σ [m] at distance d [m]: σ_sep·d² / (f·b), times ``range_noise_scale``.

    ``baseline``: the apparent LED separation b [m] (default: the fixed ``led_baseline``).
    With the visible-LED model the separation is measured between two blob centroids,
    each with σ_px of noise: σ_sep = √2·σ_px."""
    d = np.asarray(d, dtype=float)
    if baseline is None or params.range_model == "diagonal":
        b, s = params.led_baseline, params.pixel_noise
    else:
        b, s = np.maximum(np.asarray(baseline, dtype=float), 1e-6), np.sqrt(2.0) * params.pixel_noise
    return params.range_noise_scale * s * d * d / (params.focal_px_per_rad * b)


#: The UVDAR authors' own measurement emulator (ctu-mrs/uvdar_multirobot_simulator b5526f1,
#: src/uvdar_sim.cpp l.337–361, 433–458): with three markers in view (the observer 20°–70°
#: off a facing) the range error is drawn uniformly inside an ellipsoid of radial semi-axis
#: 0.1·d, with two markers 0.2·d (σ of that draw ≈ 0.036·d and 0.072·d); the covariance it
#: reports is that semi-axis as σ; beyond 12 m one marker: bearing only.
SIM_RANGE_K = {3: 0.036, 2: 0.072}  # injected σ / d
SIM_REPORTED_K = {3: 0.10, 2: 0.20}  # reported σ / d
SIM_RANGE_ONLY_BELOW_M = 12.0
SIM_THREE_MARKERS_OFF_DEG = 20.0


def sim_range_sigma(params: UvdarParams, d, baseline=None):
    """Range σ [m] injected and reported by the authors' emulator model, and bearing-only (d ≥ 12 m).

    ``baseline``: the apparent separation of the best visible pair [m]
    (:func:`visible_pair`), from which the view's angle off the pair's facing follows (three
    markers when it is 20° or more); default: two markers. Scaled by ``range_noise_scale``."""
    d = np.asarray(d, dtype=float)
    if baseline is None:
        three = np.zeros(d.shape, dtype=bool)
    else:
        three = np.asarray(baseline, dtype=float) <= params.led_pair_m * math.cos(math.radians(SIM_THREE_MARKERS_OFF_DEG)) + 1e-12
    k = np.where(three, SIM_RANGE_K[3], SIM_RANGE_K[2])
    k_rep = np.where(three, SIM_REPORTED_K[3], SIM_REPORTED_K[2])
    return params.range_noise_scale * k * d, k_rep * d, d >= SIM_RANGE_ONLY_BELOW_M


#: The LEDs face outward in four directions (uvdar_core config/models/quadrotor.txt: two
#: per arm, facing along the body axes); each facing is shared by two adjacent arms.
LED_FACINGS = np.radians([0.0, 90.0, 180.0, -90.0])


def visible_pair(view_az, params: UvdarParams) -> tuple[np.ndarray, np.ndarray]:
    """The best visible LED pair when the observer sits at azimuth ``view_az`` [rad] in the
    target's body frame: (apparent separation [m], index into :data:`LED_FACINGS`). A pair
    facing f is visible while the observer is inside its emission cone, and its 0.346 m
    baseline (perpendicular to f) is foreshortened by |cos(view_az − f)|. Separation 0
    when no pair is visible."""
    a = np.asarray(view_az, dtype=float)[..., None] - LED_FACINGS
    off = np.abs(wrap_angle(a))
    sep = np.where(off <= np.radians(params.led_cone_deg) / 2, params.led_pair_m * np.abs(cos_sin(off)[0]), 0.0)
    best = sep.argmax(axis=-1)
    return np.take_along_axis(sep, best[..., None], axis=-1)[..., 0], best


def led_separation(view_az, params: UvdarParams) -> np.ndarray:
    """Apparent separation [m] of the best visible LED pair (:func:`visible_pair`)."""
    return visible_pair(view_az, params)[0]


def phantoms(cameras: np.ndarray, params: UvdarParams, rng: np.random.Generator) -> np.ndarray:
    """True-looking relative positions (m, 3) [m] of phantom blobs, one per entry of
    ``cameras`` (index into ``params.cameras_deg``): a direction uniform in that camera's
    field of view, a distance uniform in [1 m, max_range]."""
    m = len(cameras)
    cam = np.radians(np.asarray(params.cameras_deg, dtype=float))[np.asarray(cameras, dtype=int)]
    half_h = min(np.radians(params.hfov_deg), 2 * np.pi) / 2
    az = cam + rng.uniform(-half_h, half_h, m)
    el = rng.uniform(-1.0, 1.0, m) * np.radians(params.vfov_deg) / 2
    d = rng.uniform(1.0, max(1.0, params.max_range), m)
    (ce, se), (ca, sa) = cos_sin(el), cos_sin(az)
    return d[:, None] * np.stack([ce * ca, ce * sa, se], axis=1)


def _cos_sin_deg(deg: float) -> tuple[float, float]:
    """(cos, sin) of an angle in degrees, exact at multiples of 90° (a camera at 90° with a
    180° field of view has its edge exactly ahead; cos(π/2) in floating point is 6e-17)."""
    q = round(deg / 90.0)
    r = math.radians(deg - 90.0 * q)
    c, s = math.cos(r), math.sin(r)
    for _ in range(q % 4):
        c, s = -s, c
    return c, s


def visible(
    positions: np.ndarray,
    headings: np.ndarray,
    line_of_sight: np.ndarray,
    params: UvdarParams,
    camera_ok: np.ndarray | None = None,
) -> np.ndarray:
    """(N, N) bool: observer i sees neighbour j (geometry, cones, FOV, range, occlusion).

    camera_ok: (N, cameras) bool, False for a failed camera (default: all working).
    Bearings and elevations are compared as projections (no atan2 over the N² pairs), the
    limits inclusive."""
    x = np.asarray(positions, dtype=float)
    rel = x[None, :, :] - x[:, None, :]  # rel[i, j] = x_j − x_i, world axes
    d = np.linalg.norm(rel, axis=2)
    rx, ry = rel[..., 0], rel[..., 1]
    horiz = np.sqrt(rx * rx + ry * ry)
    abs_z = np.abs(rel[..., 2])

    def elevation_within(half_deg: float) -> np.ndarray:
        """|elevation of j seen from i| <= half_deg, as |z|·cos <= horiz·sin (no atan2)."""
        if half_deg >= 90.0:
            return np.ones_like(d, dtype=bool)
        c, s = _cos_sin_deg(half_deg)
        return abs_z * c <= horiz * s

    in_elev = elevation_within(params.vfov_deg / 2)
    half_h = params.hfov_deg / 2
    cos_half_h = _cos_sin_deg(half_h)[0]
    ch, sh = cos_sin(np.asarray(headings, dtype=float))
    in_fov = np.zeros_like(d, dtype=bool)
    for k, cam in enumerate(params.cameras_deg):
        if half_h >= 180.0:
            seen = in_elev.copy()
        else:
            # the camera's axis in world axes; |bearing off it| <= half_h as cos(off)·horiz >= cos(half_h)·horiz
            cc, sc = _cos_sin_deg(cam)
            ax, ay = ch * cc - sh * sc, sh * cc + ch * sc
            seen = (rx * ax[:, None] + ry * ay[:, None] >= cos_half_h * horiz) & in_elev
        if camera_ok is not None:
            seen &= np.asarray(camera_ok)[:, k][:, None]
        in_fov |= seen
    # the observer must be inside j's LED cone: elevation of i seen from j is −elev
    in_cone = elevation_within(params.led_cone_deg / 2)
    ok = (d <= params.max_range) & in_fov & in_cone & np.asarray(line_of_sight, dtype=bool)
    np.fill_diagonal(ok, False)
    return ok


def measure(rel_body: np.ndarray, params: UvdarParams, rng: np.random.Generator, baseline=None, bias=None):
    """Noisy relative positions and covariances for true relative positions (m, 3) [m].

    ``baseline``: apparent LED separation per measurement [m] (:func:`led_separation`),
    used with ``range_model = "visible_leds"``; default: the fixed ``led_baseline``.
    ``bias``: (m, 3) persistent errors (relative range [–], azimuth [rad], elevation [rad])
    added before the noise; the reported covariance does not know them, as the real
    pipeline does not. Returns (positions (m, 3) [m], covariances (m, 3, 3) [m²],
    bearing_only (m,) bool).
    """
    rel = np.asarray(rel_body, dtype=float).reshape(-1, 3)
    m = rel.shape[0]
    d = np.linalg.norm(rel, axis=1)
    az = atan2(rel[:, 1], rel[:, 0])
    el = atan2(rel[:, 2], np.sqrt(rel[:, 0] * rel[:, 0] + rel[:, 1] * rel[:, 1]))
    sb = bearing_sigma(params)
    visible_model = baseline is not None and params.range_model == "visible_leds"
    b = np.asarray(baseline, dtype=float) if visible_model else np.full(m, params.led_baseline)
    sep_px = params.focal_px_per_rad * b / np.maximum(d, 1e-6)
    bearing_only = sep_px < params.min_separation_px
    sr = range_sigma(params, d, b if visible_model else None)
    sr_rep = sr
    if params.range_model == "uvdar_sim":
        sr, sr_rep, bearing_only = sim_range_sigma(params, d, baseline)
    bias = np.zeros((m, 3)) if bias is None else np.asarray(bias, dtype=float).reshape(m, 3)
    az_m = az + bias[:, 1] + sb * rng.standard_normal(m)
    el_m = el + bias[:, 2] + sb * rng.standard_normal(m)
    d_m = np.where(bearing_only, params.d_guess, np.maximum(0.05, d * (1 + bias[:, 0]) + sr * rng.standard_normal(m)))
    sr_rep = np.where(bearing_only, params.max_range, sr_rep)
    (ce, se), (ca, sa) = cos_sin(el_m), cos_sin(az_m)
    u = np.stack([ce * ca, ce * sa, se], axis=1)
    pos = u * d_m[:, None]
    # covariance: σ_r² along the bearing, (d·σ_b)² across it
    across = (d_m * sb) ** 2
    cov = across[:, None, None] * np.eye(3)[None] + (sr_rep**2 - across)[:, None, None] * (u[:, :, None] * u[:, None, :])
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
