"""rmw_zenoh's wire formats, as a ROS 2 Jazzy system sees them: pure functions, strings and bytes.

Nothing here opens a Zenoh session: a bridge declares what these functions spell. Each fact
was read in the sources; ``file:line`` below names the line in the commit given with it.

Sources (ros2/rmw_zenoh; the Jazzy release line, 0.2.x, carries the same code through the
backports its CHANGELOG lists, e.g. jazzy 0.2.4 "Change serialization format in
attachment_helpers.cpp (#605)" = rolling #601, and "Switch default durability to volatile"
#530 = rolling #521; CHANGELOG.rst of jazzy 0.2.5 at ``3e3e370d4e29440ca367ec8465a247985f752656``):

- ``LU`` = ``rmw_zenoh_cpp/src/detail/liveliness_utils.cpp`` at
  ``3411fdec149fe0c932f24d4d79ef908eb81d7482`` (2025, zenoh-cpp era)
- ``AH`` = ``rmw_zenoh_cpp/src/detail/attachment_helpers.cpp`` at
  ``534747dca92adf15e1b1b975123037ca278db5ba`` (rolling 0.7.0, 2025-04-24: after #601)
- ``PD`` = ``rmw_zenoh_cpp/src/detail/rmw_publisher_data.cpp`` at
  ``3e19ec730c529035a648aec80c0ae0a056943b8c``
- ``QC`` = ``rmw_zenoh_cpp/src/detail/qos.cpp`` at ``1322545421bb9f937c9e91bb0d1edceb2d52186f`` (0.5.0)
- ``ND`` = ``rmw_zenoh_cpp/src/detail/rmw_node_data.cpp`` at ``3411fdec149fe0c932f24d4d79ef908eb81d7482``
- ``TS`` = ``rmw_zenoh_cpp/src/detail/type_support_common.cpp`` at ``81d0361250d04946918c2acb2ab1f4a6288d059d``
- ``ZU`` = ``rmw_zenoh_cpp/src/detail/zenoh_utils.cpp`` at ``1975567954fafc615dec34682f877dc042741ae7``
- ``CX`` = ``rmw_zenoh_cpp/src/detail/rmw_context_impl_s.cpp`` at ``b3a8ef1c6e482a77429c702bdd25773ab3b95d67``
- ``XX`` = ``rmw_zenoh_cpp/src/detail/simplified_xxhash3.cpp`` at ``5503ad8bad4bf50c4c7b48afbedd08dd99cb7050``
- ``DM`` = ``docs/design.md`` at ``2feea92b2e423b74ae2a4c0171c56ac851db45af`` (examples from demo_nodes_cpp)
- the attachment's serializer: eclipse-zenoh/zenoh-cpp ``1.4.0`` (``7379592436398079934f4296d2fa90217f8eddf9``)
  ``include/zenoh/api/ext/serialization.hxx`` and eclipse-zenoh/zenoh ``1.4.0``
  (``b70ee93327d5d81e14cfd967587b3bdd55c53c41``) ``zenoh-ext/src/serialization.rs``; rmw_zenoh jazzy
  0.2.5 bumps Zenoh to 1.4.0 (its CHANGELOG)
- the QoS enum values: ros2/rmw jazzy ``c90c29700291eb975688326a31f8915803cf277d`` ``rmw/include/rmw/types.h``
  and ``rmw/include/rmw/time.h:54`` (``RMW_DURATION_INFINITE`` = {9223372036, 854775807})

- ``LB`` = ``rmw_zenoh_cpp/src/detail/liveliness_utils.cpp`` of the newer line that adds a 14th
  token part: ros2-gbp/rmw_zenoh-release tag ``upstream/0.12.0``
  (``d24514f0d9f8d898413eae32bb06202f2ac91ecc``; the same code in ``upstream/0.10.5``,
  ``398ee74c8783196f4ecf10f9449e4641b1240f01``), and ``PB`` = its ``rmw_publisher_data.cpp``

Checked again on the newest Jazzy release tree, rmw_zenoh 0.2.10 (``ros2-gbp/rmw_zenoh-release``
tag ``upstream/0.2.10``, ``70d155975adf9b2a1a920c02b247d9f2b6e6467f``): every fact below holds
there, the attachment since 0.2.4 (0.2.0-0.2.3 wrote a labelled layout) and the volatile default
since 0.2.3. The lines moved: LU:239-299 -> 290-351, LU:400-434 -> 449-484, LU:421-434 -> 471-484,
LU:436-443 -> 486-493, LU:477 -> 527, LU:501-504 -> 550-557, LU:647 -> 697, PD:93-104 -> 93-105,
PD:132 -> 134, PD:202 -> 204, PD:261-264 -> 309-312, ND:40-51 -> 43-54, TS:28-46 -> 31-48 (the
others are the same lines); the entity counter is an atomic ``fetch_add`` there
(rmw_context_impl_s.cpp:129-132), the same values; it vendors zenoh-c 1.8.0, whose zenoh-ext
writes arrays the same way; a subscription drops a sample without an attachment
(rmw_subscription_data.cpp:221-228). Its nodes are peers that connect to ``tcp/localhost:7447``
(``DEFAULT_RMW_ZENOH_SESSION_CONFIG.json5`` l.12, 44-46), where rmw_zenohd listens
(``tcp/[::]:7447``, ``DEFAULT_RMW_ZENOH_ROUTER_CONFIG.json5`` l.91-93).

The facts:

- Data key (LU:87-93, PD:132): ``<domain>/<topic without leading or trailing '/'>/<dds type>/<hash>``;
  the DDS type name is ``<pkg>::msg::dds_::<Type>_`` (TS:28-46); the hash is rosidl's ``RIHS01_<hex>``.
- Liveliness token (LU:100-114 the parts, LU:122-131 the constants, LU:400-434 the join):
  ``@ros2_lv/<domain>/<zid>/<nid>/<eid>/<kind>/<enclave>/<namespace>/<node>`` and, for a publisher
  (``MP``) or subscription (``MS``), ``/<topic>/<type>/<hash>/<qos>``. Every part but the admin
  space, ids and QoS is mangled: each ``/`` becomes ``%`` (LU:647, ``mangle_name``), so the
  default enclave ``/`` and namespace ``/`` read ``%`` and ``/chatter`` reads ``%chatter``.
  A part left empty ends the token early (LU:421-434), which receivers reject (LU:501-504): no
  part may be empty. ``zid`` is the session id as Zenoh prints it (LU:477 ``zid.to_string()``).
- The optional 14th part (LB:161-187 the index, LB:538-560 the spelling, LB:700-734 the parse;
  rosidl::Buffer support, rmw_zenoh 0.10.5 and 0.12.0, not Jazzy 0.2.x): ``backends:`` then
  ``<name>:<metadata>`` per buffer backend, sorted by name, joined by ``;``, each field escaped
  (``%`` -> ``%25``, ``;`` -> ``%3B``, ``:`` -> ``%3A``, ``/`` -> ``%2F``; LB:102-160), e.g.
  ``backends:cpu:`` (a publisher of a message type with Buffer fields always lists ``cpu``,
  PB:107-120). Receivers need only the first 13 parts of an endpoint token (LB:686) and read a
  14th only when it starts with ``backends:`` (LB:702-704). The GID is the hash of the whole
  token, 14th part included (LB:563-585).
- Ids (ND:40-51, PD:93-104; CX: ``Data::Data`` sets ``next_entity_id_(0)``, ``get_next_entity_id()``
  returns ``next_entity_id_++``, cited by name, not line): one counter per context, from 0, shared by
  nodes and their entities; a node's token carries its id twice (DM's listener: ``0/0``, its
  subscription ``0/10``).
- QoS string (LU:239-299): ``rel:dur:hist,depth:deadline_s,deadline_ns:lifespan_s,lifespan_ns:
  liveliness,lease_s,lease_ns``, each field left empty when it equals rmw_zenoh's default
  (QC:18-33: keep-last 42, reliable, volatile, infinite deadline/lifespan/lease, automatic),
  after ``best_available_qos`` (PD:64) turned system defaults into those defaults.
- GID (LU:436-443, XX): XXH3-128 (seed 0, default secret) of the whole liveliness token; the
  16 bytes are ``low64`` then ``high64``, each little-endian (memcpy on a little-endian host).
- Attachment (AH:67-74; PD:202 and PD:261-264): zenoh-ext serialization of ``int64 sequence
  number`` (from 1, ``sequence_number_++``), ``int64 source timestamp`` (system clock, ns since the
  epoch, ZU:68-72) and ``std::array<uint8_t, 16> gid``. Integers are little-endian
  (serialization.rs:313), and an array is a sequence: a LEB128 length first (serialization.hxx:
  184-186 and 237-239; serialization.rs:373-375, 396-399, 553), so 8 + 8 + 1 (0x10) + 16 = 33 bytes.
"""

from __future__ import annotations

import re
import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

ADMIN_SPACE = "@ros2_lv"
NODE, PUBLISHER, SUBSCRIPTION, SERVICE, CLIENT = "NN", "MP", "MS", "SS", "SC"
ENTITY_KINDS = (NODE, PUBLISHER, SUBSCRIPTION, SERVICE, CLIENT)
GID_SIZE = 16  # RMW_GID_STORAGE_SIZE in Jazzy (rmw/types.h:44)
ATTACHMENT_SIZE = 8 + 8 + 1 + GID_SIZE
FIRST_SEQUENCE_NUMBER = 1  # PublisherData's sequence_number_(1) (PD:202)

# rmw/types.h (jazzy): the enum values rmw_zenoh writes with std::to_string
RELIABILITY_SYSTEM_DEFAULT, RELIABILITY_RELIABLE, RELIABILITY_BEST_EFFORT = 0, 1, 2
DURABILITY_SYSTEM_DEFAULT, DURABILITY_TRANSIENT_LOCAL, DURABILITY_VOLATILE = 0, 1, 2
HISTORY_SYSTEM_DEFAULT, HISTORY_KEEP_LAST, HISTORY_KEEP_ALL = 0, 1, 2
LIVELINESS_SYSTEM_DEFAULT, LIVELINESS_AUTOMATIC, LIVELINESS_MANUAL_BY_TOPIC = 0, 1, 3
#: RMW_DURATION_INFINITE (rmw/time.h:54), rmw_zenoh's default deadline, lifespan and lease
DURATION_INFINITE = (9223372036, 854775807)

_HASH = re.compile(r"^RIHS01_[0-9a-f]{64}$")
_ZID = re.compile(r"^[0-9a-f]{1,32}$")
_ROS_TYPE = re.compile(r"^([A-Za-z][A-Za-z0-9_]*)/(msg|srv|action)/([A-Za-z][A-Za-z0-9_]*)$")
_DDS_TYPE = re.compile(r"^[A-Za-z][A-Za-z0-9_]*::(msg|srv|action)::dds_::[A-Za-z][A-Za-z0-9_]*_$")


def dds_type_name(type_name: str) -> str:
    """``geometry_msgs/msg/PoseStamped`` -> ``geometry_msgs::msg::dds_::PoseStamped_`` (TS:28-46).

    A name already in the DDS form is returned as it is.
    """
    if _DDS_TYPE.match(type_name):
        return type_name
    m = _ROS_TYPE.match(type_name)
    if not m:
        raise ValueError(f"not a ROS 2 type name (pkg/msg/Type): {type_name!r}")
    return f"{m[1]}::{m[2]}::dds_::{m[3]}_"


def _check_hash(type_hash: str) -> str:
    if not _HASH.match(type_hash):
        raise ValueError(f"not a RIHS01 type hash (RIHS01_ + 64 hex): {type_hash!r}")
    return type_hash


def _fully_qualified(name: str, what: str) -> str:
    """A ROS name as rcl hands it over: absolute, no trailing '/', no empty token."""
    if not name:
        raise ValueError(f"empty {what}")
    full = name if name.startswith("/") else "/" + name
    if full != "/" and (full.endswith("/") or "//" in full):
        raise ValueError(f"not a valid ROS {what}: {name!r}")
    return full


def mangle(name: str) -> str:
    """Each ``/`` becomes ``%`` (``mangle_name``, LU:647)."""
    return name.replace("/", "%")


def demangle(part: str) -> str:
    """Each ``%`` becomes ``/`` (``demangle_name``)."""
    return part.replace("%", "/")


def topic_key(domain_id: int, topic: str, type_name: str, type_hash: str) -> str:
    """The data key expression of a topic (LU:87-93): ``<domain>/<topic>/<dds type>/<RIHS01 hash>``.

    ``topic`` is the fully qualified name (``/robot1/chatter`` or ``robot1/chatter``); its leading
    and trailing ``/`` go, inner ones stay as key chunks. ``type_name`` may be the ROS form
    (``std_msgs/msg/String``) or the DDS form.
    """
    if domain_id < 0:
        raise ValueError(f"domain id must be >= 0, got {domain_id}")
    name = _fully_qualified(topic, "topic name").strip("/")
    if not name:
        raise ValueError("the topic name '/' has no key")
    return f"{int(domain_id)}/{name}/{dds_type_name(type_name)}/{_check_hash(type_hash)}"


@dataclass(frozen=True)
class QoS:
    """A QoS profile as rmw_zenoh holds it after ``best_available_qos`` (PD:64): no system defaults.

    The defaults are rmw_zenoh's own (QC:18-33) except the depth, 10: rclcpp's and rclpy's
    usual ``QoS(10)``. Durations are ``(sec, nsec)``.
    """

    reliability: int = RELIABILITY_RELIABLE
    durability: int = DURABILITY_VOLATILE
    history: int = HISTORY_KEEP_LAST
    depth: int = 10
    deadline: tuple[int, int] = DURATION_INFINITE
    lifespan: tuple[int, int] = DURATION_INFINITE
    liveliness: int = LIVELINESS_AUTOMATIC
    liveliness_lease: tuple[int, int] = DURATION_INFINITE


#: rmw_zenoh's default profile (QC:18-33): what the QoS string leaves out
RMW_ZENOH_DEFAULT_QOS = QoS(depth=42)


def qos_string(qos: QoS) -> str:
    """The compact QoS chunk of a token (``qos_to_keyexpr``, LU:239-299).

    >>> qos_string(QoS(depth=7))
    '::,7:,:,:,,'
    """
    d = RMW_ZENOH_DEFAULT_QOS

    def f(value, default) -> str:
        return "" if value == default else str(int(value))

    return (
        f"{f(qos.reliability, d.reliability)}:{f(qos.durability, d.durability)}:"
        f"{f(qos.history, d.history)},{f(qos.depth, d.depth)}:"
        f"{f(qos.deadline[0], d.deadline[0])},{f(qos.deadline[1], d.deadline[1])}:"
        f"{f(qos.lifespan[0], d.lifespan[0])},{f(qos.lifespan[1], d.lifespan[1])}:"
        f"{f(qos.liveliness, d.liveliness)},{f(qos.liveliness_lease[0], d.liveliness_lease[0])},"
        f"{f(qos.liveliness_lease[1], d.liveliness_lease[1])}"
    )


def _node_parts(domain_id: int, zid: str, node_id: int, entity_id: int, kind: str, node: str, namespace: str, enclave: str):
    if domain_id < 0 or node_id < 0 or entity_id < 0:
        raise ValueError("domain, node and entity ids must be >= 0")
    if not _ZID.match(zid):
        raise ValueError(f"zid must be the session id as Zenoh prints it (1-32 lowercase hex), got {zid!r}")
    if kind not in ENTITY_KINDS:
        raise ValueError(f"entity kind must be one of {ENTITY_KINDS}, got {kind!r}")
    if not node or "/" in node:
        raise ValueError(f"not a ROS node name: {node!r}")
    return [
        ADMIN_SPACE,
        str(int(domain_id)),
        zid,
        str(int(node_id)),
        str(int(entity_id)),
        kind,
        mangle(_fully_qualified(enclave or "/", "enclave")),
        mangle(_fully_qualified(namespace or "/", "namespace")),
        mangle(node),
    ]


def node_token(domain_id: int, zid: str, node_id: int, node: str, namespace: str = "/", enclave: str = "/") -> str:
    """A node's liveliness token: its id is both ``<nid>`` and ``<eid>`` (ND:40-51).

    ``namespace`` and ``enclave`` are rcl's (``/`` when none, mangled to ``%``); an empty string
    is taken as ``/``, since rmw_zenoh would otherwise cut the token short (LU:421-434).
    """
    return "/".join(_node_parts(domain_id, zid, node_id, node_id, NODE, node, namespace, enclave))


def endpoint_token(
    kind: str,
    domain_id: int,
    zid: str,
    node_id: int,
    entity_id: int,
    node: str,
    topic: str,
    type_name: str,
    type_hash: str,
    qos: QoS = QoS(),
    namespace: str = "/",
    enclave: str = "/",
    backends: Mapping[str, str] | None = None,
) -> str:
    """A publisher's (``MP``), subscription's (``MS``), service's or client's liveliness token.

    ``topic`` is fully qualified (a leading ``/`` is added if missing) and mangled whole, so
    ``/chatter`` -> ``%chatter``; the DDS type name and hash follow, then :func:`qos_string`;
    with ``backends`` (buffer backend name -> metadata, newer rmw_zenoh only) a 14th part,
    :func:`backends_part`.
    """
    if kind == NODE:
        raise ValueError("a node's token is node_token()")
    parts = _node_parts(domain_id, zid, node_id, entity_id, kind, node, namespace, enclave)
    parts += [
        mangle(_fully_qualified(topic, "topic name")),
        mangle(dds_type_name(type_name)),
        mangle(_check_hash(type_hash)),
        qos_string(qos),
    ]
    if backends:
        parts.append(backends_part(backends))
    return "/".join(parts)


_BACKEND_ESCAPES = {"%": "%25", ";": "%3B", ":": "%3A", "/": "%2F"}
_BACKEND_UNESCAPE = re.compile(r"%([0-9A-Fa-f]{2})")
BACKENDS_PREFIX = "backends:"


def _escape_backend_field(text: str) -> str:
    return "".join(_BACKEND_ESCAPES.get(c, c) for c in text)


def _unescape_backend_field(text: str) -> str:
    return _BACKEND_UNESCAPE.sub(lambda m: chr(int(m[1], 16)), text)


def backends_part(backends: Mapping[str, str]) -> str:
    """The optional 14th token part (LB:538-560): ``backends:`` then ``<name>:<metadata>``
    sorted by name, joined by ``;``, each field escaped (LB:102-126).

    >>> backends_part({"cpu": ""})
    'backends:cpu:'
    """
    if not backends or any(not name for name in backends):
        raise ValueError("backends: at least one, each with a name")
    return BACKENDS_PREFIX + ";".join(
        f"{_escape_backend_field(name)}:{_escape_backend_field(backends[name])}" for name in sorted(backends)
    )


def parse_backends(part: str) -> dict[str, str] | None:
    """A 14th token part read back as rmw_zenoh reads it (LB:700-734): name -> metadata, or
    None when the part is not a ``backends:`` list or lists none."""
    if not part.startswith(BACKENDS_PREFIX):
        return None
    parsed: dict[str, str] = {}
    for entry in part[len(BACKENDS_PREFIX) :].split(";"):
        if not entry:
            continue
        name, _, metadata = entry.partition(":")
        name = _unescape_backend_field(name)
        if name:
            parsed[name] = _unescape_backend_field(metadata)
    return parsed or None


def publisher_token(
    domain_id, zid, node_id, entity_id, node, topic, type_name, type_hash, qos=QoS(), namespace="/", enclave="/", backends=None
):
    """:func:`endpoint_token` for a publisher (``MP``)."""
    return endpoint_token(
        PUBLISHER, domain_id, zid, node_id, entity_id, node, topic, type_name, type_hash, qos, namespace, enclave, backends
    )


def subscription_token(
    domain_id, zid, node_id, entity_id, node, topic, type_name, type_hash, qos=QoS(), namespace="/", enclave="/"
):
    """:func:`endpoint_token` for a subscription (``MS``)."""
    return endpoint_token(
        SUBSCRIPTION, domain_id, zid, node_id, entity_id, node, topic, type_name, type_hash, qos, namespace, enclave
    )


@dataclass(frozen=True)
class Token:
    """A liveliness token read back into its parts (the inverse of the spelling above)."""

    domain_id: int
    zid: str
    node_id: int
    entity_id: int
    kind: str
    enclave: str
    namespace: str
    node: str
    topic: str | None = None
    type_name: str | None = None
    type_hash: str | None = None
    qos: str | None = None
    #: the optional 14th part of newer rmw_zenoh (buffer backend name -> metadata), else None
    backends: dict[str, str] | None = None


def parse_token(token: str) -> Token:
    """Split a liveliness token as rmw_zenoh's graph cache does (``Entity::make(keyexpr)``):
    a node's has 9 parts; an endpoint's at least 13 (LB:686): a 14th that starts with
    ``backends:`` (newer rmw_zenoh) is read into :attr:`Token.backends`, and, as there
    (LB:700-704), any other part past the 13th is ignored."""
    parts = token.split("/")
    if len(parts) < 9 or parts[0] != ADMIN_SPACE or any(not p for p in parts):
        raise ValueError(f"not an rmw_zenoh liveliness token: {token!r}")
    kind = parts[5]
    if kind not in ENTITY_KINDS:
        raise ValueError(f"unknown entity kind {kind!r} in {token!r}")
    if kind == NODE and len(parts) != 9:
        raise ValueError(f"a node token has 9 parts: {token!r}")
    if kind != NODE and len(parts) < 13:
        raise ValueError(f"an endpoint token has at least 13 parts: {token!r}")
    endpoint = kind != NODE
    return Token(
        domain_id=int(parts[1]),
        zid=parts[2],
        node_id=int(parts[3]),
        entity_id=int(parts[4]),
        kind=kind,
        enclave=demangle(parts[6]),
        namespace=demangle(parts[7]),
        node=demangle(parts[8]),
        topic=demangle(parts[9]) if endpoint else None,
        type_name=demangle(parts[10]) if endpoint else None,
        type_hash=demangle(parts[11]) if endpoint else None,
        qos=parts[12] if endpoint else None,
        backends=parse_backends(parts[13]) if endpoint and len(parts) > 13 else None,
    )


# --- the GID: XXH3-128 of the token (LU:436-443) ----------------------------------------------


def entity_gid(token: str) -> bytes:
    """The 16-byte GID rmw_zenoh gives an entity: XXH3-128 of its liveliness token, ``low64``
    then ``high64``, little-endian (LU:436-443) — the 128-bit value's little-endian bytes."""
    import xxhash  # the ros2 extra: the real XXH3 (rmw_zenoh's simplified_xxhash3.cpp is its port)

    return xxhash.xxh3_128_intdigest(token.encode()).to_bytes(GID_SIZE, "little")


# --- the sample attachment (AH:67-74) ------------------------------------------------------------

_ATTACHMENT = struct.Struct("<qqB16s")


def attachment(sequence_number: int, source_timestamp_ns: int, gid: bytes | Sequence[int]) -> bytes:
    """The 33 bytes rmw_zenoh attaches to every sample (AH:67-74): int64 LE sequence number,
    int64 LE source timestamp [ns since the epoch], LEB128 length 16 (one byte, 0x10), the GID."""
    gid = bytes(gid)
    if len(gid) != GID_SIZE:
        raise ValueError(f"a GID has {GID_SIZE} bytes, got {len(gid)}")
    if sequence_number < 1:
        raise ValueError("rmw_zenoh numbers a publisher's samples from 1")
    return _ATTACHMENT.pack(int(sequence_number), int(source_timestamp_ns), GID_SIZE, gid)


def parse_attachment(data: bytes) -> tuple[int, int, bytes]:
    """``(sequence_number, source_timestamp_ns, gid)`` from an attachment; strict."""
    data = bytes(data)
    if len(data) != ATTACHMENT_SIZE or data[16] != GID_SIZE:
        raise ValueError(f"not an rmw_zenoh attachment ({ATTACHMENT_SIZE} bytes, 0x10 at byte 16): {data.hex()}")
    seq, ts, _, gid = _ATTACHMENT.unpack(data)
    return seq, ts, gid


def sequence_numbers(start: int = FIRST_SEQUENCE_NUMBER):
    """The publisher's sample numbers, 1, 2, 3, … (PD:202, PD:264 ``sequence_number_++``)."""
    n = start
    while True:
        yield n
        n += 1
