"""``SwarmParallelEnv``: a PettingZoo ParallelEnv over a zswarm flight, one agent per UAV.

Each step is one control tick (0.2 s at 5 Hz). At every UAV's control instant the policy's
action for that UAV replaces the built-in law's command: the UAV's brain hears its radio (or
UVDAR tracks) and builds the :class:`~zswarm.agent.controller.Observation` its controller
would get, the env hands it to the policy flattened and bounded, in the UAV's heading frame
(:mod:`zswarm.env.spaces`), and the action becomes the reference, through the same brain,
the same world and the same flight stack as any controller's. A ParallelEnv steps every UAV
at once, so the UAVs' control instants are aligned (``control_phases = "aligned"``): each
observation is the one taken at the instant the action is applied, with nothing stale in
between. Take-off and the hover before flocking happen inside :meth:`reset`.

Every UAV of the episode has an observation at every step, or is reported ended, with the
reason in ``infos[agent]["ended"]``, and leaves ``agents``:

=================  ==========  ==========================================================
``ended``          reported    what happened
=================  ==========  ==========================================================
``"crashed"``      terminated  it hit another UAV or the terrain
``"landed"``       terminated  it no longer flies and did not crash (the failsafe landed it)
``"agent lost"``   truncated   its agent is gone (killed: the failsafe flies the UAV now)
``"failsafe"``     truncated   its agent is there but the failsafe flies the UAV
``"no answer"``    truncated   its agent is there but sent nothing for PROCESS_ANSWER_TIMEOUT_S
``"end of run"``   truncated   the run ended (its duration, or a UAV at the arena border)
``"max_steps"``    truncated   the env's ``max_steps``
``"world gone"``   truncated   the world stopped answering (died, or stalled for PROCESS_STEP_TIMEOUT_S)
=================  ==========  ==========================================================

A UAV in a GNSS outage stays an agent: its observation is built on its last fix and says
so (``spaces``: the fix flag and the fix's age; ``infos[agent]["fix"]``). None of these
waits: the env knows each UAV's state at each instant (the sensor frames the world sends,
the agents' liveliness), so only an agent that is there and silent is waited for, at most
PROCESS_ANSWER_TIMEOUT_S. With ``black_death=True`` an ended UAV stays in ``agents`` until
the episode ends, with zero observations and rewards (what SuperSuit's vector env needs; its
own ``black_death_v3`` wrapper up to 3.11 never ends an episode that ends by truncation).

``in_process=False`` (the default): the process graph, as ``zswarm run`` starts it (a router,
the world, one agent process per UAV, in lockstep), every agent's controller a
:class:`~zswarm.env.remote.RemotePolicy` that sends its observation to this env and flies the
action it gets back; the rewards come from the world's ground truth (``keys.truth``).
``in_process=True``: the world core and every brain in this process (``zswarm.launch.inprocess``'s
seam), for fast training; the same observations, actions and rewards: both are deterministic,
and the same seed and actions give the same episode in either. Scripted ``kill`` and
``respawn`` faults are carried out in process too (the brain stops answering, or starts anew).

Nothing outlives the env: :meth:`SwarmParallelEnv.close` (and a new :meth:`reset`) stops the
episode and waits until its processes are gone before it removes their folder; an env still
open at interpreter exit is closed then (an atexit hook); and if this process dies however
it dies, the episode's processes stop within seconds (a parent-death signal and a pipe the
episode watches, and every agent stops waiting once the env's liveliness token is gone).
"""

from __future__ import annotations

import atexit
import logging
import os
import queue
import signal
import threading
import time
import weakref
from collections import defaultdict
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import gymnasium
import numpy as np
import zenoh
from pettingzoo import ParallelEnv

from zswarm.agent.brain import Brain
from zswarm.agent.controller import Command, Controller, Observation
from zswarm.config import Kill, Respawn, Scenario
from zswarm.env import spaces
from zswarm.env.remote import ENV_ROLE
from zswarm.env.rewards import RewardState, flocking_reward
from zswarm.launch.options import RunOptions
from zswarm.results.reader import read_scenario
from zswarm.sensors import registry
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

log = logging.getLogger("zswarm.env")

#: process graph: how long the world waits for an agent each tick [s] (the policy thinks in it)
PROCESS_TICK_TIMEOUT_S = 600.0
#: ... how long reset waits for the first flocking instant (start-up, take-off, hover) [s]
PROCESS_START_TIMEOUT_S = 300.0
#: ... how long a step waits for the world's next instant (its truth and sensor frames) [s]
PROCESS_STEP_TIMEOUT_S = 60.0
#: ... how long a step waits for the observation of an agent that is there and was sent its frame [s]
PROCESS_ANSWER_TIMEOUT_S = 5.0
#: ... the same at the first flocking instant (each agent opens its link to the env then) [s]
PROCESS_FIRST_ANSWER_TIMEOUT_S = 60.0
#: how long close() waits for the episode's processes to stop before it kills them [s]
CLOSE_GRACE_S = 30.0
#: the reasons a UAV leaves an episode terminated (the others truncate it)
TERMINAL = ("crashed", "landed")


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


@dataclass
class _Instant:
    """What a backend hands the env at a control instant: the observations of the UAVs that
    asked, why each other UAV did not (``status``: a reason of the module's table), the truth
    then; or (``done``) that the run is over."""

    tick: int
    snap: _Snapshot | None
    obs: dict[int, np.ndarray] = field(default_factory=dict)
    status: dict[int, str] = field(default_factory=dict)
    done: str | None = None  # the reason the run is over ("end of run", "world gone")


def _status(i: int, f: SensorFrame, flying: bool, alive: bool) -> str | None:
    """Why UAV ``i`` (frame ``f`` at a flocking instant) will not ask; None: it asks."""
    if f.phase == Phase.CRASHED:
        return "crashed"
    if not flying:
        return "landed"
    if not alive:
        return "agent lost"
    if f.phase != Phase.FLOCK:
        return "failsafe"
    return None


class _PolicyLink:
    """The world core's link to brains in this process, whose flocking instants wait for the env."""

    lockstep = True

    def __init__(
        self, sc: Scenario, core: WorldCore, policies: list[_Policy], k: int, to_env: queue.Queue, to_world: queue.Queue, snap
    ):
        self.sc, self.core, self.policies = sc, core, policies
        self.brains = [self._brain(i) for i in range(sc.agents)]
        self.k, self.bounds = k, spaces.observation_bounds(sc)
        self.to_env, self.to_world = to_env, to_world
        self.snap = snap
        self.snapshot: _Snapshot | None = None
        self.started = False  # the first flocking instant has been handed to the env
        self.dead: set[int] = set()  # killed by a scripted fault: no liveliness, no answer
        self._faults = sorted((f for f in sc.launcher_faults() if isinstance(f, Kill | Respawn)), key=lambda f: f.t)
        self._frames: dict[int, SensorFrame] = {}

    def _brain(self, i: int) -> Brain:
        sc = self.sc
        return Brain(i, self.policies[i], sc.resolved_mode, sc.uvdar.filter, sc.control_hz, sc.agents)  # as Brain.for_scenario

    def alive(self) -> np.ndarray:
        """Liveliness at the start of each tick: the scripted kills and respawns due by then."""
        while self._faults and self._faults[0].t <= self.core.t + 1e-9:
            f = self._faults.pop(0)
            if isinstance(f, Kill):
                self.dead.add(f.agent)
            else:  # a new agent: a new brain, knowing nothing yet
                self.dead.discard(f.agent)
                self.policies[f.agent].action = np.zeros(4)
                self.brains[f.agent] = self._brain(f.agent)
        return np.array([i not in self.dead for i in range(len(self.brains))], dtype=bool)

    def send(self, frames: Sequence[SensorFrame], radio: list[RadioDelivery] | None, detections: list[Detections] | None) -> None:
        self.snapshot = self.snap()  # the state at the instant: the end of the tick before (the truth's)
        for rx in radio or ():
            if rx.agent not in self.dead:
                self.brains[rx.agent].hear(rx.packets)
        for det in detections or ():
            if det.agent not in self.dead:
                self.brains[det.agent].see(det.tracks)
        for f in frames:
            self._frames[f.agent] = f

    def _observe(self, i: int, f: SensorFrame) -> np.ndarray:
        brain = self.brains[i]
        if f.fix_valid:
            return spaces.flatten(brain.observe(f), self.k, self.bounds)
        obs, age = brain.observe_without_fix(f)
        return spaces.flatten(obs, self.k, self.bounds, age)

    def replies(self, tick: int, agents: list[int], radio_from: set[int]) -> tuple[list[Reference], list[RadioPacket], set[int]]:
        live = [i for i in agents if i not in self.dead]
        pkts = [self.brains[i].transmit(self._frames[i]) for i in live if i in radio_from]
        frames = self._frames
        if self.core.phase == Phase.FLOCK and (self.started or any(frames[i].phase == Phase.FLOCK for i in agents)):
            self.started = True
            snap = self.snapshot
            assert snap is not None
            inst = _Instant(tick, snap)
            for i in agents:
                why = _status(i, frames[i], bool(snap.flying[i]), i not in self.dead)
                if why is None:
                    inst.obs[i] = self._observe(i, frames[i])
                else:
                    inst.status[i] = why
            self.to_env.put(("instant", inst))
            msg = self.to_world.get()
            if msg[0] == "stop":
                raise _Stop
            for i in inst.obs:  # who is no longer in the episode holds (a zero step)
                self.policies[i].action = msg[1].get(i, np.zeros(4))
        refs = [self.brains[i].decide(frames[i]) for i in live]
        return refs, pkts, set()

    def arrivals(self):
        return [], []

    def pace(self, sim_t: float) -> None:
        pass


class _InProcess:
    """One episode in this process: the world core ticks in a thread of its own and stops at
    each control instant of the flocking UAVs until the env gives their actions."""

    #: launcher faults carried out in process (the others need processes and a router)
    FAULTS = ("kill", "respawn")

    def __init__(self, sc: Scenario, limits: np.ndarray, k: int):
        other = [f.describe() for f in sc.launcher_faults() if f.action not in self.FAULTS]
        if other:
            raise ValueError(
                f"in process the env carries out kill and respawn faults only, not {'; '.join(other)}: use in_process=False"
            )
        self.core = WorldCore(sc, None)
        self.policies = [_Policy(i, limits) for i in range(sc.agents)]
        self.to_env: queue.Queue = queue.Queue()
        self.to_world: queue.Queue = queue.Queue()
        self.link = _PolicyLink(sc, self.core, self.policies, k, self.to_env, self.to_world, self._snap)
        self.thread = threading.Thread(target=self._fly, name="zswarm-env-world", daemon=True)
        self.thread.start()

    def _fly(self) -> None:
        try:
            while not self.core.done:
                self.core.tick(self.link)
            self.to_env.put(("instant", _Instant(self.core.tick_count, self._snap(), done="end of run")))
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

    def next(self) -> _Instant:
        """The world's next stop: a flocking instant, or the end of the run."""
        kind, what = self.to_env.get()
        if kind == "error":
            raise what
        return what

    def act(self, actions: dict[int, np.ndarray]) -> None:
        self.to_world.put(("act", actions))

    def close(self) -> None:
        if self.thread.is_alive():
            self.to_world.put(("stop", None))
            self.thread.join(timeout=CLOSE_GRACE_S)
        self.core.close()


def _process_tree(pid: int) -> dict[int, int]:
    """Every descendant of process ``pid`` now, with its start time (clock ticks since boot: a
    reused pid has another); from /proc."""
    children: dict[int, list[tuple[int, int]]] = defaultdict(list)
    for name in os.listdir("/proc"):
        if not name.isdigit():
            continue
        try:
            with open(f"/proc/{name}/stat", "rb") as f:
                stat = f.read()
        except OSError:
            continue
        rest = stat[stat.rfind(b")") + 2 :].split()
        children[int(rest[1])].append((int(name), int(rest[19])))
    out: dict[int, int] = {}
    todo = [pid]
    while todo:
        for child, start in children.get(todo.pop(), []):
            if child not in out:
                out[child] = start
                todo.append(child)
    return out


def _running(pid: int, start: int) -> bool:
    """Is process ``pid`` (started at ``start``) still there and not a zombie?"""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            stat = f.read()
    except OSError:
        return False
    rest = stat[stat.rfind(b")") + 2 :].split()
    return int(rest[19]) == start and rest[0] not in (b"Z", b"X")


class _Processes:
    """One episode over the process graph: ``python -m zswarm.env.fly`` runs the launcher
    (router, world, one agent process per UAV, lockstep) with every agent's controller a
    :class:`~zswarm.env.remote.RemotePolicy`; the env hears their observations, the world's
    sensor frames and truth, and the agents' liveliness over Zenoh, and answers with actions."""

    def __init__(self, sc: Scenario, limits: np.ndarray, k: int, agents_start: str = "fork"):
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
        self.session: Any = None
        self.token: Any = None
        self.subs: list = []
        self.proc: subprocess.Popen | None = None
        self.dir = Path(tempfile.mkdtemp(prefix="zswarm-env-"))
        (self.dir / "scenario.json").write_bytes(to_json(sc))
        # how fly.py runs it: quiet, the env's agents_start (RunOptions, launch/options.py)
        episode = RunOptions(sc, quiet=True, show_summary=False, announce=False, agents_start=agents_start)
        (self.dir / "options.json").write_bytes(episode.to_json())
        self.log = open(self.dir / "episode.log", "wb")
        # the episode watches its stdin (EOF: this process is gone) and, when this is the main
        # thread (a parent-death signal follows the thread that started the child), gets
        # SIGTERM when this process dies
        parent = [str(os.getpid())] if threading.current_thread() is threading.main_thread() else []
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "zswarm.env.fly", str(self.dir / "scenario.json"), str(self.dir / "run"), *parent],
            stdin=subprocess.PIPE, stdout=self.log, stderr=subprocess.STDOUT, start_new_session=True,
        )  # fmt: skip
        self.cond = threading.Condition()
        self.obs: dict[int, dict[int, np.ndarray]] = defaultdict(dict)  # tick -> agent -> flat observation
        self.frames: dict[int, dict[int, SensorFrame]] = defaultdict(dict)  # tick -> agent -> frame sent
        self.truth: dict[int, Truth] = {}
        self.alive: set[int] = set()  # agents whose liveliness token is there
        self.world_gone = False
        self.tick: int | None = None  # the tick of the instant the env was last handed
        self.asked: set[int] = set()  # who asked at that instant (each is answered)
        self.dropped = 0  # messages a callback could not take (undecodable): counted, the first logged
        try:
            self._connect()
        except BaseException:  # broad: Ctrl-C or any failure while connecting closes the episode, then re-raised
            self.close()
            raise

    def _connect(self) -> None:
        """Wait for the launcher to start the run; open the env's session on its router."""
        from zswarm.wire.session import open_client

        assert self.proc is not None
        run_json = self.dir / "run" / "scenario.json"
        deadline = time.monotonic() + 120
        while not run_json.exists():
            if self.proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"the episode's processes did not start: {self._log_tail()}")
            time.sleep(0.05)
        launched = read_scenario(run_json)
        self.run = launched.run_id
        self.session = open_client([launched.endpoint])
        self.token = self.session.liveliness().declare_token(keys.alive(self.run, ENV_ROLE, 0))
        self.pubs = [self.session.declare_publisher(keys.env_action(self.run, i)) for i in range(self.n)]
        self.subs = [
            self.session.declare_subscriber(keys.env_observation(self.run, "*"), self._on_obs),
            self.session.declare_subscriber(keys.truth(self.run), self._on_truth),
            self.session.declare_subscriber(keys.sensors(self.run, "*"), self._on_frame),
            self.session.liveliness().declare_subscriber(keys.alive(self.run, "agent", "*"), self._on_agent, history=True),
            self.session.liveliness().declare_subscriber(keys.alive(self.run, "world", 0), self._on_world, history=True),
        ]

    def _log_tail(self, lines: int = 8) -> str:
        """The end of the episode's log (its folder goes with close())."""
        try:
            self.log.flush()
            text = (self.dir / "episode.log").read_text(errors="replace").strip().splitlines()
        except OSError:
            return "(no log)"
        return " | ".join(text[-lines:]) or "(its log is empty)"

    # -- what arrives (zenoh callbacks: never raise) --------------------------------------

    def _put(self, fn) -> None:
        try:
            with self.cond:
                fn()
                self.cond.notify_all()
        except Exception as e:  # broad: never raise into a zenoh callback (a DecodeError, mostly): count and log it
            self.dropped += 1
            (log.warning if self.dropped == 1 else log.debug)("the env dropped a message it could not take: %r", e)

    def _on_obs(self, sample) -> None:
        def put():
            o = decode_policy_observation(sample.payload.to_bytes())
            if 0 <= o.agent < self.n:
                self.obs[o.tick][o.agent] = o.vector

        self._put(put)

    def _on_truth(self, sample) -> None:
        def put():
            t = decode_truth(sample.payload.to_bytes())
            self.truth[t.tick] = t

        self._put(put)

    def _on_frame(self, sample) -> None:
        def put():
            f = registry.decode_frame(sample.payload.to_bytes())
            if 0 <= f.agent < self.n:
                self.frames[f.tick][f.agent] = f

        self._put(put)

    def _on_agent(self, sample) -> None:
        def put():
            i = keys.agent_id_of(sample.key_expr)
            if i is not None:
                (self.alive.add if sample.kind == zenoh.SampleKind.PUT else self.alive.discard)(i)

        self._put(put)

    def _on_world(self, sample) -> None:
        def put():
            if sample.kind != zenoh.SampleKind.PUT:
                self.world_gone = True

        self._put(put)

    # -- the env's side ---------------------------------------------------------------------

    def _hold(self, i: int, tick: int) -> None:
        """Answer agent ``i``'s instant ``tick`` with a zero step (it is no longer in the episode, or late)."""
        self.pubs[i].put(PolicyAction(i, tick, tick * self.dt, (0.0, 0.0, 0.0, 0.0)).encode())

    def _forget_before(self, tick: int) -> None:
        """Drop what is older than ``tick``; answer any observation of it (nobody waits for ever)."""
        for old in [k for k in self.obs if k < tick]:
            for i in self.obs.pop(old):
                self._hold(i, old)
        for table in (self.frames, self.truth):
            for old in [k for k in table if k < tick]:
                del table[old]

    def _first_flocking_tick(self) -> int | None:
        """The first tick at which a UAV flocks; what came before it (take-off, hover) is dropped."""
        ticks = [k for k, fs in self.frames.items() if any(f.phase == Phase.FLOCK for f in fs.values())]
        if ticks:
            return min(ticks)
        before = [k for k, fs in self.frames.items() if len(fs) == self.n and all(f.phase != Phase.DONE for f in fs.values())]
        if before:
            self._forget_before(max(before) + 1)
        return None

    def next(self) -> _Instant:
        """The next instant: the observations of the UAVs that ask, why the others do not."""
        first = self.tick is None
        deadline = time.monotonic() + (PROCESS_START_TIMEOUT_S if first else PROCESS_STEP_TIMEOUT_S)
        framed_at: float | None = None  # when the instant's frames and truth were all in
        gone_at: float | None = None  # when the world's token (or the episode's process) was seen gone
        with self.cond:
            while True:
                tick = self._first_flocking_tick() if first else self.tick + 1  # type: ignore[operator]
                if tick is not None:
                    self._forget_before(tick)  # a late answer to an instant gone by: answered now
                frames = self.frames.get(tick, {}) if tick is not None else {}
                if any(f.phase == Phase.DONE for f in frames.values()):
                    return self._end(tick, "end of run")
                if self.world_gone or self.proc.poll() is not None:  # type: ignore[union-attr]
                    # the world withdraws its token just before its end-of-run frames: a moment for them
                    gone_at = gone_at or time.monotonic()
                    if time.monotonic() - gone_at > 2.0:
                        return self._end(tick, "world gone")
                if tick is not None and len(frames) == self.n and tick in self.truth:
                    framed_at = framed_at or time.monotonic()
                    patience = PROCESS_FIRST_ANSWER_TIMEOUT_S if first else PROCESS_ANSWER_TIMEOUT_S
                    inst = self._instant(tick, frames, time.monotonic() - framed_at > patience)
                    if inst is not None:
                        self.tick, self.asked = tick, set(inst.obs)
                        return inst
                elif time.monotonic() > deadline:
                    if first:
                        raise RuntimeError(f"no flocking instant within {PROCESS_START_TIMEOUT_S:.0f} s: {self._log_tail()}")
                    return self._end(tick, "world gone")
                self.cond.wait(0.1)

    def _instant(self, tick: int, frames: dict[int, SensorFrame], late: bool) -> _Instant | None:
        """Instant ``tick`` if each UAV asked or will not (None: some may still ask);
        ``late``: a UAV that could still ask has had PROCESS_ANSWER_TIMEOUT_S."""
        snap = _snapshot_of(self.truth[tick])
        asked = self.obs.get(tick, {})
        inst = _Instant(tick, snap)
        for i in range(self.n):
            if i in asked:
                inst.obs[i] = asked[i]
                continue
            why = _status(i, frames[i], bool(snap.flying[i]), i in self.alive)
            if why is None and not late:
                return None
            inst.status[i] = why or "no answer"
        return inst

    def _end(self, tick: int | None, why: str) -> _Instant:
        truth = self.truth.get(tick) if tick is not None else None
        return _Instant(tick if tick is not None else -1, _snapshot_of(truth) if truth is not None else None, done=why)

    def act(self, actions: dict[int, np.ndarray]) -> None:
        """The actions of the instant last handed out; whoever asked and has none holds."""
        assert self.tick is not None
        for i in sorted(self.asked):
            a = actions.get(i)
            if a is None:
                self._hold(i, self.tick)
                continue
            a4 = tuple(float(x) for x in np.nan_to_num(np.asarray(a, dtype=float).reshape(4)))
            self.pubs[i].put(PolicyAction(i, self.tick, self.tick * self.dt, a4).encode())  # type: ignore[arg-type]
        self.asked = set()

    def close(self) -> None:
        """Stop the episode and wait for every one of its processes to be gone; then remove its folder."""
        import shutil

        try:
            if self.token is not None:
                token, self.token = self.token, None
                token.undeclare()  # every agent waiting for an action stops waiting
            if self.proc is not None:
                self._stop(self.proc)
        finally:
            try:
                if self.session is not None:
                    session, self.session = self.session, None
                    for sub in self.subs:
                        sub.undeclare()
                    session.close()
            finally:
                self.log.close()
                shutil.rmtree(self.dir, ignore_errors=True)

    @staticmethod
    def _stop(proc) -> None:
        """SIGTERM the episode's launcher (it stops the world and the agents), SIGKILL its tree
        after CLOSE_GRACE_S; return once every process of the tree is gone."""
        import subprocess

        tree = _process_tree(proc.pid)
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout=CLOSE_GRACE_S)
            except subprocess.TimeoutExpired:
                tree.update(_process_tree(proc.pid))
                _kill(tree)
                proc.kill()
                proc.wait()
        if proc.stdin is not None:
            try:
                proc.stdin.close()
            except OSError:
                pass
        # the episode's launcher reaps what it started before it exits: this only makes sure
        deadline = time.monotonic() + CLOSE_GRACE_S
        while any(_running(p, s) for p, s in tree.items()) and time.monotonic() < deadline:
            time.sleep(0.05)
        _kill(tree)


def _kill(tree: dict[int, int]) -> None:
    """SIGKILL every process of ``tree`` (pid: start time) still running."""
    for pid, start in tree.items():
        if _running(pid, start):
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass


#: every env with an episode running: closed at interpreter exit
_OPEN: weakref.WeakSet[SwarmParallelEnv] = weakref.WeakSet()


def _close_open_envs() -> None:
    for env in list(_OPEN):
        try:
            env.close()
        except Exception as e:  # broad: at exit, one env that fails to close must not keep the others open
            log.warning("could not close a zswarm env at exit: %r", e)


# at interpreter exit, before the threads that are not daemons are joined (zenoh's callback
# threads are not, and stay until their session closes: Python would wait for them for ever);
# atexit (after that join) as well, should the first hook not exist
try:
    threading._register_atexit(_close_open_envs)  # type: ignore[attr-defined]
except (AttributeError, RuntimeError):  # a Python without this private hook (the atexit hook below still closes them)
    pass
atexit.register(_close_open_envs)


#: the RunOptions fields the env carries out in process (it prints nothing) and over the process
#: graph (there each episode's agents also start as ``agents_start`` says); it refuses the others
ENV_IN_PROCESS_OPTIONS = ("quiet", "show_summary", "announce")
ENV_OPTIONS = (*ENV_IN_PROCESS_OPTIONS, "agents_start")


class SwarmParallelEnv(ParallelEnv):
    """A PettingZoo ParallelEnv over zswarm (see the module docstring).

    ``scenario``: a :class:`zswarm.Scenario` (its pace, control phases and recording are set
    for the env: lockstep, aligned, no recording), or a :class:`~zswarm.launch.options.RunOptions`
    holding it (``agents_start`` reaches each episode's launcher; a field the env cannot carry
    out, one not in :data:`ENV_OPTIONS` or in process :data:`ENV_IN_PROCESS_OPTIONS`, is a
    ScenarioError naming its flag); ``in_process``: brains in this process, or (False) one
    agent process per UAV; ``neighbours``: K, how many neighbours an observation
    carries (padded, with a mask); ``reward``: ``reward(RewardState) -> (n,)``, default
    :func:`~zswarm.env.rewards.flocking_reward`; ``max_steps``: truncate after this many steps
    (default: when the run ends); ``render_mode``: None (there is nothing to render: ``zswarm
    view`` shows a recorded run); ``black_death``: ended UAVs stay in ``agents`` with zero
    observations and rewards until the episode ends.

    Seeds: ``reset(seed=s)`` flies seed ``s`` (every random source of the flight) and seeds the
    env's own generator with ``s``; ``reset()`` flies the next seed that generator draws (seeded
    at construction with the scenario's seed). So each auto-reset is a new flight, and a seeded
    env replays the same sequence of flights."""

    metadata = {"name": "zswarm_flocking_v0", "render_modes": [], "is_parallelizable": True}

    def __init__(
        self,
        scenario: Scenario | RunOptions,
        in_process: bool = False,
        neighbours: int = 8,
        reward: Reward | None = None,
        max_steps: int | None = None,
        render_mode: str | None = None,
        black_death: bool = False,
    ):
        if render_mode is not None:
            raise ValueError(
                f"render_mode {render_mode!r}: the env renders nothing (render_modes {self.metadata['render_modes']})"
            )
        self.render_mode = render_mode
        if not isinstance(scenario, RunOptions):
            scenario = RunOptions(scenario)
        if in_process:
            scenario.refuse(*ENV_IN_PROCESS_OPTIONS, runner="the env in process")
        else:
            scenario.refuse(*ENV_OPTIONS, runner="the env")
        self.options = scenario  # the run options it was given (agents_start reaches each episode's launcher)
        self.scenario = scenario.scenario.replace(pace="lockstep", control_phases="aligned", record=False)
        self.in_process = in_process
        self.k = int(neighbours)
        self.reward_fn: Reward = reward or flocking_reward
        self.max_steps = max_steps
        self.black_death = bool(black_death)
        n = self.scenario.agents
        self.possible_agents = [f"uav{i}" for i in range(n)]
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self.limits = spaces.action_limits(self.scenario)
        self.bounds = spaces.observation_bounds(self.scenario)
        low, high = spaces.observation_box(self.k, self.bounds)
        obs_space = gymnasium.spaces.Box(low, high, dtype=np.float32)
        act_space = gymnasium.spaces.Box(-self.limits.astype(np.float32), self.limits.astype(np.float32), (4,), np.float32)
        # the same object every call (PettingZoo's API test checks it)
        self._obs_spaces = {a: obs_space for a in self.possible_agents}
        self._act_spaces = {a: act_space for a in self.possible_agents}
        self._seeds = np.random.default_rng(self.scenario.seed)
        self._run: _InProcess | _Processes | None = None
        self._obs: dict[int, np.ndarray] = {}
        self._steps = 0
        self._active: set[int] = set()  # the UAVs still in the episode (with black_death: not ended)
        self._ended: dict[int, str] = {}  # why each UAV that left the episode did
        self._flying = np.ones(n, dtype=bool)
        self._snapshot: _Snapshot | None = None

    def __getstate__(self):  # a copy (SuperSuit's vector envs copy the env) starts without the episode
        state = self.__dict__.copy()
        state.update(_run=None, agents=[], _active=set())
        return state

    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        return self._obs_spaces[agent]

    def action_space(self, agent: str) -> gymnasium.spaces.Box:
        return self._act_spaces[agent]

    def render(self) -> None:
        """Nothing to render (``render_mode`` None)."""
        return None

    def reset(self, seed: int | None = None, options: dict | None = None):
        """A new flight (take-off and hover done), the observation at the first flocking
        instant: seed ``seed``, or the next one the env's generator draws (class docstring)."""
        self._close_run()
        if seed is not None:
            self._seeds = np.random.default_rng(int(seed))
            episode_seed = int(seed)
        else:
            episode_seed = int(self._seeds.integers(0, 2**31 - 1))
        self.scenario = self.scenario.replace(seed=episode_seed)
        if self.in_process:
            self._run = _InProcess(self.scenario, self.limits, self.k)
        else:
            self._run = _Processes(self.scenario, self.limits, self.k, self.options.agents_start)
        _OPEN.add(self)
        self._steps = 0
        self._ended = {}
        try:
            inst = self._run.next()
        except BaseException:  # broad: whatever stops the first instant (Ctrl-C too) closes the episode, then re-raised
            self._close_run()
            raise
        if inst.done is not None or not inst.obs:
            self._close_run()
            raise RuntimeError("the flight ended before flocking started")
        snap = inst.snap
        assert snap is not None
        self._obs, self._snapshot = inst.obs, snap
        self._flying = np.asarray(snap.flying, dtype=bool).copy()
        self._ended = dict(inst.status)
        self._active = set(inst.obs)
        self.agents = list(self.possible_agents) if self.black_death else [self.possible_agents[i] for i in sorted(inst.obs)]
        obs = {a: self._observation(a) for a in self.agents}
        infos = {a: self._info(a, snap, inst.status.get(self._index[a])) for a in self.agents}
        for a in self.agents:
            infos[a]["seed"] = episode_seed
        return obs, infos

    def _observation(self, a: str) -> np.ndarray:
        i = self._index[a]
        if i in self._active:
            return self._obs[i]
        return np.zeros(spaces.observation_size(self.k), dtype=np.float32)

    def _info(self, a: str, snap: _Snapshot, ended: str | None) -> dict:
        i = self._index[a]
        info: dict[str, Any] = {"t": snap.t, "order": snap.order}
        if i in self._obs:
            info["fix"] = bool(self._obs[i][6] == 1.0)
        if ended is not None:
            info["ended"] = ended
        return info

    def step(self, actions: dict[str, Any]):
        run = self._run
        if run is None or not self.agents:
            raise RuntimeError("step() before reset(), or after the episode ended")
        names = list(self.agents)
        zero = np.zeros(4)
        run.act({i: np.asarray(actions.get(self.possible_agents[i], zero), dtype=float) for i in self._active})
        inst = run.next()
        self._steps += 1
        snap = inst.snap or self._snapshot
        assert snap is not None
        flying = np.asarray(snap.flying, dtype=bool) if inst.snap is not None else self._flying.copy()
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
        # why each UAV still in the episode leaves it at this step (None: it goes on)
        over = inst.done or ("max_steps" if self.max_steps is not None and self._steps >= self.max_steps else None)
        why: dict[int, str | None] = {}
        for i in self._active:
            why[i] = None if i in inst.obs or inst.done else inst.status.get(i, "no answer")
            if over is not None and why[i] is None:
                why[i] = over
        active_before = set(self._active)
        self._active = {i for i, w in why.items() if w is None}
        self._ended.update({i: w for i, w in why.items() if w is not None})
        self._obs = {**self._obs, **inst.obs} if not inst.done else self._obs
        self._snapshot = snap
        end = over is not None or not self._active
        observations, rewards, terminations, truncations, infos = {}, {}, {}, {}, {}
        for a in names:
            i = self._index[a]
            ended = self._ended.get(i)
            now = i in active_before and ended is not None and i not in self._active
            if self.black_death:
                observations[a] = self._obs[i] if i in active_before else np.zeros(spaces.observation_size(self.k), np.float32)
                rewards[a] = float(r[i]) if i in active_before else 0.0
                terminations[a] = end and ended in TERMINAL
                truncations[a] = end and ended not in TERMINAL
                if end and ended is None:
                    ended = over or "end of run"
            else:
                observations[a] = self._obs[i]
                rewards[a] = float(r[i])
                terminations[a] = now and ended in TERMINAL
                truncations[a] = now and ended not in TERMINAL
            infos[a] = self._info(a, snap, ended)
        if self.black_death:
            self.agents = [] if end else names
        else:
            self.agents = [a for a in names if self._index[a] in self._active]
        if not self.agents:
            self._close_run()
        return observations, rewards, terminations, truncations, infos

    def _close_run(self) -> None:
        if self._run is not None:
            run, self._run = self._run, None
            _OPEN.discard(self)
            run.close()

    def close(self) -> None:
        """End the flight and wait for it: nothing is left running (no thread, no process)."""
        self._close_run()
        self.agents = []
        self._active = set()

    def state(self) -> np.ndarray:
        """The global state at the last instant: every UAV's true position and velocity (n, 6), flattened."""
        if self._snapshot is None:
            return np.zeros(6 * len(self.possible_agents), dtype=np.float32)
        return np.column_stack([self._snapshot.positions, self._snapshot.velocities]).astype(np.float32).ravel()
