"""Fault injection through the real process graph: every fault kind, hostile input, crashes."""

import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from conftest import COARSE_TERRAIN, processes_mentioning, read_summary, wait_flocking, wait_for, zswarm

pytestmark = pytest.mark.integration


def _events(s, kind, detail=""):
    return [e for e in s["events"] if e["kind"] == kind and detail in e["detail"]]


def _first(s, kind, detail=""):
    ev = _events(s, kind, detail)
    assert ev, f"no {kind} event with {detail!r}: {s['events']}"
    return ev[0]["t"]


def _survivors(run_dir):
    endpoint = json.loads((run_dir / "scenario.json").read_text())["endpoint"]
    return sorted(set(processes_mentioning(str(run_dir)) + processes_mentioning(endpoint)))


def test_agent_faults_and_radio_faults_in_one_flight(run_dir):
    faults = [
        "t=12 kill agent=1",
        "t=24 respawn agent=1",
        "t=14 freeze agent=2 duration=3",
        "t=12 partition groups=0,1|2,3",
        "t=16 heal",
        "t=18 degrade loss=0.6 duration=3",
        "t=20 gnss-outage agent=3 duration=2",
        "t=27 gnss-jump agent=0 dx=3 duration=2",
        "t=30 gust speed=6 direction_deg=90 duration=3",
    ]
    args = ["run", "-n", 4, "--duration", 36, "--hover", 2, "--tick-timeout", 1, "--out", run_dir, "-q", *COARSE_TERRAIN]
    for f in faults:
        args += ["--fault", f]
    res = zswarm(*args)
    assert res.returncode == 0, res.stderr
    s = read_summary(run_dir)
    assert s["complete"] and s["collisions"] == 0
    # every scripted fault is an event with its sim time
    for what in (
        "kill agent=1",
        "respawn agent=1",
        "freeze agent=2",
        "thaw agent-2",
        "partition",
        "heal",
        "degrade",
        "gnss-outage",
        "gnss-jump",
        "gust",
    ):
        assert _events(s, "fault", what), what
    # the killed agent's UAV hovered, then landed; the respawned agent flew it again
    t_kill = _first(s, "fault", "kill agent=1")
    t_hover = _first(s, "failsafe_hover", "agent 1")
    t_land = _first(s, "failsafe_land", "agent 1")
    assert t_kill <= t_hover <= t_kill + 2.0
    assert t_land == pytest.approx(t_hover + 5.0, abs=0.3)  # the 5 s default
    assert _first(s, "landed", "agent 1") > t_land
    t_respawn = _first(s, "fault", "respawn agent=1")
    assert _first(s, "recovering", "agent 1") > t_respawn
    assert _first(s, "agent_resumed", "agent 1") > t_respawn
    assert s["control_final"]["1"] == "agent" and 1 not in s["landed_agents"]
    assert len(s["processes"]["agent-1"]) == 2  # two processes flew agent 1
    # the frozen agent's UAV hovered and was taken over again after the thaw
    assert _first(s, "failsafe_hover", "agent 2") >= _first(s, "fault", "freeze agent=2")
    assert _first(s, "agent_resumed", "agent 2") >= _first(s, "fault", "thaw agent-2")
    assert not _events(s, "failsafe_land", "agent 2")
    # the GNSS outage and the jump ended when they should
    assert _first(s, "fault_end", "gnss-outage") == pytest.approx(_first(s, "fault", "gnss-outage") + 2.0, abs=0.21)
    assert _first(s, "fault_end", "gnss-jump") == pytest.approx(_first(s, "fault", "gnss-jump") + 2.0, abs=0.21)
    # the partition and the degraded link lost packets that the default link would not
    assert s["radio_loss_measured"] > 0.05
    # the events are in metrics.csv too, at their tick
    text = (run_dir / "metrics.csv").read_text()
    assert "failsafe_hover:agent 1" in text and "fault:partition" in text


def test_router_restart_agents_reconnect(run_dir):
    # back in ~2.5 s of sim time (16.6 s here): flocking to 30.8 s leaves 14 s to fly on after it
    res = zswarm(
        "run", "-n", 3, "--duration", 24, "--hover", 2, "--fault", "t=14 router-restart down=2", "--out", run_dir, "-q",
        *COARSE_TERRAIN,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    s = read_summary(run_dir)
    assert s["complete"]
    t_kill = _first(s, "fault", "kill router")
    assert len(_events(s, "agent_lost")) == 3
    assert _first(s, "fault", "router restarted") >= t_kill + 2.0
    # every agent came back over the new router and flew its UAV again
    for i in range(3):
        assert _first(s, "agent_alive", f"agent {i}") > t_kill
        assert _first(s, "agent_resumed", f"agent {i}") > t_kill
    assert len(s["processes"]["router"]) == 2
    assert s["agent_exit_codes"] == {f"agent-{i}": 0 for i in range(3)}
    # each agent said both: the router lost, then back (it said only the first before)
    for i in range(3):
        log = (run_dir / "logs" / f"agent-{i}.log").read_text()
        assert "router lost" in log and "router back after" in log
        assert log.index("router lost") < log.index("router back after")


def test_uvdar_camera_failure_blinds_one_agent(run_dir):
    res = zswarm(
        "run",
        "-n",
        3,
        "--sensing",
        "uvdar",
        "--duration",
        12,
        "--hover",
        1,
        "--fault",
        "t=8 camera-fail agent=0 duration=30",
        "--out",
        run_dir,
        "-q",
        *COARSE_TERRAIN,
    )
    assert res.returncode == 0, res.stderr
    s = read_summary(run_dir)
    by = s["uvdar_detections_by_agent"]
    assert by[0] < 0.6 * min(by[1], by[2])  # blind from t = 8 s on, the others see all along
    assert _events(s, "fault", "camera-fail")


def _hostile_payloads(rng, make, own: int, other: int):
    """Payloads that must all be rejected by the decoder of the kind ``make`` builds.

    make(sender, x) builds a valid message from ``sender`` whose first coordinate is x."""
    valid = make(own, 1.0)
    out = []
    for _ in range(120):
        out.append(rng.integers(0, 256, int(rng.integers(0, 200)), dtype=np.uint8).tobytes())  # random bytes
    for _ in range(20):
        out.append(valid[: int(rng.integers(0, len(valid)))])  # truncated
        out.append(valid + rng.integers(0, 256, int(rng.integers(1, 5000)), dtype=np.uint8).tobytes())  # oversized
    wrong_version = bytearray(valid)
    wrong_version[2] ^= 0x7F
    out += [bytes(wrong_version)] * 10
    out += [make(own, x) for x in (np.nan, np.inf, -np.inf, 1e300)] * 5  # NaN, inf, huge values
    out += [make(other, 1.0)] * 10  # another agent's id
    return out


def test_fuzz_every_subscribed_key_during_a_live_run(run_dir):
    import zenoh

    from zswarm.sensors.registry import frame
    from zswarm.wire import keys
    from zswarm.wire.messages import (
        DET_DTYPE,
        RX_DTYPE,
        Detections,
        Phase,
        RadioDelivery,
        RadioPacket,
        Reference,
    )
    from zswarm.wire.session import open_client

    n = 3
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "zswarm.cli.main",
            "run",
            "-n",
            str(n),
            "--pace",
            "realtime",
            "--duration",
            "14",
            "--hover",
            "1",
            "--out",
            str(run_dir),
            "-q",
            *COARSE_TERRAIN,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    rng = np.random.default_rng(42)
    expected = {"world": 0, **{f"agent-{i}": 0 for i in range(n)}}
    try:
        wait_flocking(run_dir, proc)
        sc = json.loads((run_dir / "scenario.json").read_text())
        run = sc["run_id"]
        with open_client(sc["endpoint"]) as session:

            def put(key, payloads, owner):
                pub = session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)
                for b in payloads:
                    pub.put(b)
                pub.undeclare()
                for who in [owner] if isinstance(owner, str) else owner or ():
                    expected[who] += len(payloads)

            def sensors(k, x):
                return frame(k, 1, 1.0, Phase.FLOCK, position=(x, 2.0, 5.0), height_above_ground=5.0).encode()

            def delivery(k, x):
                rx = np.zeros(1, RX_DTYPE)
                rx["position"] = [[x, 0.0, 0.0]]
                return RadioDelivery(k, 1, 1.0, rx).encode()

            def detections(k, x):
                d = np.zeros(1, DET_DTYPE)
                d["position"] = [[x, 0.0, 0.0]]
                return Detections(k, 1, 1.0, d).encode()

            def reference(k, x):
                return Reference(k, 1, 1.0, (x, 2.0, 5.0), 0.0).encode()

            def packet(k, x):
                return RadioPacket(k, 1, 1.0, (x, 2.0, 5.0), (0.0, 0.0, 0.0), 0.0).encode()

            for i in range(n):
                j = (i + 1) % n
                put(keys.sensors(run, i), _hostile_payloads(rng, sensors, i, j), f"agent-{i}")
                put(keys.radio_rx(run, i), _hostile_payloads(rng, delivery, i, j), f"agent-{i}")
                put(keys.uvdar(run, i), _hostile_payloads(rng, detections, i, j), f"agent-{i}")
                # agent i's one subscriber covers its key space, but its reference key is not
                # an input: what comes there is the world's to judge, counted once
                put(keys.reference(run, i), _hostile_payloads(rng, reference, i, j), "world")
                put(keys.radio_tx(run, i), _hostile_payloads(rng, packet, i, j), "world")
                # another run's keys reach nobody of this run
                put(keys.sensors("someotherrun", i), _hostile_payloads(rng, sensors, i, j), None)
            # references that decode but answer a frame of long ago (tick 1): refused as late
            put(keys.reference(run, 0), [Reference(0, 1, 1.0, (9.0e4, 0.0, 5.0), 0.0).encode()] * 5, "world")
            # liveliness tokens for agents that do not exist
            tokens = [session.liveliness().declare_token(keys.alive(run, "agent", k)) for k in ("99", "x")]
            time.sleep(1.0)
            for tok in tokens:
                tok.undeclare()
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    s = read_summary(run_dir)
    assert s["complete"] and s["agent_exit_codes"] == {f"agent-{i}": 0 for i in range(n)}
    total = sum(expected.values())
    assert total > 3000
    assert s["rejected_by_process"] == expected
    assert s["rejected_messages"] == total
    assert s["rejected_by_kind"]["reference_late"] == 5
    # one line per kind, rate-limited: far fewer log lines than rejections
    lines = sum(p.read_text().count("rejected") for p in (run_dir / "logs").glob("*.log"))
    assert lines < 100
    rows = (run_dir / "metrics.csv").read_text().splitlines()
    assert rows[-1].split(",")[7] == str(n)  # nobody crashed, nobody was added


def test_kill_9_of_the_router_is_reported_and_leaves_no_orphans(run_dir):
    proc = subprocess.Popen(
        [sys.executable, "-m", "zswarm.cli.main", "run", "-n", "3", "--duration", "120", "--out", str(run_dir), "-q"]
        + list(COARSE_TERRAIN),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        wait_flocking(run_dir, proc)
        endpoint = json.loads((run_dir / "scenario.json").read_text())["endpoint"]
        router = [p for p in processes_mentioning(endpoint) if "router" in open(f"/proc/{p}/cmdline").read().split("\0")]
        assert len(router) == 1
        subprocess.run(["kill", "-9", str(router[0])], check=True)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1 and "router died" in err
    assert wait_for(lambda: _survivors(run_dir) == [], 15)
    assert len((run_dir / "metrics.csv").read_text().splitlines()) > 10


def _ctrl_c_as_on_a_terminal() -> None:
    # a test suite started in the background (`cmd &`, nohup) inherits SIGINT ignored, and
    # Python then keeps ignoring it: give the launcher the terminal's default (Python
    # turns that into KeyboardInterrupt at start-up)
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_during_start_up_leaves_no_orphans(run_dir):
    proc = subprocess.Popen(
        [sys.executable, "-m", "zswarm.cli.main", "run", "-n", "4", "--out", str(run_dir), "-q"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_ctrl_c_as_on_a_terminal,
    )
    try:
        assert wait_for(lambda: (run_dir / "scenario.json").exists() and len(processes_mentioning(str(run_dir))) >= 3, 30)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130 and "interrupted" in err
    assert wait_for(lambda: _survivors(run_dir) == [], 15)


def test_bad_fault_specs_are_one_line_exit_2(tmp_path):
    for spec, needle in (
        ("t=3 explode agent=1", "faults[0].action"),
        ("t=3 kill", "needs agent"),
        ("t=3 kill agent=77", "faults[0].agent"),
        ("t=x kill agent=1", "t: expected a number"),
    ):
        res = zswarm("run", "-n", 4, "--fault", spec, "--out", tmp_path / "never")
        assert res.returncode == 2, spec
        assert len(res.stderr.strip().splitlines()) == 1 and needle in res.stderr, res.stderr


def test_every_fault_kind_is_carried_out_by_exactly_the_side_it_names():
    """Each kind of the tagged union: exactly one of the world and the launcher handles it,
    and it is the one its ``by`` names (a kind neither knows would do nothing, silently)."""
    from zswarm.config import FAULT_TYPES
    from zswarm.launch import process_faults
    from zswarm.world import faults as world_faults

    for cls in FAULT_TYPES:
        tag = cls.__struct_config__.tag
        sides = {
            side for side, handled in (("world", world_faults.HANDLED), ("launcher", process_faults.HANDLED)) if tag in handled
        }
        assert sides == {cls.by}, f"{tag}: carried out by {sides or 'nobody'}, names {cls.by}"
    assert world_faults.HANDLED | process_faults.HANDLED == {c.__struct_config__.tag for c in FAULT_TYPES}


def test_the_fault_kinds_are_listed_once():
    """config/faults.py names each kind once outside its class (the tagged union); the
    tuple and the action table follow it, and every kind defined there is in it."""
    import ast
    import inspect

    from zswarm.config import FAULT_TYPES, FAULTS_BY_ACTION, faults

    tree = ast.parse(inspect.getsource(faults))
    kinds = [n.name for n in tree.body if isinstance(n, ast.ClassDef) and n.name != "_FaultBase"]
    uses = [n.id for n in ast.walk(tree) if isinstance(n, ast.Name) and n.id in kinds]
    assert sorted(uses) == sorted(kinds), "a fault kind is listed twice (or not at all) in config/faults.py"
    assert [c.__name__ for c in FAULT_TYPES] == kinds and list(FAULTS_BY_ACTION.values()) == list(FAULT_TYPES)


def test_a_fault_given_to_the_side_that_does_not_carry_it_out_is_a_scenario_error():
    from zswarm.config import Gust, Kill, ScenarioError
    from zswarm.launch import process_faults
    from zswarm.world import faults as world_faults

    with pytest.raises(ScenarioError, match="the world does not carry out 'kill agent=1'"):
        world_faults.check_handled([Kill(t=1.0, agent=1)])
    with pytest.raises(ScenarioError, match="the launcher does not carry out 'gust"):
        process_faults.check_handled([Gust(t=1.0, speed=3.0)])
