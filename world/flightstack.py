"""The emulated onboard flight stack, vectorised over all UAVs.

reference (position [m], heading [rad], 5 Hz) → constrained tracker (MRS-like limits on
speed and acceleration, 100 Hz) → SE(3) geometric controller (Lee, Leok, McClamroch 2010)
→ rotor thrusts. Every array has the UAVs on its first axis.

No NumPy transcendental ufunc and no BLAS call decides a flight (they pick kernels per
CPU, see :mod:`zswarm.geometry`): angles go through ``math``, the 3 × 3 algebra is
written out, and norms are square roots of sums in a fixed order.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from zswarm.config import TrackerParams
from zswarm.geometry import atan2, cos_sin, matmul_t, matvec, matvec_t, wrap_angle
from zswarm.world.airframe import GRAVITY, Airframe


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (N, 3) arrays (np.cross costs ~15 µs of overhead a call)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


#: How the tracker answers a reference: "mpc" (the default) responds like the MRS MPC
#: tracker the authors flew, "time_optimal" goes at v = min(v_max, √(2·a·d)) (the
#: emulator's earlier profile, kept for comparison).
RESPONSES = ("mpc", "time_optimal")


#: velocity gain of the tracker's cascade over its position gain (and heading rate over
#: heading): 4 damps the cascade critically (no overshoot on a step)
CASCADE_DAMPING = 4.0


def _limited_motion(e, v, speed, accel, dt):
    """Velocity step toward error vectors ``e`` (N, k) within a speed and acceleration norm."""
    dist = np.sqrt((e * e).sum(axis=1, keepdims=True))  # np.linalg.norm's overhead is most of the cost here
    direction = np.divide(e, dist, out=np.zeros_like(e), where=dist > 1e-9)
    target_speed = np.minimum(speed, np.sqrt(2.0 * accel * dist))
    target_speed = np.minimum(target_speed, dist / dt)  # land exactly on the goal, no chatter
    dv = direction * target_speed - v
    n = np.sqrt((dv * dv).sum(axis=1, keepdims=True))
    cap = accel * dt
    return np.where(n > cap, dv * (cap / np.maximum(n, 1e-12)), dv)


def _clip_norm(x: np.ndarray, cap: float | np.ndarray) -> np.ndarray:
    """Rows of ``x`` (N, k) scaled down to a norm of at most ``cap``."""
    if np.ndim(cap) == 0 and cap == math.inf:
        return x
    n = np.sqrt((x * x).sum(axis=1, keepdims=True))
    return np.where(n > cap, x * (cap / np.maximum(n, 1e-12)), x)


def cascade_step(e, v, a, gains: tuple[float, float], limits: tuple[float | np.ndarray, float, float], dt: float):
    """One step of the MPC-like response for error vectors ``e`` (N, k) [m or rad].

    v (N, k) [/s], a (N, k) [/s²]: the reference's velocity and acceleration;
    gains (position, velocity) [1/s]; limits (speed, acceleration, jerk); the speed may be
    (N, 1), one per UAV (the collision avoidance's slow-down).
    Desired velocity K_p·e within the speed limit and within √(a_max·|e|) (so that it can
    still stop at the goal: an MPC sees the constraint coming, a plain cascade would
    overshoot), desired acceleration K_v·(v* − v) within the acceleration limit, reached
    at most at the jerk limit. Returns the new (v, a)."""
    kp, kv = gains
    speed, accel, jerk = limits
    v_des = kp * e
    if accel != math.inf:
        dist = np.sqrt((e * e).sum(axis=1, keepdims=True))
        stop = np.sqrt(accel * dist)  # half the time-optimal braking speed: margin for the lag of the cascade
        n = np.sqrt((v_des * v_des).sum(axis=1, keepdims=True))
        v_des = np.where(n > stop, v_des * (stop / np.maximum(n, 1e-12)), v_des)
    v_des = _clip_norm(v_des, speed)
    a_des = _clip_norm(kv * (v_des - v), accel)
    a = a + _clip_norm(a_des - a, jerk * dt)
    return v + a * dt, a


class ConstrainedTracker:
    """Turns a goal position + heading into a smooth, limited reference trajectory.

    ``limits`` is the scenario's ``[tracker]`` (:class:`zswarm.config.TrackerParams`): the
    MRS "slow" constraints, jerk limits per axis as ``constraint_manager.yaml`` states them.
    ``limits.response`` "mpc": responds like the MRS MPC tracker (:func:`cascade_step`:
    a velocity proportional to the distance to the goal, within the speed, acceleration
    and jerk limits), so a reference re-anchored 0.3 m ahead every 0.2 s moves the UAV
    at 0.29 m/s, as the authors' UAVs moved. "time_optimal": the velocity that reaches the
    goal as fast as the limits allow (v = min(v_max, √(2·a_max·dist)), so it can still
    stop there), reached within a_max·dt per step. Horizontal, vertical and heading
    motion have their own limits, as in the MRS constraint sets.
    """

    def __init__(self, positions: np.ndarray, headings: np.ndarray, limits: TrackerParams):
        if limits.response not in RESPONSES:
            raise ValueError(f"tracker response must be one of {RESPONSES}, got {limits.response!r}")
        self.limits = limits
        self.p = np.array(positions, dtype=float)
        self.v = np.zeros_like(self.p)
        self.a = np.zeros_like(self.p)
        self.heading = np.array(headings, dtype=float)
        self.heading_rate = np.zeros_like(self.heading)  # [rad/s]
        self.heading_accel = np.zeros_like(self.heading)  # [rad/s²]
        self.goal = self.p.copy()
        self.goal_heading = self.heading.copy()
        #: set by the collision avoidance (world/avoidance.py), else None: a floor under the
        #: altitude goal (N,) [m] and a factor on the horizontal speed limit (N,)
        self.z_floor: np.ndarray | None = None
        self.speed_scale: np.ndarray | None = None

    def goal_in_force(self) -> np.ndarray:
        """The goal the tracker steers to: the reference, its altitude lifted to the floor."""
        if self.z_floor is None:
            return self.goal
        g = self.goal.copy()
        g[:, 2] = np.maximum(g[:, 2], self.z_floor)
        return g

    def _speed(self):
        """The horizontal speed limit: one number, or (N, 1) under the avoidance's slow-down."""
        if self.speed_scale is None:
            return self.limits.speed_mps
        return self.limits.speed_mps * self.speed_scale[:, None]

    def set_goal(self, index, positions, headings) -> None:
        self.goal[index] = positions
        self.goal_heading[index] = headings

    def reset(self, index, positions, headings) -> None:
        """Put UAVs ``index`` at rest at their current pose (take-over, crash)."""
        self.p[index] = positions
        self.v[index] = 0.0
        self.a[index] = 0.0
        self.heading[index] = headings
        self.heading_rate[index] = 0.0
        self.heading_accel[index] = 0.0
        self.goal[index] = positions
        self.goal_heading[index] = headings

    def step(self, dt: float) -> None:
        if self.limits.response == "mpc":
            self._step_mpc(dt)
        else:
            self._step_time_optimal(dt)

    def _step_mpc(self, dt: float) -> None:
        lim = self.limits
        e = self.goal_in_force() - self.p
        gains = (lim.position_gain_per_s, CASCADE_DAMPING * lim.position_gain_per_s)
        horizontal = (self._speed(), lim.accel_mps2, lim.jerk_mps3)
        vertical = (lim.vertical_speed_mps, lim.vertical_accel_mps2, lim.vertical_jerk_mps3)
        v, a = np.empty_like(self.v), np.empty_like(self.a)
        v[:, :2], a[:, :2] = cascade_step(e[:, :2], self.v[:, :2], self.a[:, :2], gains, horizontal, dt)
        v[:, 2:], a[:, 2:] = cascade_step(e[:, 2:], self.v[:, 2:], self.a[:, 2:], gains, vertical, dt)
        self.v, self.a = v, a
        self.p = self.p + v * dt
        dh = wrap_angle(self.goal_heading - self.heading)[:, None]
        r, ra = cascade_step(
            dh,
            self.heading_rate[:, None],
            self.heading_accel[:, None],
            (lim.heading_gain_per_s, CASCADE_DAMPING * lim.heading_gain_per_s),
            (lim.heading_rate_radps, lim.heading_accel_radps2, lim.heading_jerk_radps3),
            dt,
        )
        self.heading_rate, self.heading_accel = r[:, 0], ra[:, 0]
        self.heading = wrap_angle(self.heading + self.heading_rate * dt)

    def _step_time_optimal(self, dt: float) -> None:
        lim = self.limits
        e = self.goal_in_force() - self.p
        dv = np.empty_like(e)
        dv[:, :2] = _limited_motion(e[:, :2], self.v[:, :2], self._speed(), lim.accel_mps2, dt)
        dv[:, 2:] = _limited_motion(e[:, 2:], self.v[:, 2:], lim.vertical_speed_mps, lim.vertical_accel_mps2, dt)
        self.a = dv / dt
        self.v = self.v + dv
        self.p = self.p + self.v * dt
        dh = wrap_angle(self.goal_heading - self.heading)
        # rate and acceleration limited, as the position (MRS limits both)
        r = self.heading_rate[:, None]
        self.heading_rate = (r + _limited_motion(dh[:, None], r, lim.heading_rate_radps, lim.heading_accel_radps2, dt))[:, 0]
        self.heading = wrap_angle(self.heading + self.heading_rate * dt)


@dataclass(frozen=True)
class SE3Gains:
    """Gains of the geometric controller, scaled by mass and inertia in :func:`se3_control`.

    kp, kv: position [1/s²] and velocity [1/s] gains per unit mass;
    kr, kw: attitude [1/s²] and rate [1/s] gains per unit inertia.
    """

    kp: float = 4.0  # ω_n = 2 rad/s
    kv: float = 5.0  # ζ ≈ 1.25: no position overshoot on a tracker step
    kr: float = 300.0  # ω_n ≈ 17 rad/s, well inside the 33 rad/s motor bandwidth
    kw: float = 30.0  # ζ ≈ 0.87
    kr_yaw: float = 40.0  # yaw is slower: ω_n ≈ 6 rad/s, within its small authority
    kw_yaw: float = 11.0  # ζ ≈ 0.87
    #: integral on the vertical error [1/s³] per unit mass, the role of MRS Se3Controller's
    #: mass estimator: every tilt transient costs lift, and without it the mean altitude
    #: error is not zero (stable while ki_z < kp·kv)
    ki_z: float = 2.0
    #: integral on the horizontal error, world frame [1/s³] per unit mass: MRS Se3Controller's
    #: world integrator (mrs_uav_controllers config/default/se3.yaml: kiw 0.1 against kp 3.0,
    #: a 30 s time constant), kept at that ratio to kp: a steady wind's offset, which a
    #: reference re-anchored at the UAV's position each tick would turn into a drift, goes
    ki_xy: float = 4.0 / 30.0
    #: bound on the horizontal integral's acceleration [m/s²] (assumed: 3× what the paper's
    #: 12 km/h wind needs)
    ki_xy_limit: float = 1.0


def quat_to_rot(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3) from quaternions (N, 4) in PyBullet's (x, y, z, w) order."""
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    R = np.empty((q.shape[0], 3, 3))
    R[:, 0, 0] = 1 - 2 * (y * y + z * z)
    R[:, 0, 1] = 2 * (x * y - z * w)
    R[:, 0, 2] = 2 * (x * z + y * w)
    R[:, 1, 0] = 2 * (x * y + z * w)
    R[:, 1, 1] = 1 - 2 * (x * x + z * z)
    R[:, 1, 2] = 2 * (y * z - x * w)
    R[:, 2, 0] = 2 * (x * z - y * w)
    R[:, 2, 1] = 2 * (y * z + x * w)
    R[:, 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def heading_of(R: np.ndarray) -> np.ndarray:
    """Heading (yaw) [rad] of the body x axis projected on the horizontal plane."""
    return atan2(R[:, 1, 0], R[:, 0, 0])


#: the thrust's tilt limit: tan 35°
_TAN_MAX_TILT = math.tan(math.radians(35.0))


def _norm(v: np.ndarray) -> np.ndarray:
    """Row norms of (N, k) arrays, the squares summed left to right."""
    sq = v[:, 0] * v[:, 0]
    for k in range(1, v.shape[1]):
        sq = sq + v[:, k] * v[:, k]
    return np.sqrt(sq)


def se3_control(
    pos: np.ndarray,
    vel: np.ndarray,
    R: np.ndarray,
    omega_body: np.ndarray,
    ref_p: np.ndarray,
    ref_v: np.ndarray,
    ref_a: np.ndarray,
    ref_heading: np.ndarray,
    af: Airframe,
    gains: SE3Gains,
    omega_d: np.ndarray | None = None,
    z_integral: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Lee's SE(3) controller for all UAVs.

    pos [m], vel [m/s] world frame; R (N, 3, 3) body→world; omega_body [rad/s];
    omega_d: desired body rates [rad/s] (e.g. from :class:`SE3Controller`), default 0;
    z_integral: ∫(ref z − z) dt per UAV [m·s], default 0.
    The drag the airframe feels at ``vel`` is fed forward.
    Returns (wrenches (N, 4) = (T [N], M [N·m]), desired attitudes R_d (N, 3, 3)).
    """
    m = af.mass
    J = np.asarray(af.inertia)
    e3 = np.array([0.0, 0.0, 1.0])
    f_des = -gains.kp * m * (pos - ref_p) - gains.kv * m * (vel - ref_v) + m * ref_a + m * GRAVITY * e3 + af.drag * vel
    if z_integral is not None:
        f_des[:, 2] += gains.ki_z * m * z_integral
    # never ask for thrust pointing down, and keep the tilt under ~35°
    f_des[:, 2] = np.maximum(f_des[:, 2], 0.2 * m * GRAVITY)
    horiz = _norm(f_des[:, :2])
    max_h = _TAN_MAX_TILT * f_des[:, 2]
    scale = np.where(horiz > max_h, max_h / np.maximum(horiz, 1e-12), 1.0)
    f_des[:, :2] *= scale[:, None]
    b3 = R[:, :, 2]
    thrust = (f_des[:, 0] * b3[:, 0] + f_des[:, 1] * b3[:, 1]) + f_des[:, 2] * b3[:, 2]
    b3_d = f_des / _norm(f_des)[:, None]
    c, s = cos_sin(ref_heading)
    b1_c = np.stack([c, s, np.zeros_like(c)], axis=1)
    b2_d = _cross(b3_d, b1_c)
    b2_d /= _norm(b2_d)[:, None]
    b1_d = _cross(b2_d, b3_d)
    R_d = np.stack([b1_d, b2_d, b3_d], axis=2)
    # e_R = ½·vee(R_dᵀR − RᵀR_d), and RᵀR_d = (R_dᵀR)ᵀ
    M = matmul_t(R_d, R)
    e_r = 0.5 * np.stack([M[:, 2, 1] - M[:, 1, 2], M[:, 0, 2] - M[:, 2, 0], M[:, 1, 0] - M[:, 0, 1]], axis=1)
    if omega_d is None:
        e_w = omega_body
    else:
        e_w = omega_body - matvec_t(R, matvec(R_d, omega_d))
    kr = np.array([gains.kr, gains.kr, gains.kr_yaw])
    kw = np.array([gains.kw, gains.kw, gains.kw_yaw])
    moment = -kr * J * e_r - kw * J * e_w + _cross(omega_body, omega_body * J)
    return np.column_stack([thrust, moment]), R_d


class SE3Controller:
    """:func:`se3_control` with the desired body rate fed forward.

    The rate is the finite difference of successive desired attitudes,
    Ω_d = vee(R_dᵀ·(R_d − R_d,prev)/dt): without it the attitude lags each change of the
    reference acceleration and the UAV overshoots the tracker's speed.
    """

    def __init__(self, n: int, af: Airframe, gains: SE3Gains, dt: float):
        self.af = af
        self.gains = gains
        self.dt = dt
        self._R_d_prev: np.ndarray | None = None
        self.omega_d = np.zeros((n, 3))
        self.z_integral = np.zeros(n)  # ∫(ref z − z) dt [m·s]
        self.xy_integral = np.zeros((n, 2))  # ∫(ref − position) dt in the plane [m·s]

    def __call__(self, pos, vel, R, omega_body, ref_p, ref_v, ref_a, ref_heading) -> np.ndarray:
        # bounded: ±0.5 m·s is ±10 % of the weight at ki_z = 2
        self.z_integral = np.minimum(np.maximum(self.z_integral + (ref_p[:, 2] - pos[:, 2]) * self.dt, -0.5), 0.5)
        g = self.gains
        if g.ki_xy > 0:  # the world integrator acts as an extra reference acceleration: m·ki·∫e dt
            bound = g.ki_xy_limit / g.ki_xy
            self.xy_integral = np.minimum(np.maximum(self.xy_integral + (ref_p[:, :2] - pos[:, :2]) * self.dt, -bound), bound)
            ref_a = ref_a.copy()
            ref_a[:, :2] += g.ki_xy * self.xy_integral
        wrench, R_d = se3_control(
            pos, vel, R, omega_body, ref_p, ref_v, ref_a, ref_heading, self.af, self.gains, self.omega_d, self.z_integral
        )
        if self._R_d_prev is not None:
            dR = matmul_t(R_d, R_d - self._R_d_prev) / self.dt
            w = 0.5 * np.stack([dR[:, 2, 1] - dR[:, 1, 2], dR[:, 0, 2] - dR[:, 2, 0], dR[:, 1, 0] - dR[:, 0, 1]], axis=1)
            self.omega_d = np.minimum(np.maximum(w, -3.0), 3.0)  # a step in the reference is not a rate
        self._R_d_prev = R_d
        return wrench
