"""The scenario's sections: the law, the sensors and links, the world (one struct each).

Each field carries its default, its range (``Meta``) and a one-line description with the
unit; the models take these structs directly (``sensors.gnss.Gnss`` takes
:class:`GnssParams`, the agent's law :class:`FlockingParams`).
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

import msgspec
from msgspec import Meta, field

from zswarm.config.section import _Section

# --- the law ----------------------------------------------------------------------------


#: Table 2's "maximum interaction range" D_p [m] (Amorim et al., JINT 2024). It is not
#: λ·d_des = 10.8 m (Assumption 1, and the authors' code on the flight days: max_range_ =
#: 1.8 × 6 m), which the default cut-off follows by docs/fidelity.md's rule (the code that
#: flew beats the table); the table's value is the preset desert-gnss-fixed.
D_P_TABLE2_M = 7.2

#: The flown safety area (tiagopn/flocking_behavior, tmux_real_experiments/world_desert.yaml,
#: 8250be2): its four lat/lon corners in local metres (x east, y north) about their
#: centroid, where the swarm starts (assumed: the start inside the area is not published).
DESERT_SAFETY_AREA_M: tuple[tuple[float, float], ...] = ((-86.9, 22.1), (60.6, 80.3), (92.8, -20.7), (-66.5, -81.7))


class FlockingParams(_Section, frozen=True, kw_only=True):
    """The law's parameters (Amorim et al., JINT 2024, Table 2 defaults).

    ``lam`` is λ (``lambda`` in files and on the command line). ``d_lim`` is λ·d_des by
    default (10.8 m: the authors' code on the flight days, ``max_range_``; Table 2's D_p =
    7.2 m is a setting, ``d_lim = 7.2``). Units: metres, radians; u and ω are steps per
    control tick.
    """

    b_s: Annotated[float, Meta(description="forward bias B_s [m per tick]")] = 0.3
    kappa1: Annotated[float, Meta(description="gain κ1 on p_x")] = 0.5
    kappa2: Annotated[float, Meta(description="gain κ2 on p_y (heading)")] = 0.2
    kappa3: Annotated[float, Meta(description="gain κ3 on p_z (altitude)")] = 0.1
    alpha: Annotated[float, Meta(gt=0, description="Lennard-Jones exponent α")] = 2.0
    epsilon: Annotated[float, Meta(gt=0, description="Lennard-Jones well depth ε")] = 6.0
    d_des: Annotated[float, Meta(gt=0, description="desired inter-UAV distance d_des [m]")] = 6.0
    lam: Annotated[float, Meta(gt=0, description="perception limit λ (d_lim = λ·d_des); 'lambda' in files")] = 1.8
    gamma: Annotated[float, Meta(ge=0, lt=1, description="heading smoothing γ in [0, 1)")] = 0.95
    h_limit: Annotated[float, Meta(ge=0, description="minimum height above ground [m]")] = 2.0
    d_lim: (
        Annotated[
            float,
            Meta(
                gt=0,
                description="perception limit [m]: λ·d_des unless set (the authors' code: 1.8 × 6 = 10.8 m; Table 2's D_p: 7.2 m)",
            ),
        ]
        | None
    ) = None
    heading_law: Annotated[
        Literal["paper", "flown", "fixed"],
        Meta(
            description="fixed (default: the paper's text, Sec. 3, 'maintain the heading to a desired fixed value'); paper: SLERP of the desired heading (the paper's equation); flown: smoothed measured heading + κ2·p_y (the authors' Formation.cpp, fixed_heading: false); fixed: the heading held at its start value, motion along a virtual heading re-pinned to the physical one (Formation.cpp, fixed_heading: true)"
        ),
    ] = "fixed"
    vertical: Annotated[
        Literal["height", "altitude"],
        Meta(
            description="z of neighbours from each UAV's rangefinder height, shared on the radio (as flown), or from its altitude fix"
        ),
    ] = "height"
    altitude_law_2d: Annotated[
        Literal["paper", "flown"],
        Meta(
            description="2D altitude: paper: climb to the highest neighbour within d_lim; flown: hold (the authors' code has it commented out)"
        ),
    ] = "paper"
    dz_3d_m: Annotated[
        float,
        Meta(
            ge=0,
            description="3D law: neighbours less than this much higher or lower count in the plane (θ = π/2), as flown [m]; 0: always 3D",
        ),
    ] = 1.0

    def check(self) -> None:
        if self.d_lim is None:
            msgspec.structs.force_setattr(self, "d_lim", self.lam * self.d_des)

    @property
    def d_lim_derived(self) -> bool:
        """Whether d_lim is λ·d_des (derived, or set by hand to that same value)."""
        return self.d_lim is not None and math.isclose(self.d_lim, self.lam * self.d_des)

    @property
    def sigma(self) -> float:
        """σ = d_des / 2^{1/α} [m]: the LJ zero crossing that puts equilibrium at d_des."""
        return self.d_des / 2.0 ** (1.0 / self.alpha)


def derive_d_lim(flocking: dict) -> dict:
    """A [flocking] table (``lambda`` spelled ``lam``) as the law takes it: one that gives λ
    or d_des but no d_lim asks for d_lim = λ·d_des (``d_lim = None``), as the default does."""
    if "d_lim" not in flocking and {"lam", "d_des"} & set(flocking):
        return {**flocking, "d_lim": None}
    return flocking


#: Spellings accepted in files and ``--set`` for a field (key: alias, value: field).
ALIASES = {"flocking": {"lambda": "lam"}}


# --- sensors and links -------------------------------------------------------------------


class GnssParams(_Section, frozen=True, kw_only=True):
    """GNSS error: OU processes, common-mode + independent per receiver (sensors/gnss.py)."""

    sigma: Annotated[
        float, Meta(ge=0, description="independent per-receiver GNSS error σ per axis [m]; 0: relative positions exact")
    ] = 0.75
    common_sigma: Annotated[float, Meta(ge=0, description="common-mode GNSS error σ per axis [m]")] = 0.0
    tau: Annotated[float, Meta(gt=0, description="per-receiver error correlation time [s]")] = 10.0
    common_tau: Annotated[float, Meta(gt=0, description="common-mode error correlation time [s]")] = 300.0
    vertical_ratio: Annotated[
        float, Meta(ge=0, description="vertical σ / horizontal σ (0: height from the rangefinder, as MRS)")
    ] = 0.0
    heading_sigma_deg: Annotated[float, Meta(ge=0, description="heading noise σ [deg]")] = 1.0


class RangefinderParams(_Section, frozen=True, kw_only=True):
    """Downward rangefinder (Garmin Lidar-Lite v3)."""

    sigma: Annotated[float, Meta(ge=0, description="range noise σ [m]")] = 0.02
    max_range: Annotated[float, Meta(gt=0, description="maximum range [m]")] = 40.0


class WindParams(_Section, frozen=True, kw_only=True):
    """Mean wind + Dryden-like gusts (world/wind.py)."""

    speed: Annotated[float, Meta(ge=0, le=30, description="mean wind [m/s], gusts scale with it; 0: no wind")] = 2.5
    direction_deg: Annotated[float, Meta(description="where the wind blows to [deg]; default: seeded")] | None = None
    gust_intensity: Annotated[float, Meta(ge=0, description="gust σ / mean wind (vertical: half of it)")] = 0.2
    length_scale: Annotated[float, Meta(gt=0, description="gust length scale L_u [m]")] = 36.0


class Burst(_Section, frozen=True, kw_only=True):
    """Gilbert–Elliott bursty loss: P(good→bad), P(bad→good) per message; loss in each state."""

    p_enter: Annotated[float, Meta(ge=0, le=1, description="P(good → bad) per message")] = 0.0
    p_exit: Annotated[float, Meta(ge=0, le=1, description="P(bad → good) per message")] = 1.0
    loss_bad: Annotated[float, Meta(ge=0, le=1, description="loss probability in the bad state")] = 1.0
    loss_good: Annotated[float, Meta(ge=0, le=1, description="loss probability in the good state")] = 0.0

    @property
    def enabled(self) -> bool:
        return self.p_enter > 0


def _check_groups(groups, n: int | None) -> None:
    seen: set[int] = set()
    for g in groups:
        for i in g:
            if n is not None and not 0 <= i < n:
                raise ValueError(f"agent id {i} is out of range (agents are 0..{n - 1})")
            if i in seen:
                raise ValueError(f"agent {i} is in two groups (groups must not overlap)")
            seen.add(i)


class WifiParams(_Section, frozen=True, kw_only=True):
    """The Wi-Fi medium (sensors/medium.py): robotsim's link model, bursts, partitions."""

    delay_ms: Annotated[float, Meta(ge=0, description="fixed radio delay [ms]")] = 0.0
    jitter_ms: Annotated[float, Meta(ge=0, description="σ of the normal delay jitter [ms]")] = 0.0
    loss: Annotated[float, Meta(ge=0, le=1, description="Bernoulli loss probability")] = 0.0
    range_m: Annotated[float, Meta(gt=0, description="hard range cut-off [m] (robotsim)")] = 100.0
    distance_loss_ref_m: Annotated[float, Meta(ge=0, description="loss (d / M)² (robotsim: 80 m); 0: off")] = 80.0
    burst: Burst = field(default_factory=Burst)
    partitions: Annotated[tuple[tuple[int, ...], ...], Meta(description="radio groups that cannot hear each other")] = ()

    def check(self) -> None:
        try:
            _check_groups(self.partitions, None)
        except ValueError as e:
            raise ValueError(f"partitions: {e}") from None


class UvdarParams(_Section, frozen=True, kw_only=True):
    """UVDAR cameras and tracker (sensors/uvdar.py), from ctu-mrs/uvdar_core's geometry.

    The defaults are the UVDAR flights' (scenarios/desert-uvdar.toml takes them as they are,
    docs/fidelity.md has each source): two cameras at ±70° (the UVDAR tmux's
    test_rw_two_sided.launch, uvdar_core acff1f6 l.99-109: left, right; ~40° blind behind);
    the range error of the UVDAR authors' emulator, ``uvdar_sim`` (ctu-mrs/uvdar_multirobot_simulator
    b5526f1, src/uvdar_sim.cpp: σ ≈ 0.036·d with three markers, 0.072·d with two, bearing
    only beyond 12 m); the image latency assumed; ID swaps, phantoms and persistent biases
    off (unknown, not modelled: no publication gives a rate or a size; the fidelity bench's
    sensitivity rows fly the earlier assumed 1 %, 0.05 /s and 5 %); the identified Kalman
    filter onboard (uvdar_core src/filter.cpp).
    """

    cameras_deg: Annotated[
        tuple[float, ...], Meta(min_length=1, max_length=16, description="camera yaw offsets from the heading [deg]")
    ] = (70.0, -70.0)
    hfov_deg: Annotated[float, Meta(gt=0, le=360, description="horizontal field of view of one camera [deg]")] = 180.0
    vfov_deg: Annotated[float, Meta(gt=0, le=180, description="vertical field of view [deg]")] = 115.0
    max_range: Annotated[float, Meta(gt=0, description="UVDAR maximum range [m]")] = 15.0
    led_cone_deg: Annotated[float, Meta(gt=0, le=360, description="full emission cone of the LEDs [deg]")] = 120.0
    pixel_noise: Annotated[float, Meta(ge=0, description="pixel noise σ [px]")] = 2.0
    focal_px_per_rad: Annotated[float, Meta(gt=0, description="fisheye scale [px/rad]")] = 240.0
    led_baseline: Annotated[float, Meta(gt=0, description="LED separation used for range [m]")] = 0.49
    min_separation_px: Annotated[float, Meta(ge=0, description="below this apparent LED separation: bearing only [px]")] = 3.0
    range_noise_scale: Annotated[float, Meta(ge=0, description="scale on UVDAR's geometric range noise")] = 1.0
    decode_s: Annotated[float, Meta(ge=0, description="visibility needed to decode a blink ID [s]")] = 0.3
    track_timeout_s: Annotated[float, Meta(ge=0, description="a track unseen this long is dropped [s]")] = 3.0
    rate_hz: Annotated[float, Meta(gt=0, le=1000, description="output rate [Hz]")] = 10.0
    d_guess: Annotated[float, Meta(gt=0, description="range assumed for bearing-only detections [m]")] = 6.0
    range_model: Annotated[
        Literal["visible_leds", "diagonal", "uvdar_sim"],
        Meta(
            description="visible_leds: range from the visible adjacent-arm LED pair, foreshortened, noise on both blobs; diagonal: the fixed led_baseline; uvdar_sim: the UVDAR authors' emulator (σ ≈ 0.036·d with three markers in view, 0.072·d with two, bearing only beyond 12 m)"
        ),
    ] = "uvdar_sim"
    led_pair_m: Annotated[
        float, Meta(gt=0, description="adjacent-arm LED separation [m] (uvdar_core config/models/quadrotor.txt: 2 × 0.173 m)")
    ] = 0.346
    latency_s: Annotated[
        float,
        Meta(
            ge=0,
            le=2,
            description="image processing latency: a measurement reaches the agent this long after its frame [s] (assumed)",
        ),
    ] = 0.1
    id_swap_rate: Annotated[
        float,
        Meta(
            ge=0,
            le=1,
            description="chance that a measurement carries another visible neighbour's ID; 0: as the UVDAR authors' emulator (uvdar_sim.cpp), which never swaps",
        ),
    ] = 0.0
    bias_range_rel: Annotated[
        float,
        Meta(
            ge=0,
            le=0.5,
            description="σ of a persistent relative range bias, one per observer, neighbour and visible LED pair; 0: as the UVDAR authors' emulator",
        ),
    ] = 0.0
    bias_bearing_deg: Annotated[
        float,
        Meta(
            ge=0,
            le=10,
            description="σ of a persistent bearing bias (azimuth and elevation), drawn like bias_range_rel [deg]; 0: as the UVDAR authors' emulator",
        ),
    ] = 0.0
    false_rate_hz: Annotated[
        float,
        Meta(
            ge=0,
            le=10,
            description="phantom detections per observer: a blob (sun glint, reflection) decoded as a random neighbour's ID [1/s]; 0: as the UVDAR authors' emulator",
        ),
    ] = 0.0
    filter: Annotated[
        Literal["kalman", "none"],
        Meta(
            description="kalman: the agent runs uvdar_core's identified Kalman filter (filter.cpp) on the measurements; none: latest measurement"
        ),
    ] = "kalman"

    def check(self) -> None:
        for c in self.cameras_deg:
            if isinstance(c, bool) or not isinstance(c, (int, float)) or not math.isfinite(c):
                raise ValueError(f"cameras_deg: expected finite angles [deg], got {c!r}")


# --- the world ------------------------------------------------------------------------------


class TerrainParams(_Section, frozen=True, kw_only=True):
    """The seeded dune heightfield (world/terrain.py)."""

    extent_m: Annotated[float, Meta(ge=20, le=2000, description="side of the square terrain [m]")] = 400.0
    resolution_m: Annotated[float, Meta(ge=0.1, description="sample spacing [m], at most extent_m / 10")] = 1.0
    dune_height_m: Annotated[float, Meta(ge=0, le=50, description="highest dune [m]")] = 2.5
    seed: Annotated[int, Meta(ge=0, description="terrain seed; default: the run's seed")] | None = None

    def check(self) -> None:
        if self.resolution_m > self.extent_m / 10:
            raise ValueError(
                f"resolution_m: {self.resolution_m} is out of range (must be <= extent_m / 10 = {self.extent_m / 10:g})"
            )
        if self.extent_m / self.resolution_m > 2048:
            raise ValueError(f"resolution_m: {self.resolution_m} gives more than 2048 samples a side (raise it)")


class StartParams(_Section, frozen=True, kw_only=True):
    """The seeded start layout: a near-square grid with jitter and near-aligned headings."""

    spacing_m: Annotated[float, Meta(ge=0.8, description="grid spacing [m]; default: d_des")] | None = None
    jitter_m: Annotated[float, Meta(ge=0, description="uniform position jitter [m], at most spacing/2 − 0.35")] = 0.5
    heading_rad: Annotated[float, Meta(description="common start heading [rad]; default: seeded")] | None = None
    heading_spread_deg: Annotated[float, Meta(ge=0, le=180, description="headings within ± this of the common one [deg]")] = 15.0

    def check(self) -> None:
        if self.spacing_m is not None and self.jitter_m > self.spacing_m / 2 - 0.35:
            raise ValueError(
                f"jitter_m: {self.jitter_m} is out of range (must be <= spacing_m / 2 - 0.35 = {self.spacing_m / 2 - 0.35:g})"
            )


class ArenaParams(_Section, frozen=True, kw_only=True):
    """The flight area: a UAV reaching its border ends the run (the paper's Sec. 6)."""

    polygon_m: Annotated[
        tuple[tuple[float, float], ...],
        Meta(
            description="corners (x east, y north) [m] around the start (default: the flown desert safety area); empty: no border"
        ),
    ] = DESERT_SAFETY_AREA_M

    def check(self) -> None:
        if self.polygon_m and len(self.polygon_m) < 3:
            raise ValueError(f"polygon_m: a polygon needs at least 3 corners, got {len(self.polygon_m)}")
        for c in self.polygon_m:
            if len(c) != 2 or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in c):
                raise ValueError(f"polygon_m: corners are finite (x, y) pairs [m], got {c!r}")


class TrackerParams(_Section, frozen=True, kw_only=True):
    """The flight stack's constrained tracker: the "slow" constraints the authors flew
    (tiagopn/flocking_behavior, tmux_real_experiments/custom_configs/constraint_manager.yaml)."""

    speed_mps: Annotated[float, Meta(gt=0, description="horizontal speed limit [m/s]")] = 1.0
    accel_mps2: Annotated[float, Meta(gt=0, description="horizontal acceleration limit [m/s²]")] = 0.5
    vertical_speed_mps: Annotated[float, Meta(gt=0, description="vertical speed limit [m/s]")] = 1.0
    vertical_accel_mps2: Annotated[float, Meta(gt=0, description="vertical acceleration limit [m/s²]")] = 1.0
    heading_rate_radps: Annotated[float, Meta(gt=0, description="heading rate limit [rad/s]")] = 0.5
    heading_accel_radps2: Annotated[float, Meta(gt=0, description="heading acceleration limit [rad/s²]")] = 0.5
    jerk_mps3: Annotated[float, Meta(gt=0, description="horizontal jerk limit [m/s³] (mpc response)")] = 20.0
    vertical_jerk_mps3: Annotated[float, Meta(gt=0, description="vertical jerk limit [m/s³] (mpc response)")] = 2.0
    heading_jerk_radps3: Annotated[float, Meta(gt=0, description="heading jerk limit [rad/s³] (mpc response)")] = 10.0
    response: Annotated[
        Literal["mpc", "time_optimal"],
        Meta(
            description="mpc: responds like the MRS MPC tracker (velocity ∝ distance to the reference, fitted to its measured response); time_optimal: v = min(v_max, √(2·a·d))"
        ),
    ] = "mpc"
    position_gain_per_s: Annotated[
        float, Meta(gt=0, description="mpc response: velocity per metre of distance to the reference [1/s]")
    ] = 1.07
    heading_gain_per_s: Annotated[
        float, Meta(gt=0, description="mpc response: heading rate per radian of heading error [1/s]")
    ] = 1.1
    # the MPC tracker's collision avoidance, as flown (world/avoidance.py): on, 2.5 m, 2 s
    # (tiagopn/flocking_behavior f051910 custom_configs/mpc_tracker.yaml; the rest the MRS
    # defaults, ctu-mrs/mrs_uav_trackers c08348f config/default/mpc_tracker.yaml l.20-33)
    avoidance: Annotated[
        bool,
        Meta(
            description="the MPC tracker's collision avoidance: the higher-numbered UAV of a predicted conflict climbs over the other (as flown: on)"
        ),
    ] = True
    avoidance_radius_m: Annotated[
        float, Meta(gt=0, description="horizontal distance of a predicted conflict [m] (flown: 2.5)")
    ] = 2.5
    avoidance_altitude_threshold_m: Annotated[
        float, Meta(gt=0, description="vertical distance of a predicted conflict [m] (MRS default 2.9)")
    ] = 2.9
    avoidance_correction_m: Annotated[
        float,
        Meta(gt=0, description="the yielding UAV's altitude floor above the other's predicted altitude [m] (MRS default 3.0)"),
    ] = 3.0
    avoidance_timeout_s: Annotated[
        float, Meta(gt=0, description="a received predicted trajectory older than this is ignored [s] (flown: 2.0)")
    ] = 2.0
    avoidance_rate_hz: Annotated[
        float, Meta(gt=0, le=100, description="predicted trajectories shared over the radio [Hz] (nimbro.yaml: 2)")
    ] = 2.0


class FailsafeParams(_Section, frozen=True, kw_only=True):
    """The world's failsafes: a UAV whose agent is silent hovers, then lands."""

    reference_timeout_s: Annotated[float, Meta(ge=0.2, description="silence before the UAV hovers [s]")] = 1.0
    land_after_s: Annotated[float, Meta(ge=0, description="hover this long, then land [s]")] = 5.0
    ceiling_above_takeoff_m: Annotated[
        float, Meta(ge=1, description="references are capped this far above the take-off altitude [m]")
    ] = 25.0


class LockstepParams(_Section, frozen=True, kw_only=True):
    """Lockstep pacing: how long the world waits for agents."""

    tick_timeout_s: Annotated[float, Meta(ge=0.05, description="how long the world waits for an agent each tick [s]")] = 2.0
    startup_timeout_s: Annotated[float, Meta(ge=1, description="how long the world waits for every agent to come up [s]")] = 90.0
