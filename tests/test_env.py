"""zswarm.env: the PettingZoo ParallelEnv passes PettingZoo's own API and seed tests, its
actions fly the UAVs as the flat spaces say, every UAV has an observation at every step or
is reported ended with its reason (a GNSS outage, a killed agent, a crash: over the process
graph and in process), and it leaves nothing running (close, an exception, a killed parent)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time

import numpy as np
import pytest

pytest.importorskip("pettingzoo")

from pettingzoo.test import parallel_api_test, parallel_seed_test  # noqa: E402

from zswarm.agent.controller import Observation  # noqa: E402
from zswarm.config import Scenario  # noqa: E402
from zswarm.env import SwarmParallelEnv, spaces  # noqa: E402
from zswarm.env.parallel import PROCESS_ANSWER_TIMEOUT_S, _process_tree, _Processes, _running  # noqa: E402
from zswarm.env.rewards import RewardState, flocking_reward  # noqa: E402
from zswarm.geometry import heading_to_world, world_to_heading  # noqa: E402

from conftest import (  # noqa: E402
    COARSE_TERRAIN_SET,
    ROOT_DIR,
    processes_mentioning,  # noqa: E402
    wait_for,
)


def _scenario(n: int = 3, duration: float = 8.0, **kw) -> Scenario:
    """The env's flights are not about the terrain: each reset builds a world, on the coarse one."""
    return Scenario.load(None, agents=n, duration_s=duration, hover_s=1.0, seed=2, **COARSE_TERRAIN_SET, **kw)


def _obs(position=(1.0, 2.0, 3.0), heading=0.0, neighbours=((4.0, 0.0, 0.0), (-1.0, 1.0, 0.0)), velocity=(0.5, 0.0, 0.0)):
    nb = np.array(neighbours, dtype=float).reshape(-1, 3)
    m = len(nb)
    return Observation(
        agent=0, t=1.0, position=np.array(position), velocity=np.array(velocity), heading=heading,
        height_above_ground=2.5, neighbour_ids=np.arange(1, m + 1), neighbours=nb,
        neighbour_velocities=np.full((m, 3), np.nan), neighbour_heights=np.full(m, np.nan), neighbour_ages=np.full(m, 0.3),
    )  # fmt: skip


def test_flat_observation_layout_is_relative_and_bounded():
    v = spaces.flatten(_obs(heading=np.pi / 2), k=3)
    assert v.dtype == np.float32 and v.shape == (spaces.observation_size(3),) == (8 + 8 * 3 + spaces.readings_size(),)
    # own velocity east, the UAV heading north: to its right (−y of the heading frame); no world position anywhere
    assert np.allclose(v[:8], [0, -0.5, 0, 0, 1, 2.5, 1, 0], atol=1e-7)
    first, second, pad = v[8:16], v[16:24], v[24:32]
    assert np.allclose(first, [-1, 1, 0, 0, 0, 0, 0.3, 1])  # the nearest first; unknown velocity (UVDAR) as 0
    assert np.allclose(second, [4, 0, 0, 0, 0, 0, 0.3, 1])
    assert not pad.any()
    assert spaces.flatten(_obs(), k=1)[8:16][-1] == 1 and spaces.flatten(_obs(), k=0).shape == (8 + spaces.readings_size(),)
    # the same observation anywhere in the world: the same vector
    assert np.array_equal(spaces.flatten(_obs(position=(900.0, -400.0, 30.0)), 2), spaces.flatten(_obs(), 2))
    # out of bounds: scaled onto the box, direction kept; the vector is inside the space's box
    b = spaces.ObservationBounds(speed=5.0, height=40.0, range=100.0, age=10.0)
    far = spaces.flatten(_obs(neighbours=((300.0, 150.0, 0.0),), velocity=(20.0, 0.0, 0.0)), 1, b)
    assert np.allclose(far[0:3], [5, 0, 0]) and np.allclose(far[8:11], [100, 50, 0])
    low, high = spaces.observation_box(1, b)
    assert np.all(far >= low) and np.all(far <= high)
    # in an outage: the fix flag 0 and the fix's age, clipped to the age bound
    out = spaces.flatten(_obs(), 2, b, fix_age_s=3.4)
    assert out[6] == 0 and out[7] == pytest.approx(3.4)
    assert spaces.flatten(_obs(), 2, b, fix_age_s=99.0)[7] == 10.0


def test_flatten_matches_the_geometry_module():
    """The env's rotation is zswarm.geometry's, bit for bit (the process graph and in process agree)."""
    rng = np.random.default_rng(3)
    for _ in range(20):
        heading = float(rng.uniform(-np.pi, np.pi))
        vel = rng.normal(size=3)
        nb_vel = rng.normal(size=(4, 3))
        o = Observation(
            agent=0, t=1.0, position=np.zeros(3), velocity=vel, heading=heading, height_above_ground=3.0,
            neighbour_ids=np.arange(1, 5), neighbours=rng.normal(size=(4, 3)) * 5, neighbour_velocities=nb_vel,
            neighbour_heights=np.ones(4), neighbour_ages=np.full(4, 0.2),
        )  # fmt: skip
        v = spaces.flatten(o, 4)
        assert np.array_equal(v[0:3], world_to_heading(vel.reshape(1, 3), heading)[0].astype(np.float32))
        order = np.argsort((o.neighbours**2).sum(axis=1), kind="stable")
        rows = v[8 : 8 + 32].reshape(4, 8)
        assert np.array_equal(rows[:, 3:6], world_to_heading(nb_vel[order], heading).astype(np.float32))


def test_a_brain_shows_a_no_fix_controller_its_last_fix_during_an_outage():
    """The outage path: a controller with ``no_fix`` (the env's) is shown the observation
    built on the last fix and its age; its answer is not flown; one without it is not asked."""
    from zswarm.agent.brain import Brain
    from zswarm.agent.controller import Command, Controller
    from zswarm.sensors import registry
    from zswarm.wire.messages import FIX_VALID, RX_DTYPE, Phase

    class Seen(Controller):
        def __init__(self):
            super().__init__(0)
            self.decided, self.outages = [], []

        def decide(self, obs):
            self.decided.append(obs)
            return Command(obs.position + np.array([1.0, 0.0, 0.0]), obs.heading)

        def no_fix(self, obs, fix_age_s):
            self.outages.append((obs, fix_age_s))
            raise RuntimeError("its answer does not matter")

    def frame(tick, pos, flags=FIX_VALID, vel=(0.5, 0.0, 0.0)):
        v = vel if flags else (0.0, 0.0, 0.0)
        return registry.frame(
            0, tick, tick * 0.2, Phase.FLOCK, flags, position=pos, velocity=v, heading=0.3, height_above_ground=4.0
        )

    law = Seen()
    b = Brain(0, law, "3d")
    heard = np.zeros(1, dtype=RX_DTYPE)
    heard["sender"], heard["t"], heard["position"] = 1, 0.2, (16.0, -4.0, 5.0)
    b.hear(heard)
    flown = b.decide(frame(1, (10.0, -4.0, 5.0)))
    lost = b.decide(frame(3, (0.0, 0.0, 0.0), flags=0))
    assert lost.position == flown.position  # the last reference again: nothing new is flown
    ((obs, age),) = law.outages
    assert age == pytest.approx(0.4) and np.allclose(obs.position, (10.0, -4.0, 5.0)) and np.allclose(obs.velocity, (0.5, 0, 0))
    assert obs.heading == 0.3 and obs.height_above_ground == 4.0  # the compass and the rangefinder are current
    assert np.allclose(obs.neighbours_world(), [[6.0, 0.0, 0.0]])  # relative to where it was at its last fix
    assert b.controller_errors == 1 and len(law.decided) == 1
    # a never-fixed brain: the origin, at rest, no neighbours; a law without no_fix: not asked
    fresh = Brain(0, Seen(), "3d")
    fresh.decide(frame(2, (0.0, 0.0, 0.0), flags=0))
    ((o, a),) = fresh.controller.outages
    assert a == pytest.approx(0.4) and len(o.neighbours) == 0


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


def test_render_mode_metadata_and_bounded_spaces():
    env = SwarmParallelEnv(_scenario())
    assert env.render_mode is None and env.render() is None
    assert env.metadata["render_modes"] == [] and env.metadata["is_parallelizable"]
    space = env.observation_space("uav0")
    assert np.all(np.isfinite(space.low)) and np.all(np.isfinite(space.high)) and space.dtype == np.float32
    with pytest.raises(ValueError, match="renders nothing"):
        SwarmParallelEnv(_scenario(), render_mode="human")


@pytest.mark.integration
def test_pettingzoo_api_and_seed_tests_in_process():
    env = SwarmParallelEnv(_scenario(), in_process=True)
    assert env.observation_space("uav0") is env.observation_space("uav0")
    assert env.action_space("uav1") is env.action_space("uav1")
    parallel_api_test(env, num_cycles=20)
    env.close()
    parallel_seed_test(lambda: SwarmParallelEnv(_scenario(), in_process=True), num_cycles=10)


@pytest.mark.integration
def test_reset_without_a_seed_draws_a_fresh_one_and_a_seeded_env_replays():
    """Auto-resets get new flights; the env's own generator, seeded, replays them."""
    seeds = []
    for _ in range(2):
        env = SwarmParallelEnv(_scenario(n=2), in_process=True, max_steps=1)
        _, first = env.reset(seed=11)
        _, second = env.reset()
        _, third = env.reset()
        env.close()
        seeds.append([first["uav0"]["seed"], second["uav0"]["seed"], third["uav0"]["seed"]])
    assert seeds[0] == seeds[1] and seeds[0][0] == 11 and len(set(seeds[0])) == 3


def _toward(env: SwarmParallelEnv, obs: dict, a: str, b: str) -> np.ndarray:
    """The largest step that takes UAV ``a`` straight at UAV ``b`` (from the truth), in ``a``'s heading frame."""
    state = env.state().reshape(-1, 6)
    i, j = env.possible_agents.index(a), env.possible_agents.index(b)
    heading = float(np.arctan2(obs[a][4], obs[a][3]))
    d = world_to_heading((state[j, :3] - state[i, :3]).reshape(1, 3), heading)[0]
    lim = env.action_space(a).high
    return np.append(d / np.abs(d).max() * lim[0], 0.0).astype(np.float32)


@pytest.mark.integration
def test_actions_fly_the_uavs_and_close_leaves_nothing():
    """Every UAV asked for its largest step east each tick flies east; the
    episode ends (truncated) with the run; close() leaves no world thread."""
    env = SwarmParallelEnv(_scenario(n=2, duration=6.0), in_process=True, neighbours=2, max_steps=20)
    obs, _ = env.reset(seed=4)
    assert set(obs) == {"uav0", "uav1"} and obs["uav0"].shape == (8 + 16 + spaces.readings_size(),)
    x0 = env.state().reshape(-1, 6)[:, 0].copy()
    for _ in range(20):
        heading = {a: float(np.arctan2(o[4], o[3])) for a, o in obs.items()}
        step = float(env.action_space(env.agents[0]).high[0])
        acts = {a: np.array([step * np.cos(-heading[a]), step * np.sin(-heading[a]), 0, 0], np.float32) for a in env.agents}
        obs, rewards, term, trunc, infos = env.step(acts)
    assert not env.agents and all(trunc.values()) and not any(term.values())
    assert all(infos[a]["ended"] == "max_steps" for a in infos)
    # east, ≈ 0.7 m/s after the tracker's ramp (its response to a reference ~0.93 m ahead)
    x1 = env.state().reshape(-1, 6)[:, 0]
    assert np.all(x1 - x0 > 1.5)
    for a, o in obs.items():
        v_world = heading_to_world(o[0:3].astype(float).reshape(1, 3), float(np.arctan2(o[4], o[3])))[0]
        assert v_world[0] > 0.5, (a, v_world)
    assert all(0.0 <= infos[a]["order"] <= 1.0 for a in infos)
    env.close()
    assert not [t for t in threading.enumerate() if t.name == "zswarm-env-world"]
    # reset after an episode: a new flight, the same start for the same seed
    env.reset(seed=4)
    assert np.array_equal(env.state().reshape(-1, 6)[:, 0], x0)
    env.close()
    assert not [t for t in threading.enumerate() if t.name == "zswarm-env-world" and t.is_alive()]


@pytest.mark.integration
def test_the_env_flies_the_world_cores_flight(tmp_path):
    """The env adds nothing to the flight: zero steps in the env fly, bit for bit, what the
    world core and the brains fly alone (zswarm.launch.inprocess) with a law that holds."""
    from zswarm.launch.inprocess import run_inprocess

    env = SwarmParallelEnv(_scenario(n=3, duration=20.0), in_process=True, max_steps=30)
    env.reset(seed=6)
    while env.agents:
        _, _, _, _, infos = env.step({a: np.zeros(4, np.float32) for a in env.agents})
    t_end = float(infos["uav0"]["t"])
    law = tmp_path / "hold.py"
    law.write_text(
        "from zswarm.agent.controller import Command, Controller\n\n"
        "class Hold(Controller):\n    def decide(self, obs):\n        return Command(obs.position, obs.heading)\n"
    )
    core, _ = run_inprocess(env.scenario.replace(controller={"name": f"{law}:Hold"}), until_s=t_end)
    assert core.t == pytest.approx(t_end)
    alone = np.column_stack([core.swarm.state.position, core.swarm.state.velocity]).astype(np.float32).ravel()
    assert np.array_equal(env.state(), alone)


def _first_instant(sc: Scenario, seed: int) -> float:
    env = SwarmParallelEnv(sc, in_process=True)
    _, infos = env.reset(seed=seed)
    env.close()
    return float(infos["uav0"]["t"])


@pytest.mark.integration
def test_the_process_graph_and_in_process_give_the_same_first_50_steps_outage_included():
    """The same seed and actions: the same observations and rewards, step by step, whether each
    brain is an agent process talking over Zenoh or an object in this process; a GNSS outage
    from the first flocking instant on included (the UAV stays in, its observation says so)."""
    sc = _scenario(n=3, duration=30.0)
    t0 = _first_instant(sc, 5)
    sc = sc.replace(faults=[{"action": "gnss-outage", "t": t0, "duration": 2.0, "agent": 1}])
    episodes = []
    for in_process in (True, False):
        env = SwarmParallelEnv(sc, in_process=in_process, max_steps=50)
        obs, infos = env.reset(seed=5)
        assert infos["uav1"]["fix"] is False and obs["uav1"][6] == 0 and infos["uav0"]["fix"] is True
        steps = [obs]
        rng = np.random.default_rng(7)
        while env.agents:
            space = env.action_space(env.agents[0])
            obs, rewards, term, trunc, infos = env.step({a: rng.uniform(space.low, space.high) for a in env.agents})
            assert set(obs) == {"uav0", "uav1", "uav2"}
            steps.append((obs, rewards, term, trunc))
        env.close()
        episodes.append(steps)
    inproc, graph = episodes
    assert len(inproc) == len(graph) == 51
    for a in inproc[0]:
        assert np.array_equal(inproc[0][a], graph[0][a])
    no_fix = [k for k in range(1, 51) if inproc[k][0]["uav1"][6] == 0]
    assert no_fix == list(range(1, 10))  # 2 s of outage: the first instant and the 9 after it
    ages = [float(inproc[k][0]["uav1"][7]) for k in no_fix]
    assert ages == sorted(ages) and ages[-1] == pytest.approx(ages[0] + 1.6, abs=1e-5)
    for k in range(1, 51):
        (o1, r1, t1, u1), (o2, r2, t2, u2) = inproc[k], graph[k]
        assert set(o1) == set(o2) and t1 == t2 and u1 == u2, k
        for a in o1:
            assert np.array_equal(o1[a], o2[a]), (k, a)
            assert r1[a] == r2[a], (k, a)


@pytest.mark.integration
@pytest.mark.parametrize("in_process", [True, False], ids=["in-process", "process-graph"])
def test_an_outage_a_killed_agent_and_a_crash_each_reported_never_waited_for(in_process):
    """Four UAVs: uav2 loses its fix at the first flocking instant (2 s), uav3's agent is
    killed 1 s later, uav0 and uav1 fly into each other. At every step each UAV still in the
    episode has an observation or is reported ended with its reason, and no step waits.
    (The episode stops 5 steps after the crash: the wrecks then sink through the terrain,
    a world bug that stalls a lockstep process graph once a wreck is below -10 m.)"""
    sc = _scenario(n=4, duration=40.0, tracker={"avoidance": False})
    t0 = _first_instant(sc, 3)
    sc = sc.replace(
        faults=[{"action": "gnss-outage", "t": t0, "duration": 2.0, "agent": 2}, {"action": "kill", "t": t0 + 1.0, "agent": 3}]
    )
    env = SwarmParallelEnv(sc, in_process=in_process, max_steps=80)
    obs, _ = env.reset(seed=3)
    ended: dict[str, tuple[str, bool, bool, float]] = {}
    no_fix, slowest, after_crash = set(), 0.0, 0
    while env.agents and after_crash < 5:
        before = list(env.agents)
        acts = {a: np.zeros(4, np.float32) for a in env.agents}
        if {"uav0", "uav1"} <= set(env.agents):
            acts["uav0"], acts["uav1"] = _toward(env, obs, "uav0", "uav1"), _toward(env, obs, "uav1", "uav0")
        t = time.monotonic()
        obs, rewards, term, trunc, infos = env.step(acts)
        slowest = max(slowest, time.monotonic() - t)
        assert set(obs) == set(rewards) == set(term) == set(trunc) == set(infos) == set(before)
        for a in before:
            assert obs[a].shape == env.observation_space(a).shape and env.observation_space(a).contains(obs[a])
            if a in env.agents:
                assert not (term[a] or trunc[a]) and "ended" not in infos[a]
            else:
                assert term[a] != trunc[a], a  # one or the other, with its reason
                ended[a] = (infos[a]["ended"], term[a], trunc[a], infos[a]["t"])
            if infos[a].get("fix") is False:
                no_fix.add(a)
        after_crash += "uav0" in ended
    assert env.agents == ["uav2"]
    env.close()
    assert no_fix == {"uav2"}
    assert ended["uav3"][:3] == ("agent lost", False, True) and ended["uav3"][3] <= t0 + 2.0
    assert ended["uav0"][:3] == ended["uav1"][:3] == ("crashed", True, False)
    assert slowest < PROCESS_ANSWER_TIMEOUT_S - 1.0  # nobody was waited for until a timeout


@pytest.mark.integration
def test_black_death_keeps_every_uav_with_zero_observations_until_the_episode_ends():
    sc = _scenario(n=3, duration=40.0, tracker={"avoidance": False})
    env = SwarmParallelEnv(sc, in_process=True, max_steps=60, black_death=True)
    obs, _ = env.reset(seed=3)
    zeros = np.zeros(env.observation_space("uav0").shape, np.float32)
    crashed_at = None
    for k in range(60):
        acts = {a: np.zeros(4, np.float32) for a in env.agents}
        if crashed_at is None:
            acts["uav0"], acts["uav1"] = _toward(env, obs, "uav0", "uav1"), _toward(env, obs, "uav1", "uav0")
        obs, rewards, term, trunc, infos = env.step(acts)
        assert set(obs) == set(env.possible_agents)
        if crashed_at is None and infos["uav0"].get("ended") == "crashed":
            crashed_at = k
            assert rewards["uav0"] < -5  # the crash penalty, at the step of the crash
        elif crashed_at is not None and env.agents:
            assert np.array_equal(obs["uav0"], zeros) and rewards["uav0"] == 0.0
            assert not term["uav0"] and not trunc["uav0"] and infos["uav0"]["ended"] == "crashed"
        if not env.agents:
            break
    assert crashed_at is not None and k == 59 and not env.agents
    assert term["uav0"] and term["uav1"] and trunc["uav2"] and not term["uav2"]
    env.close()


@pytest.mark.integration
def test_supersuit_vector_env_steps_through_auto_resets():
    """The standard conversion (SuperSuit's pettingzoo_env_to_vec_env_v1 and concat_vec_envs_v1,
    what Stable-Baselines3 trains on) without wrappers of one's own: a few hundred random
    steps, every observation in its box, each episode's end an auto-reset to a new flight."""
    ss = pytest.importorskip("supersuit")
    env = SwarmParallelEnv(_scenario(n=3, duration=40.0), in_process=True, max_steps=40, black_death=True)
    venv = ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(env), 1, num_cpus=0, base_class="gymnasium")
    space = env.observation_space("uav0")
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (3, *space.shape) and obs.dtype == np.float32
    rng = np.random.default_rng(0)
    act = env.action_space("uav0")
    ends, rewards, seeds = 0, [], {0}
    for _ in range(300):
        obs, rew, term, trunc, infos = venv.step(rng.uniform(act.low, act.high, size=(3, 4)).astype(np.float32))
        assert np.all(obs >= space.low) and np.all(obs <= space.high)
        rewards.append(rew)
        if np.all(term | trunc):  # the episode's end, and the next flight's first observation
            ends += 1
            seeds.add(infos[0]["seed"])
            assert infos[0]["ended"] == "max_steps" and infos[0]["terminal_observation"].shape == space.shape
    assert ends == 300 // 40 and len(seeds) == ends + 1 and np.all(np.isfinite(rewards))
    venv.close()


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


@pytest.mark.integration
def test_close_mid_episode_stops_every_process_before_it_returns():
    env = SwarmParallelEnv(_scenario(n=3, duration=60.0), in_process=False)
    obs, _ = env.reset(seed=1)
    for _ in range(3):
        env.step({a: np.zeros(4, np.float32) for a in env.agents})
    run = env._run
    assert isinstance(run, _Processes) and run.proc is not None
    tree = _process_tree(run.proc.pid)
    assert len(tree) >= 6  # router, watch, world, fork server, 3 agents
    t = time.monotonic()
    env.close()
    assert time.monotonic() - t < 20.0
    assert run.proc.poll() is not None and not [p for p, s in tree.items() if _running(p, s)]
    assert not run.dir.exists()


_HOLDER = textwrap.dedent(
    """
    import json, os, sys, time
    from zswarm import Scenario
    from zswarm.env import SwarmParallelEnv
    from zswarm.env.parallel import _process_tree

    env = SwarmParallelEnv(Scenario.load(None, agents=3, hover_s=1.0, duration_s=60.0, **{"terrain.resolution_m": 4.0}), in_process=False)
    env.reset(seed=1)
    env.step({a: [0.0, 0.0, 0.0, 0.0] for a in env.agents})
    print(json.dumps({"tree": _process_tree(os.getpid()), "dir": str(env._run.dir)}), flush=True)
    if sys.argv[1] == "raise":
        raise RuntimeError("a learner's bug, with the env open")
    time.sleep(600)
    """
)


def _hold_an_env(how: str) -> tuple[subprocess.Popen, dict]:
    proc = subprocess.Popen(
        [sys.executable, "-c", _HOLDER, how], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT_DIR
    )
    line = proc.stdout.readline()  # type: ignore[union-attr]
    assert line, proc.stderr.read()  # type: ignore[union-attr]
    return proc, json.loads(line)


def _left(held: dict) -> list[int]:
    return [int(p) for p, s in held["tree"].items() if _running(int(p), s)]


@pytest.mark.integration
def test_an_exception_with_the_env_open_exits_and_leaves_no_process():
    proc, held = _hold_an_env("raise")
    try:
        rc = proc.wait(timeout=60)  # it exits (it used to hang in the interpreter's shutdown)
    finally:
        proc.kill()
    assert rc == 1 and "a learner's bug" in proc.stderr.read()  # type: ignore[union-attr]
    assert not _left(held) and not os.path.exists(held["dir"])


@pytest.mark.integration
def test_a_killed_parent_leaves_no_process():
    """SIGKILL of a python process holding an open env mid-episode: every process of the
    episode is gone within seconds (the parent-death signal, the pipe, the env's token)."""
    proc, held = _hold_an_env("sleep")
    assert len(held["tree"]) >= 5
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)
    assert wait_for(lambda: not _left(held), timeout=20.0), _left(held)
    assert wait_for(lambda: not os.path.exists(held["dir"]), timeout=5.0)  # its folder too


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
