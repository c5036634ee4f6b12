"""A control instant's messages encoded in one pass: every agent's bytes are the single-message encoder's."""

import numpy as np
import pytest

from zswarm.sensors import registry
from zswarm.wire.messages import (
    FIX_VALID,
    HEADER_DTYPE,
    RADIO_SLOT,
    RX_DTYPE,
    Phase,
    RadioDeliveries,
    RadioDelivery,
    RadioPacket,
    SensorFrame,
    SensorFrames,
    decode_delivery,
    frame_dtype,
    rx_records,
    rx_row,
)


def _records(n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` records of the registry's layout, every reading a random value within its bounds."""
    layout = registry.layout()
    rec = layout.records(n)
    for r in layout.readings:
        lo, hi = max(r.low, -1e3), min(r.high, 1e3)
        rec[r.name] = rng.uniform(lo, hi, (n, *r.shape))
    return rec


def test_the_header_record_is_the_struct_header():
    f = registry.frame(3, 7, 1.4, Phase.FLOCK, position=(1.0, 2.0, 5.0))
    layout = registry.layout()
    assert frame_dtype(layout).itemsize == len(f.encode())
    head = np.frombuffer(f.encode(), dtype=HEADER_DTYPE, count=1)[0]
    assert (head["magic"], head["version"], head["kind"], head["agent"], head["tick"], head["t"]) == (b"ZS", 5, 1, 3, 7, 1.4)


@pytest.mark.parametrize("n", [0, 1, 9, 100])
def test_a_batch_of_frames_encodes_each_as_the_single_frame_encoder(n):
    rng = np.random.default_rng(n)
    layout = registry.layout()
    agents = rng.permutation(3 * n)[:n].tolist()  # any ids, in any order
    phases = [Phase(int(p)) for p in rng.integers(0, len(Phase), n)]
    flags = rng.integers(0, 4, n)  # FIX_VALID and RADIO_SLOT, either, both, neither
    rec = _records(n, rng)
    tick, t = 4_000_000_000, 1234.5678901  # a u32 tick near its top, a time with every bit used
    batch = SensorFrames(layout, agents, tick, t, phases, flags, rec)
    singles = [SensorFrame(i, tick, t, p, r, int(fl)) for i, p, r, fl in zip(agents, phases, layout.rows(rec), flags)]
    assert len(batch) == n
    assert batch.payloads() == [f.encode() for f in singles]  # byte for byte
    assert list(batch) == singles  # the frames, built when read
    for payload, f in zip(batch.payloads(), singles):
        assert registry.decode_frame(payload) == f
    if n:
        assert batch[-1] == singles[-1] and batch[1:3] == singles[1:3]
        assert batch[0].fix_valid == bool(flags[0] & FIX_VALID) and batch[0].radio_slot == bool(flags[0] & RADIO_SLOT)


def test_a_frame_read_from_a_batch_is_its_own_copy():
    layout = registry.layout()
    rec = _records(2, np.random.default_rng(1))
    batch = SensorFrames(layout, [0, 1], 3, 0.6, [Phase.HOVER] * 2, FIX_VALID, rec)
    before = batch[0]
    rec["position"] = 0.0  # the caller's records change after the batch was built
    assert batch[0] == before and batch.payloads()[0] == before.encode()


def test_a_batch_of_radio_deliveries_encodes_each_as_the_single_encoder():
    rng = np.random.default_rng(2)
    pkts = [
        RadioPacket(int(s), 5, float(rng.uniform(0, 100)), tuple(rng.normal(0, 50, 3)), tuple(rng.normal(0, 5, 3)), 0.3, 4.0)
        for s in range(6)
    ]
    rows = [b"".join(rx_row(p) for p in pkts[:k]) for k in (0, 1, 3, 6)]  # an empty delivery too
    deliveries = [RadioDelivery(i, 11, 2.2, rx_records([r])) for i, r in zip([4, 0, 7, 2], rows)]
    batch = RadioDeliveries(deliveries, rows)
    assert list(batch) == deliveries
    assert batch.payloads() == [d.encode() for d in deliveries]  # byte for byte
    for payload, d in zip(batch.payloads(), deliveries):
        back = decode_delivery(payload)
        assert (back.agent, back.tick, back.t) == (d.agent, d.tick, d.t) and np.array_equal(back.packets, d.packets)
    assert RadioDeliveries([], []).payloads() == []
    assert rx_records([]).dtype == RX_DTYPE
