"""zswarm.env: the PettingZoo ParallelEnv passes PettingZoo's own API and seed tests, its
actions fly the UAVs as the flat spaces say, and it leaves nothing running."""

from __future__ import annotations

import threading

import numpy as np
import pytest

pytest.importorskip("pettingzoo")

from pettingzoo.test import parallel_api_test, parallel_seed_test  # noqa: E402

from zswarm.agent.controller import Observation  # noqa: E402
from zswarm.config import Scenario  # noqa: E402
from zswarm.env import SwarmParallelEnv, spaces  # noqa: E402
from zswarm.env.rewards import RewardState, flocking_reward  # noqa: E402

from conftest import processes_mentioning  # noqa: E402


def _scenario(n: int = 3, duration: float = 8.0) -> Scenario:
    return Scenario.load(None, agents=n, duration_s=duration, hover_s=1.0, seed=2)


def _obs(position=(1.0, 2.0, 3.0), heading=0.0, neighbours=((4.0, 0.0, 0.0), (-1.0, 1.0, 0.0))) -> Observation:
    nb = np.array(neighbours, dtype=float).reshape(-1, 3)
    m = len(nb)
    return Observation(
        agent=0, t=1.0, position=np.array(position), velocity=np.array([0.5, 0.0, 0.0]), heading=heading,
        height_above_ground=2.5, neighbour_ids=np.arange(1, m + 1), neighbours=nb,
        neighbour_velocities=np.full((m, 3), np.nan), neighbour_heights=np.full(m, np.nan), neighbour_ages=np.full(m, 0.3),
    )  # fmt: skip


def test_flat_observation_layout():
    v = spaces.flatten(_obs(), k=3)
    assert v.dtype == np.float32 and v.shape == (spaces.observation_size(3),) == (9 + 8 * 3,)
    assert np.allclose(v[:9], [1, 2, 3, 0.5, 0, 0, 1, 0, 2.5])
    first, second, pad = v[9:17], v[17:25], v[25:33]
    assert np.allclose(first, [-1, 1, 0, 0, 0, 0, 0.3, 1])  # the nearest first; unknown velocity as 0
    assert np.allclose(second, [4, 0, 0, 0, 0, 0, 0.3, 1])
    assert not pad.any()
    assert spaces.flatten(_obs(), k=1)[9:17][-1] == 1 and spaces.flatten(_obs(), k=0).shape == (9,)


def test_action_is_a_step_in_the_heading_frame_within_the_tracker_limits():
    sc = _scenario()
    lim = spaces.action_limits(sc)
    # the tracker's top speeds (1 m/s, 1 m/s, 0.5 rad/s) over its response gains (1.07, 1.1 per s)
    assert np.allclose(lim, [1 / 1.07, 1 / 1.07, 1 / 1.07, 0.5 / 1.1])
    cmd = spaces.command(_obs(heading=np.pi / 2), np.array([0.1, 0.0, 0.0, 0.05]), lim)
    assert np.allclose(cmd.position, [1.0, 2.1, 3.0]) and cmd.heading == pytest.approx(np.pi / 2 + 0.05)  # forward = north
    big = spaces.command(_obs(), np.array([5.0, -5.0, np.nan, 9.0]), lim)
    assert np.allclose(big.position, [1 + lim[0], 2 - lim[1], 3.0]) and big.heading == pytest.approx(lim[3])  # clipped, NaN as 0


def test_default_reward_rewards_order_and_spacing_and_punishes_crashes():
    pos = np.array([[0, 0, 3], [6, 0, 3], [0, 6, 3.0]])
    vel = np.array([[1, 0, 0], [1, 0, 0], [1, 0, 0.0]])
    fly = np.ones(3, dtype=bool)
    calm = flocking_reward(RewardState(pos, vel, fly, np.zeros(3, dtype=bool), 6.0, 7.2, 0.2))
    assert np.allclose(calm, 1.0)  # aligned, every neighbour at d_des
    mixed = flocking_reward(RewardState(pos, vel * [[1], [-1], [1]], fly, np.zeros(3, dtype=bool), 6.0, 7.2, 0.2))
    assert np.all(mixed < calm)
    crash = flocking_reward(RewardState(pos, vel, fly, np.array([False, True, False]), 6.0, 7.2, 0.2))
    assert crash[1] == pytest.approx(calm[1] - 10.0)


@pytest.mark.integration
def test_pettingzoo_api_and_seed_tests_in_process():
    env = SwarmParallelEnv(_scenario(), in_process=True)
    assert env.observation_space("uav0") is env.observation_space("uav0")
    assert env.action_space("uav1") is env.action_space("uav1")
    parallel_api_test(env, num_cycles=20)
    env.close()
    parallel_seed_test(lambda: SwarmParallelEnv(_scenario(), in_process=True), num_cycles=10)


@pytest.mark.integration
def test_actions_fly_the_uavs_and_close_leaves_nothing():
    """Every UAV asked for its largest step east each tick flies east; the
    episode ends (truncated) with the run; close() leaves no world thread."""
    env = SwarmParallelEnv(_scenario(n=2, duration=6.0), in_process=True, neighbours=2, max_steps=20)
    obs, _ = env.reset(seed=4)
    assert set(obs) == {"uav0", "uav1"} and obs["uav0"].shape == (9 + 16,)
    x0 = {a: float(o[0]) for a, o in obs.items()}
    for _ in range(20):
        heading = {a: float(np.arctan2(o[7], o[6])) for a, o in obs.items()}
        step = float(env.action_space(env.agents[0]).high[0])
        acts = {a: np.array([step * np.cos(-heading[a]), step * np.sin(-heading[a]), 0, 0], np.float32) for a in env.agents}
        obs, rewards, term, trunc, infos = env.step(acts)
    assert not env.agents and all(trunc.values()) and not any(term.values())
    # east, ≈ 0.7 m/s after the tracker's ramp (its response to a reference ~0.93 m ahead)
    assert all(float(obs[a][0]) - x0[a] > 1.5 and float(obs[a][3]) > 0.5 for a in obs)
    assert all(0.0 <= infos[a]["order"] <= 1.0 for a in infos)
    env.close()
    assert not [t for t in threading.enumerate() if t.name == "zswarm-env-world"]
    # reset after an episode: a new flight, the same start for the same seed
    again, _ = env.reset(seed=4)
    assert {a: float(o[0]) for a, o in again.items()} == x0
    env.close()
    assert not [t for t in threading.enumerate() if t.name == "zswarm-env-world" and t.is_alive()]


@pytest.mark.integration
def test_the_process_graph_and_in_process_give_the_same_first_50_steps():
    """The same seed and actions: the same observations and rewards, step by step, whether each
    brain is an agent process talking over Zenoh or an object in this process."""
    sc = _scenario(n=3, duration=30.0)
    episodes = []
    for in_process in (True, False):
        env = SwarmParallelEnv(sc, in_process=in_process, max_steps=50)
        obs, _ = env.reset(seed=5)
        steps = [obs]
        rng = np.random.default_rng(7)
        while env.agents:
            space = env.action_space(env.agents[0])
            obs, rewards, term, trunc, infos = env.step({a: rng.uniform(space.low, space.high) for a in env.agents})
            steps.append((obs, rewards, term, trunc))
        env.close()
        episodes.append(steps)
    inproc, graph = episodes
    assert len(inproc) == len(graph) == 51
    for a in inproc[0]:
        assert np.array_equal(inproc[0][a], graph[0][a])
    for k in range(1, 51):
        (o1, r1, t1, u1), (o2, r2, t2, u2) = inproc[k], graph[k]
        assert set(o1) == set(o2) and t1 == t2 and u1 == u2, k
        for a in o1:
            assert np.array_equal(o1[a], o2[a]), (k, a)
            assert r1[a] == r2[a], (k, a)


@pytest.mark.integration
def test_pettingzoo_api_and_seed_tests_over_the_process_graph():
    """Seven episodes (each reset is a new process graph): two UAVs, not three, is enough for the API."""
    env = SwarmParallelEnv(_scenario(n=2), in_process=False)
    parallel_api_test(env, num_cycles=8)
    env.close()
    assert env._run is None
    parallel_seed_test(lambda: SwarmParallelEnv(_scenario(n=2), in_process=False), num_cycles=5)
    leftover = processes_mentioning("zswarm.env.fly")  # this test's only: never another run's on the machine
    assert not leftover, f"episode processes left running: {leftover}"


def test_policy_messages_round_trip_and_reject_garbage():
    from zswarm.wire.messages import (
        DecodeError,
        PolicyAction,
        PolicyObservation,
        decode_policy_action,
        decode_policy_observation,
    )

    v = spaces.flatten(_obs(), k=2)
    o = decode_policy_observation(PolicyObservation(3, 41, 8.2, v).encode())
    assert (o.agent, o.tick, o.t) == (3, 41, 8.2) and np.array_equal(o.vector, v)
    a = decode_policy_action(PolicyAction(3, 41, 8.2, (0.5, -0.25, 0.0, 0.1)).encode())
    assert a.action == (0.5, -0.25, 0.0, 0.1)
    with pytest.raises(DecodeError):
        decode_policy_observation(PolicyObservation(3, 41, 8.2, v).encode()[:-2])
    with pytest.raises(DecodeError):
        decode_policy_action(PolicyAction(3, 41, 8.2, (np.nan, 0.0, 0.0, 0.0)).encode())
    with pytest.raises(DecodeError):
        decode_policy_action(PolicyObservation(3, 41, 8.2, v).encode())  # another kind
