"""Message codecs: fixed little-endian layouts with a schema version, validated on decode.

Every message starts with the same header::

    magic "ZS" | schema version u8 | kind u8 | agent id i32 | tick u32 | sim time t f64 [s]

The agent id is the sender of an agent → world message (``RadioPacket.sender``,
``Reference.sender``) and the addressee of a world → agent one (``SensorFrame.agent``,
``RadioDelivery.agent``, ``Detections.agent``).

A payload that does not decode or fails validation (wrong magic, version or kind, wrong
length, NaN/inf, values out of range) raises :class:`DecodeError`; the nodes count it and
drop it, it never reaches the physics or the law.
"""

from __future__ import annotations

import enum
import math
import struct
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import cast, overload

import numpy as np

from zswarm.wire.readings import Layout, Readings

SCHEMA_VERSION = 5
MAGIC = b"ZS"

_HEADER = struct.Struct("<2sBBiId")
#: The header as a packed NumPy record (the same bytes as ``_HEADER``): a batch of messages
#: is encoded as one array of it, each message's bytes a slice of one buffer.
HEADER_DTYPE = np.dtype([("magic", "S2"), ("version", "u1"), ("kind", "u1"), ("agent", "<i4"), ("tick", "<u4"), ("t", "<f8")])
assert HEADER_DTYPE.itemsize == _HEADER.size

#: Positions beyond this magnitude [m] are rejected as garbage (the terrain is ~400 m).
MAX_ABS_POSITION_M = 1.0e5
#: Velocities beyond this magnitude [m/s] are rejected.
MAX_ABS_VELOCITY = 1.0e3
#: At most this many radio packets in one sensor frame.
MAX_RX = 4096


class Kind(enum.IntEnum):
    SENSORS = 1
    REFERENCE = 2
    RADIO = 3
    RADIO_RX = 4
    DETECTIONS = 5
    TRUTH = 6
    POLICY_OBSERVATION = 7
    POLICY_ACTION = 8


class Phase(enum.IntEnum):
    """Flight phase the world is in, sent to each agent with its sensor data."""

    TAKEOFF = 0
    HOVER = 1
    FLOCK = 2
    CRASHED = 3  # this agent's UAV has crashed: its references are ignored
    DONE = 4  # the run is over: the agent may exit


class DecodeError(ValueError):
    """A payload that is not a valid message of the expected kind."""


def _header(kind: Kind, agent: int, tick: int, t: float) -> bytes:
    return _HEADER.pack(MAGIC, SCHEMA_VERSION, int(kind), int(agent), int(tick), float(t))


def _check_header(buf: bytes, kind: Kind) -> tuple[int, int, float]:
    if len(buf) < _HEADER.size:
        raise DecodeError(f"truncated: {len(buf)} bytes")
    magic, version, k, agent, tick, t = _HEADER.unpack_from(buf)
    if magic != MAGIC:
        raise DecodeError("bad magic")
    if version != SCHEMA_VERSION:
        raise DecodeError(f"schema version {version}, expected {SCHEMA_VERSION}")
    if k != kind:
        raise DecodeError(f"kind {k}, expected {int(kind)}")
    if not math.isfinite(t) or not (0.0 <= t < 1.0e7):
        raise DecodeError("sim time out of range")
    if not (0 <= agent < 1_000_000):
        raise DecodeError("agent id out of range")
    return agent, tick, t


def _check_vec(name: str, v, limit: float) -> None:
    """Every value of ``v`` (a float, a tuple of floats or an array) finite and within ±``limit``.

    One comparison per value: NaN and ±inf fail ``|x| <= limit`` too (plain floats for a
    tuple, one pass for an array: a decode is on every message's path)."""
    if isinstance(v, np.ndarray):
        ok = v.size == 0 or float(np.abs(v).max()) <= limit
    elif isinstance(v, tuple):
        ok = all(-limit <= x <= limit for x in v)
    else:
        ok = -limit <= v <= limit
    if not ok:
        a = np.asarray(v, dtype=float)
        raise DecodeError(f"{name} not finite" if not np.all(np.isfinite(a)) else f"{name} out of range")


# --- radio packet: what an agent transmits about itself -------------------------------

_RADIO_BODY = struct.Struct("<3d3ddd")  # position [m], velocity [m/s], heading [rad], height [m]


@dataclass(frozen=True)
class RadioPacket:
    """An agent's broadcast of its own GNSS state.

    sender: agent id; tick: the agent's tick counter; t: sim time of the fix [s];
    position [m] and velocity [m/s] in the world frame; heading [rad]; height: its
    rangefinder height above ground [m] (the flown system shared ``odometry/height``).
    """

    sender: int
    tick: int
    t: float
    position: tuple[float, float, float]
    velocity: tuple[float, float, float]
    heading: float
    height: float = 0.0

    def encode(self) -> bytes:
        return _header(Kind.RADIO, self.sender, self.tick, self.t) + _RADIO_BODY.pack(
            *self.position, *self.velocity, self.heading, self.height
        )


def decode_radio(buf: bytes) -> RadioPacket:
    buf = bytes(buf)
    sender, tick, t = _check_header(buf, Kind.RADIO)
    if len(buf) != _HEADER.size + _RADIO_BODY.size:
        raise DecodeError(f"radio packet of {len(buf)} bytes")
    v = _RADIO_BODY.unpack_from(buf, _HEADER.size)
    _check_vec("position", v[0:3], MAX_ABS_POSITION_M)
    _check_vec("velocity", v[3:6], MAX_ABS_VELOCITY)
    _check_vec("heading", v[6], 1.0e3)
    if not math.isfinite(v[7]) or not 0.0 <= v[7] <= MAX_ABS_POSITION_M:
        raise DecodeError("height not finite or out of range")
    return RadioPacket(sender, tick, t, tuple(v[0:3]), tuple(v[3:6]), v[6], v[7])


# --- reference: what an agent asks of its flight stack --------------------------------

_REF_BODY = struct.Struct("<3ddd")  # target position [m], heading [rad], motion heading [rad] (NaN: none)


@dataclass(frozen=True)
class Reference:
    """A position + heading reference for the flight stack of UAV ``sender``.

    tick: the sensor tick this answers (lockstep); t: sim time [s];
    position [m] world frame; heading [rad]; motion_heading [rad]: the heading the law
    moves the UAV along when it is not the physical one (a virtual heading), NaN: none.
    """

    sender: int
    tick: int
    t: float
    position: tuple[float, float, float]
    heading: float
    motion_heading: float = math.nan

    def encode(self) -> bytes:
        return _header(Kind.REFERENCE, self.sender, self.tick, self.t) + _REF_BODY.pack(
            *self.position, self.heading, self.motion_heading
        )


def decode_reference(buf: bytes) -> Reference:
    buf = bytes(buf)
    sender, tick, t = _check_header(buf, Kind.REFERENCE)
    if len(buf) != _HEADER.size + _REF_BODY.size:
        raise DecodeError(f"reference of {len(buf)} bytes")
    v = _REF_BODY.unpack_from(buf, _HEADER.size)
    _check_vec("position", v[0:3], MAX_ABS_POSITION_M)
    _check_vec("heading", v[3], 1.0e3)
    if not math.isnan(v[4]):
        _check_vec("motion heading", v[4], 1.0e3)
    return Reference(sender, tick, t, tuple(v[0:3]), v[3], v[4])


# --- sensor frame: what the world tells one agent about itself -------------------------

_SENS_HEAD = struct.Struct("<BB")  # phase, flags; then one record of the readings' Layout

#: SensorFrame.flags bit: the GNSS fix is valid (clear during a GNSS outage)
FIX_VALID = 1
#: SensorFrame.flags bit: this control instant is the agent's radio slot: it transmits its state
RADIO_SLOT = 2


@dataclass(frozen=True)
class SensorFrame:
    """One control tick's own sensor data for agent ``agent`` (the addressee).

    phase: :class:`Phase`; readings: one record of every own-state reading the registered
    sensors declare (:class:`~zswarm.wire.readings.Readings`, by name; the registry is
    ``zswarm.sensors.registry``); flags: :data:`FIX_VALID` (without it, position and
    velocity carry no information), :data:`RADIO_SLOT` (transmit now).

    The built-in sensors' readings are also attributes: position [m] and velocity [m/s]
    (own GNSS fix, world frame), heading [rad], height_above_ground [m] (downward
    rangefinder).
    """

    agent: int
    tick: int
    t: float
    phase: Phase
    readings: Readings
    flags: int = FIX_VALID

    @property
    def position(self) -> tuple[float, float, float]:
        return self.readings["position"]

    @property
    def velocity(self) -> tuple[float, float, float]:
        return self.readings["velocity"]

    @property
    def heading(self) -> float:
        return self.readings["heading"]

    @property
    def height_above_ground(self) -> float:
        return self.readings["height_above_ground"]

    @property
    def fix_valid(self) -> bool:
        return bool(self.flags & FIX_VALID)

    @property
    def radio_slot(self) -> bool:
        return bool(self.flags & RADIO_SLOT)

    def encode(self) -> bytes:
        return (
            _header(Kind.SENSORS, self.agent, self.tick, self.t)
            + _SENS_HEAD.pack(int(self.phase), int(self.flags))
            + self.readings.raw
        )


def decode_sensors(buf: bytes, layout: Layout) -> SensorFrame:
    """The frame in ``buf``, its readings a record of ``layout`` (the registry's:
    ``zswarm.sensors.registry.LAYOUT``, or ``registry.decode_frame``), each reading checked
    against its declared bounds."""
    buf = bytes(buf)
    agent, tick, t = _check_header(buf, Kind.SENSORS)
    if len(buf) != _HEADER.size + _SENS_HEAD.size + layout.itemsize:
        raise DecodeError(f"sensor frame of {len(buf)} bytes")
    phase, flags = _SENS_HEAD.unpack_from(buf, _HEADER.size)
    if phase not in Phase._value2member_map_:
        raise DecodeError(f"unknown phase {phase}")
    if flags & ~(FIX_VALID | RADIO_SLOT):
        raise DecodeError(f"unknown flags {flags:#x}")
    try:
        readings = layout.unpack(buf[_HEADER.size + _SENS_HEAD.size :])
    except ValueError as e:
        raise DecodeError(str(e)) from None
    return SensorFrame(agent, tick, t, Phase(phase), readings, flags)


@lru_cache(maxsize=8)
def frame_dtype(layout: Layout) -> np.dtype:
    """A whole encoded sensor frame of ``layout`` as one packed NumPy record: header, phase,
    flags, readings (the bytes :meth:`SensorFrame.encode` writes)."""
    return np.dtype([("head", HEADER_DTYPE), ("phase", "u1"), ("flags", "u1"), ("readings", layout.dtype)])


#: a blank sensor frame's bytes and record per layout, by identity (hashing a Layout hashes
#: every reading): the header's constants set; a batch starts as copies of it
_BLANK: dict[int, tuple[Layout, bytes, np.dtype]] = {}


def _blank(layout: Layout) -> tuple[bytes, np.dtype]:
    entry = _BLANK.get(id(layout))
    if entry is None or entry[0] is not layout:
        rec = np.zeros(1, dtype=frame_dtype(layout))
        rec["head"]["magic"], rec["head"]["version"], rec["head"]["kind"] = MAGIC, SCHEMA_VERSION, int(Kind.SENSORS)
        entry = _BLANK[id(layout)] = (layout, rec.tobytes(), rec.dtype)
    return entry[1], entry[2]


class SensorFrames(Sequence[SensorFrame]):
    """The sensor frames of one control instant (tick ``tick``, sim time ``t`` [s]) of
    ``agents``, as one :func:`frame_dtype` array. Its ``records`` column holds the readings
    (given as a filled :meth:`Layout.records` array, one row per agent, or filled in place),
    ``phases`` and ``flags`` likewise. :meth:`payloads` encodes every frame in one pass (one
    buffer, each agent's bytes a slice: the bytes :meth:`SensorFrame.encode` gives); a frame
    is built as a :class:`SensorFrame` only when it is read (``frames[k]``, iteration)."""

    def __init__(
        self,
        layout: Layout,
        agents: Sequence[int],
        tick: int,
        t: float,
        phases: Sequence[int] | np.ndarray | None = None,
        flags: Sequence[int] | np.ndarray | int | None = None,
        records: np.ndarray | None = None,
    ):
        n = len(agents)
        self.layout, self.tick, self.t = layout, int(tick), float(t)
        self.agents = [int(i) for i in agents]
        blank, dtype = _blank(layout)
        self.array = a = np.frombuffer(bytearray(blank * n), dtype=dtype)
        head = a["head"]
        head["agent"], head["tick"], head["t"] = self.agents, self.tick, self.t
        if phases is not None:
            a["phase"] = phases
        if flags is not None:
            a["flags"] = flags
        if records is not None:
            a["readings"] = records
        self._raw: bytes | None = None
        self._frames: list[SensorFrame | None] = [None] * n

    @property
    def records(self) -> np.ndarray:
        """(n,) the readings, a view (a :meth:`Layout.records` row per agent): fill before encoding."""
        return self.array["readings"]

    @property
    def phases(self) -> np.ndarray:
        """(n,) u1: each frame's :class:`Phase`, a view."""
        return self.array["phase"]

    @property
    def flags(self) -> np.ndarray:
        """(n,) u1: each frame's flags (:data:`FIX_VALID`, :data:`RADIO_SLOT`), a view."""
        return self.array["flags"]

    def _buffer(self) -> bytes:
        if self._raw is None:
            self._raw = self.array.tobytes()
        return self._raw

    def payloads(self) -> list[bytes]:
        """Each frame's encoded bytes, in order, from one buffer."""
        raw, k = self._buffer(), self.array.itemsize
        return [raw[j : j + k] for j in range(0, len(raw), k)]

    def __len__(self) -> int:
        return len(self.agents)

    def __iter__(self) -> Iterator[SensorFrame]:
        if None in self._frames:
            raw, k, at, size = self._buffer(), self.array.itemsize, _HEADER.size + _SENS_HEAD.size, self.layout.itemsize
            for j, (phase, flags) in enumerate(zip(self.array["phase"].tolist(), self.array["flags"].tolist())):
                if self._frames[j] is None:
                    readings = Readings(self.layout, raw[j * k + at : j * k + at + size])
                    self._frames[j] = SensorFrame(self.agents[j], self.tick, self.t, Phase(phase), readings, flags)
        return iter(cast("list[SensorFrame]", self._frames))

    @overload
    def __getitem__(self, k: int) -> SensorFrame: ...
    @overload
    def __getitem__(self, k: slice) -> list[SensorFrame]: ...
    def __getitem__(self, k):
        if isinstance(k, slice):
            return list(self)[k]
        f = self._frames[k]
        return f if f is not None else list(self)[k]


# --- radio delivery: what one agent's radio received ------------------------------------

_RX_COUNT = struct.Struct("<H")
#: One received radio packet.
RX_DTYPE = np.dtype(
    [
        ("sender", "<i4"),
        ("t", "<f8"),
        ("position", "<f8", (3,)),
        ("velocity", "<f8", (3,)),
        ("heading", "<f8"),
        ("height", "<f8"),
    ]
)
_RX_ROW = struct.Struct("<id3d3ddd")  # one RX_DTYPE record, packed
assert _RX_ROW.size == RX_DTYPE.itemsize


def rx_row(pkt: RadioPacket) -> bytes:
    """The packet as one received record (``RX_DTYPE``), in bytes: what the medium carries."""
    return _RX_ROW.pack(pkt.sender, pkt.t, *pkt.position, *pkt.velocity, pkt.heading, pkt.height)


def rx_records(rows: list[bytes]) -> np.ndarray:
    """Received records (``rx_row``) as one read-only ``RX_DTYPE`` array."""
    return np.frombuffer(b"".join(rows), dtype=RX_DTYPE)


#: The nine floats of an RX_DTYPE record (t, position, velocity, heading, height) as one row,
#: and the bound each must be within: one pass checks a whole delivery.
_RX_FLOATS = np.dtype({"names": ["f"], "formats": [("<f8", (9,))], "offsets": [4], "itemsize": RX_DTYPE.itemsize})
_RX_LIMITS = np.array([np.finfo(float).max] + [MAX_ABS_POSITION_M] * 3 + [MAX_ABS_VELOCITY] * 3 + [1.0e3, MAX_ABS_POSITION_M])


def _encode_records(kind: Kind, agent: int, tick: int, t: float, records: np.ndarray, dtype: np.dtype) -> bytes:
    rec = np.ascontiguousarray(records, dtype=dtype)
    return _header(kind, agent, tick, t) + _RX_COUNT.pack(len(rec)) + rec.tobytes()


def _decode_records(buf: bytes, kind: Kind, dtype: np.dtype, what: str):
    """Header, then a u16 count, then exactly that many records of ``dtype``."""
    buf = bytes(buf)
    agent, tick, t = _check_header(buf, kind)
    off = _HEADER.size
    if len(buf) < off + _RX_COUNT.size:
        raise DecodeError(f"{what} of {len(buf)} bytes")
    (n,) = _RX_COUNT.unpack_from(buf, off)
    if n > MAX_RX:
        raise DecodeError(f"{n} records in {what}")
    off += _RX_COUNT.size
    if len(buf) != off + n * dtype.itemsize:
        raise DecodeError(f"{what} of {len(buf)} bytes for {n} records")
    return agent, tick, t, np.frombuffer(buf, dtype=dtype, count=n, offset=off).copy()


@dataclass(frozen=True)
class RadioDelivery:
    """The radio packets the medium delivered to agent ``agent`` at tick ``tick`` (sim time t).

    packets: structured array of :data:`RX_DTYPE`. In lockstep one is sent every tick,
    possibly empty, so the agent knows the tick's radio is complete.
    """

    agent: int
    tick: int
    t: float
    packets: np.ndarray

    def encode(self) -> bytes:
        return _encode_records(Kind.RADIO_RX, self.agent, self.tick, self.t, self.packets, RX_DTYPE)


#: A radio delivery's header and record count, packed in one call.
_RX_HEAD = struct.Struct("<2sBBiIdH")


class RadioDeliveries(list[RadioDelivery]):
    """The radio deliveries of one control instant; ``rows``: each one's received records
    (:func:`rx_row` bytes, joined), kept so that :meth:`payloads` encodes each as its header
    and those bytes (no per-delivery array round trip): the bytes :meth:`RadioDelivery.encode`
    gives."""

    def __init__(self, deliveries: Sequence[RadioDelivery], rows: Sequence[bytes]):
        super().__init__(deliveries)
        self.rows = list(rows)

    def payloads(self) -> list[bytes]:
        """Each delivery's encoded bytes, in order."""
        head, kind = _RX_HEAD.pack, int(Kind.RADIO_RX)
        return [
            head(MAGIC, SCHEMA_VERSION, kind, d.agent, d.tick, d.t, len(row) // RX_DTYPE.itemsize) + row
            for d, row in zip(self, self.rows)
        ]


def decode_delivery(buf: bytes) -> RadioDelivery:
    agent, tick, t, rx = _decode_records(buf, Kind.RADIO_RX, RX_DTYPE, "radio delivery")
    if len(rx) and (not bool((np.abs(rx.view(_RX_FLOATS)["f"]) <= _RX_LIMITS).all()) or int(rx["sender"].min()) < 0):
        # something is wrong: say what, field by field
        _check_vec("rx position", rx["position"], MAX_ABS_POSITION_M)
        _check_vec("rx velocity", rx["velocity"], MAX_ABS_VELOCITY)
        _check_vec("rx heading", rx["heading"], 1.0e3)
        _check_vec("rx height", rx["height"], MAX_ABS_POSITION_M)
        if not np.all(np.isfinite(rx["t"])) or np.any(rx["sender"] < 0):
            raise DecodeError("rx time not finite or sender negative")
    return RadioDelivery(agent, tick, t, rx)


# --- UVDAR detections: the neighbours one agent's cameras see -------------------------

#: One UVDAR measurement: neighbour id (as decoded: it may be wrong), its time [s],
#: position in the observer's heading frame at that time [m], covariance [m²],
#: bearing-only flag, and the observer's own position [m] and heading [rad] (its
#: odometry) at that time, so that the agent's filter can place it.
DET_DTYPE = np.dtype(
    [
        ("id", "<i4"),
        ("t", "<f8"),
        ("position", "<f8", (3,)),
        ("cov", "<f8", (3, 3)),
        ("bearing_only", "u1"),
        ("origin", "<f8", (3,)),
        ("origin_heading", "<f8"),
    ]
)


@dataclass(frozen=True)
class Detections:
    """UVDAR output for agent ``agent`` at tick ``tick``: structured array of :data:`DET_DTYPE`."""

    agent: int
    tick: int
    t: float
    tracks: np.ndarray

    def encode(self) -> bytes:
        return _encode_records(Kind.DETECTIONS, self.agent, self.tick, self.t, self.tracks, DET_DTYPE)


def decode_detections(buf: bytes) -> Detections:
    agent, tick, t, d = _decode_records(buf, Kind.DETECTIONS, DET_DTYPE, "detections")
    if len(d):
        _check_vec("detection position", d["position"], MAX_ABS_POSITION_M)
        _check_vec("detection covariance", d["cov"], 1.0e6)
        _check_vec("detection origin", d["origin"], MAX_ABS_POSITION_M)
        _check_vec("detection origin heading", d["origin_heading"], 1.0e3)
        if not np.all(np.isfinite(d["t"])) or np.any(d["id"] < 0):
            raise DecodeError("detection time not finite or id negative")
    return Detections(agent, tick, t, d)


# --- ground truth: every UAV's true state, for observers (the ROS 2 bridge) -------------

#: One UAV's true state after a tick, world frame: position [m], orientation quaternion
#: (x, y, z, w), velocity [m/s], angular velocity [rad/s], and whether it flies (neither
#: crashed nor landed).
TRUTH_DTYPE = np.dtype(
    [
        ("position", "<f8", (3,)),
        ("quaternion", "<f8", (4,)),
        ("velocity", "<f8", (3,)),
        ("angular_velocity", "<f8", (3,)),
        ("flying", "u1"),
    ]
)
_TRUTH_ORDER = struct.Struct("<d")


@dataclass(frozen=True)
class Truth:
    """The world's ground truth at the end of tick ``tick`` (sim time t [s]): ``states`` is a
    :data:`TRUTH_DTYPE` array, row i = UAV i; ``order``: the tick's ψ (NaN before there is one).
    The header's agent id is the number of UAVs."""

    tick: int
    t: float
    order: float
    states: np.ndarray

    def encode(self) -> bytes:
        rec = np.ascontiguousarray(self.states, dtype=TRUTH_DTYPE)
        return (
            _header(Kind.TRUTH, len(rec), self.tick, self.t)
            + _TRUTH_ORDER.pack(self.order)
            + _RX_COUNT.pack(len(rec))
            + rec.tobytes()
        )


def decode_truth(buf: bytes) -> Truth:
    buf = bytes(buf)
    n, tick, t = _check_header(buf, Kind.TRUTH)
    off = _HEADER.size
    if len(buf) < off + _TRUTH_ORDER.size + _RX_COUNT.size:
        raise DecodeError(f"truth of {len(buf)} bytes")
    (order,) = _TRUTH_ORDER.unpack_from(buf, off)
    (count,) = _RX_COUNT.unpack_from(buf, off + _TRUTH_ORDER.size)
    off += _TRUTH_ORDER.size + _RX_COUNT.size
    if count != n or len(buf) != off + n * TRUTH_DTYPE.itemsize:
        raise DecodeError(f"truth of {len(buf)} bytes for {n} UAVs")
    states = np.frombuffer(buf, dtype=TRUTH_DTYPE, count=n, offset=off).copy()
    if n:
        _check_vec("truth position", states["position"], MAX_ABS_POSITION_M)
        _check_vec("truth quaternion", states["quaternion"], 1.01)
        _check_vec("truth velocity", states["velocity"], MAX_ABS_VELOCITY)
        _check_vec("truth angular velocity", states["angular_velocity"], 1.0e4)
    if not (math.isnan(order) or 0.0 <= order <= 1.0 + 1e-9):
        raise DecodeError("truth order out of range")
    return Truth(tick, t, order, states)


# --- the learning env's link to a policy controller in an agent process ------------------


@dataclass(frozen=True)
class PolicyObservation:
    """Agent ``agent``'s flat observation (float32, ``zswarm.env.spaces``) at its control
    instant of tick ``tick`` (sim time t [s]), for the learning env."""

    agent: int
    tick: int
    t: float
    vector: np.ndarray

    def encode(self) -> bytes:
        v = np.ascontiguousarray(self.vector, dtype="<f4").reshape(-1)
        return _header(Kind.POLICY_OBSERVATION, self.agent, self.tick, self.t) + _RX_COUNT.pack(len(v)) + v.tobytes()


def decode_policy_observation(buf: bytes) -> PolicyObservation:
    buf = bytes(buf)
    agent, tick, t = _check_header(buf, Kind.POLICY_OBSERVATION)
    off = _HEADER.size
    if len(buf) < off + _RX_COUNT.size:
        raise DecodeError(f"policy observation of {len(buf)} bytes")
    (n,) = _RX_COUNT.unpack_from(buf, off)
    off += _RX_COUNT.size
    if len(buf) != off + 4 * n:
        raise DecodeError(f"policy observation of {len(buf)} bytes for {n} values")
    v = np.frombuffer(buf, dtype="<f4", count=n, offset=off).copy()
    if not np.all(np.isfinite(v)):
        raise DecodeError("policy observation not finite")
    return PolicyObservation(agent, tick, t, v)


_ACTION_BODY = struct.Struct("<4d")


@dataclass(frozen=True)
class PolicyAction:
    """The learning env's action for agent ``agent``'s instant of tick ``tick`` (sim time t
    [s]): a step forward, left, up [m] in its heading frame and a heading step [rad]."""

    agent: int
    tick: int
    t: float
    action: tuple[float, float, float, float]

    def encode(self) -> bytes:
        return _header(Kind.POLICY_ACTION, self.agent, self.tick, self.t) + _ACTION_BODY.pack(*self.action)


def decode_policy_action(buf: bytes) -> PolicyAction:
    buf = bytes(buf)
    agent, tick, t = _check_header(buf, Kind.POLICY_ACTION)
    if len(buf) != _HEADER.size + _ACTION_BODY.size:
        raise DecodeError(f"policy action of {len(buf)} bytes")
    a = _ACTION_BODY.unpack_from(buf, _HEADER.size)
    _check_vec("policy action", a, 1.0e3)
    return PolicyAction(agent, tick, t, a)
