"""The world process: wires :class:`zswarm.world.core.WorldCore` to Zenoh and paces it.

The core's tick decides what happens when; this module only moves bytes, through a
:class:`ZenohLink` (the core's ``AgentLink``). lockstep: each tick, publish every agent's
sensor frame, wait until every live agent has answered with its radio packet (GNSS
sensing) and its reference for that tick, or the tick timeout passes. realtime: publish,
take whatever arrived after each physics step, sleep until the wall clock catches up.

Subscriptions: one wildcard subscriber per kind of input (references, radio), whose
callbacks only decode and enqueue; the main loop does everything else.
"""

from __future__ import annotations

import errno
import json
import logging
import os
import queue
import resource
import signal
import socket
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from pathlib import Path

import msgspec
import numpy as np
import zenoh

from zswarm import records
from zswarm.config import Scenario, ScenarioError, for_run, from_json, to_json
from zswarm.heartbeat import Heartbeat
from zswarm.provenance import provenance
from zswarm.wire import keys
from zswarm.wire.messages import (
    DecodeError,
    Detections,
    RadioDeliveries,
    RadioDelivery,
    RadioPacket,
    Reference,
    SensorFrame,
    SensorFrames,
    decode_radio,
    decode_reference,
)
from zswarm.wire.rejects import Rejects
from zswarm.wire.session import Endpoints, open_client
from zswarm.world.admission import AnswerGuard
from zswarm.world.core import WorldCore
from zswarm.world.latency import ReplyClock

log = logging.getLogger("zswarm.world")

EXIT_OK, EXIT_ERROR, EXIT_AGENTS_MISSING = 0, 1, 3
#: How often the world rewrites its record while it flies [s of wall time]: a world killed
#: hard (SIGKILL, the OOM killer) still leaves everything flown up to then. A record costs
#: a few ms (3–20 UAVs: ~6 ms, 0.3 % of the wall time); a long, large flight's costs more
#: (its radio delay percentiles grow with the flight), so the records are spaced out to
#: keep their share of the wall time under RECORD_MAX_SHARE.
RECORD_EVERY_S = 2.0
RECORD_MAX_SHARE = 0.005
#: OSError numbers that mean the run folder's disk is full
DISK_FULL = (errno.ENOSPC, errno.EDQUOT)
#: Exit code of a world on its own started into a run folder where its run already flew
#: (crashed and restarted, say): it refuses to fly the run a second time (2: a bad scenario).
EXIT_ALREADY_FLOWN = 5


class _Inbox:
    """Thread-safe intake for the callbacks: decoded messages in a queue, rejects counted."""

    def __init__(self, n: int):
        self.n = n  # ids outside 0 … n−1 are refused here, before they queue
        self.q: queue.Queue = queue.Queue()
        self.rejects = Rejects(log)
        self.reject = self.rejects.add

    def on_reference(self, sample: zenoh.Sample) -> None:
        try:
            ref = decode_reference(sample.payload.to_bytes())
            if keys.agent_id_of(sample.key_expr) != ref.sender:
                raise DecodeError("sender does not match key")
            if not 0 <= ref.sender < self.n:
                self.reject("reference_sender", f"agent {ref.sender} is not in this run of {self.n}")
                return
            self.q.put(("ref", ref, time.monotonic()))
        except DecodeError as e:
            self.reject("reference", str(e))
        except Exception as e:  # never raise into a zenoh callback
            self.reject("reference", repr(e))

    def on_radio(self, sample: zenoh.Sample) -> None:
        try:
            pkt = decode_radio(sample.payload.to_bytes())
            if keys.agent_id_of(sample.key_expr) != pkt.sender:
                raise DecodeError("sender does not match key")
            if not 0 <= pkt.sender < self.n:
                self.reject("radio_sender", f"agent {pkt.sender} is not in this run of {self.n}")
                return
            self.q.put(("tx", pkt, 0.0))
        except DecodeError as e:
            self.reject("radio", str(e))
        except Exception as e:
            self.reject("radio", repr(e))


class _Commands:
    """References for UAVs flown from outside (``keys.command``), decoded in the callback,
    taken by the main loop before each tick."""

    def __init__(self, rejects: Rejects):
        self._lock = threading.Lock()
        self._refs: list[Reference] = []
        self.reject = rejects.add

    def on_command(self, sample: zenoh.Sample) -> None:
        try:
            ref = decode_reference(sample.payload.to_bytes())
            if keys.agent_id_of(sample.key_expr) != ref.sender:
                raise DecodeError("UAV id does not match key")
            with self._lock:
                self._refs.append(ref)
        except Exception as e:  # never raise into a zenoh callback
            self.reject("command", str(e) if isinstance(e, DecodeError) else repr(e))

    def drain(self) -> list[Reference]:
        with self._lock:
            refs, self._refs = self._refs, []
        return refs


class _Liveliness:
    def __init__(self, n: int):
        self.n = n
        self.alive: set[int] = set()
        self._lock = threading.Lock()

    def on_sample(self, sample: zenoh.Sample) -> None:
        i = keys.agent_id_of(sample.key_expr)
        if i is None or not 0 <= i < self.n:
            return
        with self._lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self.alive.add(i)
            else:
                self.alive.discard(i)

    def snapshot(self) -> set[int]:
        with self._lock:
            return set(self.alive)


class ZenohLink:
    """The core's :class:`~zswarm.world.core.AgentLink` over Zenoh publishers and the inbox."""

    def __init__(
        self,
        session: zenoh.Session,
        run: str,
        n: int,
        lockstep: bool,
        tick_timeout: float,
        deadline_s: float,
        inbox: _Inbox,
        live: _Liveliness,
        stop: threading.Event,
        terrain_extent_m: float,
    ):
        self.lockstep = lockstep
        self.n = n
        self.timeout = tick_timeout
        self.inbox, self.live, self.stop = inbox, live, stop
        self.t0 = time.monotonic()  # wall clock of sim time 0 (realtime), set by start()
        block = zenoh.CongestionControl.BLOCK
        self.sensor_pubs = [session.declare_publisher(keys.sensors(run, i), congestion_control=block) for i in range(n)]
        self.rx_pubs = [session.declare_publisher(keys.radio_rx(run, i), congestion_control=block) for i in range(n)]
        self.uv_pubs = [session.declare_publisher(keys.uvdar(run, i), congestion_control=block) for i in range(n)]
        self._tick = -1  # the tick whose "anybody there?" wait is done
        # answers that came while the world waited for an earlier instant's: (kind, sender, tick) → message
        self._early: dict[tuple[str, int, int], Reference | RadioPacket] = {}
        self.guard = AnswerGuard(n, terrain_extent_m)  # every answer checked against the frames sent
        self.clock = ReplyClock(deadline_s, lockstep=lockstep)
        self.max_behind_s = 0.0  # realtime: the most sim time fell behind the wall clock [s]
        self._warn_behind_s = 1.0  # the next lag that is logged (doubling: 1, 2, 4 … s)

    def start(self) -> None:
        self.t0 = time.monotonic()

    def alive(self) -> np.ndarray:
        now = self.live.snapshot()
        return np.array([i in now for i in range(self.n)], dtype=bool)

    def send(self, frames: Sequence[SensorFrame], radio: list[RadioDelivery] | None, detections: list[Detections] | None) -> None:
        # the radio delivery (or UVDAR tracks) first: the agent answers once it has both;
        # a batch is encoded in one pass, each message's bytes put as they are (one put per
        # message and key: zenoh-python 1.x has no batched put, its transport batches)
        if radio:
            rx_bytes = radio.payloads() if isinstance(radio, RadioDeliveries) else [rx.encode() for rx in radio]
            for rx, payload in zip(radio, rx_bytes):
                self.rx_pubs[rx.agent].put(payload)
        for det in detections or ():
            self.uv_pubs[det.agent].put(det.encode())
        pubs, guard, clock = self.sensor_pubs, self.guard, self.clock
        for (i, tick, t), payload in _frame_payloads(frames):
            guard.frame_sent(i, tick, t)
            pubs[i].put(payload)
            clock.sent(i, tick, time.monotonic())

    def _take(self, kind: str, msg, t_arrived: float, waiting_tick: int | None = None) -> bool:
        """Admit an answer taken from the inbox (False: refused and counted)."""
        why = self.guard.admit(kind, msg, waiting_tick)
        if why is not None:
            what = "reference" if kind == "ref" else "radio"
            self.inbox.reject(f"{what}_{why}", f"agent {msg.sender}, tick {msg.tick}: {why}")
            return False
        if kind == "ref":
            self.clock.received(msg.sender, msg.tick, t_arrived)
        return True

    def send_final(self, frames: Sequence[SensorFrame]) -> None:
        for (i, _, _), payload in _frame_payloads(frames):
            self.sensor_pubs[i].put(payload)

    def _await_anybody(self, tick: int) -> None:
        # nobody alive (the router is down, say): wait, bounded, for someone to come back
        # rather than racing through the flight with every UAV on its failsafe
        if self._tick == tick:
            return
        self._tick = tick
        deadline = time.monotonic() + self.timeout
        while not self.live.snapshot() and time.monotonic() < deadline and not self.stop.is_set():
            time.sleep(0.02)

    def replies(self, tick: int, agents: list[int], radio_from: set[int]) -> tuple[list[Reference], list[RadioPacket], set[int]]:
        """Wait until every live agent of ``agents`` sent its reference for ``tick`` (and
        those of ``radio_from`` their radio packet), or the tick timeout passes.

        Returns (references, radio packets, the live ids still silent). With a control
        latency the answers of later instants may come first: they are kept for their
        turn. Messages of earlier ticks are stale (the agent answered after its timeout)
        and dropped."""
        if not self.live.snapshot():
            self._await_anybody(tick)
        want = set(agents)
        early = self._early
        refs: dict[int, Reference] = {}
        pkts: dict[int, RadioPacket] = {}
        for i in want:
            if isinstance(m := early.pop(("ref", i, tick), None), Reference):
                refs[i] = m
        for i in radio_from:
            if isinstance(m := early.pop(("tx", i, tick), None), RadioPacket):
                pkts[i] = m
        if len(early) > 4 * self.n:  # answers nobody will collect (a stopped wait): keep only the current
            self._early = early = {k: m for k, m in early.items() if k[2] >= tick}
        deadline = time.monotonic() + self.timeout
        while not self.stop.is_set():
            live = self.live.snapshot()
            waiting = ((want & live) - set(refs)) | ((radio_from & live) - set(pkts))
            if not waiting:
                break
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                log.warning("tick %d: no answer from agents %s", tick, sorted(waiting))
                self._gave_up(tick, want - set(refs))
                return list(refs.values()), list(pkts.values()), waiting
            try:
                kind, msg, t_arrived = self.inbox.q.get(timeout=min(remaining, 0.1))
            except queue.Empty:
                continue
            if not self._take(kind, msg, t_arrived, tick):
                continue
            if msg.tick == tick and kind == "ref" and msg.sender in want:
                refs[msg.sender] = msg
            elif msg.tick == tick and kind == "tx" and msg.sender in radio_from:
                pkts[msg.sender] = msg
            else:
                early[(kind, msg.sender, msg.tick)] = msg
        if not self.stop.is_set():
            self._gave_up(tick, want - set(refs))  # agents gone: their instants went without a reference
        return list(refs.values()), list(pkts.values()), set()

    def _gave_up(self, tick: int, agents: set[int]) -> None:
        """lockstep: the world goes on without these agents' references for ``tick`` (late ticks, in sim time)."""
        for i in agents:
            self.clock.unanswered(i, tick)

    def arrivals(self) -> tuple[list[Reference], list[RadioPacket]]:
        refs, pkts = [], []
        while True:
            try:
                kind, msg, t_arrived = self.inbox.q.get_nowait()
            except queue.Empty:
                break
            if self._take(kind, msg, t_arrived):
                (refs if kind == "ref" else pkts).append(msg)
        self.clock.expire(time.monotonic())
        return refs, pkts

    def pace(self, sim_t: float) -> None:
        lag = (self.t0 + sim_t) - time.monotonic()
        if lag > 0:
            time.sleep(lag)
            return
        # behind the wall clock: a real-time run that cannot keep pace must say so
        self.max_behind_s = max(self.max_behind_s, -lag)
        if -lag >= self._warn_behind_s:
            log.warning(
                "falling behind real time: sim t=%.1f s is %.1f s behind the wall clock (real-time factor %.2f)",
                sim_t,
                -lag,
                sim_t / max(time.monotonic() - self.t0, 1e-9),
            )
            self._warn_behind_s *= 2.0


def _frame_payloads(frames: Sequence[SensorFrame]) -> Iterator[tuple[tuple[int, int, float], bytes]]:
    """((addressee, tick, sim time), encoded bytes) of each frame; a :class:`SensorFrames`
    batch from its one buffer, its frames never built."""
    if isinstance(frames, SensorFrames):
        return zip([(i, frames.tick, frames.t) for i in frames.agents], frames.payloads())
    return (((f.agent, f.tick, f.t), f.encode()) for f in frames)


class _Record:
    """The world's record: rewritten every RECORD_EVERY_S of wall time while it flies
    (``complete: false``, ``ended_by: in_flight``), and once at the end. A write that fails
    (a full disk) is logged in one line, never raised: the flight goes on, or ends, as it would."""

    def __init__(self, path: Path, build):
        """``build(ended_by)``: the summary so far; ``ended_by`` None: the world's own."""
        self.path = path
        self.build = build
        self.next = time.monotonic() + RECORD_EVERY_S  # when the next is due (monotonic clock [s])
        self.written = 0
        self.cost_s = 0.0  # wall time spent on the periodic records [s]
        self._failed = False

    def maybe(self) -> None:
        """Write the record so far if it is due."""
        if time.monotonic() < self.next:
            return
        t = time.perf_counter()
        self.write(self.build("in_flight"))
        cost = time.perf_counter() - t
        self.cost_s += cost
        self.written += 1
        self.next = time.monotonic() + max(RECORD_EVERY_S, cost / RECORD_MAX_SHARE)

    def write(self, summary: records.Summary, path: Path | None = None, final: bool = False) -> bool:
        """Write ``summary`` to ``path`` (default: the periodic record's); False if it failed."""
        path = path or self.path
        try:
            records.write(path, summary)
            return True
        except OSError as e:
            if final or not self._failed:  # a full disk fails every periodic write after the first: one line
                log.error("could not write the world's record %s: %s", path, e.strerror or e)
            self._failed = True
            return False


def run_world(
    sc: Scenario,
    connect: Endpoints,
    out_dir: Path,
    stop: threading.Event,
    record_path: Path | None = None,
    listen: Endpoints = (),
) -> int:
    """Run the world of ``sc`` until done or ``stop``; write its record (the summary) to
    ``record_path`` (default: ``out_dir/summary.json``)."""
    keys.check_run_id(sc.run_id)
    sys.setswitchinterval(0.0005)  # let the zenoh callback threads in quickly (docs/design.md §7)
    world = _World(sc, out_dir, stop, record_path)
    with open_client(connect, listen) as session:
        world.open(session)
        try:
            missing = world.fly()
        finally:
            world.finish()
    if missing is not None:
        return missing
    log.info("done: %.1f s simulated in %.2f s wall", world.core.t, world.wall)
    return world.rc


class _World:
    """One world process's flight (:func:`run_world`): the core, its Zenoh side, its records."""

    def __init__(self, sc: Scenario, out_dir: Path, stop: threading.Event, record_path: Path | None):
        self.sc, self.out_dir, self.stop, self.record_path = sc, out_dir, stop, record_path
        self.run = sc.run_id
        self.n = n = sc.agents
        self.lockstep = sc.pace == "lockstep"
        self.t_build = time.monotonic()
        self.core = core = WorldCore(sc, out_dir)
        log.info(
            "world built in %.2f s: %d UAVs, terrain %d² at %.2f m",
            time.monotonic() - self.t_build,
            n,
            core.terrain.size,
            core.terrain.resolution,
        )
        self.inbox = _Inbox(n)
        self.live = _Liveliness(n)
        self.recorder = _recorder(sc, core, out_dir)
        self.rc = EXIT_OK
        self.wall = 0.0  # the flight's wall time [s]
        self.t0: float | None = None  # when the flight started (every agent up)
        self.ended_by: str | None = None  # set when the world ends the flight itself for a reason of its own (disk_full)
        self.served = to_json(sc)
        if record_path is None:
            (out_dir / "logs").mkdir(parents=True, exist_ok=True)

    def _serve_scenario(self, query: zenoh.Query) -> None:
        try:
            query.reply(query.key_expr, self.served)
        except Exception as e:  # never raise into a zenoh callback
            log.warning("could not answer a scenario query: %r", e)

    def open(self, session: zenoh.Session) -> None:
        """Declare the world's side on ``session``: the scenario, its token, the link, the inputs."""
        sc, run = self.sc, self.run
        # agents started with only a run id and an endpoint ask for the scenario here
        self.queryable = session.declare_queryable(keys.scenario(run), self._serve_scenario)
        self.token: zenoh.LivelinessToken | None = session.liveliness().declare_token(keys.alive(run, "world", 0))
        self.beat = Heartbeat.from_env(lambda: bool(session.info.routers_zid())).__enter__()
        self.link = ZenohLink(
            session, run, self.n, self.lockstep, sc.lockstep.tick_timeout_s, sc.reference_deadline_s, self.inbox,
            self.live, self.stop, sc.terrain.extent_m,
        )  # fmt: skip
        # beside the launcher: its --record file; on its own, beside its log (summary.json is the final record)
        self.periodic = _Record(self.record_path or self.out_dir / "logs" / "world.record.json", self.summary_so_far)
        # the ground truth, for observers (the ROS 2 bridge): encoded only while one listens
        self.truth_pub = session.declare_publisher(keys.truth(run))
        self.commands = _Commands(self.inbox.rejects)
        self.subs = [
            session.declare_subscriber(keys.reference(run, "*"), self.inbox.on_reference),
            session.declare_subscriber(keys.radio_tx(run, "*"), self.inbox.on_radio),
            session.liveliness().declare_subscriber(keys.alive(run, "agent", "*"), self.live.on_sample, history=True),
        ]
        if sc.external_control:
            self.subs.append(session.declare_subscriber(keys.command(run, "*"), self.commands.on_command))

    def summary_so_far(self, ending: str | None, wall_s: float | None = None) -> records.Summary:
        """The world's record now; ``ending``: its ended_by (and then not complete), None: the core's."""
        if wall_s is None:
            wall_s = 0.0 if self.t0 is None else time.monotonic() - self.t0
        summary = self.core.summary(
            wall_s,
            rejected_by_kind=dict(self.inbox.rejects.counts),
            wall_breakdown=self.lockstep,
            max_rss_mb=round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
        )
        return msgspec.structs.replace(
            summary,
            **self.link.clock.stats(time.monotonic()),
            realtime_behind_s=None if self.lockstep else round(self.link.max_behind_s, 3),
            world_cpu_s=records.cpu_seconds(),
            provenance=provenance(),
            **({} if ending is None else {"ended_by": ending, "complete": False}),
        )

    def fly(self) -> int | None:
        """Wait for every agent, fly to the end (or ``stop``), send the last frames; the exit
        code when the agents did not come up (None: they did)."""
        n, core = self.n, self.core
        deadline = time.monotonic() + self.sc.lockstep.startup_timeout_s
        while len(self.live.snapshot()) < n and not self.stop.is_set():
            if time.monotonic() > deadline:
                missing = sorted(set(range(n)) - self.live.snapshot())
                log.error("agents %s did not come up within the start-up timeout", missing)
                return EXIT_AGENTS_MISSING
            time.sleep(0.02)
        log.info("all %d agents alive; starting (%s)", n, self.sc.pace)
        self.t0 = t0 = time.monotonic()
        self.link.start()
        self.periodic.next = t0  # the first record at the first tick: a world killed at any point of its flight leaves one
        provenance()  # computed once per process (git, library versions: ~25 ms): not in the first record's cost
        try:
            self._loop()
        except OSError as e:
            if e.errno not in DISK_FULL:
                raise
            # metrics.csv or trajectory.csv could not be written: flying on would leave
            # a flight nobody can read back
            self.ended_by = "disk_full"
            log.error("the disk of %s is full (%s): the flight stops at t=%.1f s", self.out_dir, e.strerror, core.t)
            self.rc = EXIT_ERROR
        self.wall = time.monotonic() - t0
        # the token goes first: an agent takes an end-of-run frame only once the world is
        # gone (anybody on an open bus can send one: agent/admission.py)
        token, self.token = self.token, None
        if token is not None:
            token.undeclare()
        self.link.send_final(core.final_frames())
        if self.stop.is_set():
            log.warning("stopped at t=%.1f s", core.t)
            self.rc = EXIT_ERROR
        return None

    def _loop(self) -> None:
        """The ticks: outside commands in, a tick, the truth and the recorder out, the periodic record."""
        core, recorder = self.core, self.recorder
        while not core.done and not self.stop.is_set():
            core.apply_commands(self.commands.drain())  # the latest of each UAV's wins
            m = core.tick(self.link)
            if _matching(self.truth_pub):
                self.truth_pub.put(core.truth(m).encode())
            if recorder is not None:
                t_rec = time.perf_counter()
                recorder.tick(core.view(m))
                core.wall["recording_s"] += time.perf_counter() - t_rec  # the recorder's share of the loop
            if core.tick_count % 25 == 0:
                log.info(
                    "t=%.1f s phase=%s order=%.3f groups=%d alive=%d",
                    core.t, m["phase"], m["order"], m["groups"], m["alive"],
                )  # fmt: skip
            self.periodic.maybe()

    def finish(self) -> None:
        """The final record (summary.json beside the launcher's record), then close everything."""
        periodic = self.periodic
        final = self.summary_so_far(self.ended_by, self.wall or None)  # (wall 0: it did not get to the end of its loop)
        target = self.record_path or self.out_dir / "summary.json"
        if periodic.path != target:  # on its own: the periodic record is not left saying in_flight
            periodic.write(final, final=True)
        if not periodic.write(final, target, final=True):
            self.rc = EXIT_ERROR
        if periodic.written:
            log.info(
                "periodic records: %d written, %.1f ms each on average (%.3f %% of the wall time)",
                periodic.written,
                1e3 * periodic.cost_s / periodic.written,
                100 * periodic.cost_s / max(time.monotonic() - (self.t0 or self.t_build), 1e-9),
            )
        try:
            self.core.close()
        except OSError as e:  # the last rows of a full disk's metrics.csv: lost, and said so
            log.error("could not close metrics.csv and trajectory.csv: %s", e.strerror or e)
        if self.recorder is not None:
            # stopped (SIGTERM, Ctrl-C): the launcher's grace is 5 s, too short to compact safely
            self.recorder.close(compact_file=not self.stop.is_set())
        self.beat.__exit__()
        for s in self.subs:
            s.undeclare()
        self.truth_pub.undeclare()
        if self.token is not None:
            self.token.undeclare()
        self.queryable.undeclare()


def _matching(pub: zenoh.Publisher) -> bool:
    """Does any subscriber match ``pub`` now? (zenoh-python 1.x returns a MatchingStatus;
    its type stubs say bool)."""
    status: object = pub.matching_status
    return bool(getattr(status, "matching", status))


def _recorder(sc: Scenario, core: WorldCore, out_dir: Path):
    """The rerun recorder, unless recording is off or rerun-sdk is not installed."""
    if not sc.record:
        return None
    try:
        from zswarm.world.recording import Recorder

        return Recorder(out_dir / "recording.rrd", core.terrain, core.n, sc.run_id, sc.view_url)
    except ImportError:
        log.warning("rerun-sdk is not installed: no recording.rrd (pip install 'zswarm[record]', or [viz] for the viewer too)")
        return None


def _ended_by(path: Path) -> str | None:
    """The ``ended_by`` of the summary at ``path`` (None: unreadable)."""
    try:
        return json.loads(path.read_bytes()).get("ended_by")
    except (OSError, ValueError, AttributeError):
        return None


def _last_sim_time(metrics: Path) -> float | None:
    """The sim time of metrics.csv's last complete row [s]; None without a data row."""
    try:
        lines = metrics.read_bytes().splitlines()
    except OSError:
        return None
    for line in reversed(lines[1:]):  # the last line may be half written (a crash mid-write)
        try:
            return float(line.split(b",", 1)[0])
        except ValueError:
            continue
    return None


def _earlier_flight(sc: Scenario, out_dir: Path) -> records.WorldRefusal | None:
    """Why this world must not fly: ``out_dir`` holds the marker of an earlier start of a
    world on its own and that start flew (metrics.csv has a row, or it left a summary).
    None: fly (no marker, or the earlier start ended before its first tick)."""
    try:
        earlier = json.loads((out_dir / records.WORLD_STARTED).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(earlier, dict):
        earlier = {}
    until = _last_sim_time(out_dir / "metrics.csv")
    summary = (out_dir / "summary.json").exists()
    if until is None and not summary:
        log.warning(
            "an earlier start of this world (pid %s, %s) never flew: flying the run now", earlier.get("pid"), earlier.get("host")
        )
        return None
    run = earlier.get("run", "?")
    # a summary rebuilt by zswarm report from a dead world's last record still says it crashed
    crashed = not summary or _ended_by(out_dir / "summary.json") == "world_died"
    if not summary:
        how = f"flew until t = {until:g} s and ended without a summary (a crash: killed, or the OOM killer)"
    elif crashed:
        how = f"flew until t = {until:g} s and died (ended without a summary: zswarm report rebuilt it from its last record)"
    else:
        how = "flew and left its summary"
    detail = (
        f"run {run} already flew into {out_dir}: its world (pid {earlier.get('pid')} on {earlier.get('host')}) {how}; "
        f"refusing to fly run {sc.run_id} a second time into the same folder (exit {EXIT_ALREADY_FLOWN}): "
        "remove the folder, or give another run id, to fly anew"
    )
    return records.WorldRefusal(
        run=sc.run_id,
        refused_at=round(time.time(), 3),
        exit_code=EXIT_ALREADY_FLOWN,
        detail=detail,
        crashed=crashed,
        flown_until_s=until,
        earlier_start=earlier or None,
    )


def _mark_start(sc: Scenario, out_dir: Path) -> None:
    """Leave the marker a restarted world finds (:data:`records.WORLD_STARTED`), before the
    folder holds anything of this flight; a refusal left by an earlier start goes."""
    marker = out_dir / records.WORLD_STARTED
    try:
        starts = int(json.loads(marker.read_text()).get("starts", 0))
    except (OSError, ValueError, AttributeError, TypeError):
        starts = 0
    mark = {"run": sc.run_id, "pid": os.getpid(), "host": socket.gethostname(), "started_at": round(time.time(), 3)}
    tmp = marker.with_name(marker.name + ".tmp")
    tmp.write_text(json.dumps({**mark, "starts": starts + 1}) + "\n")
    tmp.replace(marker)
    (out_dir / records.WORLD_REFUSED).unlink(missing_ok=True)


def main(
    scenario_path: Path,
    connect: Endpoints,
    out_dir: Path,
    record_path: Path | None = None,
    run_id: str | None = None,
    listen: Endpoints = (),
) -> int:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s", stream=sys.stdout)
    try:
        sc = for_run(from_json(Path(scenario_path).read_bytes()), run_id)
    except ScenarioError as e:
        log.error("%s", e)
        return 2
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    out_dir.mkdir(parents=True, exist_ok=True)
    if record_path is None:
        # on its own (a container, another host): the run folder the launcher would leave,
        # with what the world knows — the resolved scenario and its own log
        (out_dir / "logs").mkdir(exist_ok=True)
        handler = logging.FileHandler(out_dir / "logs" / "world.log")
        handler.setFormatter(logging.Formatter("%(asctime)s %(name)s %(levelname)s %(message)s"))
        logging.getLogger().addHandler(handler)
        # a restart (restart: on-failure after a crash) would fly the run again from t = 0
        # over what the first flight wrote, and its summary would say complete: refuse,
        # before touching anything of the folder, and leave a record the report reads
        refusal = _earlier_flight(sc, out_dir)
        if refusal is not None:
            log.error("%s", refusal.detail)
            records.write(out_dir / records.WORLD_REFUSED, refusal)
            return EXIT_ALREADY_FLOWN
        _mark_start(sc, out_dir)
        (out_dir / "scenario.json").write_bytes(to_json(sc, provenance()))
    return run_world(sc, connect, out_dir, stop, record_path, listen)
