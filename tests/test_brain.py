"""The agent's pure core (Brain) fed frames directly: no Zenoh, no process."""

import numpy as np
import pytest

from zswarm.agent.brain import Brain
from zswarm.agent.flocking import ProximalFlocking
from zswarm.config import FlockingParams
from zswarm.sensors import registry
from zswarm.wire.messages import DET_DTYPE, FIX_VALID, RX_DTYPE, Phase

P = FlockingParams()


def brain_of(agent, mode, uvdar_filter="kalman"):
    """A brain with the paper's law at its defaults, as an agent process builds it."""
    return Brain(agent, ProximalFlocking(agent, {"mode": mode}), mode, uvdar_filter)


def frame(tick, t, phase=Phase.FLOCK, pos=(0.0, 0.0, 5.0), heading=0.0, hag=5.0, flags=FIX_VALID):
    return registry.frame(
        0, tick, t, phase, flags, position=pos, velocity=(0.0, 0.0, 0.0), heading=heading, height_above_ground=hag
    )


def rx(sender, t, pos, height=0.0):
    r = np.zeros(1, dtype=RX_DTYPE)
    r["sender"], r["t"], r["position"], r["height"] = sender, t, pos, height
    return r


def test_outside_flocking_it_holds_where_it_is():
    b = brain_of(0, "3d")
    ref = b.decide(frame(0, 0.0, Phase.HOVER, pos=(1.0, 2.0, 5.0), heading=0.3))
    assert ref.position == (1.0, 2.0, 5.0) and ref.heading == 0.3 and b.controller.state is None


def test_alone_it_flies_forward_by_the_bias():
    b = brain_of(0, "3d")
    ref = b.decide(frame(5, 1.0, heading=np.pi / 2))
    assert ref.tick == 5 and ref.sender == 0
    assert np.allclose(ref.position, (0.0, P.b_s, 5.0), atol=1e-12)


def test_without_a_fix_it_repeats_the_last_reference():
    b = brain_of(0, "3d")
    first = b.decide(frame(1, 0.2, pos=(10.0, -4.0, 5.0)))
    lost = b.decide(frame(2, 0.4, pos=(0.0, 0.0, 0.0), flags=0))
    assert lost.position == first.position and lost.heading == first.heading
    assert lost.tick == 2
    # a brain that never had a fix asks for nothing it could not know: the origin, its heading
    assert brain_of(1, "3d").decide(frame(0, 0.0, heading=0.7, flags=0)).position == (0.0, 0.0, 0.0)


def test_a_neighbour_heard_on_the_radio_attracts_and_goes_stale():
    b = brain_of(0, "3d")
    b.hear(rx(1, 1.0, (7.0, 0.0, 5.0), height=5.0))  # 7 m ahead, level: beyond d_des, inside d_lim 7.2 m
    ref = b.decide(frame(6, 1.2))
    assert ref.position[0] > P.b_s + 0.1  # pulled forward beyond the bias
    b2 = brain_of(0, "3d")
    b2.hear(rx(1, 1.0, (9.0, 0.0, 5.0)))
    stale = b2.decide(frame(20, 3.2))  # heard 2.2 s ago: dropped
    assert stale.position[0] == pytest.approx(P.b_s)
    b3 = brain_of(0, "3d")
    b3.hear(rx(0, 1.0, (3.0, 0.0, 5.0)))  # a packet claiming to be from us is no neighbour
    assert b3.decide(frame(6, 1.2)).position[0] == pytest.approx(P.b_s)


def _det(i, t, pos, origin=(0.0, 0.0, 5.0), heading=0.0, sigma=0.1):
    d = np.zeros(1, dtype=DET_DTYPE)
    d["id"], d["t"], d["position"], d["origin"], d["origin_heading"] = i, t, pos, origin, heading
    d["cov"] = np.eye(3) * sigma**2
    return d


def test_uvdar_measurements_are_filtered_placed_and_age_out():
    b = brain_of(0, "2d")
    # 3 m to the left, seen ten times (10 Hz) before the filter validates the track
    for k in range(9):
        b.see(_det(1, 0.1 * k, (0.0, 3.0, 0.0)))
    assert b.decide(frame(5, 0.95, heading=0.0)).position[0] == pytest.approx(P.b_s)  # not validated yet
    b.see(_det(1, 0.9, (0.0, 3.0, 0.0)))
    ref = b.decide(frame(6, 1.0, heading=0.0))
    assert b.controller.state is not None and b.controller.state.heading_d < 0  # too close on the left: turned away (right)
    assert ref.position[2] == pytest.approx(5.0)  # 2d: the altitude is held
    # measured with the observer facing north: placed with its own origin and heading
    c = brain_of(0, "2d", uvdar_filter="none")
    c.see(_det(1, 1.0, (3.0, 0.0, 0.0), origin=(10.0, 0.0, 5.0), heading=np.pi / 2))  # 3 m ahead of a north-facing UAV
    assert c.uvdar is not None
    ids, pos = c.uvdar.positions(1.0)
    assert list(ids) == [1] and pos[0] == pytest.approx([10.0, 3.0, 5.0])
    # a track unseen for 3 s is dropped
    assert len(c.uvdar.positions(4.5)[0]) == 0
