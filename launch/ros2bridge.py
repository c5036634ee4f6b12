"""``zswarm ros2``: a run as ROS 2 sees it over rmw_zenoh, and UAVs a ROS 2 node can fly.

A process of its own beside the world (nothing ROS-related runs in the agents). It listens
to the run (the world's ground truth, ``keys.truth``; what each agent asked for,
``keys.reference``; with ``belief``, what each agent was told, ``keys.sensors``) and
publishes, under rmw_zenoh's key expressions with its 33-byte attachment and with the
liveliness tokens that make the ROS graph see a node ``zswarm_bridge`` and its topics:

=========================  =============================  ====================================
topic                      type                           what
=========================  =============================  ====================================
``<ns>/uav<i>/odom``       nav_msgs/msg/Odometry          UAV i, frame ``world`` → ``uav<i>``: the truth (or the agent's GNSS fix)
``<ns>/uav<i>/reference``  geometry_msgs/msg/PoseStamped  the reference agent i sent, frame ``world``
``/tf``                    tf2_msgs/msg/TFMessage         ``world`` → ``uav<i>`` for every UAV
``<ns>/swarm/order``       std_msgs/msg/Float64           the tick's ψ
``/clock``                 rosgraph_msgs/msg/Clock        sim time, for ``use_sim_time``
=========================  =============================  ====================================

and, for the UAVs of ``control`` (the run's ``external_control``), subscribes to
``<ns>/uav<i>/cmd_reference`` (geometry_msgs/msg/PoseStamped, frame ``world``). What it
takes is what rmw_zenoh's own subscription takes (``rmw_subscription_data.cpp``: a sample
with an attachment): a sample no larger than :data:`MAX_COMMAND_BYTES` (checked before a
byte is copied), with a well-formed 33-byte attachment, a PoseStamped in frame ``world``.
With ``strict_publishers`` it also requires what rmw_zenoh does not: the publisher's
liveliness token in the graph, its GID = XXH3(token), and a sequence number above that
publisher's last (checked before the payload is decoded). A sample taken becomes a
reference on ``keys.command`` for the world, which checks it as it checks any (flying,
over the terrain) and, of those that arrive within one control period, takes the latest.
Anything else is counted, by reason, and dropped. For a UAV flown from ROS, ``reference``
shows the last command relayed, stamped with the tick from which the world flies it, not
the agent's reference (which the world ignores).

Stamps [s]: sim time, as ``/clock`` gives it (``use_sim_time``). A stamp of zero or of
:data:`WALL_CLOCK_STAMP_S` or more (wall-clock time: a node not on sim time) means "now": it
is restamped with the sim time of the last tick the bridge saw, and counted
(``commands_restamped``: ``zero``, ``wall_clock``). Lengths [m].

Two sessions: one to the run's router (``connect``), one to the ROS side (``ros_connect``:
rmw_zenohd's router, by default ``tcp/localhost:7447``), or one for both when they are the
same endpoints. The bridge ends when the run's world leaves (after it was seen) or on
SIGTERM/SIGINT, and writes what it did to ``record_path`` (JSON).
"""

from __future__ import annotations

import json
import logging
import math
import signal
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

from zswarm.config import Scenario
from zswarm.ros2 import messages as msgs
from zswarm.ros2 import rmw
from zswarm.sensors import registry
from zswarm.wire import keys
from zswarm.wire.messages import Reference, decode_reference, decode_truth
from zswarm.wire.session import Endpoints, endpoint_list, open_client

log = logging.getLogger("zswarm.ros2")

NODE_NAME = "zswarm_bridge"
DEFAULT_ROS_CONNECT = ("tcp/localhost:7447",)  # rmw_zenohd's default listen endpoint
ROS_CONNECT_TIMEOUT_MS = 10_000  # how long the bridge looks for the ROS side's router
WORLD_FRAME = "world"
#: the reasons a cmd_reference sample is dropped by the bridge (the world counts its own);
#: unknown_publisher and stale only with strict_publishers
DROP_REASONS = ("malformed_attachment", "unknown_publisher", "stale", "bad_message", "wrong_frame", "too_large")
#: the largest cmd_reference sample decoded [bytes] (a PoseStamped in frame "world" is 84 bytes
#: of CDR): a larger one is dropped as ``too_large`` before it is copied.
MAX_COMMAND_BYTES = msgs.MAX_POSE_STAMPED_BYTES
#: a stamp at or above this [s] is wall-clock time (the epoch's 10^7 s was 1970-04-26; a run's
#: sim time never gets there, and the world refuses a reference stamped there)
WALL_CLOCK_STAMP_S = 1.0e7


@dataclass(frozen=True)
class BridgeOptions:
    """How the bridge presents the run: ROS domain id, namespace (``/`` or ``/name``),
    reliability of its publishers (``reliable`` or ``best_effort``) and their history depth,
    which UAVs take ROS references, and whether odom is the agent's belief (its GNSS fix)."""

    domain_id: int = 0
    namespace: str = "/"
    reliability: str = "reliable"
    depth: int = 10
    control: tuple[int, ...] = ()
    belief: bool = False
    #: also require the publisher's token in the graph, GID = XXH3(token) and rising sequence numbers
    strict_publishers: bool = False

    def qos(self) -> rmw.QoS:
        rel = rmw.RELIABILITY_BEST_EFFORT if self.reliability == "best_effort" else rmw.RELIABILITY_RELIABLE
        return rmw.QoS(reliability=rel, depth=self.depth)

    def topic(self, relative: str) -> str:
        """A topic name in the bridge's namespace (``uav3/odom`` → ``/ns/uav3/odom``)."""
        ns = self.namespace.rstrip("/")
        return f"{ns}/{relative}"


@dataclass
class _Endpoint:
    """One ROS publisher: its data key, token and GID, and its sample numbers."""

    key: str
    token: str
    gid: bytes
    publisher: zenoh.Publisher
    seq: int = 0

    def put(self, payload: bytes) -> None:
        self.seq += 1
        self.publisher.put(payload, attachment=rmw.attachment(self.seq, time.time_ns(), self.gid))


@dataclass
class BridgeStats:
    """What the bridge did: samples published per topic kind, cmd_reference samples received,
    forwarded to the world (restamped, by kind of stamp) and dropped (by reason)."""

    published: Counter = field(default_factory=Counter)
    commands_received: int = 0
    commands_forwarded: int = 0
    commands_dropped: Counter = field(default_factory=Counter)
    commands_restamped: Counter = field(default_factory=Counter)
    truth_ticks: int = 0
    bad_inputs: int = 0
    strict_publishers: bool = False

    def as_dict(self) -> dict:
        return {
            "published": dict(self.published),
            "truth_ticks": self.truth_ticks,
            "commands_received": self.commands_received,
            "commands_forwarded": self.commands_forwarded,
            "commands_dropped": {r: self.commands_dropped[r] for r in DROP_REASONS if self.commands_dropped[r]},
            "commands_restamped": {k: self.commands_restamped[k] for k in RESTAMP_KINDS if self.commands_restamped[k]},
            "strict_publishers": self.strict_publishers,
            "bad_inputs": self.bad_inputs,
        }


class KnownPublishers:
    """The ROS publishers on the cmd_reference topics the graph shows (their liveliness
    tokens), by GID, with the last sequence number taken from each."""

    def __init__(self, domain_id: int, topics: dict[str, int]):
        self.domain_id = domain_id
        self.topics = topics  # fully qualified topic → UAV id
        self._lock = threading.Lock()
        self._gids: dict[bytes, int] = {}  # GID → UAV id whose topic it publishes
        self._last: dict[bytes, int] = {}

    def on_token(self, sample: zenoh.Sample) -> None:
        self.update(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)

    def update(self, token: str, alive: bool) -> None:
        """A liveliness token appeared (``alive``) or left: keep the cmd_reference publishers'."""
        try:
            t = rmw.parse_token(token)
        except ValueError:
            return
        if t.kind != rmw.PUBLISHER or t.domain_id != self.domain_id or t.topic not in self.topics:
            return
        if t.type_name != rmw.dds_type_name(msgs.POSE_STAMPED):
            return
        gid = rmw.entity_gid(token)
        with self._lock:
            if alive:
                self._gids[gid] = self.topics[t.topic]
            else:
                self._gids.pop(gid, None)
                self._last.pop(gid, None)

    def check(self, uav: int, gid: bytes, seq: int) -> str | None:
        """None if a sample numbered ``seq`` from ``gid`` on UAV ``uav``'s topic is taken; else why not."""
        with self._lock:
            if self._gids.get(gid) != uav:
                return "unknown_publisher"
            if seq <= self._last.get(gid, 0):
                return "stale"
            self._last[gid] = seq
        return None


#: the kinds of stamp the bridge replaces with "now" (BridgeStats.commands_restamped)
RESTAMP_KINDS = ("zero", "wall_clock")


def command_time(stamp: float, now: float) -> tuple[float, str | None]:
    """The sim time [s] a cmd_reference stamped ``stamp`` [s] is given, ``now`` being the sim
    time of the last tick seen: ``(now, "zero")`` for a zero stamp, ``(now, "wall_clock")`` for
    one at or above :data:`WALL_CLOCK_STAMP_S`, else the stamp itself (sim time; a negative
    one is 0) and None."""
    if stamp == 0.0:
        return now, "zero"
    if stamp >= WALL_CLOCK_STAMP_S:
        return now, "wall_clock"
    return max(stamp, 0.0), None


@dataclass(frozen=True)
class Command:
    """What the bridge makes of one cmd_reference sample: the world's Reference, or why it was
    dropped; and, when its stamp was replaced by "now", the kind of stamp (:data:`RESTAMP_KINDS`)."""

    ref: Reference | None
    why: str | None = None
    restamped: str | None = None


def check_command(
    uav: int, payload: bytes, attachment: bytes | None, known: KnownPublishers | None = None, now: float = 0.0
) -> Command:
    """A cmd_reference sample for UAV ``uav``, checked in this order: its size, its attachment,
    (with ``known``, strict publishers) its publisher and sequence number, then its payload is
    decoded and its frame checked. ``now``: the sim time of the last tick seen [s]."""
    if len(payload) > MAX_COMMAND_BYTES:
        return Command(None, "too_large")
    if attachment is None:
        return Command(None, "malformed_attachment")
    try:
        seq, _stamp_ns, gid = rmw.parse_attachment(attachment)
    except ValueError:
        return Command(None, "malformed_attachment")
    if known is not None:
        why = known.check(uav, gid, seq)
        if why is not None:
            return Command(None, why)
    try:
        pose = msgs.decode_pose_stamped(payload)
    except ValueError:
        return Command(None, "bad_message")
    if pose.frame_id != WORLD_FRAME:  # an empty frame_id too: docs/ros2.md
        return Command(None, "wrong_frame")
    t, restamped = command_time(pose.t, now)
    p = pose.position
    return Command(Reference(uav, 0, t, (float(p[0]), float(p[1]), float(p[2])), float(pose.yaw)), None, restamped)


def command_reference(
    uav: int, payload: bytes, attachment: bytes | None, known: KnownPublishers | None = None, now: float = 0.0
) -> tuple[Reference | None, str | None]:
    """A cmd_reference sample for UAV ``uav`` → (the world's Reference, None), or (None, why
    dropped): :func:`check_command`; ``known`` None takes any publisher (rmw_zenoh's rule)."""
    c = check_command(uav, payload, attachment, known, now)
    return c.ref, c.why


class Bridge:
    """The bridge's state: its ROS publishers and tokens, built once the run's size is known."""

    def __init__(self, sc: Scenario, zs: zenoh.Session, ros: zenoh.Session, opts: BridgeOptions):
        self.sc, self.zs, self.ros, self.opts = sc, zs, ros, opts
        self.run = keys.check_run_id(sc.run_id)
        self.n = sc.agents
        # every piece of state the callbacks use, before anything is declared
        self._lock = threading.Lock()  # the callbacks' publishing and counting
        self.stats = BridgeStats(strict_publishers=opts.strict_publishers)
        self._now = 0.0  # sim time of the last tick seen [s]
        self._controlled = frozenset(opts.control)
        self._commanded: dict[int, Reference] = {}  # the last command relayed for each ROS-flown UAV
        self.zid = str(ros.zid())
        self._next_id = 0
        self._tokens: list[zenoh.LivelinessToken] = []
        self._subs: list[zenoh.Subscriber] = []
        reliability = zenoh.Reliability.BEST_EFFORT if opts.reliability == "best_effort" else zenoh.Reliability.RELIABLE
        self._reliability = reliability
        self.node_id = self._entity_id()
        self._tokens.append(
            ros.liveliness().declare_token(rmw.node_token(opts.domain_id, self.zid, self.node_id, NODE_NAME, opts.namespace))
        )
        self.odom = [self._publisher(opts.topic(f"uav{i}/odom"), msgs.ODOMETRY) for i in range(self.n)]
        self.reference = [self._publisher(opts.topic(f"uav{i}/reference"), msgs.POSE_STAMPED) for i in range(self.n)]
        self.tf = self._publisher("/tf", msgs.TF_MESSAGE)
        self.order = self._publisher(opts.topic("swarm/order"), msgs.FLOAT64)
        self.clock = self._publisher("/clock", msgs.CLOCK)
        self.command_pubs = {i: zs.declare_publisher(keys.command(self.run, i)) for i in opts.control}
        topics = {opts.topic(f"uav{i}/cmd_reference"): i for i in opts.control}
        self.known = KnownPublishers(opts.domain_id, topics) if opts.strict_publishers else None
        if topics and self.known is not None:
            self._subs.append(
                ros.liveliness().declare_subscriber(f"{rmw.ADMIN_SPACE}/{opts.domain_id}/**", self.known.on_token, history=True)
            )
        for topic, i in topics.items():
            self._subscription(topic, msgs.POSE_STAMPED, self._on_command(i))

    # -- declaring ---------------------------------------------------------------------

    def _entity_id(self) -> int:
        i, self._next_id = self._next_id, self._next_id + 1
        return i

    def _publisher(self, topic: str, type_name: str) -> _Endpoint:
        h = msgs.type_hash(type_name)
        token = rmw.publisher_token(
            self.opts.domain_id, self.zid, self.node_id, self._entity_id(), NODE_NAME, topic, type_name, h,
            self.opts.qos(), self.opts.namespace,
        )  # fmt: skip
        key = rmw.topic_key(self.opts.domain_id, topic, type_name, h)
        pub = self.ros.declare_publisher(key, reliability=self._reliability)
        self._tokens.append(self.ros.liveliness().declare_token(token))
        return _Endpoint(key, token, rmw.entity_gid(token), pub)

    def _subscription(self, topic: str, type_name: str, callback: Callable[[zenoh.Sample], None]) -> None:
        h = msgs.type_hash(type_name)
        token = rmw.subscription_token(
            self.opts.domain_id, self.zid, self.node_id, self._entity_id(), NODE_NAME, topic, type_name, h,
            self.opts.qos(), self.opts.namespace,
        )  # fmt: skip
        self._subs.append(self.ros.declare_subscriber(rmw.topic_key(self.opts.domain_id, topic, type_name, h), callback))
        self._tokens.append(self.ros.liveliness().declare_token(token))

    def listen(self) -> None:
        """Subscribe to the run."""
        zs, run = self.zs, self.run
        self._subs.append(zs.declare_subscriber(keys.truth(run), self._guard(self.on_truth)))
        self._subs.append(zs.declare_subscriber(keys.reference(run, "*"), self._guard(self.on_reference)))
        if self.opts.belief:
            self._subs.append(zs.declare_subscriber(keys.sensors(run, "*"), self._guard(self.on_sensors)))

    def _guard(self, handler: Callable[[zenoh.Sample], None]) -> Callable[[zenoh.Sample], None]:
        def cb(sample: zenoh.Sample) -> None:
            try:
                handler(sample)
            except Exception as e:  # never raise into a zenoh callback
                with self._lock:
                    self.stats.bad_inputs += 1
                log.warning("dropped an input on %s: %r", sample.key_expr, e)

        return cb

    # -- the run → ROS -----------------------------------------------------------------

    def on_truth(self, sample: zenoh.Sample) -> None:
        truth = decode_truth(sample.payload.to_bytes())
        st = truth.states
        frames = [msgs.Transform(truth.t, WORLD_FRAME, f"uav{i}", st["position"][i], st["quaternion"][i]) for i in range(len(st))]
        with self._lock:
            self._now = truth.t
            self.stats.truth_ticks += 1
            self.clock.put(msgs.clock(truth.t))
            self._count("clock")
            # a ROS-flown UAV's reference: the command the world flies from this tick on
            for i, ref in self._commanded.items():
                if i < len(st) and st["flying"][i]:
                    self.reference[i].put(msgs.pose_stamped(truth.t, ref.position, ref.heading, frame_id=WORLD_FRAME))
                    self._count("reference")
            if not self.opts.belief:
                for i in range(min(len(st), self.n)):
                    self.odom[i].put(
                        msgs.odometry(
                            truth.t, st["position"][i], st["quaternion"][i], st["velocity"][i], st["angular_velocity"][i],
                            frame_id=WORLD_FRAME, child_frame_id=f"uav{i}", velocity_frame="parent",
                        )
                    )  # fmt: skip
                    self._count("odom")
            self.tf.put(msgs.tf_message(frames))
            self._count("tf")
            if math.isfinite(truth.order):
                self.order.put(msgs.float64(truth.order))
                self._count("order")

    def on_sensors(self, sample: zenoh.Sample) -> None:
        f = registry.decode_frame(sample.payload.to_bytes())
        if not 0 <= f.agent < self.n or not f.fix_valid:
            return
        with self._lock:
            self.odom[f.agent].put(
                msgs.odometry(
                    f.t, f.position, f.heading, f.velocity, (0.0, 0.0, 0.0),
                    frame_id=WORLD_FRAME, child_frame_id=f"uav{f.agent}", velocity_frame="parent",
                )
            )  # fmt: skip
            self._count("odom")

    def on_reference(self, sample: zenoh.Sample) -> None:
        ref = decode_reference(sample.payload.to_bytes())
        if not 0 <= ref.sender < self.n or keys.agent_id_of(sample.key_expr) != ref.sender:
            raise ValueError("a reference whose sender does not match its key")
        if ref.sender in self._controlled:  # the world ignores it: /uav<i>/reference shows the command
            return
        with self._lock:
            self.reference[ref.sender].put(msgs.pose_stamped(ref.t, ref.position, ref.heading, frame_id=WORLD_FRAME))
            self._count("reference")

    def _count(self, what: str) -> None:
        self.stats.published[what] += 1

    # -- ROS → the run -----------------------------------------------------------------

    def _on_command(self, uav: int) -> Callable[[zenoh.Sample], None]:
        def cb(sample: zenoh.Sample) -> None:
            try:
                if len(sample.payload) > MAX_COMMAND_BYTES:  # sized, not copied
                    c = Command(None, "too_large")
                elif sample.attachment is not None and len(sample.attachment) != rmw.ATTACHMENT_SIZE:
                    c = Command(None, "malformed_attachment")
                else:
                    att = sample.attachment.to_bytes() if sample.attachment is not None else None
                    c = check_command(uav, sample.payload.to_bytes(), att, self.known, self._now)
            except Exception as e:  # never raise into a zenoh callback
                c = Command(None, "bad_message")
                log.warning("cmd_reference for uav%d: %r", uav, e)
            with self._lock:
                self.stats.commands_received += 1
                if c.ref is None:
                    self.stats.commands_dropped[c.why] += 1
                    return
                if c.restamped is not None:
                    self.stats.commands_restamped[c.restamped] += 1
                self.command_pubs[uav].put(c.ref.encode())
                self._commanded[uav] = c.ref
                self.stats.commands_forwarded += 1

        return cb

    def close(self) -> None:
        for s in self._subs:
            s.undeclare()
        for t in self._tokens:
            t.undeclare()


def _same(a: Endpoints, b: Endpoints) -> bool:
    return sorted(endpoint_list(a)) == sorted(endpoint_list(b))


def run_bridge(
    sc: Scenario,
    connect: Endpoints,
    opts: BridgeOptions,
    stop: threading.Event,
    ros_connect: Endpoints = DEFAULT_ROS_CONNECT,
    record_path: Path | None = None,
    world_wait_s: float = 120.0,
) -> int:
    """Bridge run ``sc`` until its world leaves or ``stop``; 0 when it saw the world, 3 when not."""
    for i in opts.control:
        if i not in sc.external_control:
            raise ValueError(
                f"UAV {i} is not flown from outside in run {sc.run_id} (its external_control is "
                f"{list(sc.external_control)}): start the run with --ros2-control"
            )
    run = keys.check_run_id(sc.run_id)
    world_seen, world_gone = threading.Event(), threading.Event()

    def on_world(sample: zenoh.Sample) -> None:
        (world_seen if sample.kind == zenoh.SampleKind.PUT else world_gone).set()

    rc = 0
    with open_client(connect) as zs:
        if _same(connect, ros_connect):
            ros = zs
        else:
            try:
                ros = open_client(ros_connect, connect_timeout_ms=ROS_CONNECT_TIMEOUT_MS)
            except Exception as e:  # zenoh.ZError: no router there
                log.error(
                    "no ROS 2 router at %s (%s): start rmw_zenohd (ros2 run rmw_zenoh_cpp rmw_zenohd) or give --ros2-connect",
                    ", ".join(endpoint_list(ros_connect)),
                    e,
                )
                return 3
        bridge = Bridge(sc, zs, ros, opts)
        watch = zs.liveliness().declare_subscriber(keys.alive(run, "world", 0), on_world, history=True)
        bridge.listen()
        token = zs.liveliness().declare_token(keys.alive(run, "bridge", 0))  # the launcher waits for it
        log.info(
            "bridging run %s (%d UAVs) to ROS 2 domain %d, namespace %s, node %s%s",
            run, sc.agents, opts.domain_id, opts.namespace, NODE_NAME,
            (f"; ROS references for UAVs {list(opts.control)}" + (" (strict publishers)" if opts.strict_publishers else ""))
            if opts.control
            else "",
        )  # fmt: skip
        deadline = time.monotonic() + world_wait_s
        try:
            while not stop.is_set():
                if world_gone.is_set() and world_seen.is_set():
                    log.info("the world of run %s has left: the bridge ends", run)
                    break
                if not world_seen.is_set() and time.monotonic() > deadline:
                    log.error("no world of run %s within %.0f s", run, world_wait_s)
                    rc = 3
                    break
                stop.wait(0.1)
        finally:
            token.undeclare()
            watch.undeclare()
            bridge.close()
            if ros is not zs:
                ros.close()
            stats = bridge.stats.as_dict()
            log.info("bridge done: %s", json.dumps(stats))
            if record_path is not None:
                record_path.parent.mkdir(parents=True, exist_ok=True)
                record_path.write_text(json.dumps(stats, indent=1) + "\n")
    return rc


def main(
    sc: Scenario,
    connect: Endpoints,
    opts: BridgeOptions,
    ros_connect: Endpoints = DEFAULT_ROS_CONNECT,
    record_path: Path | None = None,
) -> int:
    """The bridge process: logs to stdout, ends on SIGTERM/SIGINT."""
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    return run_bridge(sc, connect, opts, stop, ros_connect, record_path)
