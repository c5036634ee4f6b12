"""``SwarmParallelEnv``: a PettingZoo ParallelEnv over a zswarm flight, one agent per UAV.

Each step is one control tick (0.2 s at 5 Hz). At every UAV's control instant the policy's
action for that UAV replaces the built-in law's command: the UAV's brain hears its radio (or
UVDAR tracks) and builds the :class:`~zswarm.agent.controller.Observation` its controller
would get, the env hands it to the policy flattened (:mod:`zswarm.env.spaces`), and the
action becomes the reference, through the same brain, the same world and the same flight
stack as any controller's. A ParallelEnv steps every UAV at once, so the UAVs' control
instants are aligned (``control_phases = "aligned"``): each observation is the one taken at
the instant the action is applied, with nothing stale in between. Take-off and the hover
before flocking happen inside :meth:`reset`; the episode ends (truncated) when the run ends
(its duration, or a UAV at the arena border) or after ``max_steps``; a UAV that crashes is
terminated.

``in_process=True``: the world core and every brain in this process (``zswarm.launch.inprocess``'s
seam), lockstep, deterministic: the same seed and actions give the same episode.
``in_process=False`` (the process graph: a router, the world and one agent process per UAV)
is not built yet; it raises :class:`NotImplementedError` (issue 21).
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable
from typing import Any

import gymnasium
import numpy as np
from pettingzoo import ParallelEnv

from zswarm.agent.brain import Brain
from zswarm.agent.controller import Command, Controller, Observation
from zswarm.config import Scenario
from zswarm.env import spaces
from zswarm.env.rewards import RewardState, flocking_reward
from zswarm.wire.messages import Detections, Phase, RadioDelivery, RadioPacket, Reference, SensorFrame
from zswarm.world.core import WorldCore

Reward = Callable[[RewardState], np.ndarray]


class _Policy(Controller):
    """The controller of every UAV in the env: the command is the action the env set."""

    def __init__(self, agent_id: int, limits: np.ndarray):
        super().__init__(agent_id)
        self.limits = limits
        self.action = np.zeros(4)

    def decide(self, obs: Observation) -> Command:
        return spaces.command(obs, self.action, self.limits)


class _Stop(Exception):
    """The env closed or reset while the world waited for actions: unwind the world thread."""


class _PolicyLink:
    """The world core's link to brains in this process, whose flocking instants wait for the env."""

    lockstep = True

    def __init__(self, brains: list[Brain], policies: list[_Policy], to_env: queue.Queue, to_world: queue.Queue):
        self.brains, self.policies = brains, policies
        self.to_env, self.to_world = to_env, to_world
        self._frames: dict[int, SensorFrame] = {}

    def alive(self) -> np.ndarray:
        return np.ones(len(self.brains), dtype=bool)

    def send(self, frames: list[SensorFrame], radio: list[RadioDelivery] | None, detections: list[Detections] | None) -> None:
        for rx in radio or ():
            self.brains[rx.agent].hear(rx.packets)
        for det in detections or ():
            self.brains[det.agent].see(det.tracks)
        for f in frames:
            self._frames[f.agent] = f

    def replies(self, tick: int, agents: list[int], radio_from: set[int]) -> tuple[list[Reference], list[RadioPacket], set[int]]:
        pkts = [self.brains[i].transmit(self._frames[i]) for i in agents if i in radio_from]
        asking = [i for i in agents if self._frames[i].phase == Phase.FLOCK and self._frames[i].fix_valid]
        if asking:
            obs = {i: self.brains[i].observe(self._frames[i]) for i in asking}
            self.to_env.put(("obs", obs))
            msg = self.to_world.get()
            if msg[0] == "stop":
                raise _Stop
            for i, a in msg[1].items():
                self.policies[i].action = a
        refs = [self.brains[i].decide(self._frames[i]) for i in agents]
        return refs, pkts, set()

    def arrivals(self):
        return [], []

    def pace(self, sim_t: float) -> None:
        pass


class _InProcess:
    """One episode in this process: the world core ticks in a thread of its own and stops at
    each control instant of the flocking UAVs until the env gives their actions."""

    def __init__(self, sc: Scenario, limits: np.ndarray):
        self.core = WorldCore(sc, None)
        self.policies = [_Policy(i, limits) for i in range(sc.agents)]
        brains = [Brain(i, self.policies[i], sc.resolved_mode, sc.uvdar.filter, sc.control_hz) for i in range(sc.agents)]
        self.to_env: queue.Queue = queue.Queue()
        self.to_world: queue.Queue = queue.Queue()
        self.link = _PolicyLink(brains, self.policies, self.to_env, self.to_world)
        self.thread = threading.Thread(target=self._fly, name="zswarm-env-world", daemon=True)
        self.thread.start()

    def _fly(self) -> None:
        try:
            while not self.core.done:
                self.core.tick(self.link)
            self.to_env.put(("done", None))
        except _Stop:
            pass
        except BaseException as e:  # hand it to the env's thread, which raises it
            self.to_env.put(("error", e))

    def next(self) -> tuple[str, Any]:
        """The world's next stop: ("obs", {i: Observation}) at an instant, or ("done", None)."""
        kind, what = self.to_env.get()
        if kind == "error":
            raise what
        return kind, what

    def act(self, actions: dict[int, np.ndarray]) -> None:
        self.to_world.put(("act", actions))

    def close(self) -> None:
        if self.thread.is_alive():
            self.to_world.put(("stop", None))
            self.thread.join(timeout=30)
        self.core.close()


class SwarmParallelEnv(ParallelEnv):
    """A PettingZoo ParallelEnv over zswarm (see the module docstring).

    ``scenario``: a :class:`zswarm.Scenario` (its pace, control phases and recording are set
    for the env: lockstep, aligned, no recording); ``neighbours``: K, how many neighbours an
    observation carries (padded, with a mask); ``reward``: ``reward(RewardState) -> (n,)``,
    default :func:`~zswarm.env.rewards.flocking_reward`; ``max_steps``: truncate after this
    many steps (default: when the run ends)."""

    metadata = {"name": "zswarm_flocking_v0", "render_modes": [], "is_parallelizable": True}

    def __init__(
        self,
        scenario: Scenario,
        in_process: bool = False,
        neighbours: int = 8,
        reward: Reward | None = None,
        max_steps: int | None = None,
    ):
        if not in_process:
            raise NotImplementedError(
                "SwarmParallelEnv over the process graph (in_process=False) is not built yet; use in_process=True"
            )
        self.scenario = scenario.replace(pace="lockstep", control_phases="aligned", record=False)
        self.in_process = in_process
        self.k = int(neighbours)
        self.reward_fn: Reward = reward or flocking_reward
        self.max_steps = max_steps
        n = self.scenario.agents
        self.possible_agents = [f"uav{i}" for i in range(n)]
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self.limits = spaces.action_limits(self.scenario)
        obs_space = gymnasium.spaces.Box(-np.inf, np.inf, (spaces.observation_size(self.k),), np.float32)
        act_space = gymnasium.spaces.Box(-self.limits.astype(np.float32), self.limits.astype(np.float32), (4,), np.float32)
        # the same object every call (PettingZoo's API test checks it)
        self._obs_spaces = {a: obs_space for a in self.possible_agents}
        self._act_spaces = {a: act_space for a in self.possible_agents}
        self._run: _InProcess | None = None
        self._obs: dict[int, Observation] = {}
        self._steps = 0
        self._crashed = np.zeros(n, dtype=bool)

    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        return self._obs_spaces[agent]

    def action_space(self, agent: str) -> gymnasium.spaces.Box:
        return self._act_spaces[agent]

    def reset(self, seed: int | None = None, options: dict | None = None):
        """A new flight (take-off and hover done): every random source from ``seed`` (default:
        the scenario's), the observation at the first flocking instant."""
        self._close_run()
        if seed is not None:
            self.scenario = self.scenario.replace(seed=int(seed))
        self._run = _InProcess(self.scenario, self.limits)
        self._steps = 0
        self._crashed = np.zeros(self.scenario.agents, dtype=bool)
        kind, obs = self._run.next()
        if kind != "obs":
            raise RuntimeError("the flight ended before flocking started")
        self._obs = obs
        self.agents = [self.possible_agents[i] for i in sorted(obs)]
        return self._observations(), {a: {} for a in self.agents}

    def step(self, actions: dict[str, Any]):
        run = self._run
        if run is None or not self.agents:
            raise RuntimeError("step() before reset(), or after the episode ended")
        acting = sorted(self._obs)
        run.act({i: np.asarray(actions.get(self.possible_agents[i], np.zeros(4)), dtype=float) for i in acting})
        kind, obs = run.next()
        self._steps += 1
        core = run.core
        sw = core.swarm
        crashed_now = sw.crashed & ~self._crashed
        self._crashed = sw.crashed.copy()
        state = RewardState(
            sw.state.position.copy(),
            sw.state.velocity.copy(),
            ~sw.crashed & ~sw.landed,
            crashed_now,
            self.scenario.flocking.d_des,
            core.d_lim,
            core.control_dt,
        )
        r = np.asarray(self.reward_fn(state), dtype=float).reshape(-1)
        ended = kind == "done" or (self.max_steps is not None and self._steps >= self.max_steps)
        self._obs = obs if kind == "obs" else {}
        names = list(self.agents)
        rewards = {a: float(r[self._index[a]]) for a in names}
        terminations = {a: bool(sw.crashed[self._index[a]]) for a in names}
        truncations = {a: ended and not terminations[a] for a in names}
        observations = {
            a: (spaces.flatten(self._obs[self._index[a]], self.k) if self._index[a] in self._obs else self._last(a))
            for a in names
        }
        last = core.log.acc.last  # the tick's metrics: ψ over the headings and over the velocities
        info = {"t": core.t, "order": last.get("order"), "order_velocity": last.get("order_velocity")}
        infos: dict[str, dict] = {a: dict(info) for a in names}
        self.agents = [] if ended else [a for a in names if not terminations[a] and self._index[a] in self._obs]
        if ended:
            self._close_run()
        return observations, rewards, terminations, truncations, infos

    def _last(self, agent: str) -> np.ndarray:
        return np.zeros(spaces.observation_size(self.k), dtype=np.float32)

    def _observations(self) -> dict[str, np.ndarray]:
        return {self.possible_agents[i]: spaces.flatten(o, self.k) for i, o in sorted(self._obs.items())}

    def _close_run(self) -> None:
        if self._run is not None:
            self._run.close()
            self._run = None

    def close(self) -> None:
        """End the flight; nothing is left running."""
        self._close_run()
        self.agents = []

    def state(self) -> np.ndarray:
        """The global state: every UAV's true position and velocity (n, 6), flattened."""
        if self._run is None:
            return np.zeros(6 * len(self.possible_agents), dtype=np.float32)
        st = self._run.core.swarm.state
        return np.column_stack([st.position, st.velocity]).astype(np.float32).ravel()
