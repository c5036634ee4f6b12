"""ROS 2 Jazzy messages as rmw_zenoh carries them: classic little-endian CDR, from plain numbers.

The message types, their CDR and their RIHS01 type hashes come from rosbags' Jazzy type store
(``Stores.ROS2_JAZZY``), loaded on first use, so ``import zswarm.ros2.messages`` costs nothing
and needs rosbags only when a message is built (the ``ros2`` extra).

rmw_zenoh serializes with Fast CDR in ``DDS_CDR`` mode (classic CDR, XCDR1) at the host's
endianness (ros2/rmw_zenoh ``rmw_zenoh_cpp/src/detail/cdr.cpp:23-28`` at
``d0ed920afebf008659ab02e4584eb2466cbba29b``), the type support writing the 4-byte
encapsulation header first: ``00 01 00 00`` for little-endian (CDR_LE), which is what
rosbags' ``serialize_cdr(..., little_endian=True)`` writes (checked in the tests).

Units: positions [m], angles [rad] (a quaternion ``(x, y, z, w)`` or a yaw about +z),
velocities [m/s] and [rad/s], stamps in simulated seconds (``builtin_interfaces/Time``:
``sec`` int32, ``nanosec`` uint32 in [0, 1e9)). Frames follow REP 103/105: ENU ``map`` or
``odom``, FLU ``base_link``; an Odometry's twist is in its child frame.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np

ODOMETRY = "nav_msgs/msg/Odometry"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
FLOAT64 = "std_msgs/msg/Float64"
CLOCK = "rosgraph_msgs/msg/Clock"
#: the types this module builds (and the one it decodes, PoseStamped)
TYPES = (ODOMETRY, POSE_STAMPED, TF_MESSAGE, FLOAT64, CLOCK)
#: the 4-byte encapsulation header of classic little-endian CDR (CDR_LE)
CDR_LE_HEADER = b"\x00\x01\x00\x00"
#: the largest PoseStamped :func:`decode_pose_stamped` decodes [bytes]. One in frame ``world``
#: is 84 bytes (encapsulation 4, stamp 8, frame_id 4 + 6, padding 6, pose 56); 1 KiB
#: leaves room for a frame_id of ~950 characters and refuses anything that cannot be a pose.
MAX_POSE_STAMPED_BYTES = 1024


@cache
def typestore():
    """rosbags' ROS 2 Jazzy type store (imported on first use)."""
    try:
        from rosbags.typesys import Stores, get_typestore
    except ImportError as e:  # pragma: no cover - the ros2 extra is missing
        raise ImportError("zswarm.ros2.messages needs rosbags: pip install 'zswarm[ros2]'") from e
    return get_typestore(Stores.ROS2_JAZZY)


@cache
def type_hash(type_name: str) -> str:
    """The RIHS01 type hash (REP 2011) of a Jazzy type, e.g. ``RIHS01_df668c74…`` for std_msgs/msg/String."""
    return typestore().hash_rihs01(type_name)


def type_hashes() -> dict[str, str]:
    """The RIHS01 hash of every type in :data:`TYPES`."""
    return {t: type_hash(t) for t in TYPES}


def stamp(t: float) -> tuple[int, int]:
    """Sim seconds -> ``(sec, nanosec)``, rounded to the nanosecond, ``nanosec`` in [0, 1e9)."""
    if not math.isfinite(t):
        raise ValueError(f"stamp must be finite, got {t}")
    ns = round(t * 1e9)
    sec, nanosec = divmod(ns, 1_000_000_000)
    if not -(2**31) <= sec < 2**31:
        raise ValueError(f"stamp {t} s does not fit builtin_interfaces/Time's int32 seconds")
    return int(sec), int(nanosec)


def seconds(sec: int, nanosec: int) -> float:
    return sec + nanosec * 1e-9


def quaternion(orientation: float | Sequence[float]) -> tuple[float, float, float, float]:
    """A unit quaternion ``(x, y, z, w)`` from a yaw [rad] about +z or from a quaternion (normalised)."""
    if np.ndim(orientation) == 0:
        yaw = float(orientation)  # type: ignore[arg-type]
        return 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)
    q = np.asarray(orientation, dtype=np.float64).reshape(-1)
    if q.shape != (4,):
        raise ValueError(f"a quaternion is (x, y, z, w), got shape {q.shape}")
    n = float(np.linalg.norm(q))
    if not math.isfinite(n) or n < 1e-12:
        raise ValueError(f"not a rotation: {q}")
    x, y, z, w = (q / n).tolist()
    return x, y, z, w


def yaw_of(q: Sequence[float] | np.ndarray) -> float:
    """Heading [rad] about +z of a quaternion ``(x, y, z, w)`` (ZYX yaw)."""
    x, y, z, w = (float(v) for v in q)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _rotate_inverse(q: tuple[float, float, float, float], v: np.ndarray) -> np.ndarray:
    """``v`` expressed in the frame rotated by ``q``: R(q)^T v."""
    x, y, z, w = q
    r = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    return r.T @ v


def _vec3(v, what: str) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64).reshape(-1)
    if a.shape != (3,):
        raise ValueError(f"{what} is 3 numbers, got shape {a.shape}")
    return a


def _covariance(c) -> np.ndarray:
    if c is None:
        return np.zeros(36, dtype=np.float64)
    a = np.asarray(c, dtype=np.float64).reshape(-1)
    if a.shape != (36,):
        raise ValueError(f"a covariance is 6 x 6 (36 numbers), got {a.size}")
    return a


def _serialize(msg, type_name: str) -> bytes:
    return bytes(typestore().serialize_cdr(msg, type_name, little_endian=True))


def _header(t: float, frame_id: str):
    T = typestore().types
    sec, nanosec = stamp(t)
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec), frame_id=frame_id)


def _pose(position, orientation):
    T = typestore().types
    p = _vec3(position, "a position")
    x, y, z, w = quaternion(orientation)
    return T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](x=float(p[0]), y=float(p[1]), z=float(p[2])),
        orientation=T["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w),
    )


def _vector3(v):
    a = _vec3(v, "a vector")
    return typestore().types["geometry_msgs/msg/Vector3"](x=float(a[0]), y=float(a[1]), z=float(a[2]))


def odometry(
    t: float,
    position,
    orientation,
    linear=(0.0, 0.0, 0.0),
    angular=(0.0, 0.0, 0.0),
    *,
    frame_id: str = "map",
    child_frame_id: str = "base_link",
    velocity_frame: str = "child",
    pose_covariance=None,
    twist_covariance=None,
) -> bytes:
    """nav_msgs/msg/Odometry, CDR. The twist is in ``child_frame_id`` (REP 105): pass
    ``velocity_frame="parent"`` to give world-frame velocities, rotated into the body here."""
    if velocity_frame not in ("child", "parent"):
        raise ValueError(f"velocity_frame is 'child' or 'parent', got {velocity_frame!r}")
    T = typestore().types
    q = quaternion(orientation)
    lin, ang = _vec3(linear, "a linear velocity"), _vec3(angular, "an angular velocity")
    if velocity_frame == "parent":
        lin, ang = _rotate_inverse(q, lin), _rotate_inverse(q, ang)
    msg = T[ODOMETRY](
        header=_header(t, frame_id),
        child_frame_id=child_frame_id,
        pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=_pose(position, q), covariance=_covariance(pose_covariance)),
        twist=T["geometry_msgs/msg/TwistWithCovariance"](
            twist=T["geometry_msgs/msg/Twist"](linear=_vector3(lin), angular=_vector3(ang)),
            covariance=_covariance(twist_covariance),
        ),
    )
    return _serialize(msg, ODOMETRY)


def pose_stamped(t: float, position, orientation, *, frame_id: str = "map") -> bytes:
    """geometry_msgs/msg/PoseStamped, CDR."""
    T = typestore().types
    return _serialize(T[POSE_STAMPED](header=_header(t, frame_id), pose=_pose(position, orientation)), POSE_STAMPED)


@dataclass(frozen=True)
class Transform:
    """One transform of a TF message: ``child`` in ``parent`` at time ``t``."""

    t: float
    parent: str
    child: str
    translation: Sequence[float]
    orientation: float | Sequence[float]


def tf_message(transforms: Iterable[Transform]) -> bytes:
    """tf2_msgs/msg/TFMessage (what /tf and /tf_static carry), CDR."""
    T = typestore().types
    items = []
    for tr in transforms:
        p = _vec3(tr.translation, "a translation")
        x, y, z, w = quaternion(tr.orientation)
        items.append(
            T["geometry_msgs/msg/TransformStamped"](
                header=_header(tr.t, tr.parent),
                child_frame_id=tr.child,
                transform=T["geometry_msgs/msg/Transform"](
                    translation=T["geometry_msgs/msg/Vector3"](x=float(p[0]), y=float(p[1]), z=float(p[2])),
                    rotation=T["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w),
                ),
            )
        )
    return _serialize(T[TF_MESSAGE](transforms=items), TF_MESSAGE)


def float64(value: float) -> bytes:
    """std_msgs/msg/Float64, CDR."""
    return _serialize(typestore().types[FLOAT64](data=float(value)), FLOAT64)


def clock(t: float) -> bytes:
    """rosgraph_msgs/msg/Clock (what /clock carries for ``use_sim_time``), CDR."""
    T = typestore().types
    sec, nanosec = stamp(t)
    return _serialize(T[CLOCK](clock=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)), CLOCK)


@dataclass(frozen=True)
class PoseReference:
    """A decoded PoseStamped: the reference a ROS node sends (``cmd_reference``)."""

    t: float
    frame_id: str
    position: np.ndarray  # (3,) [m]
    orientation: np.ndarray  # (4,) unit quaternion (x, y, z, w)

    @property
    def yaw(self) -> float:
        return yaw_of(self.orientation)


def decode_pose_stamped(data: bytes) -> PoseReference:
    """geometry_msgs/msg/PoseStamped from CDR; strict: at most :data:`MAX_POSE_STAMPED_BYTES`,
    classic CDR (either endianness), a finite position and a non-zero quaternion (normalised
    here), else ValueError."""
    if len(data) > MAX_POSE_STAMPED_BYTES:
        raise ValueError(f"{len(data)} bytes: larger than any PoseStamped decoded here ({MAX_POSE_STAMPED_BYTES})")
    data = bytes(data)
    if len(data) < 4 or data[0] != 0 or data[1] not in (0, 1):
        raise ValueError(f"not classic CDR (header {data[:4].hex()})")
    try:
        msg: Any = typestore().deserialize_cdr(data, POSE_STAMPED)
    except Exception as e:  # rosbags raises several kinds on short or corrupt input
        raise ValueError(f"not a PoseStamped: {e}") from e
    p, o = msg.pose.position, msg.pose.orientation
    position = np.array([p.x, p.y, p.z], dtype=np.float64)
    if not np.all(np.isfinite(position)):
        raise ValueError(f"position is not finite: {position}")
    q = np.array(quaternion((o.x, o.y, o.z, o.w)), dtype=np.float64)
    s = msg.header.stamp
    return PoseReference(t=seconds(s.sec, s.nanosec), frame_id=msg.header.frame_id, position=position, orientation=q)
