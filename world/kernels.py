"""The world's per-step work as compiled whole-swarm kernels (optional).

Per physics step, for every UAV at once, they do what the NumPy code does:
:func:`split_state`, the bodies' state rows split into arrays with the rotation matrices
and headings (:func:`~zswarm.world.flightstack.quat_to_rot`,
:func:`~zswarm.world.flightstack.heading_of`); :func:`avoidance_step`, the collision
avoidance's per-step part (:meth:`~zswarm.world.avoidance.Avoidance.update`'s floor decay
and slow-down); :func:`track_step`, the whole MPC-like tracker step
(:meth:`~zswarm.world.flightstack.ConstrainedTracker.step`, response "mpc": the floor, the
slow-down, the cascades of :func:`tracker_step` and the heading's wraps); and
:func:`control_step`, what :class:`~zswarm.world.flightstack.SE3Controller`,
:meth:`~zswarm.world.airframe.Airframe.mix`, :func:`~zswarm.world.airframe.motor_step`,
:func:`~zswarm.world.airframe.rotor_thrust` and the force/torque sums of
:meth:`~zswarm.world.bullet.Scene.apply` do: the integrals, Lee's SE(3) law, the desired
rate fed forward, the mixer, the motor lag, the rotor thrusts and the one force and torque
per body. :func:`heights_at` is :func:`~zswarm.world.terrain.height_at`, which takes it on
this path. The NumPy code stays the reference (and the path when Numba is not installed);
these repeat its arithmetic operation for operation, in the same order: the same IEEE
products, sums, divisions and square roots, NaN kept where ``np.maximum``/``np.minimum``
keep it. They are compiled with ``fastmath`` off (no reassociation, no FMA contraction)
and call no C library function but ``atan2`` (the one the reference calls through
``math.atan2``, never fused with another) and the exact ``fmod`` of the heading's wrap, so
the flight is the same bits on any x86-64 CPU (``tests/test_kernels.py`` flies both paths
and compares).

The path is chosen by the environment variable ``ZSWARM_WORLD_KERNELS``: ``numpy`` (the
default) or ``numba``; ``numba`` without Numba installed is a one-line error. Numba
(``pip install 'zswarm[kernels]'``) is a dependency of the world only: an agent never
imports this module.
"""

from __future__ import annotations

import math
import os

import numpy as np

from zswarm.config.section import ScenarioError
from zswarm.world.airframe import GRAVITY
from zswarm.world.flightstack import CASCADE_DAMPING

#: the environment variable that picks the world's per-step path
ENV = "ZSWARM_WORLD_KERNELS"
PATHS = ("numpy", "numba")


class KernelError(ScenarioError):
    """The path asked for cannot run here (unknown name, Numba not installed)."""


def chosen_path(env: dict | None = None) -> str:
    """The path ``ZSWARM_WORLD_KERNELS`` asks for ("numpy" when unset or empty)."""
    value = ((env if env is not None else os.environ).get(ENV) or "numpy").strip().lower()
    if value not in PATHS:
        raise KernelError(f"{ENV} must be one of {', '.join(PATHS)}, got {value!r}")
    return value


def check(env: dict | None = None) -> str:
    """:func:`chosen_path`, and for "numba" that Numba is installed (without importing it):
    what the launcher asks before it starts a world. KernelError otherwise."""
    import importlib.util

    path = chosen_path(env)
    if path == "numba" and importlib.util.find_spec("numba") is None:
        raise KernelError(f"{ENV}=numba needs Numba: pip install 'zswarm[kernels]'")
    return path


_compiled: dict = {}


def _compile() -> dict:
    """The compiled kernels by name (compiled, or loaded from Numba's cache, on first use)."""
    if not _compiled:
        try:
            import numba  # pyright: ignore[reportMissingImports]  (the optional extra)
        except ImportError as e:
            raise KernelError(f"{ENV}=numba needs Numba: pip install 'zswarm[kernels]' ({e})") from None
        jit = numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True)
        # the helpers the kernels call, compiled first so that the kernels call them compiled
        globals().update(_max=jit(_max), _min=jit(_min))
        globals().update(_clip=jit(_clip))
        globals().update(_cascade=jit(_cascade))
        globals().update(
            _thrust_and_attitude=jit(_thrust_and_attitude),
            _body_torques=jit(_body_torques),
            _motors_and_wrench=jit(_motors_and_wrench),
        )
        globals().update(tracker_step=jit(tracker_step), _wrap=jit(_wrap))
        _compiled.update(
            control=jit(control_step),
            tracker=globals()["tracker_step"],
            track=jit(track_step),
            state=jit(split_state),
            avoidance=jit(avoidance_step),
            heights=jit(heights_at),
            wrap=globals()["_wrap"],
            predict=jit(predict_paths),
            check=jit(check_pairs),
        )
    return _compiled


def compiled_control():
    """The compiled :func:`control_step`."""
    return _compile()["control"]


def compiled_tracker():
    """The compiled :func:`tracker_step`."""
    return _compile()["tracker"]


def compiled(name: str):
    """A compiled kernel by name: "control", "tracker", "track" (:func:`track_step`),
    "state" (:func:`split_state`), "avoidance" (:func:`avoidance_step`), "predict"
    (:func:`predict_paths`), "check" (:func:`check_pairs`), "heights"
    (:func:`heights_at`) or "wrap" (:func:`_wrap`, for the tests)."""
    return _compile()[name]


def _clip(x, k, cap):
    """flightstack._clip_norm on the first ``k`` entries of ``x``, in place."""
    if cap == math.inf:
        return
    sq = x[0] * x[0]
    for j in range(1, k):
        sq = sq + x[j] * x[j]
    n = math.sqrt(sq)
    if n > cap:
        f = cap / _max(n, 1e-12)
        for j in range(k):
            x[j] = x[j] * f


def _cascade(e, v, a, k, kp, kv, speed, accel, jerk, dt, v_out, a_out, work):
    """flightstack.cascade_step for one UAV's ``k`` axes (1-D arrays), into ``v_out``, ``a_out``."""
    vd, ad = work[0], work[1]
    for j in range(k):
        vd[j] = kp * e[j]
    if accel != math.inf:
        sq = e[0] * e[0]
        for j in range(1, k):
            sq = sq + e[j] * e[j]
        stop = math.sqrt(accel * math.sqrt(sq))
        sq = vd[0] * vd[0]
        for j in range(1, k):
            sq = sq + vd[j] * vd[j]
        n = math.sqrt(sq)
        if n > stop:
            f = stop / _max(n, 1e-12)
            for j in range(k):
                vd[j] = vd[j] * f
    _clip(vd, k, speed)
    for j in range(k):
        ad[j] = kv * (vd[j] - v[j])
    _clip(ad, k, accel)
    for j in range(k):
        ad[j] = ad[j] - a[j]
    _clip(ad, k, jerk * dt)
    for j in range(k):
        a_out[j] = a[j] + ad[j]
        v_out[j] = v[j] + a_out[j] * dt


def tracker_step(goal, p, v, a, dh, rate, rate_accel, speed, q, p_out, v_out, a_out, rate_out, rate_accel_out):
    """ConstrainedTracker._step_mpc's cascades for every UAV, into the ``*_out`` arrays.

    ``goal`` (N, 3): the goal in force; ``dh`` (N,): the wrapped heading error; ``speed``
    (N,): the horizontal speed limit per UAV; ``q``: the scalars (:func:`tracker_params`).
    The wrap of the new heading stays with the caller (NumPy's ``%``)."""
    kp, kv, accel, jerk, vspeed, vaccel, vjerk = q[0], q[1], q[2], q[3], q[4], q[5], q[6]
    hkp, hkv, hrate, haccel, hjerk, dt = q[7], q[8], q[9], q[10], q[11], q[12]
    work = np.empty((2, 3))
    e = np.empty(3)
    h_e = np.empty(1)
    h_v = np.empty(1)
    h_a = np.empty(1)
    h_vo = np.empty(1)
    h_ao = np.empty(1)
    for i in range(p.shape[0]):
        for j in range(3):
            e[j] = goal[i, j] - p[i, j]
        _cascade(e, v[i], a[i], 2, kp, kv, speed[i], accel, jerk, dt, v_out[i], a_out[i], work)
        _cascade(e[2:], v[i, 2:], a[i, 2:], 1, kp, kv, vspeed, vaccel, vjerk, dt, v_out[i, 2:], a_out[i, 2:], work)
        for j in range(3):
            p_out[i, j] = p[i, j] + v_out[i, j] * dt
        h_e[0], h_v[0], h_a[0] = dh[i], rate[i], rate_accel[i]
        _cascade(h_e, h_v, h_a, 1, hkp, hkv, hrate, haccel, hjerk, dt, h_vo, h_ao, work)
        rate_out[i], rate_accel_out[i] = h_vo[0], h_ao[0]


def _wrap(a):
    """zswarm.geometry.wrap_angle for one float: (a + π) mod 2π − π, the modulo as NumPy's
    and Python's (fmod, exact, then the divisor's sign)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def track_step(goal, z_floor, speed_scale, goal_heading, heading, p, v, a, rate, rate_accel, speed, q):
    """The whole MPC-like tracker step (``ConstrainedTracker._step_mpc``) for every UAV:
    the goal lifted to the avoidance's floor (``goal_in_force``; ``z_floor`` empty: none),
    the horizontal speed limit ``speed`` [m/s] scaled by ``speed_scale`` (empty: none), the
    wrapped heading error, :func:`tracker_step`'s cascades and the new wrapped heading.
    Returns new arrays (p, v, a, heading_rate, heading_accel, heading)."""
    n = p.shape[0]
    g = np.empty((n, 3))
    speeds = np.empty(n)
    dh = np.empty(n)
    for i in range(n):
        g[i, 0], g[i, 1], g[i, 2] = goal[i, 0], goal[i, 1], goal[i, 2]
        if z_floor.shape[0] > 0:
            g[i, 2] = _max(goal[i, 2], z_floor[i])
        speeds[i] = speed * speed_scale[i] if speed_scale.shape[0] > 0 else speed
        dh[i] = _wrap(goal_heading[i] - heading[i])
    p_out, v_out, a_out = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
    rate_out, rate_accel_out, heading_out = np.empty(n), np.empty(n), np.empty(n)
    tracker_step(g, p, v, a, dh, rate, rate_accel, speeds, q, p_out, v_out, a_out, rate_out, rate_accel_out)
    dt = q[12]
    for i in range(n):
        heading_out[i] = _wrap(heading[i] + rate_out[i] * dt)
    return p_out, v_out, a_out, rate_out, rate_accel_out, heading_out


def split_state(raw):
    """Scene.read's rows (N, 13: position, quaternion x y z w, velocity, world rates) as
    new arrays (position, quaternion, velocity, rates, R (N, 3, 3), heading (N,)): what
    ``flightstack.quat_to_rot`` and ``heading_of`` compute (``atan2`` the C library's)."""
    n = raw.shape[0]
    pos, quat, vel, omega = np.empty((n, 3)), np.empty((n, 4)), np.empty((n, 3)), np.empty((n, 3))
    R, heading = np.empty((n, 3, 3)), np.empty(n)
    for i in range(n):
        for k in range(3):
            pos[i, k] = raw[i, k]
            vel[i, k] = raw[i, 7 + k]
            omega[i, k] = raw[i, 10 + k]
        for k in range(4):
            quat[i, k] = raw[i, 3 + k]
        x, y, z, w = raw[i, 3], raw[i, 4], raw[i, 5], raw[i, 6]
        R[i, 0, 0] = 1 - 2 * (y * y + z * z)
        R[i, 0, 1] = 2 * (x * y - z * w)
        R[i, 0, 2] = 2 * (x * z + y * w)
        R[i, 1, 0] = 2 * (x * y + z * w)
        R[i, 1, 1] = 1 - 2 * (x * x + z * z)
        R[i, 1, 2] = 2 * (y * z - x * w)
        R[i, 2, 0] = 2 * (x * z - y * w)
        R[i, 2, 1] = 2 * (y * z + x * w)
        R[i, 2, 2] = 1 - 2 * (x * x + y * y)
        heading[i] = math.atan2(R[i, 1, 0], R[i, 0, 0])
    return pos, quat, vel, omega, R, heading


def avoidance_step(floor, yielding, slowing, slow, ref_p, goal, decay, coef, speed_scale):
    """``Avoidance.update``'s per-step part for every UAV, in place: a floor nobody needs
    (not ``yielding``, finite) sinks by ``decay`` [m] and is gone 10 m below the reference's
    altitude (``ref_p`` (N, 3)); ``speed_scale`` (N,) is ``coef`` over the desired altitude
    (``goal`` (N, 3)), else the held slow-down ``slow`` where ``slowing``, else 1."""
    for i in range(floor.shape[0]):
        f = floor[i]
        if not yielding[i] and math.isfinite(f):
            f = f - decay
            if f < ref_p[i, 2] - 10.0:
                f = -math.inf
            floor[i] = f
        scale = coef * slow[i] + (1.0 - slow[i]) if slowing[i] else 1.0
        speed_scale[i] = coef if f > goal[i, 2] else scale


def predict_paths(p, v, goal, w, t, decay, speed, vspeed):
    """``avoidance.predict`` for every UAV: (N, H, 3) [m], the tracker's unlimited response
    from ``p, v`` (N, 3) towards ``goal`` (N, 3) at the points ``t`` (H,) [s] ahead, with
    ``decay`` (H,) = exp(−w·t) from NumPy (the caller's), capped at the horizontal ``speed``
    and the vertical ``vspeed`` [m/s] times t."""
    n, h = p.shape[0], t.shape[0]
    out = np.empty((n, h, 3))
    d = np.empty(3)
    for i in range(n):
        e0, e1, e2 = p[i, 0] - goal[i, 0], p[i, 1] - goal[i, 1], p[i, 2] - goal[i, 2]
        s0, s1, s2 = v[i, 0] + w * e0, v[i, 1] + w * e1, v[i, 2] + w * e2
        for k in range(h):
            tk, ek = t[k], decay[k]
            d[0] = -e0 + (e0 + s0 * tk) * ek
            d[1] = -e1 + (e1 + s1 * tk) * ek
            d[2] = -e2 + (e2 + s2 * tk) * ek
            cap = speed * tk
            norm = math.sqrt(d[0] * d[0] + d[1] * d[1])
            if norm > cap:
                f = cap / _max(norm, 1e-12)
                d[0], d[1] = d[0] * f, d[1] * f
            vcap = vspeed * tk
            d[2] = _min(_max(d[2], -vcap), vcap)
            for c in range(3):
                out[i, k, c] = p[i, c] + d[c]
    return out


def check_pairs(
    t, near_i, near_j, rx_t, rx_slot, own, pubs, pub_reach, flying, desired_z, q, floor, yielding, slowing, slow, slow_t
):
    """``Avoidance._check`` for the pairs (receiver ``near_i``, sender ``near_j``): updates
    ``floor``, ``yielding``, ``slowing``, ``slow`` and ``slow_t`` (N,) in place and returns
    the climbs begun. ``q``: timeout [s], radius [m], altitude threshold [m], inflation
    [m], correction [m], the last climbing point, slow fully, slow start, hold [s]."""
    n, h = own.shape[0], own.shape[1]
    timeout, radius, thr, infl, corr = q[0], q[1], q[2], q[3], q[4]
    climb_pts, fully, start, hold = int(q[5]), q[6], q[7], q[8]
    r_in, thr_in = radius + infl, thr + infl
    reach = np.empty(n)
    for a in range(n):
        m = 0.0
        for k in range(1, h):
            dx, dy = own[a, k, 0] - own[a, 0, 0], own[a, k, 1] - own[a, 0, 1]
            m = _max(m, math.sqrt(dx * dx + dy * dy))
        reach[a] = m
    new_floor = np.full(n, -math.inf)
    new_yield = np.zeros(n, dtype=np.bool_)
    first = np.full(n, h)
    for m in range(near_i.shape[0]):
        i, j = near_i[m], near_j[m]
        if not ((t - rx_t[i, j]) < timeout and flying[i]):
            continue
        s = rx_slot[i, j]
        dx, dy = own[i, 0, 0] - pubs[j, s, 0, 0], own[i, 0, 1] - pubs[j, s, 0, 1]
        if not math.sqrt(dx * dx + dy * dy) < r_in + reach[i] + pub_reach[j, s]:
            continue
        slow_at, lift, yields = h, -math.inf, False
        for k in range(h):
            dx, dy = own[i, k, 0] - pubs[j, s, k, 0], own[i, k, 1] - pubs[j, s, k, 1]
            dz = abs(own[i, k, 2] - pubs[j, s, k, 2])
            d2 = dx * dx + dy * dy
            if slow_at == h and d2 < r_in * r_in and dz < thr_in:
                slow_at = k
            if j < i and d2 < radius * radius and dz < thr:
                yields = True
                if k <= climb_pts:
                    lift = _max(lift, pubs[j, s, k, 2] + corr)
        if slow_at < h:  # a conflict needs the inflated one
            first[i] = min(first[i], slow_at)
            new_yield[i] = new_yield[i] or yields
            new_floor[i] = _max(new_floor[i], lift)
    climbs = 0
    for a in range(n):
        if new_floor[a] > desired_z[a] and not (floor[a] > desired_z[a]):
            climbs += 1
        floor[a] = _max(floor[a], new_floor[a])
        yielding[a] = new_yield[a]
        slowing[a] = first[a] < h
        fa = first[a] if slowing[a] else -1
        g = 1.0 - (fa - fully) / (start - fully)
        f = 1.0 if fa <= fully else g * g
        f = f if (fa >= 0 and fa <= start) else 0.0
        if slowing[a] and f > slow[a]:
            slow[a], slow_t[a] = f, t
        if slowing[a] and (t - slow_t[a]) > hold:
            slow[a] = f
    return climbs


def heights_at(h, resolution, xy, out):
    """``terrain.height_at`` for points ``xy`` (m, 2) [m] on the heightfield ``h`` (n, n),
    into ``out`` (m,): the same two triangles per cell, 0 outside the field."""
    n = h.shape[0]
    half = (n - 1) / 2
    for k in range(xy.shape[0]):
        fc = xy[k, 0] / resolution + half
        fr = xy[k, 1] / resolution + half
        if not (fc >= 0 and fc <= n - 1 and fr >= 0 and fr <= n - 1):
            out[k] = 0.0
            continue
        c0 = min(max(int(math.floor(fc)), 0), n - 2)
        r0 = min(max(int(math.floor(fr)), 0), n - 2)
        u = _min(_max(fc - c0, 0.0), 1.0)
        v = _min(_max(fr - r0, 0.0), 1.0)
        h00, h01, h10, h11 = h[r0, c0], h[r0, c0 + 1], h[r0 + 1, c0], h[r0 + 1, c0 + 1]
        if u + v <= 1.0:
            out[k] = h00 + u * (h01 - h00) + v * (h10 - h00)
        else:
            out[k] = h11 + (1.0 - u) * (h10 - h11) + (1.0 - v) * (h01 - h11)


def tracker_params(lim, dt: float) -> np.ndarray:
    """The scalars :func:`tracker_step` reads, in its order, from a TrackerParams."""
    kp, hkp = lim.position_gain_per_s, lim.heading_gain_per_s
    return np.array(
        [
            kp,
            CASCADE_DAMPING * kp,
            lim.accel_mps2,
            lim.jerk_mps3,
            lim.vertical_speed_mps,
            lim.vertical_accel_mps2,
            lim.vertical_jerk_mps3,
            hkp,
            CASCADE_DAMPING * hkp,
            lim.heading_rate_radps,
            lim.heading_accel_radps2,
            lim.heading_jerk_radps3,
            dt,
        ],
        dtype=float,
    )


def _max(a, b):
    """np.maximum for floats: NaN wins."""
    if a != a or a >= b:
        return a
    return b


def _min(a, b):
    """np.minimum for floats: NaN wins."""
    if a != a or a <= b:
        return a
    return b


def control_step(
    pos,
    vel,
    R,
    omega_world,
    ref_p,
    ref_v,
    ref_a,
    cos_h,
    sin_h,
    powered,
    wind,
    z_integral,
    xy_integral,
    omega_d,
    R_d_prev,
    has_prev,
    rpm,
    force,
    torque,
    p,
    inv,
    alloc_t,
):
    """One physics step of the flight stack below the tracker, for every UAV, in place.

    Updates ``z_integral`` (N,), ``xy_integral`` (N, 2), ``omega_d`` (N, 3), ``R_d_prev``
    (N, 3, 3) and ``rpm`` (N, 4); ``cos_h``, ``sin_h`` (N,) are the reference headings'
    cosines and sines from :func:`zswarm.geometry.cos_sin` (the C library's ``cos`` and
    ``sin``: compiled, LLVM would fuse the two into one ``sincos`` call, another function
    of the C library, so they are not computed here); writes ``force`` and ``torque`` (N, 3), world frame.
    ``p`` holds the scalars (:func:`params`), ``inv`` the mixer's inverse allocation (4, 4),
    ``alloc_t`` the allocation's transpose (4, 4). Pure Python: runs as is (slowly) or
    compiled by :func:`compiled_control`."""
    n = pos.shape[0]
    f, b3d, b2d, b1d = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    Rd, M = np.empty((3, 3)), np.empty((3, 3))
    wb, t1, t2 = np.empty(3), np.empty(3), np.empty(3)
    wr, base, yaw = np.empty(4), np.empty(4), np.empty(4)
    for i in range(n):
        thrust = _thrust_and_attitude(
            i, pos, vel, R, ref_p, ref_v, ref_a, cos_h, sin_h, z_integral, xy_integral, p, f, b3d, b2d, b1d, Rd
        )
        _body_torques(i, R, omega_world, omega_d, R_d_prev, has_prev, p, Rd, M, wb, t1, t2, wr, thrust)
        _motors_and_wrench(i, vel, R, powered, wind, rpm, force, torque, p, inv, alloc_t, wr, base, yaw)


def _thrust_and_attitude(i, pos, vel, R, ref_p, ref_v, ref_a, cos_h, sin_h, z_integral, xy_integral, p, f, b3d, b2d, b1d, Rd):
    """UAV ``i``: the integrals, the SE(3) force (tilt-limited) and the desired attitude
    ``Rd``; returns the collective thrust [N] along the body's z axis."""
    m, g_acc, drag, dt = p[0], p[1], p[2], p[3]
    kp, kv, ki_z, ki_xy, ki_xy_limit = p[4], p[5], p[6], p[7], p[8]
    tan_tilt = p[16]
    neg_kpm = -kp * m
    kvm = kv * m
    mg = m * g_acc
    kizm = ki_z * m
    floor_z = 0.2 * m * g_acc
    bound = ki_xy_limit / ki_xy if ki_xy > 0 else 0.0
    e3 = (0.0, 0.0, 1.0)
    # --- SE3Controller.__call__: the integrals
    z_integral[i] = _min(_max(z_integral[i] + (ref_p[i, 2] - pos[i, 2]) * dt, -0.5), 0.5)
    ra0, ra1, ra2 = ref_a[i, 0], ref_a[i, 1], ref_a[i, 2]
    if ki_xy > 0:
        for k in range(2):
            xy_integral[i, k] = _min(_max(xy_integral[i, k] + (ref_p[i, k] - pos[i, k]) * dt, -bound), bound)
        ra0 = ra0 + ki_xy * xy_integral[i, 0]
        ra1 = ra1 + ki_xy * xy_integral[i, 1]
    ra = (ra0, ra1, ra2)
    # --- se3_control
    for k in range(3):
        f[k] = (((neg_kpm * (pos[i, k] - ref_p[i, k]) - kvm * (vel[i, k] - ref_v[i, k])) + m * ra[k]) + mg * e3[k]) + drag * vel[
            i, k
        ]
    f[2] = f[2] + kizm * z_integral[i]
    f[2] = _max(f[2], floor_z)
    horiz = math.sqrt(f[0] * f[0] + f[1] * f[1])
    max_h = tan_tilt * f[2]
    scale = max_h / _max(horiz, 1e-12) if horiz > max_h else 1.0
    f[0] = f[0] * scale
    f[1] = f[1] * scale
    thrust = (f[0] * R[i, 0, 2] + f[1] * R[i, 1, 2]) + f[2] * R[i, 2, 2]
    nf = math.sqrt((f[0] * f[0] + f[1] * f[1]) + f[2] * f[2])
    for k in range(3):
        b3d[k] = f[k] / nf
    c_h = cos_h[i]
    s_h = sin_h[i]
    # _cross(b3_d, (c, s, 0))
    b2d[0] = b3d[1] * 0.0 - b3d[2] * s_h
    b2d[1] = b3d[2] * c_h - b3d[0] * 0.0
    b2d[2] = b3d[0] * s_h - b3d[1] * c_h
    n2 = math.sqrt((b2d[0] * b2d[0] + b2d[1] * b2d[1]) + b2d[2] * b2d[2])
    for k in range(3):
        b2d[k] = b2d[k] / n2
    b1d[0] = b2d[1] * b3d[2] - b2d[2] * b3d[1]
    b1d[1] = b2d[2] * b3d[0] - b2d[0] * b3d[2]
    b1d[2] = b2d[0] * b3d[1] - b2d[1] * b3d[0]
    for r in range(3):
        Rd[r, 0] = b1d[r]
        Rd[r, 1] = b2d[r]
        Rd[r, 2] = b3d[r]
    return thrust


def _body_torques(i, R, omega_world, omega_d, R_d_prev, has_prev, p, Rd, M, wb, t1, t2, wr, thrust):
    """UAV ``i``: the attitude and rate errors against ``Rd`` into the wrench ``wr`` (thrust
    [N], torques [N·m], body frame); updates the fed-forward desired rate and ``R_d_prev``."""
    dt = p[3]
    kr, kr_yaw, kw, kw_yaw = p[9], p[10], p[11], p[12]
    j0, j1, j2 = p[13], p[14], p[15]
    jj = (j0, j1, j2)
    kr3 = (-kr, -kr, -kr_yaw)
    kw3 = (kw, kw, kw_yaw)
    # body rates: matvec_t(R, omega_world)
    for c in range(3):
        wb[c] = (R[i, 0, c] * omega_world[i, 0] + R[i, 1, c] * omega_world[i, 1]) + R[i, 2, c] * omega_world[i, 2]
    # M = R_dᵀ·R (matmul_t)
    for a in range(3):
        for b in range(3):
            M[a, b] = (Rd[0, a] * R[i, 0, b] + Rd[1, a] * R[i, 1, b]) + Rd[2, a] * R[i, 2, b]
    er0 = 0.5 * (M[2, 1] - M[1, 2])
    er1 = 0.5 * (M[0, 2] - M[2, 0])
    er2 = 0.5 * (M[1, 0] - M[0, 1])
    er = (er0, er1, er2)
    # e_w = ω − Rᵀ·(R_d·ω_d)
    for a in range(3):
        t1[a] = (Rd[a, 0] * omega_d[i, 0] + Rd[a, 1] * omega_d[i, 1]) + Rd[a, 2] * omega_d[i, 2]
    for c in range(3):
        t2[c] = (R[i, 0, c] * t1[0] + R[i, 1, c] * t1[1]) + R[i, 2, c] * t1[2]
    wj0, wj1, wj2 = wb[0] * j0, wb[1] * j1, wb[2] * j2
    gyro = (wb[1] * wj2 - wb[2] * wj1, wb[2] * wj0 - wb[0] * wj2, wb[0] * wj1 - wb[1] * wj0)
    wr[0] = thrust
    for k in range(3):
        e_w = wb[k] - t2[k]
        wr[k + 1] = (kr3[k] * jj[k] * er[k] - kw3[k] * jj[k] * e_w) + gyro[k]
    # desired rate fed forward: vee(R_dᵀ·(R_d − R_d,prev)/dt)
    if has_prev:
        for a in range(3):
            for b in range(3):
                t = (Rd[0, a] * (Rd[0, b] - R_d_prev[i, 0, b]) + Rd[1, a] * (Rd[1, b] - R_d_prev[i, 1, b])) + Rd[2, a] * (
                    Rd[2, b] - R_d_prev[i, 2, b]
                )
                M[a, b] = t / dt
        omega_d[i, 0] = _min(_max(0.5 * (M[2, 1] - M[1, 2]), -3.0), 3.0)
        omega_d[i, 1] = _min(_max(0.5 * (M[0, 2] - M[2, 0]), -3.0), 3.0)
        omega_d[i, 2] = _min(_max(0.5 * (M[1, 0] - M[0, 1]), -3.0), 3.0)
    for a in range(3):
        for b in range(3):
            R_d_prev[i, a, b] = Rd[a, b]


def _motors_and_wrench(i, vel, R, powered, wind, rpm, force, torque, p, inv, alloc_t, wr, base, yaw):
    """UAV ``i``: the mixer (``Airframe.mix``), the motors' lag and the rotors' wrench, into
    ``force`` [N] and ``torque`` [N·m], world frame (drag against the wind included)."""
    drag = p[2]
    lo, hi, kf, rpm_min, rpm_max, k_motor = p[17], p[18], p[19], p[20], p[21], p[22]
    # --- Airframe.mix
    kmin = 0.0
    for r in range(4):
        base[r] = (wr[0] * inv[r, 0] + wr[1] * inv[r, 1]) + wr[2] * inv[r, 2]
        yaw[r] = wr[3] * inv[r, 3]
        if yaw[r] > 0:
            room = (hi - base[r]) / yaw[r]
        elif yaw[r] < 0:
            room = (lo - base[r]) / yaw[r]
        else:
            room = math.inf
        # room.min(): NaN wins, as in NumPy
        if r == 0 or (kmin == kmin and (room != room or room < kmin)):
            kmin = room
    kk = _min(_max(kmin, 0.0), 1.0)
    # --- motors: thrust_to_rpm, motor_step, rotor_thrust; the wrench at the centre of mass
    for r in range(4):
        f_cmd = _min(_max(base[r] + kk * yaw[r], lo), hi)
        cmd = math.sqrt(_max(f_cmd, 0.0) / kf)
        rpm[i, r] = rpm[i, r] + k_motor * (_min(_max(cmd, rpm_min), rpm_max) - rpm[i, r])
    for c in range(4):
        t = (kf * (rpm[i, 0] * rpm[i, 0])) * alloc_t[0, c]
        for r in range(1, 4):
            t = t + (kf * (rpm[i, r] * rpm[i, r])) * alloc_t[r, c]
        wr[c] = t
    on = powered[i]
    for k in range(3):
        fk = -drag * (vel[i, k] - wind[k])
        if on:
            fk = fk + R[i, k, 2] * wr[0]
        force[i, k] = fk
    for a in range(3):
        tq = (R[i, a, 0] * wr[1] + R[i, a, 1] * wr[2]) + R[i, a, 2] * wr[3]
        torque[i, a] = tq * (1.0 if on else 0.0)


def params(af, gains, dt: float, tan_tilt: float) -> np.ndarray:
    """The scalars :func:`control_step` reads, in its order."""
    return np.array(
        [
            af.mass,
            GRAVITY,
            af.drag,
            dt,
            gains.kp,
            gains.kv,
            gains.ki_z,
            gains.ki_xy,
            gains.ki_xy_limit,
            gains.kr,
            gains.kr_yaw,
            gains.kw,
            gains.kw_yaw,
            *af.inertia,
            tan_tilt,
            af.thrust_min,
            af.thrust_max,
            af.kf,
            af.rpm_min,
            af.rpm_max,
            1.0 - math.exp(-dt / af.motor_tau),
        ],
        dtype=float,
    )
