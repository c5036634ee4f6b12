"""The admission checks, pure: the world's of the agents' answers, an agent's of its inputs."""

import numpy as np

from zswarm.agent.admission import FrameGuard, time_fits_tick
from zswarm.agent.perception import NeighbourTable
from zswarm.sensors.registry import frame
from zswarm.wire.messages import RX_DTYPE, Phase, RadioDelivery, RadioPacket, Reference
from zswarm.world.admission import ANSWER_WINDOW_TICKS, AnswerGuard

DT = 0.2


def _ref(i, k, t=None, pos=(0.0, 0.0, 5.0)):
    return Reference(i, k, k * DT + 0.05 if t is None else t, pos, 0.0)


def test_the_world_admits_one_answer_per_frame_sent_and_says_why_it_refuses_the_rest():
    g = AnswerGuard(3, 400.0)
    for k in range(10):
        g.frame_sent(1, k, k * DT + 0.05)
    assert g.admit("ref", _ref(3, 9)) == "sender"
    assert g.admit("ref", _ref(-1, 9)) == "sender"
    assert g.admit("ref", _ref(1, 10)) == "tick"  # no frame of tick 10 was sent
    assert g.admit("ref", _ref(1, 10**6)) == "tick"
    assert g.admit("ref", _ref(1, 9 - ANSWER_WINDOW_TICKS)) == "late"
    assert g.admit("ref", _ref(1, 9, t=9 * DT)) == "time"
    assert g.admit("ref", _ref(1, 8)) is None
    assert g.admit("ref", _ref(1, 8)) == "replay"
    assert g.admit("ref", _ref(1, 7)) == "replay"  # an answer to an older frame than one answered
    assert g.admit("ref", _ref(1, 9), waiting_tick=10) == "late"  # lockstep: the world gave up on it
    assert g.admit("ref", _ref(1, 9)) is None
    assert g.admit("ref", _ref(0, 0)) == "tick"  # nothing was sent to agent 0
    # radio packets: the same, and a position on the terrain
    pkt = RadioPacket(1, 9, 9 * DT + 0.05, (1e4, 0.0, 5.0), (0.0, 0.0, 0.0), 0.0, 3.0)
    assert g.admit("tx", pkt) == "position"
    pkt = RadioPacket(1, 9, 9 * DT + 0.05, (10.0, 0.0, 5.0), (0.0, 0.0, 0.0), 0.0, 3.0)
    assert g.admit("tx", pkt) is None  # the reference of tick 9 does not make it a replay


def _frame(k, phase=Phase.FLOCK, agent=0, x=0.0):
    return frame(agent, k, k * DT + 0.04, phase, position=(x, 0.0, 5.0), heading=0.0, height_above_ground=3.0)


def test_time_fits_its_tick():
    assert time_fits_tick(10, 2.0, DT) and time_fits_tick(10, 2.19, DT) and time_fits_tick(10, 2.2, DT)
    assert not time_fits_tick(10, 1.99, DT) and not time_fits_tick(4_000_000_000, 100.0, DT)


def test_an_agent_takes_frames_in_order_and_refuses_replays_stale_and_far_ahead_ones():
    g = FrameGuard(4, DT, 400.0)
    assert g.frame(_frame(5), 0.0) is None
    assert g.frame(_frame(5), 0.1) == "replay"  # the same frame again
    assert g.frame(_frame(5, x=1.0), 0.1) == "replay"  # another for the same tick
    assert g.frame(_frame(4), 0.1) == "stale"
    assert g.frame(frame(0, 6, 100.0, Phase.FLOCK, position=(0.0, 0.0, 5.0), height_above_ground=3.0), 0.1) == "time"
    assert g.frame(_frame(6, x=1e4), 0.1) == "position"
    assert g.frame(_frame(10_000), 0.1) == "tick"
    assert g.frame(_frame(6), 0.2) is None  # the real next one: the far-ahead one did not re-base
    assert g.frame(_frame(7, Phase.TAKEOFF), 0.4) == "phase"
    assert g.frame(_frame(8, Phase.HOVER), 0.6) is None  # flock ⇄ hover both ways (the failsafe)
    assert g.frame(_frame(9, Phase.FLOCK), 0.8) is None


def test_one_forged_frame_costs_at_most_an_instant_and_two_real_ones_re_base():
    g = FrameGuard(4, DT, 400.0)
    assert g.frame(_frame(5), 0.0) is None
    assert g.frame(_frame(15, x=3.0), 0.05) is None  # forged, 10 ticks ahead: within what 50 ms allows
    assert g.frame(_frame(6), 0.2) == "stale"  # the real ones now look old ...
    assert g.frame(_frame(7), 0.4) is None  # ... until two in a row re-base the guard
    assert g.last is not None and g.last.tick == 7
    # replayed frames never re-base it, in a row or not
    for k in (5, 6, 7):
        assert g.frame(_frame(k), 0.5) == "replay"
    # a world that jumped ahead (the router was away) is followed after two frames
    assert g.frame(_frame(50_000), 0.6) == "tick"
    assert g.frame(_frame(50_001), 0.8) is None


def test_an_end_of_run_frame_is_checked_but_never_becomes_the_last_frame():
    g = FrameGuard(4, DT, 400.0)
    assert g.frame(_frame(5), 0.0) is None
    assert g.frame(_frame(6, Phase.DONE), 0.1) is None
    assert g.last is not None and g.last.tick == 5 and g.frame(_frame(6), 0.2) is None
    assert g.frame(_frame(3, Phase.DONE), 0.3) == "stale"


def _delivery(k, senders, t_rx=None, t=None):
    rx = np.zeros(len(senders), RX_DTYPE)
    rx["sender"] = senders
    rx["t"] = k * DT if t_rx is None else t_rx
    rx["position"] = [0.0, 0.0, 5.0]
    return RadioDelivery(0, k, k * DT + 0.04 if t is None else t, rx)


def test_a_delivery_must_fit_the_run_and_the_last_frame():
    g = FrameGuard(4, DT, 400.0)
    assert g.frame(_frame(5), 0.0) is None
    assert g.delivery(_delivery(6, [1, 2]), 0.1) is None
    assert g.delivery(_delivery(6, [1, 999_999]), 0.1) == "sender"
    assert g.delivery(_delivery(6, [1], t_rx=1e12), 0.1) == "time"
    assert g.delivery(_delivery(6, [1], t=50.0), 0.1) == "time"
    assert g.delivery(_delivery(10_000, [1]), 0.1) == "tick"
    pkt = RadioPacket(2, 6, 6 * DT, (0.0, 0.0, 5.0), (0.0,) * 3, 0.0, 3.0)
    assert g.direct(pkt) is None
    assert g.direct(RadioPacket(7, 6, 6 * DT, (0.0, 0.0, 5.0), (0.0,) * 3, 0.0, 3.0)) == "sender"
    assert g.direct(RadioPacket(2, 60, 60 * DT, (0.0, 0.0, 5.0), (0.0,) * 3, 0.0, 3.0)) == "time"


def test_the_neighbour_table_stays_within_the_run_and_a_future_fix_is_not_fresh():
    table = NeighbourTable(0, n=4)
    rx = np.zeros(3, RX_DTYPE)
    rx["sender"], rx["t"] = [1, 3, 999_999], [1.0, 1.0, 1.0]
    table.update(rx)
    assert len(table._t) == 4
    assert list(table.fresh(1.5).ids) == [1, 3]
    rx = np.zeros(1, RX_DTYPE)
    rx["sender"], rx["t"] = 2, 1.0e12
    table.update(rx)
    assert list(table.fresh(1.5).ids) == [1, 3]  # a fix from the future is no fix
