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

``in_process=False`` (the default): the process graph, as ``zswarm run`` starts it (a router,
the world, one agent process per UAV, in lockstep), every agent's controller a
:class:`~zswarm.env.remote.RemotePolicy` that sends its observation to this env and flies the
action it gets back; the rewards come from the world's ground truth (``keys.truth``).
``in_process=True``: the world core and every brain in this process (``zswarm.launch.inprocess``'s
seam), for fast training; the same observations, actions and rewards: both are deterministic,
and the same seed and actions give the same episode in either.
"""

from __future__ import annotations

import json
import math
import os
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium
import numpy as np
from pettingzoo import ParallelEnv

from zswarm.agent.brain import Brain
from zswarm.agent.controller import Command, Controller, Observation
from zswarm.config import Scenario
from zswarm.env import spaces
from zswarm.env.rewards import RewardState, flocking_reward
from zswarm.wire import keys
from zswarm.wire.messages import (
    Detections,
    Phase,
    PolicyAction,
    RadioDelivery,
    RadioPacket,
    Reference,
    SensorFrame,
    Truth,
    decode_policy_observation,
    decode_truth,
)
from zswarm.world.core import WorldCore

Reward = Callable[[RewardState], np.ndarray]

#: process graph: how long the world waits for an agent each tick [s] (the policy thinks in it)
PROCESS_TICK_TIMEOUT_S = 600.0
#: ... how long reset waits for the first flocking instant (start-up, take-off, hover) [s]
PROCESS_START_TIMEOUT_S = 300.0
#: ... and how long a step waits for the next instant's observations [s]
PROCESS_STEP_TIMEOUT_S = 60.0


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

    def __init__(self, brains: list[Brain], policies: list[_Policy], to_env: queue.Queue, to_world: queue.Queue, snap):
        self.brains, self.policies = brains, policies
        self.to_env, self.to_world = to_env, to_world
        self.snap = snap
        self.snapshot: _Snapshot | None = None
        self.k = 8  # neighbours in an observation (set by _InProcess)
        self._frames: dict[int, SensorFrame] = {}

    def alive(self) -> np.ndarray:
        return np.ones(len(self.brains), dtype=bool)

    def send(self, frames: list[SensorFrame], radio: list[RadioDelivery] | None, detections: list[Detections] | None) -> None:
        self.snapshot = self.snap()  # the state at the instant: the end of the tick before (the truth's)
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
            obs = {i: spaces.flatten(self.brains[i].observe(self._frames[i]), self.k) for i in asking}
            self.to_env.put(("obs", (obs, self.snapshot)))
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


@dataclass(frozen=True)
class _Snapshot:
    """The swarm at a control instant, true, world frame: what the truth message carries."""

    t: float
    positions: np.ndarray  # (n, 3) [m]
    velocities: np.ndarray  # (n, 3) [m/s]
    flying: np.ndarray  # (n,) bool
    order: float  # the last tick's ψ


def _snapshot_of(truth: Truth) -> _Snapshot:
    st = truth.states
    return _Snapshot(truth.t, st["position"].copy(), st["velocity"].copy(), st["flying"].astype(bool), truth.order)


class _InProcess:
    """One episode in this process: the world core ticks in a thread of its own and stops at
    each control instant of the flocking UAVs until the env gives their actions."""

    def __init__(self, sc: Scenario, limits: np.ndarray, k: int):
        self.core = WorldCore(sc, None)
        self.policies = [_Policy(i, limits) for i in range(sc.agents)]
        brains = [Brain(i, self.policies[i], sc.resolved_mode, sc.uvdar.filter, sc.control_hz) for i in range(sc.agents)]
        self.to_env: queue.Queue = queue.Queue()
        self.to_world: queue.Queue = queue.Queue()
        self.link = _PolicyLink(brains, self.policies, self.to_env, self.to_world, self._snap)
        self.link.k = k
        self.thread = threading.Thread(target=self._fly, name="zswarm-env-world", daemon=True)
        self.thread.start()

    def _fly(self) -> None:
        try:
            while not self.core.done:
                self.core.tick(self.link)
            self.to_env.put(("done", ({}, self._snap())))
        except _Stop:
            pass
        except BaseException as e:  # hand it to the env's thread, which raises it
            self.to_env.put(("error", e))

    def _snap(self) -> _Snapshot:
        sw = self.core.swarm
        return _Snapshot(
            self.core.t,
            sw.state.position.copy(),
            sw.state.velocity.copy(),
            ~sw.crashed & ~sw.landed,
            float(self.core.log.acc.last.get("order", np.nan)),
        )

    def next(self) -> tuple[str, tuple[dict[int, np.ndarray], _Snapshot]]:
        """The world's next stop: ("obs", ({i: flat observation}, state)) at an instant, or
        ("done", ({}, state)) when the run is over."""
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


class _Processes:
    """One episode over the process graph: ``python -m zswarm.env.fly`` runs the launcher
    (router, world, one agent process per UAV, lockstep) with every agent's controller a
    :class:`~zswarm.env.remote.RemotePolicy`; the env hears their observations and the world's
    truth over Zenoh and answers with actions."""

    def __init__(self, sc: Scenario, limits: np.ndarray, k: int):
        import subprocess
        import sys
        import tempfile
        from pathlib import Path

        from zswarm.config import to_json

        self.n = sc.agents
        self.dt = 1.0 / sc.control_hz
        sc = sc.replace(
            controller={"name": "zswarm.env.remote:RemotePolicy", "params": {"neighbours": k}},
            lockstep={"tick_timeout_s": PROCESS_TICK_TIMEOUT_S},
        )
        self.dir = Path(tempfile.mkdtemp(prefix="zswarm-env-"))
        (self.dir / "scenario.json").write_bytes(to_json(sc))
        self.log = open(self.dir / "episode.log", "wb")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "zswarm.env.fly", str(self.dir / "scenario.json"), str(self.dir / "run")],
            stdout=self.log, stderr=subprocess.STDOUT, start_new_session=True,
        )  # fmt: skip
        self.obs: queue.Queue = queue.Queue()
        self.truth: dict[int, Truth] = {}
        self._truth_lock = threading.Lock()
        self.session = None
        run_json = self.dir / "run" / "scenario.json"
        deadline = time.monotonic() + 120
        while not run_json.exists():
            if self.proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"the episode's processes did not start; see {self.dir / 'episode.log'}")
            time.sleep(0.05)
        launched = json.loads(run_json.read_text())
        from zswarm.wire.session import open_client

        self.run = launched["run_id"]
        self.session = open_client([launched["endpoint"]])
        self.pubs = [self.session.declare_publisher(keys.env_action(self.run, i)) for i in range(self.n)]
        self.subs = [
            self.session.declare_subscriber(keys.env_observation(self.run, "*"), self._on_obs),
            self.session.declare_subscriber(keys.truth(self.run), self._on_truth),
        ]
        self.tick: int | None = None  # the tick of the instant the env was last handed

    def _on_obs(self, sample) -> None:
        try:
            self.obs.put(decode_policy_observation(sample.payload.to_bytes()))
        except Exception:  # never raise into a zenoh callback
            pass

    def _on_truth(self, sample) -> None:
        try:
            t = decode_truth(sample.payload.to_bytes())
        except Exception:
            return
        with self._truth_lock:
            self.truth[t.tick] = t

    def _truth_at(self, tick: int, deadline: float) -> Truth | None:
        while time.monotonic() < deadline:
            with self._truth_lock:
                t = self.truth.pop(tick, None)
                for old in [k for k in self.truth if k < tick]:
                    del self.truth[old]
            if t is not None:
                return t
            if self.proc.poll() is not None:
                return None
            time.sleep(0.002)
        return None

    def next(self) -> tuple[str, tuple[dict[int, np.ndarray], _Snapshot]]:
        """The next instant at which the flying UAVs ask: their observations and the truth then."""
        got: dict[int, np.ndarray] = {}
        want_tick = None if self.tick is None else self.tick + 1
        deadline = time.monotonic() + (PROCESS_START_TIMEOUT_S if self.tick is None else PROCESS_STEP_TIMEOUT_S)
        expect: set[int] | None = None
        snap: _Snapshot | None = None
        while time.monotonic() < deadline:
            if want_tick is not None and snap is None:
                truth = self._truth_at(want_tick, deadline)
                if truth is None:
                    break  # the run is over
                snap = _snapshot_of(truth)
                expect = {i for i in range(self.n) if snap.flying[i]}
            if expect is not None and expect <= set(got):
                break
            try:
                o = self.obs.get(timeout=0.05)
            except queue.Empty:
                if self.proc.poll() is not None and self.obs.empty():
                    break
                continue
            if want_tick is None:
                want_tick = o.tick
            if o.tick == want_tick and 0 <= o.agent < self.n:
                got[o.agent] = o.vector
        if snap is None and want_tick is not None and self.proc.poll() is None:
            truth = self._truth_at(want_tick, time.monotonic() + PROCESS_STEP_TIMEOUT_S)
            if truth is not None:
                snap = _snapshot_of(truth)
        if snap is None:
            snap = _Snapshot(math.nan, np.zeros((self.n, 3)), np.zeros((self.n, 3)), np.zeros(self.n, dtype=bool), math.nan)
        if not got:
            return "done", ({}, snap)
        self.tick = want_tick
        return "obs", (got, snap)

    def act(self, actions: dict[int, np.ndarray]) -> None:
        assert self.tick is not None
        for i, a in actions.items():
            a4 = tuple(float(x) for x in np.nan_to_num(np.asarray(a, dtype=float).reshape(4)))
            self.pubs[i].put(PolicyAction(i, self.tick, self.tick * self.dt, a4).encode())  # type: ignore[arg-type]

    def close(self) -> None:
        import shutil
        import signal

        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
            try:
                self.proc.wait(timeout=30)
            except Exception:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()
        if self.session is not None:
            for s in self.subs:
                s.undeclare()
            self.session.close()
            self.session = None
        self.log.close()
        shutil.rmtree(self.dir, ignore_errors=True)


class SwarmParallelEnv(ParallelEnv):
    """A PettingZoo ParallelEnv over zswarm (see the module docstring).

    ``scenario``: a :class:`zswarm.Scenario` (its pace, control phases and recording are set
    for the env: lockstep, aligned, no recording); ``in_process``: brains in this process, or
    (False) one agent process per UAV; ``neighbours``: K, how many neighbours an observation
    carries (padded, with a mask); ``reward``: ``reward(RewardState) -> (n,)``, default
    :func:`~zswarm.env.rewards.flocking_reward`; ``max_steps``: truncate after this many steps
    (default: when the run ends)."""

    metadata = {"name": "zswarm_flocking_v0", "render_modes": [], "is_parallelizable": True}

    def __init__(
        self,
        scenario: Scenario,
        in_process: bool = False,
        neighbours: int = 8,
        reward: Reward | None = None,
        max_steps: int | None = None,
    ):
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
        self._run: _InProcess | _Processes | None = None
        self._obs: dict[int, np.ndarray] = {}
        self._steps = 0
        self._flying = np.ones(n, dtype=bool)
        self._snapshot: _Snapshot | None = None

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
        backend = _InProcess if self.in_process else _Processes
        self._run = backend(self.scenario, self.limits, self.k)
        self._steps = 0
        kind, (obs, snap) = self._run.next()
        if kind != "obs":
            self._close_run()
            raise RuntimeError("the flight ended before flocking started")
        self._obs, self._snapshot = obs, snap
        self._flying = np.asarray(snap.flying, dtype=bool).copy()
        self.agents = [self.possible_agents[i] for i in sorted(obs)]
        return {a: self._obs[self._index[a]] for a in self.agents}, {a: {"t": snap.t} for a in self.agents}

    def step(self, actions: dict[str, Any]):
        run = self._run
        if run is None or not self.agents:
            raise RuntimeError("step() before reset(), or after the episode ended")
        names = list(self.agents)
        run.act({self._index[a]: np.asarray(actions.get(a, np.zeros(4)), dtype=float) for a in names})
        kind, (obs, snap) = run.next()
        self._steps += 1
        flying = np.asarray(snap.flying, dtype=bool)
        state = RewardState(
            snap.positions,
            snap.velocities,
            flying,
            self._flying & ~flying,
            self.scenario.flocking.d_des,
            float(self.scenario.flocking.d_lim or self.scenario.flocking.d_des),
            1.0 / self.scenario.control_hz,
        )
        self._flying = flying.copy()
        r = np.asarray(self.reward_fn(state), dtype=float).reshape(-1)
        ended = kind == "done" or (self.max_steps is not None and self._steps >= self.max_steps)
        rewards = {a: float(r[self._index[a]]) for a in names}
        terminations = {a: not bool(flying[self._index[a]]) for a in names}
        truncations = {a: ended and not terminations[a] for a in names}
        zeros = np.zeros(spaces.observation_size(self.k), dtype=np.float32)
        observations = {a: obs.get(self._index[a], self._obs.get(self._index[a], zeros)) for a in names}
        infos: dict[str, dict] = {a: {"t": snap.t, "order": snap.order} for a in names}
        self._obs, self._snapshot = obs, snap
        self.agents = [] if ended else [a for a in names if not terminations[a] and self._index[a] in obs]
        if ended:
            self._close_run()
        return observations, rewards, terminations, truncations, infos

    def _close_run(self) -> None:
        if self._run is not None:
            self._run.close()
            self._run = None

    def close(self) -> None:
        """End the flight; nothing is left running (no thread, no process)."""
        self._close_run()
        self.agents = []

    def state(self) -> np.ndarray:
        """The global state at the last instant: every UAV's true position and velocity (n, 6), flattened."""
        if self._snapshot is None:
            return np.zeros(6 * len(self.possible_agents), dtype=np.float32)
        return np.column_stack([self._snapshot.positions, self._snapshot.velocities]).astype(np.float32).ravel()
