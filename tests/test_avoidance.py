"""The MPC tracker's collision avoidance (world/avoidance.py): the pure parts on arrays,
the yield rule and the floor on a real tracker, and two real PyBullet quadrotors flown
head-on, which collide without it and pass with it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from zswarm.config import TrackerParams
from zswarm.world import avoidance as av
from zswarm.world.airframe import Airframe
from zswarm.world.flightstack import ConstrainedTracker
from zswarm.world.swarm import Swarm
from zswarm.world.terrain import generate_dunes

LIM = TrackerParams()


def test_the_prediction_runs_the_tracker_forward_to_its_goal():
    p = np.array([[0.0, 0.0, 5.0], [10.0, 0.0, 5.0]])
    goal = p + np.array([[0.3, 0.0, 0.0], [0.0, 0.0, 0.0]])
    pred = av.predict(p, np.zeros_like(p), goal, LIM)
    assert pred.shape == (2, av.HORIZON, 3)
    assert np.allclose(pred[:, -1], goal, atol=1e-3)  # 5 s ahead: at the goal
    assert np.all(np.diff(pred[0, :, 0]) >= -1e-12) and np.allclose(pred[1], goal[1])  # no overshoot; at rest stays
    # the state is not changed by predicting
    assert np.array_equal(p[:, 0], [0.0, 10.0])


def test_conflicts_are_point_by_point_within_the_radius_and_the_altitude_threshold():
    own = np.zeros((1, av.HORIZON, 3))
    other = np.zeros((1, av.HORIZON, 3))
    other[0, :, 0] = np.linspace(10.0, -10.0, av.HORIZON)  # passes through us
    hit = av.conflicts(own, other, 2.5, 2.9)[0]
    assert hit.any() and not hit[0] and not hit[-1]
    assert np.all(np.abs(other[0, hit, 0]) < 2.5)
    other[0, :, 2] = 3.0  # 3 m above: clear of the 2.9 m threshold
    assert not av.conflicts(own, other, 2.5, 2.9).any()


def test_the_slow_down_factor_is_full_near_and_none_beyond_25_points():
    f = av.slow_down_factor(np.array([-1, 0, 10, 11, 17, 25, 26]))
    assert f[0] == 0.0 and f[1] == f[2] == 1.0 and f[5] == 0.0 and f[6] == 0.0
    assert 0.0 < f[4] < f[3] < 1.0
    assert f[3] == pytest.approx((1 - 1 / 15) ** 2)


def _head_on_tracker():
    p = np.array([[-3.0, 0.0, 5.0], [3.0, 0.0, 5.0], [40.0, 0.0, 5.0]])  # the third far away
    tr = ConstrainedTracker(p, np.zeros(3), LIM)
    tr.set_goal(slice(None), np.array([[3.0, 0.0, 5.0], [-3.0, 0.0, 5.0], [40.0, 0.0, 5.0]]), np.zeros(3))
    return tr


def test_the_higher_number_yields_by_raising_its_floor_and_both_slow_down():
    tr = _head_on_tracker()
    a = av.Avoidance(3, LIM, range_m=100.0, loss=0.0, seed=1)
    a.update(0.0, 0.01, tr, np.ones(3, dtype=bool))
    assert a.yielding.tolist() == [False, True, False]  # uav 1 yields to uav 0; the far one is clear
    assert tr.z_floor[1] == pytest.approx(5.0 + LIM.avoidance_correction_m, abs=0.01)
    assert tr.z_floor[0] == -math.inf and tr.z_floor[2] == -math.inf
    assert tr.speed_scale[0] < 1.0 and tr.speed_scale[1] == pytest.approx(av.SPEED_COEF) and tr.speed_scale[2] == 1.0
    assert a.climbs == 1
    # the floor lifts the tracker's reference; the other's stays
    for k in range(1, 300):
        a.update(k * 0.01, 0.01, tr, np.ones(3, dtype=bool))
        tr.step(0.01)
    assert tr.p[1, 2] > 6.5 and abs(tr.p[0, 2] - 5.0) < 1e-6


def test_the_floor_sinks_at_2_m_per_s_once_nobody_is_in_the_way_and_stale_trajectories_count_for_nothing():
    tr = _head_on_tracker()
    a = av.Avoidance(3, LIM, range_m=100.0, loss=0.0, seed=1)
    a.update(0.0, 0.01, tr, np.ones(3, dtype=bool))
    assert a.yielding[1]
    top = a.floor[1]
    # the radio goes silent (every copy lost): after the 2 s timeout nothing is avoided
    a.loss = 1.0
    t = 0.0
    while t < LIM.avoidance_timeout_s + 0.5:
        t += 0.01
        a.update(t, 0.01, tr, np.ones(3, dtype=bool))
    assert not a.yielding.any()
    assert a.floor[1] < top - 2.0 * 0.4  # sinking for ≥ 0.5 s at 2 m/s
    # out of range: nothing is received at all
    b = av.Avoidance(3, LIM, range_m=1.0, loss=0.0, seed=1)
    b.update(0.0, 0.01, _head_on_tracker(), np.ones(3, dtype=bool))
    assert not b.yielding.any() and np.all(np.isinf(b.rx_t))


@pytest.mark.integration
@pytest.mark.parametrize("avoid", [False, True])
def test_two_quadrotors_flown_head_on_collide_without_it_and_pass_with_it(avoid):
    flat = generate_dunes(1, extent_m=60, resolution=1.0, max_height=0.0)
    starts = np.array([[-5.0, 0.0, 5.0], [5.0, 0.0, 5.0]])
    a = av.Avoidance(2, LIM, range_m=100.0, loss=0.0, seed=1) if avoid else None
    sw = Swarm(flat, starts, np.zeros(2), avoidance=a)
    sw.rpm[:] = np.sqrt(Airframe().mass * 9.81 / 4 / Airframe().kf)
    try:
        sw.airborne[:] = True
        top = 0.0
        for k in range(4500):  # 45 s: goals re-anchored 0.3 m ahead at 5 Hz, as the law sends them
            if k % 20 == 0:
                goal = sw.state.position.copy()
                goal[:, 0] += [0.3, -0.3]
                goal[:, 2] = 5.0
                sw.set_goals(slice(None), goal, np.zeros(2))
            sw.step(np.zeros(2))
            top = max(top, float(sw.state.position[1, 2]))
        if avoid:
            assert sw.crashes == [] and top > 7.0  # uav 1 climbed over uav 0
            assert sw.state.position[0, 0] > 2.0 and sw.state.position[1, 0] < -2.0  # and they passed
        else:
            assert sw.crashes and sw.crashes[0].kind == "uav"
    finally:
        sw.close()


def test_the_closed_form_prediction_follows_the_tracker_it_predicts():
    # a small step (the limits stay inactive after the first moments): the tracker, stepped
    # at 100 Hz, against the prediction at its points
    p = np.array([[0.0, 0.0, 5.0]])
    goal = p + [[0.1, -0.05, 0.05]]
    tr = ConstrainedTracker(p, np.zeros(1), LIM)
    tr.set_goal(slice(None), goal, np.zeros(1))
    pred = av.predict(p, np.zeros_like(p), goal, LIM)[0]
    steps = np.rint(av._T / 0.01).astype(int)
    seen = []
    for k in range(steps[-1] + 1):
        if k in set(steps.tolist()):
            seen.append(tr.p[0].copy())
        tr.step(0.01)
    err = np.abs(np.array(seen) - pred).max()
    assert err < 0.02  # within 2 cm of a 12 cm step


def test_a_far_goal_is_predicted_within_the_speed_limits():
    p = np.array([[0.0, 0.0, 2.0]])
    goal = np.array([[30.0, 0.0, 12.0]])
    pred = av.predict(p, np.zeros_like(p), goal, LIM)[0]
    h = np.hypot(pred[:, 0] - p[0, 0], pred[:, 1] - p[0, 1])
    assert np.all(h <= LIM.speed_mps * av._T + 1e-9)
    assert np.all(np.abs(pred[:, 2] - p[0, 2]) <= LIM.vertical_speed_mps * av._T + 1e-9)
    assert h[-1] == pytest.approx(LIM.speed_mps * av._T[-1])  # 7.8 s at 1 m/s, still on its way


def test_the_pairs_kept_between_publications_hold_every_conflict():
    # random swarms with goals near and far: every pair with an inflated conflict over the
    # whole horizon, found by brute force, is among the pairs the avoidance checks
    rng = np.random.default_rng(3)
    for _ in range(20):
        n = 12
        p = np.column_stack([rng.uniform(-15, 15, (n, 2)), rng.uniform(3, 8, n)])
        tr = ConstrainedTracker(p, np.zeros(n), LIM)
        tr.set_goal(slice(None), p + rng.normal(0, 1, (n, 3)) * rng.choice([0.3, 10.0], (n, 1)), np.zeros(n))
        a = av.Avoidance(n, LIM, range_m=100.0, loss=0.0, seed=1)
        fly = np.ones(n, dtype=bool)
        for k in range(50):  # 0.5 s: one publication, then checks as the tracker moves on
            a.update(k * 0.01, 0.01, tr, fly)
            tr.step(0.01)
            if k % 10 == 0:
                kept = set(zip(a._near_i.tolist(), a._near_j.tolist()))
                for i in range(n):
                    for j in range(n):
                        if i != j:
                            other = a.pubs[j, a.rx_slot[i, j]][None]
                            if av.conflicts(
                                a.own[i][None], other, LIM.avoidance_radius_m + 1.0, LIM.avoidance_altitude_threshold_m + 1.0
                            ).any():
                                assert (i, j) in kept


def _two_at(a, first_meeting: int | None):
    """uav 0 at rest at the origin; uav 1's prediction far away until point ``first_meeting``."""
    a.own = np.zeros((2, av.HORIZON, 3))
    a.own[:, :, 2] = 5.0
    a.own[1, :, 0] = 100.0
    if first_meeting is not None:
        a.own[1, first_meeting:, 0] = 0.0
    a.pubs[:, 0] = a.own
    a.pub_reach[:, 0] = av._reach(a.own)
    a.rx_slot[:] = 0
    a._near_i, a._near_j = np.array([0, 1]), np.array([1, 0])


def test_the_slow_down_rises_at_once_and_falls_only_after_2_s():
    a = av.Avoidance(2, LIM, range_m=100.0, loss=0.0, seed=1)
    flying, z = np.ones(2, dtype=bool), np.full(2, 5.0)
    f20 = float(av.slow_down_factor(np.array([20]))[0])
    for t, meet, slow in ((0.0, 0, 1.0), (1.0, 20, 1.0), (1.9, 20, 1.0), (2.1, 20, f20), (2.2, None, f20)):
        _two_at(a, meet)
        a.rx_t[:] = t
        a._check(t, flying, z)
        assert a.slow[0] == pytest.approx(slow), t
    assert not a.slowing.any()  # no conflict now: the held factor is not applied


def test_a_far_conflict_keeps_a_climb_but_does_not_start_one_and_a_lower_one_does_not_lower_it():
    n = 2
    lim = LIM
    a = av.Avoidance(n, lim, range_m=100.0, loss=0.0, seed=1)
    _two_at(a, 30)  # they meet 30 points ahead: beyond the 25 that start a climb
    a.rx_t[:] = 0.0
    a._check(0.1, np.ones(n, dtype=bool), np.full(n, 5.0))
    assert a.yielding.tolist() == [False, True] and a.floor[1] == -math.inf  # yielding, no climb yet
    a.floor[1] = 9.0
    a.own[1, :, 0] = 0.0  # now near: the lift would be 5 + 3 = 8 m, below the floor in force
    a.pubs[:, 0] = a.own
    a.pub_reach[:, 0] = av._reach(a.own)
    a._check(0.2, np.ones(n, dtype=bool), np.full(n, 5.0))
    assert a.floor[1] == 9.0 and a.climbs == 0
    # a receiver that does not fly does not yield
    a._check(0.3, np.array([True, False]), np.full(n, 5.0))
    assert not a.yielding.any()


def test_the_floor_sinks_at_exactly_2_m_per_s():
    tr = _head_on_tracker()
    a = av.Avoidance(3, LIM, range_m=100.0, loss=0.0, seed=1)
    a.floor[:] = [-math.inf, 9.0, -math.inf]
    a._next_check = a._next_pub = math.inf  # no checks: only the sinking
    for k in range(50):
        a.update(k * 0.01, 0.01, tr, np.ones(3, dtype=bool))
    assert a.floor[1] == pytest.approx(9.0 - 2.0 * 0.5)
