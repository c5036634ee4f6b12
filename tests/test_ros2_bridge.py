"""The ROS 2 bridge: its pure parts (the truth message, the command checks, the world's
command gate) and a real run seen and flown through rmw_zenoh's key expressions by plain
Zenoh sessions, as a ROS 2 node on rmw_zenoh would see and fly it (no ROS 2 here)."""

from __future__ import annotations

import json
import math
import struct
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("rosbags")

from zswarm.config import Scenario  # noqa: E402
from zswarm.launch import ros2bridge as rb  # noqa: E402
from zswarm.launch.inprocess import run_inprocess  # noqa: E402
from zswarm.launch.ros2bridge import KnownPublishers, command_reference  # noqa: E402
from zswarm.ros2 import messages as msgs  # noqa: E402
from zswarm.ros2 import rmw  # noqa: E402
from zswarm.wire.messages import (  # noqa: E402
    TRUTH_DTYPE,
    DecodeError,
    Phase,
    Reference,
    Truth,
    decode_reference,
    decode_truth,
)

from conftest import COARSE_TERRAIN, require  # noqa: E402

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


def test_any_publisher_with_rmw_zenohs_attachment_is_taken_by_default():
    """rmw_zenoh's own subscription takes any sample with an attachment: so does the bridge
    without strict publishers (zenoh-ros2-sdk: uuid4 GIDs, numbers from 0, no token needed)."""
    uuid_gid = bytes(range(16))
    payload = msgs.pose_stamped(3.0, (1.0, 2.0, 3.0), 0.5, frame_id="world")
    for seq in (0, 0, 7, 3):  # numbered from 0, repeated, out of order: all taken
        # zenoh-ros2-sdk's publisher.py _create_attachment: <Q seq, <Q stamp, B len, the GID
        sdk_att = struct.pack("<QQB", seq, 1_700_000_000_000_000_000, 16) + uuid_gid
        ref, why = command_reference(0, payload, sdk_att)
        assert why is None and ref is not None and ref.position == (1.0, 2.0, 3.0)
    payload, att = _sample(1, uuid_gid)
    assert command_reference(0, payload, None) == (None, "malformed_attachment")  # no attachment
    assert command_reference(0, payload, att[:32]) == (None, "malformed_attachment")
    assert command_reference(0, payload, att + b"\x00") == (None, "malformed_attachment")
    assert command_reference(0, payload, att[:16] + b"\x0f" + att[17:]) == (None, "malformed_attachment")  # not 16 bytes of GID
    assert command_reference(0, *_sample(1, uuid_gid, frame="")) == (None, "wrong_frame")  # docs/ros2.md: only "world"
    assert command_reference(0, *_sample(1, uuid_gid, frame="map")) == (None, "wrong_frame")


def test_a_sample_too_large_is_refused_before_anything_else():
    payload, att = _sample(1, bytes(16))
    big = payload + bytes(rb.MAX_COMMAND_BYTES)  # a valid PoseStamped and trailing junk, over the cap
    assert rb.check_command(0, big, att).why == "too_large"
    assert rb.check_command(0, big, None).why == "too_large"  # the size first: no attachment looked at
    long_frame = msgs.pose_stamped(3.0, (1.0, 2.0, 3.0), 0.0, frame_id="w" * 900)
    assert len(long_frame) <= rb.MAX_COMMAND_BYTES
    assert rb.check_command(0, long_frame, att).why == "wrong_frame"  # under the cap: decoded (and its frame refused)
    with pytest.raises(ValueError, match="larger than"):
        msgs.decode_pose_stamped(big)


def test_strict_publishers_are_checked_before_the_payload_is_decoded():
    known = KnownPublishers(0, {TOPIC: 0})
    garbage = b"\x00\x01\x00\x00" + bytes(8)  # not a PoseStamped
    att = rmw.attachment(1, 0, bytes(16))
    assert rb.check_command(0, garbage, att, known).why == "unknown_publisher"  # not "bad_message": never decoded
    assert rb.check_command(0, garbage, att).why == "bad_message"  # without strict publishers it is decoded


def test_strict_publishers_know_the_14_part_tokens_of_newer_rmw_zenoh():
    """rmw_zenoh 0.10.5/0.12.0 append ``backends:cpu:`` to a Buffer-aware publisher's token;
    its GID is the hash of the whole 14-part token."""
    known = KnownPublishers(0, {TOPIC: 0})
    token = rmw.publisher_token(
        0, ZID, 0, 5, "commander", TOPIC, msgs.POSE_STAMPED, msgs.type_hash(msgs.POSE_STAMPED), backends={"cpu": ""}
    )
    assert token.endswith("/backends:cpu:") and len(token.split("/")) == 14
    known.update(token, alive=True)
    gid = rmw.entity_gid(token)
    assert gid != rmw.entity_gid(token.rsplit("/", 1)[0])
    assert command_reference(0, *_sample(1, gid), known)[1] is None
    assert command_reference(0, *_sample(1, rmw.entity_gid(token.rsplit("/", 1)[0])), known)[1] == "unknown_publisher"


def test_wall_clock_and_zero_stamps_mean_now():
    assert rb.command_time(0.0, 42.4) == (42.4, "zero")
    assert rb.command_time(1_700_000_000.25, 42.4) == (42.4, "wall_clock")  # a node not on sim time
    assert rb.command_time(rb.WALL_CLOCK_STAMP_S, 42.4) == (42.4, "wall_clock")
    assert rb.command_time(rb.WALL_CLOCK_STAMP_S - 1.0, 42.4) == (rb.WALL_CLOCK_STAMP_S - 1.0, None)  # sim time, as sent
    assert rb.command_time(41.8, 42.4) == (41.8, None)
    assert rb.command_time(-3.0, 42.4) == (0.0, None)
    # through the check: the world gets "now", in range for its decoder
    wall = msgs.pose_stamped(1_700_000_000.0, (1.0, 2.0, 3.0), 0.0, frame_id="world")
    c = rb.check_command(0, wall, rmw.attachment(1, 0, bytes(16)), now=17.2)
    assert c.ref is not None and c.ref.t == 17.2 and c.restamped == "wall_clock"
    assert decode_reference(c.ref.encode()).t == 17.2


@pytest.mark.integration
def test_the_latest_command_of_a_period_wins():
    """In process: several commands for UAV 0 in one control period: the last one is flown,
    the earlier ones are counted as superseded; the agent's own reference is not shown as UAV
    0's reference (the world ignores it)."""
    sc = Scenario.load(None, agents=2, seed=3, duration_s=8.0, hover_s=1.0, record=False, external_control=(0,))
    seen: dict = {}

    def on_tick(core, link, row):
        if core.phase != Phase.FLOCK:
            return
        p = core.swarm.state.position[0]
        if "target" not in seen:
            seen["target"] = p + np.array([0.0, 4.0, 0.0])
            seen["decoy"] = p + np.array([0.0, -4.0, 0.0])
        decoy, target = (tuple(float(x) for x in seen[k]) for k in ("decoy", "target"))
        batch = [Reference(0, 0, core.t, decoy, 0.0), Reference(0, 0, core.t, decoy, 0.0), Reference(0, 0, core.t, target, 0.0)]
        assert core.apply_commands(batch) == 1
        assert tuple(core.reference[0]) == target  # what UAV 0 flies, not its agent's reference
        seen["end"] = p.copy()

    core, s = run_inprocess(sc, on_tick=on_tick)
    assert s.commands_applied and s.commands_applied > 10
    assert s.commands_rejected == {"superseded": 2 * s.commands_applied}
    assert np.linalg.norm(seen["end"] - seen["target"]) < 1.5  # flown to the latest, never to the decoy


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


class RmwNode:
    """A ROS 2 node as rmw_zenoh spells one, from a plain Zenoh session on the run's router:
    a subscription to ``/uav0/odom`` (each Odometry decoded, with the wall time it came and its
    rmw_zenoh attachment) and a publisher on ``/uav0/cmd_reference`` (its liveliness token,
    GID = XXH3(token), sequence numbers from 1)."""

    def __init__(self, endpoint: str):
        from zswarm.wire.session import open_client

        self.ts = msgs.typestore()
        self.odoms: list[tuple[float, Any, tuple[int, int, bytes]]] = []  # (wall time received, Odometry, attachment)
        self.session: Any = open_client([endpoint])
        self.zid = str(self.session.zid())
        odom_key = rmw.topic_key(0, "/uav0/odom", msgs.ODOMETRY, msgs.type_hash(msgs.ODOMETRY))
        self.cmd_key = rmw.topic_key(0, TOPIC, msgs.POSE_STAMPED, msgs.type_hash(msgs.POSE_STAMPED))
        self._sub = self.session.declare_subscriber(odom_key, self._on_odom)
        token = _pub_token(zid=self.zid)
        self._live = self.session.liveliness().declare_token(token)
        self.pub = self.session.declare_publisher(self.cmd_key)
        self.gid = rmw.entity_gid(token)
        self.seq = 0  # the last sequence number sent

    def _on_odom(self, sample) -> None:
        att = sample.attachment
        m = self.ts.deserialize_cdr(sample.payload.to_bytes(), msgs.ODOMETRY)
        self.odoms.append((time.monotonic(), m, rmw.parse_attachment(att.to_bytes())))

    def command(self, t_sim: float, target) -> None:
        """A PoseStamped to ``target`` (world frame, stamped ``t_sim``; 0: "now") with rmw_zenoh's
        attachment and the next sequence number."""
        self.seq += 1
        attachment = rmw.attachment(self.seq, time.time_ns(), self.gid)
        self.pub.put(msgs.pose_stamped(t_sim, target, 0.0, frame_id="world"), attachment=attachment)

    def close(self) -> None:
        if self.session is not None:
            self._sub.undeclare()
            self._live.undeclare()
            self.session.close()
            self.session = None


@pytest.fixture
def ros2_run(tmp_path: Path):
    """``start(*extra, duration=12.0, node=True) -> (proc, scenario.json, RmwNode | None)``:
    ``zswarm run --ros2 --ros2-control 0`` (2 UAVs, seed 2, real time, 1 s hover) with
    ``extra`` flags into ``tmp_path/run``, and (``node``) a plain rmw_zenoh node on its router.
    After the test the node is closed and a run still going is killed."""
    procs: list[subprocess.Popen] = []
    nodes: list[RmwNode] = []

    def start(*extra: str, duration: float = 12.0, node: bool = True):
        out = tmp_path / "run"
        cmd = [sys.executable, "-m", "zswarm.cli.main", "run", "-n", "2", "--seed", "2", "--pace", "realtime"]
        cmd += ["--duration", str(duration), "--hover", "1", "--no-record", "-q", "--out", str(out)]
        cmd += ["--ros2", "--ros2-control", "0", *COARSE_TERRAIN, *extra]  # not about the terrain
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        procs.append(proc)
        deadline = time.monotonic() + 60
        while not (out / "scenario.json").exists():
            if proc.poll() is not None or time.monotonic() > deadline:
                proc.kill()
                raise AssertionError(f"the run did not start: {proc.communicate()[1][-3000:]}")
            time.sleep(0.1)
        time.sleep(0.2)  # written whole
        sc = json.loads((out / "scenario.json").read_text())
        if node:
            nodes.append(RmwNode(sc["endpoint"]))
        return proc, sc, nodes[-1] if node else None

    yield start
    for n in nodes:
        n.close()
    for proc in procs:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


@pytest.mark.integration
def test_a_run_seen_and_flown_over_rmw_zenoh(tmp_path: Path, ros2_run):
    """``zswarm run --ros2 --ros2-control 0 --ros2-strict-publishers``: a plain Zenoh subscriber
    on rmw_zenoh's Odometry key decodes UAVs' odometry with rmw_zenoh's attachment; a plain
    publisher with a token and a valid attachment on ``/uav0/cmd_reference`` moves UAV 0; a
    malformed attachment, (strict) an unknown publisher and an 8 MiB sample are counted and dropped; its zero
    stamps are restamped "now" and counted."""
    import zenoh

    out = tmp_path / "run"
    proc, sc, node = ros2_run("--ros2-strict-publishers", duration=11)
    assert node is not None
    odoms = node.odoms
    target = None
    graph: list[str] = []  # the ROS graph's liveliness tokens
    seq_while_flying, seen_odoms = 0, 0  # the samples sent by the last odometry received (the world's last tick)
    t_end = time.monotonic() + 90
    while proc.poll() is None and time.monotonic() < t_end:
        time.sleep(0.3)
        if len(odoms) > seen_odoms:
            seen_odoms, seq_while_flying = len(odoms), node.seq
        if not odoms:
            continue
        pose = odoms[-1][1].pose.pose.position
        if target is None and pose.z > 1.5:  # airborne: a point 5 m to its left
            target = (pose.x, pose.y + 5.0, pose.z)
            start = (pose.x, pose.y, pose.z)
            # the ROS graph as rmw_zenoh's graph cache reads it: every token of domain 0
            graph = [str(r.ok.key_expr) for r in node.session.liveliness().get(f"{rmw.ADMIN_SPACE}/0/**", timeout=2.0) if r.ok]
        if target is None:
            continue
        node.command(0.0, target)
        if node.seq == 3:
            node.pub.put(msgs.pose_stamped(0.0, target, 0.0, frame_id="world"), attachment=b"\x01\x02")
            node.pub.put(
                msgs.pose_stamped(0.0, target, 0.0, frame_id="world"),
                attachment=rmw.attachment(1, time.time_ns(), bytes(16)),  # nobody's GID
            )
            # 8 MiB: refused from its length, never decoded (its attachment is rmw_zenoh's); sent
            # blocking, so that Zenoh does not drop it on the way when the machine is busy
            node.session.put(
                node.cmd_key,
                bytes(8 << 20),
                attachment=rmw.attachment(node.seq, time.time_ns(), node.gid),
                congestion_control=zenoh.CongestionControl.BLOCK,
            )
    node.close()
    seq, zid = node.seq, node.zid
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 0, stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    # the odometry: rmw_zenoh's attachment, numbered from 1, the bridge's GID; frames as documented
    assert len(odoms) > 20
    seqs = [a[0] for _, _, a in odoms]
    assert seqs[0] == 1 and seqs == sorted(seqs)
    assert len({a[2] for _, _, a in odoms}) == 1
    first = odoms[0][1]
    assert first.header.frame_id == "world" and first.child_frame_id == "uav0"
    # UAV 0 flew to where ROS asked
    assert target is not None
    end = odoms[-1][1].pose.pose.position
    assert math.dist(start, target) == pytest.approx(5.0)
    assert math.dist((end.x, end.y, end.z), target) < 1.5
    assert summary["commands_applied"] >= 5 and summary["external_control"] == [0]
    bridge = summary["ros2_bridge"]
    assert bridge["exit_code"] == 0
    assert bridge["commands_dropped"] == {"malformed_attachment": 1, "unknown_publisher": 1, "too_large": 1}
    assert bridge["strict_publishers"] is True
    assert bridge["commands_restamped"] == {"zero": bridge["commands_forwarded"]}  # stamped 0: "now"
    # every valid sample sent while the run flew is relayed (after its last tick the bridge
    # leaves), and the world took at most one per control period of them
    assert seq_while_flying - 2 <= bridge["commands_forwarded"] <= seq
    assert summary["commands_applied"] <= bridge["commands_forwarded"]
    assert bridge["published"]["odom"] > 0 and bridge["published"]["tf"] > 0 and bridge["published"]["clock"] > 0
    # the ROS graph: the bridge's node, its publishers and its cmd_reference subscription
    tokens = [rmw.parse_token(k) for k in graph if k.split("/")[2] != zid]
    kinds = {(t.kind, t.topic) for t in tokens if t.node == "zswarm_bridge"}
    assert (rmw.NODE, None) in kinds and (rmw.PUBLISHER, "/uav0/odom") in kinds and (rmw.PUBLISHER, "/tf") in kinds
    assert (
        (rmw.PUBLISHER, "/clock") in kinds and (rmw.SUBSCRIPTION, TOPIC) in kinds and (rmw.PUBLISHER, "/uav1/reference") in kinds
    )


@pytest.mark.integration
@pytest.mark.parametrize("flag", [["--ros2-control", "0"], ["--ros2-strict-publishers"]])
def test_run_rejects_ros2_flags_without_ros2(flag):
    res = subprocess.run([sys.executable, "-m", "zswarm.cli.main", "run", "-n", "2", *flag], capture_output=True, text=True)
    assert res.returncode == 2 and "need --ros2" in res.stderr and "Traceback" not in res.stderr


# -- a real ROS 2 client from PyPI: zenoh-ros2-sdk (ROBOTIS) ------------------------------

#: the message definitions zenoh-ros2-sdk reads (fields as in ros2/common_interfaces and
#: ros2/rcl_interfaces, Jazzy): by default it git-clones those repositories for them; here it
#: reads this folder instead (its MessageRegistry's messages_dir), so no network is needed
ROS_MSG_FILES = {
    "builtin_interfaces/msg/Time": "int32 sec\nuint32 nanosec\n",
    "std_msgs/msg/Header": "builtin_interfaces/Time stamp\nstring frame_id\n",
    "geometry_msgs/msg/Point": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/msg/Quaternion": "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
    "geometry_msgs/msg/Vector3": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/msg/Pose": "Point position\nQuaternion orientation\n",
    "geometry_msgs/msg/PoseStamped": "std_msgs/Header header\nPose pose\n",
    "geometry_msgs/msg/PoseWithCovariance": "Pose pose\nfloat64[36] covariance\n",
    "geometry_msgs/msg/Twist": "Vector3 linear\nVector3 angular\n",
    "geometry_msgs/msg/TwistWithCovariance": "Twist twist\nfloat64[36] covariance\n",
    "nav_msgs/msg/Odometry": (
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\n"
        "geometry_msgs/TwistWithCovariance twist\n"
    ),
}


def _ros2_sdk():
    """zenoh_ros2_sdk, or a one-line skip when it is not installed (pip install -e
    '.[ros2-test]'); a failure instead under ZSWARM_REQUIRE_TOOLS=1 (CI, which installs it)."""
    require("a UAV flown from zenoh-ros2-sdk (pip install -e '.[ros2-test]')", modules=("zenoh_ros2_sdk",))
    import zenoh_ros2_sdk

    return zenoh_ros2_sdk


@pytest.mark.integration
def test_a_uav_flown_from_zenoh_ros2_sdk(tmp_path: Path, ros2_run):
    """zenoh-ros2-sdk, a pure-Python ROS 2 client (uuid4 GIDs, sequence numbers from 0, wall-clock
    stamps: a node not on sim time), lists the bridge's topics as ``ros2 topic list`` would,
    subscribes to UAV 0's odometry and reference, and streams PoseStampeds at 50 Hz to
    ``/uav0/cmd_reference``: every one is relayed, restamped "now", the latest of each control
    period flown, and UAV 0 flies there; ``/uav0/reference`` shows that command."""
    sdk = _ros2_sdk()
    from zenoh_ros2_sdk import message_registry

    msg_dir = tmp_path / "msgs"
    for name, text in ROS_MSG_FILES.items():
        (msg_dir / f"{name}.msg").parent.mkdir(parents=True, exist_ok=True)
        (msg_dir / f"{name}.msg").write_text(text)
    message_registry._registry = None  # a registry of its own, on that folder
    sdk.get_registry(str(msg_dir))

    out = tmp_path / "run"
    proc, sc, _ = ros2_run(node=False)  # zenoh-ros2-sdk is the ROS side here
    host, port = sc["endpoint"].removeprefix("tcp/").rsplit(":", 1)
    where = {"router_ip": host, "router_port": int(port)}
    odoms: list = []
    refs: list = []
    topics: dict[str, list[str]] = {}
    sent, start, target = 0, None, None
    sent_while_flying, seen_odoms = 0, 0  # the commands sent by the last odometry received (the world's last tick)
    entities = []
    try:
        entities.append(sdk.ROS2Subscriber("/uav0/odom", "nav_msgs/msg/Odometry", odoms.append, node_name="watcher", **where))
        entities.append(sdk.ROS2Subscriber("/uav0/reference", msgs.POSE_STAMPED, refs.append, node_name="watcher", **where))
        pub = sdk.ROS2Publisher("/uav0/cmd_reference", msgs.POSE_STAMPED, node_name="commander", **where)
        entities.append(pub)
        cls = sdk.get_message_class
        Header, Stamp, Pose = cls("std_msgs/msg/Header"), cls("builtin_interfaces/msg/Time"), cls("geometry_msgs/msg/Pose")
        Point, Quaternion = cls("geometry_msgs/msg/Point"), cls("geometry_msgs/msg/Quaternion")
        t_end = time.monotonic() + 90
        while proc.poll() is None and time.monotonic() < t_end:
            time.sleep(0.02)  # 50 Hz
            if len(odoms) > seen_odoms:
                seen_odoms, sent_while_flying = len(odoms), sent
            if target is None:
                if odoms and odoms[-1].pose.pose.position.z > 1.5:  # airborne: a point 5 m to its left
                    p = odoms[-1].pose.pose.position
                    start, target = (p.x, p.y, p.z), (p.x, p.y + 5.0, p.z)
                    topics = dict(sdk.get_topic_names_and_types(timeout=2.0, **where))
                continue
            now = time.time()  # wall clock, as any node not on sim time stamps
            pub.publish(
                header=Header(stamp=Stamp(sec=int(now), nanosec=int(now % 1 * 1e9)), frame_id="world"),
                pose=Pose(
                    position=Point(x=target[0], y=target[1], z=target[2]), orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)
                ),
            )
            sent += 1
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        for e in entities:
            e.close()
        sdk.ZenohSession.get_instance().close()
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    bridge = summary["ros2_bridge"]
    print(f"\n[zenoh-ros2-sdk] sent {sent} ({sent_while_flying} by the last tick), bridge {json.dumps(bridge)}, world applied {summary['commands_applied']}, "
          f"rejected {summary['commands_rejected']}")  # fmt: skip
    # the ROS graph, as zenoh-ros2-sdk lists it (ros2 topic list -t)
    assert topics.get("/uav0/odom") == [msgs.ODOMETRY] and topics.get("/uav1/odom") == [msgs.ODOMETRY]
    assert topics.get("/uav0/reference") == [msgs.POSE_STAMPED] and topics.get("/uav0/cmd_reference") == [msgs.POSE_STAMPED]
    assert topics.get("/tf") == [msgs.TF_MESSAGE] and topics.get("/clock") == [msgs.CLOCK]
    assert topics.get("/swarm/order") == [msgs.FLOAT64]
    # every command relayed while the run flew (after its last tick the bridge leaves), none dropped, each restamped
    forwarded = bridge["commands_forwarded"]
    assert sent_while_flying > 100 and bridge["exit_code"] == 0 and bridge["strict_publishers"] is False
    assert bridge["commands_dropped"] == {} and bridge["commands_received"] == forwarded
    assert sent_while_flying - 15 <= forwarded <= sent
    assert bridge["commands_restamped"] == {"wall_clock": forwarded}
    # the world flew the latest of each period: one per period applied, the others superseded, none refused for time
    applied, rejected = summary["commands_applied"], summary["commands_rejected"]
    assert applied >= 15 and rejected.get("superseded", 0) >= 5 * applied and "rate" not in rejected
    assert forwarded - 15 <= applied + sum(rejected.values()) <= forwarded  # (the last few relayed after the world's last tick)
    end = odoms[-1].pose.pose.position
    assert start is not None and target is not None
    assert math.dist((end.x, end.y, end.z), target) < 1.5
    # /uav0/reference: the command flown, stamped in sim time, never the agent's own reference
    assert len(refs) >= 10
    assert all((r.pose.position.x, r.pose.position.y, r.pose.position.z) == pytest.approx(target) for r in refs)
    assert all(r.header.frame_id == "world" and r.header.stamp.sec < 1000 for r in refs)


# -- a 50 Hz stream: how long a UAV takes to answer a step -----------------------------------

STEP_M = 1.0  # each step of the stream's target [m]
STEP_HOLD_S = 4.0  # how long the stream holds each target [s, wall]: the UAV is at rest at the next step
ONSET_M = 0.03  # a UAV has answered a step once it has moved this far towards the new target [m]


def _pose(odometry) -> tuple[float, np.ndarray]:
    """An Odometry's sim-time stamp [s] and position."""
    p, stamp = odometry.pose.pose.position, odometry.header.stamp
    return stamp.sec + stamp.nanosec * 1e-9, np.array([p.x, p.y, p.z])


def _step_onsets(ros2_run, out: Path, steps: int = 6) -> dict:
    """Fly UAV 0 of a real-time run (``zswarm run --ros2 --ros2-control 0``) with a 50 Hz
    PoseStamped stream from a plain Zenoh session as rmw_zenoh spells it (:class:`RmwNode`:
    token, GID = XXH3(token), sequence numbers from 1, sim-time stamps from the odometry: what
    every version of the bridge takes) that holds UAV 0 where it is, then steps ``STEP_M`` back
    and forth, each target held ``STEP_HOLD_S`` plus a share of a control period that differs
    from step to step (so that the steps fall at every phase of the world's ticks). Returns, for
    each step, the wall time from its first command to the first odometry (as received) that
    shows UAV 0 ``ONSET_M`` closer to the new target, and the run's summary. No wind: the UAV
    holds its position within millimetres between steps."""
    holds = [STEP_HOLD_S + 0.2 * k / steps for k in range(steps)]  # 0.2 s: the control period
    # the stream starts at 4 s of sim time and ends as its last step starts, after every hold
    # but that step's: flocking (from 5.6 s) for the holds and 4 s more leaves over 5 s to spare
    proc, sc, node = ros2_run("--set", "wind.speed=0", "--set", "wind.gust_intensity=0", duration=4.0 + sum(holds))
    assert node is not None
    lags: list[float] = []
    home = None
    targets: list[tuple[float, np.ndarray, np.ndarray]] = []  # (wall time of its first command, target, position then)
    t_end = time.monotonic() + 120
    while proc.poll() is None and time.monotonic() < t_end and len(targets) <= steps:
        time.sleep(0.02)  # 50 Hz
        if not node.odoms:
            continue
        t_sim, p = _pose(node.odoms[-1][1])
        if home is None:
            if p[2] > 1.5 and t_sim > 4.0:  # airborne and flocking: the stream starts, holding it there
                home = p.copy()
                targets.append((time.monotonic(), home, p.copy()))
            continue
        if time.monotonic() - targets[-1][0] >= holds[len(targets) - 1]:
            goal = home + np.array([0.0, STEP_M if len(targets) % 2 == 1 else 0.0, 0.0])
            targets.append((time.monotonic(), goal, p.copy()))
        node.command(t_sim, targets[-1][1])
    node.close()
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 0, stderr[-3000:]
    track = [(w, _pose(m)[1]) for w, m, _ in node.odoms]  # (wall time received, position)
    for (t0, goal, p0), _next in zip(targets[1:], [*targets[2:], None]):
        if _next is None:
            break
        direction = (goal - p0) / np.linalg.norm(goal - p0)
        answered = [w for w, p in track if t0 < w < _next[0] and float(np.dot(p - p0, direction)) >= ONSET_M]
        if answered:
            lags.append(answered[0] - t0)
    return {"lags": lags, "sent": node.seq, "summary": json.loads((out / "summary.json").read_text())}


@pytest.mark.integration
def test_a_50hz_stream_is_flown_with_its_latest_command(tmp_path: Path, ros2_run):
    """A 50 Hz stream (ten commands per control period): the world takes the latest of each
    period, so a step is answered within the flight stack's own response plus at most one
    period; when the oldest won (before issue 34) a step waited one period more (the mean
    below was 0.82 s then, docs/ros2.md)."""
    r = _step_onsets(ros2_run, tmp_path / "run")
    lags, s = r["lags"], r["summary"]
    mean = sum(lags) / len(lags)
    print(f"\n[50 Hz stream] step onsets {[round(x, 3) for x in lags]} s, mean {mean:.3f} s; sent {r['sent']}, "
          f"applied {s['commands_applied']}, rejected {s['commands_rejected']}")  # fmt: skip
    assert len(lags) >= 5  # every step answered
    applied, rejected = s["commands_applied"], s["commands_rejected"]
    assert "rate" not in rejected and rejected["superseded"] >= 8 * applied
    assert mean < 0.75


@pytest.mark.integration
def test_seeds_with_ros2_start_a_bridge_beside_each_seed(tmp_path: Path):
    """`zswarm run --seeds K --ros2` once lost the bridge (fly_seeds had no ros2): each
    seed's summary has the bridge's record, and the UAV it flies is under external control."""
    out = tmp_path / "seeds"
    cmd = [sys.executable, "-m", "zswarm.cli.main", "run", "-n", "2", "--seeds", "1", "--duration", "3", "--hover", "1",
           "--no-record", "-q", "--ros2", "--ros2-control", "0", "--out", str(out)]  # fmt: skip
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    s = json.loads((out / "seed-1" / "summary.json").read_text())
    assert s["ros2_bridge"] is not None and s["external_control"] == [0]
