"""The agent process: one UAV's brain (:mod:`zswarm.agent.brain`), wired to Zenoh and nothing else.

It hears only its own sensor key (own GNSS fix, rangefinder, what its radio received),
transmits its own GNSS state on the radio key, and publishes a position + heading
reference computed by the pure law in :mod:`zswarm.agent.flocking`. No state is shared
with any other process.

The world sends each agent its frame at the agent's own control instant (5 Hz, at a
seeded phase), after what its radio received since the last one (or its UVDAR tracks).
The agent answers each instant once both are in: in its radio slot (1 Hz, as the authors'
nimbro relay) its state goes on air, then its reference. Lockstep and realtime differ
only in whether the world waits for the answer.
"""

from __future__ import annotations

import logging
import resource
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import zenoh

from zswarm import records
from zswarm.agent.admission import FrameGuard
from zswarm.agent.brain import Brain
from zswarm.agent.controller import ControllerError
from zswarm.agent.costs import InstantCosts
from zswarm.config import Scenario, ScenarioError, for_run, from_json
from zswarm.heartbeat import Heartbeat
from zswarm.sensors import registry
from zswarm.wire import keys
from zswarm.wire.messages import (
    RX_DTYPE,
    DecodeError,
    Phase,
    RadioPacket,
    SensorFrame,
    decode_delivery,
    decode_detections,
    decode_radio,
)
from zswarm.wire.rejects import Rejects
from zswarm.wire.session import Endpoints, endpoint_list, one_runtime_thread, open_client

log = logging.getLogger("zswarm.agent")

#: How long an agent waits for a world it has lost, while the router is there, before it exits [s].
WORLD_GRACE_S = 10.0
#: Exit code of an agent whose world was gone for WORLD_GRACE_S: its run cannot end well
#: (0 would tell a container runtime or a Job that the agent finished its run).
EXIT_WORLD_LOST = 4
#: How long an agent waits for a lost router (its session re-links by itself) before it exits [s].
ROUTER_GRACE_S = 120.0
#: Lease of a direct-radio session of its own [ms]: a lossy link must not drop it.
RADIO_LEASE_MS = 10000
#: How long an agent waits for the world to appear at all [s].
WORLD_STARTUP_S = 180.0
#: How often the main thread looks at the world and the router while the callbacks fly
#: [s]. Each look wakes the process (it was 0.2 s: 5 wake-ups a second, ~10 % of an
#: agent's CPU at N = 100); the run's end (``done``) ends the wait at once, a SIGTERM
#: within this period.
WATCH_PERIOD_S = 1.0
#: How long an end-of-run frame waits for the world's token to go (the world withdraws it
#: before it sends them) before the frame counts as forged (``sensors_done``) [s].
DONE_CONFIRM_S = 5.0


class _World:
    """Tracks the world's liveliness token."""

    def __init__(self):
        self.seen = threading.Event()
        self.lost_at: float | None = None

    def on_sample(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            self.seen.set()
            self.lost_at = None
        else:
            self.lost_at = time.monotonic()


class _Answerer:
    """What the agent does with each message, run in the Zenoh callback that delivers it
    (no queue, no hand-off to another thread: the answer goes out from there).

    It answers an instant once its own frame and its radio delivery (or UVDAR tracks) for
    that tick are in; in its radio slot its state goes on air first. With direct radio
    (``direct``) there is no delivery to wait for: packets come from the other agents
    whenever the network brings them (:meth:`hear_direct`)."""

    def __init__(
        self,
        brain: Brain,
        need_radio: bool,
        ref_pub,
        tx_pub,
        done: threading.Event,
        direct: bool = False,
        world_gone=lambda: True,
    ):
        self.brain, self.need_radio, self.direct = brain, need_radio, direct
        self.world_gone = world_gone  # () -> bool: the world's liveliness token is gone
        self.done_pending: tuple[SensorFrame, float] | None = None  # an end-of-run frame, the world still there
        self.ref_pub, self.tx_pub, self.done = ref_pub, tx_pub, done
        self.radio_sent = 0  # packets this agent put on the radio
        self.heard_from: dict[int, int] = {}  # direct radio: packets received, by sender
        self.lock = threading.Lock()  # the callback thread and the main loop's end
        self.latest: SensorFrame | None = None  # the newest own-sensor frame
        self.heard_tick = -1  # the newest tick whose radio delivery (or UVDAR tracks) arrived
        self.answered_tick = -1
        self.sent = 0
        self.costs = InstantCosts()

    def handle(self, kind: str, msg: Any) -> None:
        clock, add = self.costs.clock, self.costs.add
        with self.lock:
            if self.done.is_set():
                return
            if kind == "sensors":
                if msg.phase == Phase.DONE:
                    if self.world_gone():
                        log.info("run complete at t=%.1f s", msg.t)
                        self.done.set()
                    elif self.done_pending is None:
                        self.done_pending = (msg, time.monotonic())  # the watch loop confirms it
                    return
                self.latest = msg
            elif kind == "radio" and self.need_radio:
                c0 = clock()
                self.brain.hear(msg.packets)
                add("hear", clock() - c0)
                self.heard_tick = max(self.heard_tick, msg.tick)
            elif kind == "uvdar" and not self.need_radio:
                c0 = clock()
                self.brain.see(msg.tracks)
                add("hear", clock() - c0)
                self.heard_tick = max(self.heard_tick, msg.tick)
            f = self.latest
            if f is None or f.tick <= self.answered_tick or (self.heard_tick < f.tick and not self.direct):
                return
            c0 = clock()
            if self.need_radio and f.radio_slot and f.fix_valid:
                c0 = self._publish(self.tx_pub, self.brain.transmit, f, c0)  # our slot: our state on air
                self.radio_sent += 1
            self._publish(self.ref_pub, self.brain.decide, f, c0)
            self.sent += 1
            self.answered_tick = f.tick
            self.costs.answered()

    def _publish(self, pub, make, f: SensorFrame, c0: int) -> int:
        """Make the answer to ``f``, encode it and put it, each stage charged to its part
        from CPU time ``c0`` on; the CPU time after."""
        clock, add = self.costs.clock, self.costs.add
        msg = make(f)
        c1 = clock()
        data = msg.encode()
        c2 = clock()
        pub.put(data)
        c3 = clock()
        add("law", c1 - c0)
        add("encode", c2 - c1)
        add("send", c3 - c2)
        return c3

    def confirm_done(self, now: float, rejects: Rejects) -> bool:
        """The watch loop's check of a pending end-of-run frame: True once the world's token
        is gone (the run is over); refused as ``sensors_done`` if the world is still there
        after DONE_CONFIRM_S (somebody else sent it)."""
        with self.lock:
            if self.done_pending is None:
                return False
            frame, since = self.done_pending
            if self.world_gone():
                log.info("run complete at t=%.1f s", frame.t)
                self.done.set()
                return True
            if now - since > DONE_CONFIRM_S:
                self.done_pending = None
                rejects.add("sensors_done", f"an end-of-run frame (tick {frame.tick}) while the world is still there")
            return False

    def hear_direct(self, pkt: RadioPacket) -> None:
        """Direct radio: another agent's packet, straight from the network."""
        rec = np.zeros(1, dtype=RX_DTYPE)
        rec["sender"], rec["t"], rec["position"] = pkt.sender, pkt.t, pkt.position
        rec["velocity"], rec["heading"], rec["height"] = pkt.velocity, pkt.heading, pkt.height
        with self.lock:
            if not self.done.is_set():
                self.brain.hear(rec)
                self.heard_from[pkt.sender] = self.heard_from.get(pkt.sender, 0) + 1


#: What the agent's heartbeat file says (:mod:`zswarm.heartbeat`): from the process start
#: until its world's token is there, then while it flies.
WAITING_FOR_WORLD, FLYING = "waiting for world", "flying"


class _Health:
    """The agent's heartbeat, from the process start (before it has its scenario):
    ``waiting for world`` — healthy, router or not — for ``wait_s`` (the agent's own wait for
    its world plus one connect: by then it has exited 3 by itself), then ``flying`` once the
    world's token was seen: healthy while its session is linked to a router."""

    def __init__(self, wait_s: float):
        self.wait_s = wait_s
        self.since = time.monotonic()
        self.session: zenoh.Session | None = None
        self.world: _World | None = None

    def status(self) -> str:
        return FLYING if self.world is not None and self.world.seen.is_set() else WAITING_FOR_WORLD

    def healthy(self) -> bool:
        if self.status() == WAITING_FOR_WORLD:
            return time.monotonic() - self.since < self.wait_s
        return self.session is not None and bool(self.session.info.routers_zid())


class _Outputs:
    """The agent's publishers: its reference, and its radio transmissions — through the world,
    or direct (``comms = direct``: best effort, never blocking, on a session of its own when
    given its own endpoints, a UDP link, say, where a real network may lose packets)."""

    def __init__(self, session: zenoh.Session, run: str, agent_id: int, sc: Scenario, radio_connect: Endpoints):
        block = zenoh.CongestionControl.BLOCK
        self.ref = session.declare_publisher(keys.reference(run, agent_id), congestion_control=block)
        self.direct = sc.comms == "direct"
        self.radio_session = open_client(radio_connect, lease_ms=RADIO_LEASE_MS) if self.direct and radio_connect else None
        self.radio = self.radio_session or session
        if self.direct:
            self.tx = self.radio.declare_publisher(
                keys.radio_direct(run, agent_id),
                reliability=zenoh.Reliability.BEST_EFFORT,
                congestion_control=zenoh.CongestionControl.DROP,
            )
        else:
            self.tx = session.declare_publisher(keys.radio_tx(run, agent_id), congestion_control=block)

    def close(self) -> None:
        if self.radio_session is not None:
            self.radio_session.close()


class _Inbox:
    """The Zenoh callbacks: each message decoded, checked (:class:`FrameGuard`) and handed to
    the answerer, in the callback that delivers it. A bad message is counted (``rejects``)
    and never raised into Zenoh, which would only print it and drop it."""

    def __init__(self, agent_id: int, run: str, sc: Scenario, answer: _Answerer, rejects: Rejects, done: threading.Event):
        self.agent_id, self.answer, self.rejects, self.done = agent_id, answer, rejects, done
        self.failed = threading.Event()  # the brain raised: exit 1
        self.guard = FrameGuard(sc.agents, 1.0 / sc.control_hz, sc.terrain.extent_m)
        self.checks = {"sensors": self.guard.frame, "radio": self.guard.delivery, "uvdar": self.guard.detections}
        # what the world sends this agent, by the last part(s) of the key
        self.inputs = {
            keys.sensors(run, agent_id): ("sensors", registry.decode_frame),
            keys.radio_rx(run, agent_id): ("radio", decode_delivery),
            keys.uvdar(run, agent_id): ("uvdar", decode_detections),
        }
        self.own_reference = keys.reference(run, agent_id)

    def _refuse(self, kind: str, e: Exception) -> None:
        """A message that failed to decode or check. A DecodeError is the message's fault:
        counted. Anything else is a bug in a decoder or a check, not in the message: counted
        too (the callback must not raise), and logged with its traceback, so it is seen."""
        if not isinstance(e, DecodeError):
            log.error("agent %d: decoding a %s message raised", self.agent_id, kind, exc_info=e)
        self.rejects.add(kind, str(e))

    def on_direct(self, sample: zenoh.Sample) -> None:
        """Direct radio: another agent's packet, straight from the network."""
        try:
            pkt = decode_radio(sample.payload.to_bytes())
            if keys.agent_id_of(sample.key_expr) != pkt.sender or pkt.sender == self.agent_id:
                raise DecodeError("sender does not match key")
        except Exception as e:  # never raise into a zenoh callback: counted, and logged if not a bad packet
            self._refuse("radio", e)
            return
        why = self.guard.direct(pkt)
        if why is not None:
            self.rejects.add(f"radio_{why}", f"agent {pkt.sender}, tick {pkt.tick}: {why}")
            return
        self.answer.hear_direct(pkt)

    def on_sample(self, sample: zenoh.Sample) -> None:
        """The world's messages to this agent: its frame, its radio delivery, its UVDAR tracks."""
        clock, add = self.answer.costs.clock, self.answer.costs.add
        c0 = clock()
        key = str(sample.key_expr)
        if key == self.own_reference:
            return  # not an input: what is published there is the world's to judge (and count)
        kind, decode = self.inputs.get(key, ("unknown", None))
        try:
            if decode is None:
                raise DecodeError(f"not an input key: {key}")
            data = sample.payload.to_bytes()
            c1 = clock()
            msg = decode(data)
            if msg.agent != self.agent_id:
                raise DecodeError("addressed to another agent")
            why = self.checks[kind](msg, time.monotonic())
            if why is not None:
                self.rejects.add(f"{kind}_{why}", f"tick {msg.tick}, t={msg.t:.3f} s: {why}")
                return
            add("receive", c1 - c0)
            add("decode", clock() - c1)
        except Exception as e:  # never raise into a zenoh callback: counted, and logged if not a bad message
            self._refuse(kind, e)
            return
        try:
            self.answer.handle(kind, msg)
        except Exception:
            # the law or its bookkeeping raised (a user controller's own errors are caught and
            # counted in Brain): the agent's state may be broken, so it stops and exits 1
            log.exception("agent %d failed on a %s message", self.agent_id, kind)
            self.failed.set()
            self.done.set()


def _subscribe(session: zenoh.Session, out: _Outputs, inbox: _Inbox, world: _World, run: str, agent_id: int) -> list:
    """The agent's subscribers: direct radio (if so), its inputs, the world's token."""
    remote = zenoh.Locality.REMOTE
    subs = (
        []
        if not out.direct
        else [out.radio.declare_subscriber(keys.radio_direct(run, "*"), inbox.on_direct, allowed_origin=remote)]
    )
    return subs + [
        # one subscriber (one callback thread) for all three inputs, in the order they
        # arrive; our own reference (same key space) does not come back to us
        session.declare_subscriber(keys.agent_inputs(run, agent_id), inbox.on_sample, allowed_origin=remote),
        session.liveliness().declare_subscriber(keys.alive(run, "world", 0), world.on_sample, history=True),
    ]


class _Watch:
    """The main thread's loop while the callbacks fly the UAV: the run's end, a world that
    never came, a world lost (exit 4), the router lost (and back), its exit code."""

    def __init__(self, session: zenoh.Session, world: _World, answer: _Answerer, rejects: Rejects):
        self.session, self.world, self.answer, self.rejects = session, world, answer, rejects
        self.t_start = time.monotonic()
        self.router_lost_at: float | None = None

    def run(self, stop: threading.Event, done: threading.Event) -> int:
        while not stop.is_set() and not done.wait(WATCH_PERIOD_S):
            rc = self.step(time.monotonic())
            if rc is not None:
                return rc
        return 0

    def step(self, now: float) -> int | None:
        """One look; the exit code once the agent should go, else None."""
        world = self.world
        if self.answer.confirm_done(now, self.rejects):
            return 0
        if not world.seen.is_set() and now - self.t_start > WORLD_STARTUP_S:
            log.error("no world after %.0f s; exiting", WORLD_STARTUP_S)
            return EXIT_NO_WORLD
        if self.router_lost_at is not None and self.session.info.routers_zid():
            log.info("router back after %.1f s", now - self.router_lost_at)
            self.router_lost_at = None
        if world.lost_at is None:
            return None
        # without a router the world's token is gone too: that is not the world's end
        if not self.session.info.routers_zid():
            if self.router_lost_at is None:
                self.router_lost_at = now
                log.warning("router lost; waiting for it (up to %.0f s)", ROUTER_GRACE_S)
            if now - self.router_lost_at > ROUTER_GRACE_S:
                log.warning("router gone for %.0f s; exiting", ROUTER_GRACE_S)
                return 0
            world.lost_at = now
        elif now - world.lost_at > WORLD_GRACE_S:
            log.warning("world gone for %.0f s; exiting (exit code %d)", WORLD_GRACE_S, EXIT_WORLD_LOST)
            return EXIT_WORLD_LOST
        return None


def run_agent(
    agent_id: int,
    sc: Scenario,
    connect: Endpoints,
    stop: threading.Event,
    record_path: Path | None = None,
    listen: Endpoints = (),
    radio_connect: Endpoints = (),
    health: _Health | None = None,
) -> int:
    """Fly UAV ``agent_id`` of ``sc`` until the run ends or ``stop``; write an exit record to
    ``record_path``. ``health``: the process's heartbeat state (:func:`main` starts it at the
    process start); without it, a heartbeat of its own."""
    if health is None:
        health = _Health(WORLD_STARTUP_S + FETCH_CONNECT_MS / 1000)
        with Heartbeat.from_env(health.healthy, health.status):
            return run_agent(agent_id, sc, connect, stop, record_path, listen, radio_connect, health)
    run = keys.check_run_id(sc.run_id)
    brain = Brain.for_scenario(agent_id, sc)
    rejects = Rejects(log)
    world = _World()
    done = threading.Event()
    with open_client(connect, listen) as session:
        out = _Outputs(session, run, agent_id, sc, radio_connect)
        answer = _Answerer(
            brain, sc.sensing == "gnss", out.ref, out.tx, done, direct=out.direct, world_gone=lambda: world.lost_at is not None
        )
        inbox = _Inbox(agent_id, run, sc, answer, rejects, done)
        subs = _subscribe(session, out, inbox, world, run, agent_id)
        # the token comes last: once the world sees it, everything above is in place
        token = session.liveliness().declare_token(keys.alive(run, "agent", agent_id))
        health.session, health.world = session, world
        log.info("agent %d up (%s, %s)", agent_id, sc.pace, sc.resolved_mode)
        try:
            # the callbacks fly the UAV; this loop only watches the world and the router
            rc = _Watch(session, world, answer, rejects).run(stop, done)
            if inbox.failed.is_set():
                rc = 1
        finally:
            done.set()  # callbacks still in flight do nothing more
            token.undeclare()
            for s in subs:
                s.undeclare()
            out.close()
    return _exit_record(agent_id, rc, record_path, brain, answer, rejects)


def _exit_record(agent_id: int, rc: int, record_path: Path | None, brain: Brain, answer: _Answerer, rejects: Rejects) -> int:
    """Log the agent's end and write its exit record; the exit code (1 if the record could not be written)."""
    rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    pss_mb, uss_mb = records.memory_mb()
    log.info("agent %d exits (rejected %d messages, max RSS %.1f MB)", agent_id, rejects.total, rss_mb)
    if record_path is None:
        return rc
    try:
        records.write(
            record_path,
            records.AgentRecord(
                agent=agent_id,
                exit_code=rc,
                rejected=rejects.total,
                rejected_by_kind=dict(rejects.counts),
                max_rss_mb=round(rss_mb, 1),
                references_sent=answer.sent,
                controller_errors=brain.controller_errors,
                instant_cpu_us=answer.costs.per_instant_us(),
                radio_sent=answer.radio_sent,
                radio_heard={str(k): v for k, v in sorted(answer.heard_from.items())} if answer.direct else None,
                cpu_s=records.cpu_seconds(),
                pss_mb=pss_mb,
                uss_mb=uss_mb,
            ),
        )
    except OSError as e:  # a full disk, say: one line, not a traceback; the launcher counts the record missing
        log.error("agent %d: could not write its exit record %s: %s", agent_id, record_path, e.strerror or e)
        rc = rc or 1
    return rc


#: Exit code when the world never served the scenario (as "no world after WORLD_STARTUP_S").
EXIT_NO_WORLD = 3


#: How long one session waits to reach a router when fetching the scenario [ms]; then a new one tries
FETCH_CONNECT_MS = 10000


def fetch_scenario(connect: Endpoints, run: str, timeout_s: float, stop: threading.Event) -> bytes | None:
    """The resolved scenario the world of run ``run`` serves (``keys.scenario``), asked
    for every half second until ``timeout_s`` [s]; None if it never answered.

    Each session waits at most FETCH_CONNECT_MS for a router, then a new one tries: a
    container restarted after a crash was seen (2 restarts in ~20, podman 4.3) with a
    first session that never linked to a router that was there all along."""
    deadline = time.monotonic() + timeout_s
    while not stop.is_set() and time.monotonic() < deadline:
        try:
            session = open_client(connect, connect_timeout_ms=FETCH_CONNECT_MS)
        except zenoh.ZError as e:  # no router within the timeout: said, and a new session tries
            log.warning(
                "no router at %s within %.0f s (%s); trying a new session",
                ", ".join(endpoint_list(connect)),
                FETCH_CONNECT_MS / 1000,
                e,
            )
            continue
        with session:
            while not stop.is_set() and time.monotonic() < deadline:
                for reply in session.get(keys.scenario(run), timeout=2.0):
                    if reply.ok is not None:
                        return reply.ok.payload.to_bytes()
                stop.wait(0.5)
    return None


def main(
    agent_id: int,
    scenario_path: Path | None,
    connect: Endpoints,
    record_path: Path | None = None,
    run_id: str | None = None,
    listen: Endpoints = (),
    scenario_timeout: float = 120.0,
    radio_connect: Endpoints = (),
) -> int:
    """The agent process: its scenario from ``scenario_path``, or else from the world of
    run ``run_id`` over Zenoh; then fly until the run ends. Its heartbeat starts here, before
    it has a scenario: ``waiting for world`` for its wait (``scenario_timeout``, or
    WORLD_STARTUP_S with a scenario at hand) plus one connect, then ``flying``."""
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s", stream=sys.stdout)
    one_runtime_thread()  # before the first session (the scenario's fetch, or the flight's)
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    health = _Health((WORLD_STARTUP_S if scenario_path is not None else scenario_timeout) + FETCH_CONNECT_MS / 1000)
    with Heartbeat.from_env(health.healthy, health.status):
        if scenario_path is not None:
            data = Path(scenario_path).read_bytes()
        else:
            assert run_id
            log.info(
                "agent %d: asking the world of run %s for the scenario at %s",
                agent_id,
                run_id,
                ", ".join(endpoint_list(connect)),
            )
            fetched = fetch_scenario(connect, run_id, scenario_timeout, stop)
            if fetched is None:
                if not stop.is_set():
                    log.error("no world of run %s served its scenario within %.0f s; exiting", run_id, scenario_timeout)
                return EXIT_NO_WORLD
            data = fetched
        try:
            sc = for_run(from_json(data), run_id)
        except ScenarioError as e:
            log.error("%s", e)
            return 2
        if not 0 <= agent_id < sc.agents:
            log.error("agent id %d out of range for %d agents", agent_id, sc.agents)
            return 2
        try:
            return run_agent(agent_id, sc, connect, stop, record_path, listen, radio_connect, health)
        except ControllerError as e:
            log.error("%s", e)
            return 2
