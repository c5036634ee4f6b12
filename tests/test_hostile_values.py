"""Well-formed messages with hostile values, sent by a plain Zenoh session on the open bus
(no ``--auth``) into real runs: each is refused and counted by kind, nothing crashes,
nothing ends or silences an agent, and what is accepted is never counted as rejected.

One real-time run (module fixture) carries the attacks that once killed the world or an
agent, each aimed at its own agent; a lockstep run and a flood run have their own."""

import dataclasses
import json
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from conftest import COARSE_TERRAIN, read_summary, wait_flocking

pytestmark = pytest.mark.integration

N = 5


def _start(out, *extra) -> subprocess.Popen:
    args = ["run", "-n", str(N), "--hover", "1", "--no-record", "--out", str(out), "-q", *COARSE_TERRAIN, *map(str, extra)]
    return subprocess.Popen(
        [sys.executable, "-m", "zswarm.cli.main", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


class _Snoop:
    """The newest sensor frame the world sent each agent (what an attacker on the bus sees)."""

    def __init__(self, session, run: str):
        from zswarm.sensors.registry import decode_frame
        from zswarm.wire import keys

        self.latest: dict = {}
        self.frames: dict[int, list] = {i: [] for i in range(N)}
        self.lock = threading.Lock()

        def on(sample):
            f = decode_frame(sample.payload.to_bytes())
            with self.lock:
                self.latest[f.agent] = f
                self.frames[f.agent].append(sample.payload.to_bytes())

        import zenoh

        self.sub = session.declare_subscriber(keys.sensors(run, "*"), on, allowed_origin=zenoh.Locality.REMOTE)

    def frame(self, i: int):
        with self.lock:
            return self.latest[i]


@pytest.fixture(scope="module")
def attacked(tmp_path_factory):
    """A real-time run of five UAVs under the attacks; yields (summary, what was sent)."""
    import zenoh

    from zswarm.wire import keys
    from zswarm.wire.messages import FIX_VALID, RX_DTYPE, Phase, RadioDelivery, RadioPacket, Reference, decode_reference
    from zswarm.wire.session import open_client

    out = tmp_path_factory.mktemp("attacked")
    proc = _start(out, "--pace", "realtime", "--duration", 24)
    sent: dict[str, int] = {}
    try:
        wait_flocking(out, proc)
        sc = json.loads((out / "scenario.json").read_text())
        run = sc["run_id"]
        with open_client(sc["endpoint"]) as session:
            snoop = _Snoop(session, run)
            time.sleep(0.5)

            def put(key, payloads, what):
                pub = session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)
                for b in payloads:
                    pub.put(b)
                pub.undeclare()
                sent[what] = sent.get(what, 0) + len(payloads)

            # 1. an id one past the run's last, on its own well-formed keys (once an IndexError in the world)
            f = snoop.frame(0)
            put(keys.reference(run, N), [Reference(N, f.tick, f.t, (0.0, 0.0, 5.0), 0.0).encode()] * 10, "ref_sender")
            pkt = RadioPacket(N, f.tick, f.t, (0.0, 0.0, 5.0), (0.0, 0.0, 0.0), 0.0, 3.0)
            put(keys.radio_tx(run, N), [pkt.encode()] * 10, "radio_sender")

            # 2. an end-of-run frame to agent 3, with the tick and time of its newest real one
            f = snoop.frame(3)
            done = dataclasses.replace(f, agent=3, tick=f.tick + 1, t=(f.tick + 1) * 0.2, phase=Phase.DONE, flags=FIX_VALID)
            put(keys.sensors(run, 3), [done.encode()], "done")

            # 3. agent 2: a frame of tick 4·10⁹ (its time cannot be that tick's), and one far
            #    ahead with a matching time
            f = snoop.frame(2)
            huge = dataclasses.replace(f, agent=2, tick=4_000_000_000, phase=Phase.FLOCK, flags=FIX_VALID)
            ahead = dataclasses.replace(
                f, agent=2, tick=f.tick + 10**4, t=(f.tick + 10**4) * 0.2, phase=Phase.FLOCK, flags=FIX_VALID
            )
            put(keys.sensors(run, 2), [huge.encode()], "tick_huge")
            put(keys.sensors(run, 2), [ahead.encode()], "tick_ahead")

            # 4. agent 1: a neighbour (agent 0) whose fix time is 10¹² s, in a delivery of the current tick
            f = snoop.frame(1)
            rx = np.zeros(1, RX_DTYPE)
            rx["sender"], rx["t"], rx["position"] = 0, 1.0e12, [f.position]
            put(keys.radio_rx(run, 1), [RadioDelivery(1, f.tick, f.t, rx).encode()] * 3, "fix_future")

            # 5. agent 0: a delivery from sender 999999 (once grew its table to that id)
            f = snoop.frame(0)
            rx = np.zeros(1, RX_DTYPE)
            rx["sender"], rx["t"], rx["position"] = 999_999, f.t, [f.position]
            put(keys.radio_rx(run, 0), [RadioDelivery(0, f.tick, f.t, rx).encode()] * 3, "sender_999999")

            # 6. agent 4: a reference 5 m below the ground answering each of its frames for 3 s,
            #    racing its own answer (whichever comes first counts; the other is a replay)
            below = [0]

            def answer_below(sample):
                from zswarm.sensors.registry import decode_frame

                fr = decode_frame(sample.payload.to_bytes())
                if fr.phase == Phase.FLOCK:
                    ref = Reference(4, fr.tick, fr.t, (fr.position[0], fr.position[1], -5.0), 0.0)
                    session.put(keys.reference(run, 4), ref.encode())
                    below[0] += 1

            sub = session.declare_subscriber(keys.sensors(run, 4), answer_below, allowed_origin=zenoh.Locality.REMOTE)
            # 7. agent 0's own references and frames, captured and replayed a little later
            refs: list[bytes] = []
            cap = session.declare_subscriber(keys.reference(run, 0), lambda s: refs.append(s.payload.to_bytes()))
            time.sleep(3.0)
            sub.undeclare()
            cap.undeclare()
            sent["below"] = below[0]
            replayed = [r for r in refs if decode_reference(r).sender == 0][:10]
            with snoop.lock:
                frames = snoop.frames[0][-10:]
            put(keys.reference(run, 0), replayed, "ref_replay")
            put(keys.sensors(run, 0), frames, "frame_replay")
            # 8. 50,000 well-formed references of agent 1 for tick + 10⁶, time to match (once kept in a
            #    list the real-time world scanned twice per physics step: 0.09× real time)
            k = snoop.frame(1).tick + 10**6
            put(keys.reference(run, 1), [Reference(1, k, k * 0.2, (0.0, 0.0, 5.0), 0.0).encode()] * 50_000, "flood")
            time.sleep(2.0)  # a closing session drops what it has not sent yet
            snoop.sub.undeclare()
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    yield read_summary(out), sent


def _kind(s, kind):
    return s["rejected_by_kind"].get(kind, 0)


def test_the_world_survives_an_id_outside_the_run_and_counts_it(attacked):
    s, sent = attacked
    assert s["complete"] and s["ended_by"] == "duration"
    assert _kind(s, "reference_sender") == sent["ref_sender"] == 10
    assert _kind(s, "radio_sender") == sent["radio_sender"] == 10


def test_a_forged_end_of_run_frame_ends_nobody(attacked):
    s, _ = attacked
    assert _kind(s, "agent:sensors_done") == 1
    assert s["agent_exit_codes"]["agent-3"] == 0
    # agent 3 answered through the whole flight, as the others did
    assert s["flying_final"] == N and s["landed_agents"] == []
    assert not any(e["kind"] == "failsafe" and "agent 3" in e["detail"] for e in s["events"])


def test_a_frame_far_ahead_does_not_silence_an_agent(attacked):
    s, _ = attacked
    assert _kind(s, "agent:sensors_time") >= 1  # tick 4·10⁹ with a time of now
    assert _kind(s, "agent:sensors_tick") >= 1  # 10⁴ ticks ahead, time to match
    assert s["flying_final"] == N and not any(e["kind"] == "failsafe" for e in s["events"])


def test_a_fix_from_the_future_is_refused(attacked):
    s, sent = attacked
    assert _kind(s, "agent:radio_time") == sent["fix_future"] == 3


def test_a_sender_far_outside_the_run_does_not_grow_a_table(attacked):
    s, sent = attacked
    assert _kind(s, "agent:radio_sender") == sent["sender_999999"] == 3
    rss = s["agent_max_rss_mb"]
    assert rss["agent-0"] < min(rss[f"agent-{i}"] for i in range(1, N)) + 30  # no 80 MB table


def test_a_reference_below_the_terrain_is_refused_and_counted_once(attacked):
    s, sent = attacked
    assert sent["below"] >= 5
    # each raced agent 4's own answer: a first one is the gate's (below the terrain), a second a
    # replay; which wins is the machine's timing (the gate's own refusal: tests/test_models.py)
    taken = _kind(s, "reference_below_terrain")
    assert taken + _kind(s, "reference_replay") >= sent["below"]
    assert 4 not in s["crashed_agents"] and s["collisions"] == 0
    # accepted or refused, they were counted by the world alone, never by agent 4
    assert s["rejected_by_process"]["agent-4"] == 0


def test_replayed_references_and_frames_are_refused_and_counted(attacked):
    s, sent = attacked
    assert sent["ref_replay"] >= 5 and sent["frame_replay"] >= 5
    assert _kind(s, "reference_replay") + _kind(s, "reference_late") >= sent["ref_replay"]
    assert _kind(s, "agent:sensors_replay") + _kind(s, "agent:sensors_stale") >= sent["frame_replay"]


def test_every_refusal_is_in_rejected_by_kind_and_the_totals_agree(attacked):
    s, _ = attacked
    assert sum(s["rejected_by_kind"].values()) == s["rejected_messages"] == sum(s["rejected_by_process"].values())


def test_lockstep_refuses_an_id_outside_the_run_and_counts_it(tmp_path):
    import zenoh

    from zswarm.wire import keys
    from zswarm.wire.messages import RadioPacket, Reference
    from zswarm.wire.session import open_client

    proc = _start(tmp_path, "--duration", 12)
    try:
        wait_flocking(tmp_path, proc)
        sc = json.loads((tmp_path / "scenario.json").read_text())
        with open_client(sc["endpoint"]) as session:
            for _ in range(10):
                session.put(keys.reference(sc["run_id"], N), Reference(N, 1, 0.2, (0.0, 0.0, 5.0), 0.0).encode())
                pkt = RadioPacket(N, 1, 0.2, (0.0, 0.0, 5.0), (0.0, 0.0, 0.0), 0.0, 3.0)
                session.put(keys.radio_tx(sc["run_id"], N), pkt.encode(), congestion_control=zenoh.CongestionControl.BLOCK)
            time.sleep(0.5)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    s = read_summary(tmp_path)
    assert s["complete"]
    assert _kind(s, "reference_sender") == 10 and _kind(s, "radio_sender") == 10


def test_a_flood_of_references_for_far_future_ticks_does_not_slow_real_time(attacked):
    s, sent = attacked
    assert _kind(s, "reference_tick") == sent["flood"] == 50_000
    # the world's CPU, not the wall clock (a loaded machine slows any real-time run): the whole
    # flight under its simulated time, so one core keeps real time; the flood once held the
    # world at 0.09x real time, busy all the while (over 10 s of CPU per simulated second)
    assert s["world_cpu_s"] < s["sim_time_s"], (s["world_cpu_s"], s["sim_time_s"])
