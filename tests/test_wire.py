"""Codecs round-trip and reject garbage; key expressions are scoped by run id."""

import math
import struct

import numpy as np
import pytest

from zswarm.sensors import registry
from zswarm.wire import keys
from zswarm.wire.messages import (
    DET_DTYPE,
    RX_DTYPE,
    SCHEMA_VERSION,
    DecodeError,
    Detections,
    Phase,
    RadioDelivery,
    RadioPacket,
    Reference,
    decode_delivery,
    decode_detections,
    decode_radio,
    decode_reference,
)


def _frame(**kw):
    base = dict(
        agent=3,
        tick=7,
        t=1.4,
        phase=Phase.FLOCK,
        position=(1.0, 2.0, 5.0),
        velocity=(0.5, 0.0, 0.1),
        heading=0.3,
        height_above_ground=4.2,
    )
    base.update(kw)
    return registry.frame(**base)


def test_round_trips():
    f = _frame()
    assert registry.decode_frame(f.encode()) == f
    r = Reference(2, 9, 1.8, (1.0, -2.0, 5.5), -3.0, 0.25)
    assert decode_reference(r.encode()) == r
    none = decode_reference(Reference(2, 9, 1.8, (1.0, -2.0, 5.5), -3.0).encode())
    assert math.isnan(none.motion_heading) and none.heading == -3.0  # no virtual heading: NaN on the wire
    p = RadioPacket(4, 1, 0.2, (1.0, 2.0, 3.0), (0.1, 0.2, 0.3), 1.0)
    assert decode_radio(p.encode()) == p
    rx = np.zeros(2, dtype=RX_DTYPE)
    rx["sender"] = [1, 5]
    rx["position"] = [[1, 2, 3], [4, 5, 6]]
    d = decode_delivery(RadioDelivery(0, 3, 0.6, rx).encode())
    assert d.agent == 0 and d.tick == 3 and np.array_equal(d.packets, rx)
    assert decode_delivery(RadioDelivery(0, 3, 0.6, np.zeros(0, RX_DTYPE)).encode()).packets.size == 0


@pytest.mark.parametrize(
    "buf",
    [
        b"",
        b"garbage",
        _frame().encode()[:-1],  # truncated
        _frame().encode() + b"\0",  # oversized
        Reference(1, 1, 0.0, (0, 0, 0), 0).encode(),  # wrong kind
    ],
)
def test_sensors_reject_malformed(buf):
    with pytest.raises(DecodeError):
        registry.decode_frame(buf)


def test_reject_wrong_version_nan_and_huge():
    good = bytearray(_frame().encode())
    good[2] = SCHEMA_VERSION + 1
    with pytest.raises(DecodeError, match="version"):
        registry.decode_frame(bytes(good))
    with pytest.raises(DecodeError):
        registry.decode_frame(_frame(position=(math.nan, 0.0, 0.0)).encode())
    with pytest.raises(DecodeError):
        registry.decode_frame(_frame(height_above_ground=math.inf).encode())
    with pytest.raises(DecodeError):
        decode_reference(Reference(1, 1, 0.0, (1e9, 0, 0), 0).encode())
    with pytest.raises(DecodeError):
        decode_radio(RadioPacket(1, 1, 0.0, (0, 0, 0), (0, 0, math.inf), 0).encode())
    rx = np.zeros(1, dtype=RX_DTYPE)
    rx["position"] = [[math.nan, 0, 0]]
    with pytest.raises(DecodeError):
        decode_delivery(RadioDelivery(0, 0, 0.0, rx).encode())
    # a delivery whose count claims more packets than the payload holds
    buf = bytearray(RadioDelivery(0, 0, 0.0, np.zeros(1, RX_DTYPE)).encode())
    struct.pack_into("<H", buf, 20, 5)
    with pytest.raises(DecodeError):
        decode_delivery(bytes(buf))


def test_random_bytes_never_raise_anything_but_decode_error():
    rng = np.random.default_rng(0)
    good = _frame().encode()
    for _ in range(2000):
        n = int(rng.integers(0, 120))
        buf = rng.integers(0, 256, n, dtype=np.uint8).tobytes()
        if rng.random() < 0.5:  # keep a valid header, scramble the rest
            buf = good[:20] + buf
        for decode in (registry.decode_frame, decode_reference, decode_radio, decode_delivery):
            try:
                decode(buf)
            except DecodeError:
                pass


def test_keys_are_scoped_and_ids_parse():
    assert keys.sensors("r1", 3) == "zswarm/r1/agent/3/sensors"
    assert keys.radio_rx("r1", 3) == "zswarm/r1/agent/3/radio/rx"
    assert keys.reference("r1", 3) == "zswarm/r1/agent/3/reference"
    assert keys.radio_tx("r1", 3) == "zswarm/r1/radio/tx/3"
    assert keys.alive("r1", "agent", 3) == "zswarm/r1/alive/agent/3"
    for k in (
        keys.sensors("r", 12),
        keys.radio_rx("r", 12),
        keys.reference("r", 12),
        keys.radio_tx("r", 12),
        keys.alive("r", "agent", 12),
    ):
        assert keys.agent_id_of(k) == 12
    assert keys.agent_id_of("zswarm/r/agent/x/reference") is None
    # a liveliness token read back: its role and id (the launcher's watch, the router's run-over)
    assert keys.alive_of(keys.alive("r", "world", 0)) == ("world", "0")
    assert keys.alive_of(keys.alive("r", "env", 0)) == ("env", "0")
    assert keys.alive_of(keys.sensors("r", 1)) is None and keys.alive_of("zswarm/r/alive/agent") is None
    with pytest.raises(ValueError):
        keys.check_run_id("a/b")
    assert keys.check_run_id("r0123abc") == "r0123abc"


def test_detections_round_trip_and_reject_garbage():
    d = np.zeros(2, dtype=DET_DTYPE)
    d["id"] = [2, 5]
    d["position"] = [[3, 1, 0], [-4, 2, 0.5]]
    d["cov"] = np.eye(3) * 0.01
    out = decode_detections(Detections(1, 4, 0.8, d).encode())
    assert out.agent == 1 and np.array_equal(out.tracks, d)
    bad = d.copy()
    bad["cov"][0, 0, 0] = np.nan
    with pytest.raises(DecodeError):
        decode_detections(Detections(1, 4, 0.8, bad).encode())
    with pytest.raises(DecodeError):
        decode_detections(Detections(1, 4, 0.8, d).encode()[:-3])
    with pytest.raises(DecodeError):  # a sensor frame is not a detection list
        decode_detections(_frame().encode())


def test_endpoints_from_flags_and_environment_and_the_ordinal_of_a_host_name():
    from zswarm.wire.session import agent_id_from_hostname, endpoint_list

    assert endpoint_list("tcp/10.0.0.1:7447,tcp/10.0.0.2:7447") == ["tcp/10.0.0.1:7447", "tcp/10.0.0.2:7447"]
    assert endpoint_list(["tcp/a:1", " tcp/b:2  tcp/c:3 "]) == ["tcp/a:1", "tcp/b:2", "tcp/c:3"]
    assert endpoint_list(None) == [] and endpoint_list("") == []
    assert agent_id_from_hostname("agent-7") == 7
    assert agent_id_from_hostname("zswarm-agent-12.zswarm.default.svc.cluster.local") == 12
    assert agent_id_from_hostname("agent") is None and agent_id_from_hostname("agent-7x") is None
