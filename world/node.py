"""The world process: wires :class:`zswarm.world.core.WorldCore` to Zenoh and paces it.

lockstep: each tick, publish every agent's sensor frame, wait until every live agent
has answered with its reference (and, with GNSS sensing, its radio packet) for that
tick or the tick timeout passes, then run the physics. realtime: publish, take whatever
arrived, run the physics, sleep until the wall clock catches up.

Subscriptions: one wildcard subscriber per kind of input (references, radio), whose
callbacks only decode and enqueue; the main loop does everything else.
"""

from __future__ import annotations

import json
import logging
import queue
import resource
import signal
import sys
import threading
import time
from collections import Counter
from pathlib import Path

import zenoh

from zswarm.wire import keys
from zswarm.wire.messages import DecodeError, decode_radio, decode_reference
from zswarm.wire.rejects import Rejects
from zswarm.wire.session import open_client
from zswarm.world.core import WorldCore

log = logging.getLogger("zswarm.world")

EXIT_OK, EXIT_ERROR, EXIT_AGENTS_MISSING = 0, 1, 3


class _Inbox:
    """Thread-safe intake for the callbacks: decoded messages in a queue, rejects counted."""

    def __init__(self):
        self.q: queue.Queue = queue.Queue()
        self.rejects = Rejects(log)
        self.reject = self.rejects.add

    def on_reference(self, sample: zenoh.Sample) -> None:
        try:
            ref = decode_reference(sample.payload.to_bytes())
            if keys.agent_id_of(sample.key_expr) != ref.sender:
                raise DecodeError("sender does not match key")
            self.q.put(("ref", ref))
        except DecodeError as e:
            self.reject("reference", str(e))
        except Exception as e:  # never raise into a zenoh callback
            self.reject("reference", repr(e))

    def on_radio(self, sample: zenoh.Sample) -> None:
        try:
            pkt = decode_radio(sample.payload.to_bytes())
            if keys.agent_id_of(sample.key_expr) != pkt.sender:
                raise DecodeError("sender does not match key")
            self.q.put(("tx", pkt))
        except DecodeError as e:
            self.reject("radio", str(e))
        except Exception as e:
            self.reject("radio", repr(e))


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


def run_world(scenario: dict, connect: str, out_dir: Path, stop: threading.Event) -> int:
    run = keys.check_run_id(scenario["run_id"])
    n = int(scenario["agents"])
    lockstep = scenario["pace"] == "lockstep"
    tick_timeout = float(scenario["lockstep"]["tick_timeout_s"])
    need_radio = scenario["sensing"] == "gnss"
    sys.setswitchinterval(0.0005)  # let the zenoh callback threads in quickly (DESIGN §7)
    t_build = time.monotonic()
    core = WorldCore(scenario, out_dir)
    log.info("world built in %.2f s: %d UAVs, terrain %d² at %.2f m", time.monotonic() - t_build, n,
             core.terrain.size, core.terrain.resolution)
    inbox = _Inbox()
    live = _Liveliness(n)
    recorder = _recorder(scenario, core, out_dir)
    rc = EXIT_OK
    wall = 0.0
    breakdown: Counter = Counter()  # lockstep wall time [s]: waiting for agents, physics
    with open_client(connect) as session:
        token = session.liveliness().declare_token(keys.alive(run, "world", 0))
        block = zenoh.CongestionControl.BLOCK
        sensor_pubs = [session.declare_publisher(keys.sensors(run, i), congestion_control=block) for i in range(n)]
        rx_pubs = [session.declare_publisher(keys.radio_rx(run, i), congestion_control=block) for i in range(n)]
        uv_pubs = [session.declare_publisher(keys.uvdar(run, i), congestion_control=block) for i in range(n)]
        subs = [
            session.declare_subscriber(keys.reference(run, "*"), inbox.on_reference),
            session.declare_subscriber(keys.radio_tx(run, "*"), inbox.on_radio),
            session.liveliness().declare_subscriber(keys.alive(run, "agent", "*"), live.on_sample, history=True),
        ]
        try:
            deadline = time.monotonic() + float(scenario["lockstep"]["startup_timeout_s"])
            while len(live.snapshot()) < n and not stop.is_set():
                if time.monotonic() > deadline:
                    missing = sorted(set(range(n)) - live.snapshot())
                    log.error("agents %s did not come up within the start-up timeout", missing)
                    return EXIT_AGENTS_MISSING
                time.sleep(0.02)
            log.info("all %d agents alive; starting (%s)", n, scenario["pace"])
            t0 = time.monotonic()
            while not core.done and not stop.is_set():
                alive_now = live.snapshot()
                core.set_alive([i in alive_now for i in range(n)])
                for pub, frame in zip(sensor_pubs, core.sensor_frames()):
                    pub.put(frame.encode())
                if not need_radio:
                    for pub, det in zip(uv_pubs, core.detections()):
                        pub.put(det.encode())
                if lockstep:
                    m = _lockstep_tick(core, inbox, live, rx_pubs, tick_timeout, need_radio, stop, breakdown)
                else:
                    m = _realtime_tick(core, inbox, rx_pubs, t0)
                if recorder is not None:
                    st = core.swarm.state
                    recorder.tick(core.t, st.position, st.heading, ~core.swarm.crashed & ~core.swarm.landed, m,
                                  core.uvdar_rays() if not need_radio else None,
                                  [(e.kind, e.detail) for e in core.last_events])
                if core.tick % 25 == 0:
                    log.info("t=%.1f s phase=%s order=%.3f groups=%d alive=%d", core.t, m["phase"], m["order"], m["groups"], m["alive"])
            wall = time.monotonic() - t0
            for pub, frame in zip(sensor_pubs, core.final_frames()):
                pub.put(frame.encode())
            if stop.is_set():
                log.warning("stopped at t=%.1f s", core.t)
                rc = EXIT_ERROR
        finally:
            summary = core.summary(wall)
            summary["rejected_messages"] = inbox.rejects.total + core.rejected_references
            summary["rejected_by_kind"] = {**inbox.rejects.counts, "reference_out_of_bounds": core.rejected_references}
            summary["wall_breakdown_s"] = {k: round(v, 3) for k, v in breakdown.items()}
            summary["world_max_rss_mb"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)
            summary["complete"] = core.done
            (out_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
            core.close()
            if recorder is not None:
                recorder.close()
            for s in subs:
                s.undeclare()
            token.undeclare()
    log.info("done: %.1f s simulated in %.2f s wall", core.t, wall)
    return rc


def _recorder(scenario: dict, core: WorldCore, out_dir: Path):
    """The rerun recorder, unless recording is off or rerun-sdk is not installed."""
    if not scenario.get("record", True):
        return None
    try:
        from zswarm.world.recording import Recorder

        return Recorder(out_dir / "recording.rrd", core.terrain, core.n, scenario["run_id"], scenario.get("view_url"))
    except ImportError:
        log.warning("rerun-sdk is not installed: no recording.rrd (pip install 'zswarm[viz]')")
        return None


def _lockstep_tick(core: WorldCore, inbox: _Inbox, live: _Liveliness, rx_pubs, timeout: float, need_radio: bool, stop, wall: Counter) -> dict:
    """One deterministic tick. Stage 1: every live agent transmits its fix; the medium
    delivers what is due by now. Stage 2: every live agent answers with its reference."""
    tick = core.tick
    t0 = time.perf_counter()
    # nobody alive (the router is down, say): wait, bounded, for someone to come back
    # rather than racing through the flight with every UAV on its failsafe
    deadline = time.monotonic() + timeout
    while not live.snapshot() and time.monotonic() < deadline and not stop.is_set():
        time.sleep(0.02)
    if need_radio:
        txs, silent = _collect(inbox, live, "tx", tick, timeout, stop)
        for pkt in sorted(txs, key=lambda p: (p.sender, p.tick)):
            core.transmit(pkt)
        for pub, rx in zip(rx_pubs, core.deliveries(everyone=True)):
            pub.put(rx.encode())
        if silent:
            log.warning("tick %d: no radio packet from agents %s", tick, sorted(silent))
    refs, silent = _collect(inbox, live, "ref", tick, timeout, stop)
    if silent:
        core.note_silent(silent)
        log.warning("tick %d: no reference from agents %s", tick, sorted(silent))
    for ref in sorted(refs, key=lambda r: r.sender):
        core.apply_reference(ref)
    t1 = time.perf_counter()
    m = core.advance()
    wall["waiting_for_agents_s"] += t1 - t0
    wall["physics_s"] += time.perf_counter() - t1
    return m


def _collect(inbox: _Inbox, live: _Liveliness, want: str, tick: int, timeout: float, stop):
    """Wait until every live agent sent a ``want`` message ("tx" or "ref") for ``tick``.

    Returns (the messages of that tick, one per agent; the ids still silent at the timeout).
    Stale messages of other ticks are dropped: in lockstep they carry nothing usable.
    """
    got: dict[int, object] = {}
    deadline = time.monotonic() + timeout
    while not stop.is_set():
        waiting = live.snapshot() - set(got)
        if not waiting:
            break
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return list(got.values()), waiting
        try:
            kind, msg = inbox.q.get(timeout=min(remaining, 0.1))
        except queue.Empty:
            continue
        if kind == want and msg.tick == tick:
            got[msg.sender] = msg
    return list(got.values()), set()


def _realtime_tick(core: WorldCore, inbox: _Inbox, rx_pubs, t0: float) -> dict:
    """One tick on the wall clock: after each physics step, take what arrived, deliver
    what is due, and sleep until the wall clock catches up with sim time."""

    def between_steps():
        while True:
            try:
                kind, msg = inbox.q.get_nowait()
            except queue.Empty:
                break
            if kind == "ref":
                core.apply_reference(msg)
            else:
                core.transmit(msg)
        for rx in core.deliveries(everyone=False):
            rx_pubs[rx.sender].put(rx.encode())
        lag = (t0 + core.swarm.t) - time.monotonic()
        if lag > 0:
            time.sleep(lag)

    return core.advance(between_steps)


def main(scenario_path: Path, connect: str, out_dir: Path) -> int:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s", stream=sys.stdout)
    scenario = json.loads(Path(scenario_path).read_text())
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    out_dir.mkdir(parents=True, exist_ok=True)
    return run_world(scenario, connect, out_dir, stop)
