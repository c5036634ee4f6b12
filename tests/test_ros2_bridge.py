"""The ROS 2 bridge: its pure parts (the truth message, the command checks, the world's
command gate) and a real run seen and flown through rmw_zenoh's key expressions by plain
Zenoh sessions, as a ROS 2 node on rmw_zenoh would see and fly it (no ROS 2 here)."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags")

from zswarm.config import Scenario  # noqa: E402
from zswarm.launch.inprocess import run_inprocess  # noqa: E402
from zswarm.launch.ros2bridge import KnownPublishers, command_reference  # noqa: E402
from zswarm.ros2 import messages as msgs  # noqa: E402
from zswarm.ros2 import rmw  # noqa: E402
from zswarm.wire.messages import TRUTH_DTYPE, DecodeError, Phase, Reference, Truth, decode_truth  # noqa: E402

ZID = "1f2e3d4c5b6a79880123456789abcdef"
TOPIC = "/uav0/cmd_reference"


def _pub_token(zid: str = ZID, topic: str = TOPIC, entity: int = 5) -> str:
    return rmw.publisher_token(
        0, zid, 0, entity, "commander", topic, msgs.POSE_STAMPED, msgs.type_hash(msgs.POSE_STAMPED)
    )  # fmt: skip


# -- pure parts ---------------------------------------------------------------------------


def test_truth_round_trip_and_rejects():
    st = np.zeros(3, dtype=TRUTH_DTYPE)
    st["position"] = [[1, 2, 3], [4, 5, 6], [-7, 8, 9.5]]
    st["quaternion"] = [0, 0, 0, 1]
    st["velocity"][1] = [0.5, -0.25, 0]
    st["flying"] = [1, 0, 1]
    t = decode_truth(Truth(12, 2.4, 0.75, st).encode())
    assert (t.tick, t.t, t.order) == (12, 2.4, 0.75)
    assert np.array_equal(t.states, st)
    assert math.isnan(decode_truth(Truth(0, 0.0, math.nan, st).encode()).order)
    bad = st.copy()
    bad["position"][0, 0] = np.nan
    with pytest.raises(DecodeError):
        decode_truth(Truth(1, 0.2, 0.5, bad).encode())
    with pytest.raises(DecodeError):
        decode_truth(Truth(1, 0.2, 0.5, st).encode()[:-1])  # truncated
    with pytest.raises(DecodeError):
        decode_truth(Truth(1, 0.2, 1.5, st).encode())  # no order above 1


def _sample(seq: int, gid: bytes, position=(1.0, 2.0, 3.0), yaw=0.5, frame="world") -> tuple[bytes, bytes]:
    return msgs.pose_stamped(3.0, position, yaw, frame_id=frame), rmw.attachment(seq, 1_700_000_000_000_000_000, gid)


def test_command_reference_checks_every_sample():
    known = KnownPublishers(0, {TOPIC: 0})
    token = _pub_token()
    gid = rmw.entity_gid(token)
    payload, att = _sample(1, gid)
    assert command_reference(0, payload, att, known) == (None, "unknown_publisher")  # no token seen yet
    known.update(token, alive=True)
    ref, why = command_reference(0, payload, att, known)
    assert why is None and isinstance(ref, Reference)
    assert ref.sender == 0 and ref.position == (1.0, 2.0, 3.0) and ref.heading == pytest.approx(0.5)
    assert command_reference(0, payload, att, known) == (None, "stale")  # the same sequence number again
    assert command_reference(0, *_sample(2, gid), known)[1] is None
    assert command_reference(0, payload, None, known) == (None, "malformed_attachment")
    assert command_reference(0, payload, att[:20], known) == (None, "malformed_attachment")
    assert command_reference(0, payload[:10], rmw.attachment(3, 0, gid), known) == (None, "bad_message")
    assert command_reference(0, *_sample(4, gid, frame="map"), known) == (None, "wrong_frame")
    assert command_reference(1, *_sample(5, gid), known) == (None, "unknown_publisher")  # publishes UAV 0's topic, not 1's
    # a token for another topic, another domain or another type makes nobody known
    for other in (
        _pub_token(topic="/uav1/cmd_reference", entity=6),
        rmw.publisher_token(3, ZID, 0, 7, "c", TOPIC, msgs.POSE_STAMPED, msgs.type_hash(msgs.POSE_STAMPED)),
        rmw.publisher_token(0, ZID, 0, 8, "c", TOPIC, msgs.FLOAT64, msgs.type_hash(msgs.FLOAT64)),
    ):
        known.update(other, alive=True)
        assert command_reference(0, *_sample(1, rmw.entity_gid(other)), known) == (None, "unknown_publisher")
    known.update(token, alive=False)  # the publisher left
    assert command_reference(0, *_sample(9, gid), known) == (None, "unknown_publisher")


@pytest.mark.integration
def test_world_takes_commands_only_for_external_uavs_once_per_period():
    """In process: UAV 0 flown from outside goes where the commands say; UAV 1's agent flies it."""
    sc = Scenario.load(None, agents=2, seed=3, duration_s=12.0, hover_s=1.0, record=False, external_control=(0,))
    seen: dict = {}

    def on_tick(core, link, row):
        if core.phase != Phase.FLOCK:
            return
        if "target" not in seen:
            p = core.swarm.state.position[0]
            seen["start"] = p.copy()
            seen["target"] = p + np.array([0.0, 6.0, 0.0])
        target = tuple(float(x) for x in seen["target"])
        if "first" not in seen:
            seen["first"] = True
            assert not core.apply_command(Reference(0, 0, core.t, (1e4, 0.0, 3.0), 0.0))  # off the terrain
        assert core.apply_command(Reference(0, 0, core.t, target, 0.0))
        assert not core.apply_command(Reference(0, 0, core.t, target, 0.0))  # twice in one period
        assert not core.apply_command(Reference(1, 0, core.t, target, 0.0))  # UAV 1 is its agent's
        seen["end"] = core.swarm.state.position[0].copy()

    core, s = run_inprocess(sc, on_tick=on_tick)
    assert s.external_control == [0] and s.commands_applied and s.commands_applied > 20
    assert s.commands_rejected == {"out_of_bounds": 1, "rate": s.commands_applied, "not_external": s.commands_applied}
    assert np.linalg.norm(seen["start"] - seen["target"]) == pytest.approx(6.0)
    assert np.linalg.norm(seen["end"] - seen["target"]) < 1.5  # flown there


def test_external_control_ids_are_checked():
    with pytest.raises(Exception, match="external_control"):
        Scenario.load(None, agents=3, external_control=(3,))
    with pytest.raises(Exception, match="twice"):
        Scenario.load(None, agents=3, external_control=(1, 1))


# -- the process graph ---------------------------------------------------------------------


@pytest.mark.integration
def test_a_run_seen_and_flown_over_rmw_zenoh(tmp_path: Path):
    """``zswarm run --ros2 --ros2-control 0``: a plain Zenoh subscriber on rmw_zenoh's Odometry
    key decodes UAVs' odometry with rmw_zenoh's attachment; a plain publisher with a token and a
    valid attachment on ``/uav0/cmd_reference`` moves UAV 0; a malformed attachment and an
    unknown publisher are counted and dropped."""
    import zenoh

    from zswarm.wire.session import open_client

    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "zswarm.cli.main", "run", "-n", "2", "--seed", "2", "--pace", "realtime"]
    cmd += ["--duration", "11", "--hover", "1", "--no-record", "-q", "--out", str(out), "--ros2", "--ros2-control", "0"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env={**os.environ})
    try:
        deadline = time.monotonic() + 60
        while not (out / "scenario.json").exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        sc = json.loads((out / "scenario.json").read_text())
        odom_key = rmw.topic_key(0, "/uav0/odom", msgs.ODOMETRY, msgs.type_hash(msgs.ODOMETRY))
        cmd_key = rmw.topic_key(0, TOPIC, msgs.POSE_STAMPED, msgs.type_hash(msgs.POSE_STAMPED))
        odoms: list[tuple[object, tuple[int, int, bytes]]] = []
        ts = msgs.typestore()

        def on_odom(sample: zenoh.Sample) -> None:
            att = sample.attachment
            odoms.append((ts.deserialize_cdr(sample.payload.to_bytes(), msgs.ODOMETRY), rmw.parse_attachment(att.to_bytes())))

        with open_client([sc["endpoint"]]) as s:
            sub = s.declare_subscriber(odom_key, on_odom)
            zid = str(s.zid())
            token = _pub_token(zid=zid)
            live = s.liveliness().declare_token(token)
            pub = s.declare_publisher(cmd_key)
            gid = rmw.entity_gid(token)
            target = None
            nodes: list[str] = []
            seq = 0
            t_end = time.monotonic() + 90
            while proc.poll() is None and time.monotonic() < t_end:
                time.sleep(0.3)
                if not odoms:
                    continue
                pose = odoms[-1][0].pose.pose.position
                if target is None and pose.z > 1.5:  # airborne: a point 5 m to its left
                    target = (pose.x, pose.y + 5.0, pose.z)
                    start = (pose.x, pose.y, pose.z)
                    # the ROS graph as rmw_zenoh's graph cache reads it: every token of domain 0
                    nodes = [str(r.ok.key_expr) for r in s.liveliness().get(f"{rmw.ADMIN_SPACE}/0/**", timeout=2.0) if r.ok]
                if target is None:
                    continue
                seq += 1
                pub.put(
                    msgs.pose_stamped(0.0, target, 0.0, frame_id="world"), attachment=rmw.attachment(seq, time.time_ns(), gid)
                )
                if seq == 3:
                    pub.put(msgs.pose_stamped(0.0, target, 0.0, frame_id="world"), attachment=b"\x01\x02")
                    pub.put(
                        msgs.pose_stamped(0.0, target, 0.0, frame_id="world"),
                        attachment=rmw.attachment(1, time.time_ns(), bytes(16)),  # nobody's GID
                    )
            sub.undeclare()
            live.undeclare()
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    # the odometry: rmw_zenoh's attachment, numbered from 1, the bridge's GID; frames as documented
    assert len(odoms) > 20
    seqs = [a[0] for _, a in odoms]
    assert seqs[0] == 1 and seqs == sorted(seqs)
    assert len({a[2] for _, a in odoms}) == 1
    first = odoms[0][0]
    assert first.header.frame_id == "world" and first.child_frame_id == "uav0"
    # UAV 0 flew to where ROS asked
    assert target is not None
    end = odoms[-1][0].pose.pose.position
    assert math.dist(start, target) == pytest.approx(5.0)
    assert math.dist((end.x, end.y, end.z), target) < 1.5
    assert summary["commands_applied"] >= 5 and summary["external_control"] == [0]
    bridge = summary["ros2_bridge"]
    assert bridge["exit_code"] == 0
    assert bridge["commands_dropped"] == {"malformed_attachment": 1, "unknown_publisher": 1}
    # every valid sample is relayed (but the last few, sent while the run was ending), and the
    # world took at most one per control period of them
    assert seq - 5 <= bridge["commands_forwarded"] <= seq
    assert summary["commands_applied"] <= bridge["commands_forwarded"]
    assert bridge["published"]["odom"] > 0 and bridge["published"]["tf"] > 0 and bridge["published"]["clock"] > 0
    # the ROS graph: the bridge's node, its publishers and its cmd_reference subscription
    tokens = [rmw.parse_token(k) for k in nodes if k.split("/")[2] != zid]
    kinds = {(t.kind, t.topic) for t in tokens if t.node == "zswarm_bridge"}
    assert (rmw.NODE, None) in kinds and (rmw.PUBLISHER, "/uav0/odom") in kinds and (rmw.PUBLISHER, "/tf") in kinds
    assert (
        (rmw.PUBLISHER, "/clock") in kinds and (rmw.SUBSCRIPTION, TOPIC) in kinds and (rmw.PUBLISHER, "/uav1/reference") in kinds
    )


@pytest.mark.integration
def test_run_rejects_ros2_flags_without_ros2():
    res = subprocess.run(
        [sys.executable, "-m", "zswarm.cli.main", "run", "-n", "2", "--ros2-control", "0"], capture_output=True, text=True
    )
    assert res.returncode == 2 and "need --ros2" in res.stderr and "Traceback" not in res.stderr
