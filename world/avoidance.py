"""The MPC tracker's collision avoidance, as the MRS UAV system flew it in the desert.

Every UAV's MpcTracker publishes its predicted trajectory (40 points, the MPC's horizon)
at 2 Hz over the radio bridge; each UAV checks its own prediction against every other
UAV's latest one, point by point (no time re-alignment). Where they come within
``radius`` horizontally and ``altitude_threshold`` vertically, the UAV with the higher
name number yields: the floor of its altitude reference rises to the other UAV's
predicted altitude + ``correction``, if the conflict is at most 25 points (≈ 5 s) ahead.
When it yields to nobody the floor sinks back at 0.02 m per MPC cycle (2 m/s). Both UAVs
slow down horizontally when a conflict within radius + 1 m and threshold + 1 m is coming.
A trajectory older than ``timeout`` (by its time of receipt) is ignored.

Source: ctu-mrs/mrs_uav_trackers c08348f (16 Apr 2021), ``src/mpc_tracker/mpc_tracker.cpp``
l.1580–1677 (conflicts, who yields, the floor and its decay), l.1942–1982 (the slow-down),
l.3351–3455 (publishing), ``config/default/mpc_tracker.yaml`` l.20–33; the flown overrides
(radius 2.5 m, timeout 2 s) and the 2 Hz bridge: tiagopn/flocking_behavior f051910,
``tmux_real_experiments/custom_configs/mpc_tracker.yaml`` and ``nimbro.yaml``.

Modelled: the prediction is this emulator's tracker response (critically damped, ω =
2·position gain: :func:`zswarm.world.flightstack.cascade_step`) in closed form from the
current reference state towards the current goal (the MPC, too, sees only the current
goal), its displacement capped at the speed limits (the cascade's acceleration and jerk
limits are left out); the own prediction and the check run at 10 Hz, not at the MPC's
100 Hz; every UAV publishes at the same instants; the radio drops a copy with
the Wi-Fi link's loss and beyond its range, with no delay (the receiver stamps it on
receipt, so only the content ages). Not modelled: the climb-rate factor on the speed
limit (``ascend``: which quantity the solver wrote there in 2021 is not known).

Pure functions on arrays (:func:`predict`, :func:`conflicts`, :func:`slow_down_factor`)
and one small stateful part (:class:`Avoidance`) that the swarm steps.
"""

from __future__ import annotations

import math

import numpy as np

from zswarm import seeds
from zswarm.config import TrackerParams
from zswarm.world.flightstack import CASCADE_DAMPING, _clip_norm

assert CASCADE_DAMPING == 4.0, "predict() assumes the critically damped cascade"

#: the MPC's horizon: 40 points, the first 0.01 s ahead, then 0.2 s apart (mpc_tracker.yaml
#: horizon_len 40, dt2 0.2; dt1 = 1 / mpc_rate)
HORIZON = 40
POINT_DT_S = 0.2
FIRST_POINT_S = 0.01
#: a conflict further ahead than this many points does not lift the floor (collision_start_climbing)
START_CLIMBING = 25
#: slow-down: full within 10 points, none beyond 25 (collision_slow_down_fully / _start)
SLOW_FULLY, SLOW_START = 10, 25
_T = FIRST_POINT_S + POINT_DT_S * np.arange(HORIZON)  # [s] ahead
#: the speed limit's share during the manoeuvre (collision_horizontal_speed_coef)
SPEED_COEF = 0.25
#: the slow-down zone is radius + 1 m and threshold + 1 m (hard-coded in mpc_tracker.cpp)
INFLATION_M = 1.0
#: the floor sinks 0.02 m per 100 Hz MPC cycle when the UAV yields to nobody [m/s]
FLOOR_DECAY_MPS = 2.0
#: the largest slow-down factor is held this long while a conflict lasts [s]
SLOW_HOLD_S = 2.0
#: the own prediction and the check are refreshed at this rate [Hz] (MRS: 100 Hz)
CHECK_HZ = 10.0


def predict(p: np.ndarray, v: np.ndarray, goal: np.ndarray, lim: TrackerParams) -> np.ndarray:
    """(N, HORIZON, 3) [m]: each UAV's reference over the points a conflict acts on, from its
    state ``p, v`` (N, 3) towards the fixed ``goal`` (N, 3): the tracker's response without
    its limits, x(t) = goal + (e + (v + ω·e)·t)·exp(−ω·t) with e = p − goal and ω the
    cascade's double pole (kv·kp = ω², kv = 2ω)."""
    w = 2.0 * lim.position_gain_per_s  # CASCADE_DAMPING = 4: kv = 4·kp puts both poles at −2·kp
    e = p - goal
    t = _T[None, :, None]
    d = -e[:, None, :] + (e[:, None, :] + (v + w * e)[:, None, :] * t) * np.exp(-w * t)  # displacement from p
    # no further than the speed limits allow (horizontal norm, vertical on its own)
    n = d.shape[0]
    cap = np.broadcast_to(lim.speed_mps * _T, (n, HORIZON)).reshape(-1, 1)
    d[..., :2] = _clip_norm(d[..., :2].reshape(-1, 2), cap).reshape(n, HORIZON, 2)
    vcap = lim.vertical_speed_mps * _T[None, :]
    d[..., 2] = np.clip(d[..., 2], -vcap, vcap)
    return p[:, None, :] + d


def conflicts(own: np.ndarray, other: np.ndarray, radius: float, threshold: float) -> np.ndarray:
    """(M, HORIZON) bool: point k of ``own`` (M, HORIZON, 3) within ``radius`` [m]
    horizontally and ``threshold`` [m] vertically of point k of ``other`` (index by index,
    as the MPC tracker compares them)."""
    d = own - other
    return (d[..., 0] ** 2 + d[..., 1] ** 2 < radius * radius) & (np.abs(d[..., 2]) < threshold)


def _reach(traj: np.ndarray) -> np.ndarray:
    """(N,) [m]: the largest horizontal distance of each trajectory (N, H, 3) from its first point."""
    d = traj[:, :, :2] - traj[:, :1, :2]
    return np.sqrt((d * d).sum(axis=2)).max(axis=1)


def slow_down_factor(first: np.ndarray) -> np.ndarray:
    """Slow-down factor in [0, 1] for the first conflicting point ``first`` (int array; -1:
    none): 1 within SLOW_FULLY points, falling as a square to 0 at SLOW_START."""
    f = np.where(first <= SLOW_FULLY, 1.0, (1.0 - (first - SLOW_FULLY) / (SLOW_START - SLOW_FULLY)) ** 2)
    return np.where((first >= 0) & (first <= SLOW_START), f, 0.0)


class Avoidance:
    """Each UAV's MPC collision avoidance: received trajectories, its altitude floor and
    its horizontal speed scale. :meth:`update` is called before each tracker step and
    sets ``tracker.z_floor`` and ``tracker.speed_scale``."""

    def __init__(self, n: int, lim: TrackerParams, range_m: float, loss: float, seed: int):
        self.n, self.lim = n, lim
        self.range_m, self.loss = range_m, loss
        self.rng = np.random.default_rng([seed, seeds.AVOIDANCE])  # its own stream: the radio's draws stay as they were
        # the last few publications of every UAV (enough to outlast the timeout), and which
        # one each receiver holds: rx_slot[i, j] of j's, received at rx_t[i, j]
        self.slots = int(lim.avoidance_timeout_s * lim.avoidance_rate_hz) + 2
        self.pubs = np.full((n, self.slots, HORIZON, 3), np.nan)
        self.pub_reach = np.zeros((n, self.slots))  # each publication's largest horizontal displacement [m]
        self.rx_slot = np.zeros((n, n), dtype=np.intp)
        self.rx_t = np.full((n, n), -math.inf)  # [s]
        self.published = 0
        self.own = np.full((n, HORIZON, 3), np.nan)
        self.floor = np.full(n, -math.inf)  # [m]; -inf: no floor
        self.slow = np.zeros(n)  # the held slow-down factor (the source's coef_scaler)
        self.slow_t = np.full(n, -math.inf)  # when it was last raised [s] (coef_time)
        self.slowing = np.zeros(n, dtype=bool)  # an inflated conflict somewhere on the horizon
        self.yielding = np.zeros(n, dtype=bool)
        self.climbs = 0  # times a UAV began to climb over another (for the summary)
        self._next_pub = 0.0
        self._next_check = 0.0
        self._near_i = self._near_j = np.zeros(0, dtype=np.intp)  # pairs (receiver, sender) to check
        # predict()'s constants for the compiled prediction: ω, the points' times, exp(−ω·t)
        # as NumPy computes it there, the speed limits
        w = 2.0 * lim.position_gain_per_s
        decay = np.exp(-w * _T[None, :, None]).ravel()
        self._predict_args = (w, _T.copy(), decay, float(lim.speed_mps), float(lim.vertical_speed_mps))
        # _check()'s scalars for the compiled check, in kernels.check_pairs' order
        self._check_args = np.array(
            [
                lim.avoidance_timeout_s,
                lim.avoidance_radius_m,
                lim.avoidance_altitude_threshold_m,
                INFLATION_M,
                lim.avoidance_correction_m,
                START_CLIMBING,
                SLOW_FULLY,
                SLOW_START,
                SLOW_HOLD_S,
            ],
            dtype=float,
        )

    def update(self, t: float, dt: float, tracker, flying: np.ndarray, kernels=None) -> None:
        """Before a tracker step at sim time ``t`` [s] of ``dt`` [s]; ``flying`` (N,) bool.
        ``kernels``: {"predict": world/kernels.py ``predict_paths``, "check":
        ``check_pairs``, "step": ``avoidance_step``}, compiled (the same bits as
        :func:`predict`, :meth:`_check` and the NumPy lines below), or None."""
        if t + 1e-9 >= self._next_check:
            self._next_check += 1.0 / CHECK_HZ
            if kernels is None:
                self.own = predict(tracker.p, tracker.v, tracker.goal_in_force(), self.lim)
            else:
                self.own = kernels["predict"](tracker.p, tracker.v, tracker.goal_in_force(), *self._predict_args)
            if t + 1e-9 >= self._next_pub:
                self._next_pub += 1.0 / self.lim.avoidance_rate_hz
                self._publish(t, flying)
            if kernels is None:
                self._check(t, flying, tracker.goal[:, 2])
            else:
                self.climbs += kernels["check"](
                    t,
                    self._near_i,
                    self._near_j,
                    self.rx_t,
                    self.rx_slot,
                    self.own,
                    self.pubs,
                    self.pub_reach,
                    flying,
                    tracker.goal[:, 2].copy(),
                    self._check_args,
                    self.floor,
                    self.yielding,
                    self.slowing,
                    self.slow,
                    self.slow_t,
                )
        if kernels is not None:
            scale = np.empty(self.n)
            kernels["step"](
                self.floor,
                self.yielding,
                self.slowing,
                self.slow,
                tracker.p,
                tracker.goal,
                FLOOR_DECAY_MPS * dt,
                SPEED_COEF,
                scale,
            )
            tracker.z_floor, tracker.speed_scale = self.floor, scale
            return
        # a floor the UAV no longer needs sinks back at 2 m/s; far below it is gone
        sink = ~self.yielding & np.isfinite(self.floor)
        if sink.any():
            self.floor[sink] -= FLOOR_DECAY_MPS * dt
            self.floor[sink & (self.floor < tracker.p[:, 2] - 10.0)] = -math.inf
        tracker.z_floor = self.floor
        scale = np.where(self.slowing, SPEED_COEF * self.slow + (1.0 - self.slow), 1.0)
        lifted = self.floor > tracker.goal[:, 2]  # over the desired altitude: a quarter of the speed
        tracker.speed_scale = np.where(lifted, SPEED_COEF, scale)

    def _publish(self, t: float, flying: np.ndarray) -> None:
        """Every flying UAV's prediction to every other within range, each copy lost with the link's loss."""
        slot = self.published % self.slots
        self.published += 1
        self.pubs[:, slot] = self.own
        self.pub_reach[:, slot] = _reach(self.own)
        p0 = self.own[:, 0, :2]
        d2 = ((p0[:, None, :] - p0[None, :, :]) ** 2).sum(axis=2)
        got = (d2 < self.range_m**2) & flying[None, :] & flying[:, None] & ~np.eye(self.n, dtype=bool)
        if self.loss > 0.0:
            got &= self.rng.random((self.n, self.n)) >= self.loss
        self.rx_slot[got] = slot
        self.rx_t[got] = t
        # the pairs worth checking until the next publication: those whose predictions can
        # come within the inflated radius. Point k of two predictions is no nearer than their
        # first points' distance less both displacements; until the next publication the own
        # prediction stays within the speed limit over the horizon (predict caps it) and its
        # first point moves at most one publication period at that speed (+10 %: the
        # tracker's velocity may overshoot its limit a little)
        lim = self.lim
        sender = np.arange(self.n)[None, :]
        start = self.pubs[:, :, 0, :2][sender, self.rx_slot]  # (N, N, 2): the first point of j's copy at i
        gap = np.sqrt(((p0[:, None, :] - start) ** 2).sum(axis=2))
        own = 1.1 * lim.speed_mps * (_T[-1] + 1.0 / lim.avoidance_rate_hz)
        reach = lim.avoidance_radius_m + INFLATION_M + own + self.pub_reach[sender, self.rx_slot]
        near = np.isfinite(self.rx_t) & (gap < reach)
        self._near_i, self._near_j = np.nonzero(near)

    def _check(self, t: float, flying: np.ndarray, desired_z: np.ndarray) -> None:
        lim = self.lim
        i, j = self._near_i, self._near_j
        keep = ((t - self.rx_t[i, j]) < lim.avoidance_timeout_s) & flying[i]
        i, j = i[keep], j[keep]
        # the same bound with the own prediction as it is now (most pairs end here, cheaply)
        slot = self.rx_slot[i, j]
        gap = np.sqrt(((self.own[i, 0, :2] - self.pubs[j, slot, 0, :2]) ** 2).sum(axis=1))
        keep = gap < lim.avoidance_radius_m + INFLATION_M + _reach(self.own)[i] + self.pub_reach[j, slot]
        i, j = i[keep], j[keep]
        own, other = self.own[i], self.pubs[j, self.rx_slot[i, j]]
        slow = conflicts(own, other, lim.avoidance_radius_m + INFLATION_M, lim.avoidance_altitude_threshold_m + INFLATION_M)
        # a conflict needs the inflated one: test those pairs only
        k = np.nonzero(slow.any(axis=1))[0]
        hit = conflicts(own[k], other[k], lim.avoidance_radius_m, lim.avoidance_altitude_threshold_m)
        # who yields: the higher name number (uav2 yields to uav1), for a conflict anywhere on
        # the horizon; only one at most 25 points ahead raises the floor
        yields = hit & (j[k] < i[k])[:, None]
        lift = np.where(
            yields[:, : START_CLIMBING + 1], other[k, : START_CLIMBING + 1, 2] + lim.avoidance_correction_m, -math.inf
        )
        yielding = np.zeros(self.n, dtype=bool)
        yielding[i[k][yields.any(axis=1)]] = True
        floor = np.full(self.n, -math.inf)
        np.maximum.at(floor, i[k], lift.max(axis=1, initial=-math.inf))
        # a climb begins where no floor lifted the UAV before
        self.climbs += int(np.count_nonzero((floor > desired_z) & ~(self.floor > desired_z)))
        self.yielding = yielding
        self.floor = np.maximum(self.floor, floor)
        # both UAVs of a conflict in the inflated zone slow down by how near the first one is;
        # the factor rises at once and falls only after 2 s (coef_scaler, coef_time)
        first = np.full(self.n, HORIZON)
        np.minimum.at(first, i, np.where(slow.any(axis=1), slow.argmax(axis=1), HORIZON))
        self.slowing = first < HORIZON
        f = slow_down_factor(np.where(self.slowing, first, -1))
        up = self.slowing & (f > self.slow)
        self.slow = np.where(up, f, self.slow)
        self.slow_t = np.where(up, t, self.slow_t)
        expired = self.slowing & ((t - self.slow_t) > SLOW_HOLD_S)
        self.slow = np.where(expired, f, self.slow)
