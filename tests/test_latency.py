"""The world's sensor-to-reference latency and late-tick count (world/latency.py)."""

import pytest

from zswarm.world.latency import ReplyClock


def test_latency_percentiles_and_late_ticks():
    c = ReplyClock(deadline_s=0.2)
    for k in range(100):
        c.sent(0, k, 10.0 + k)
        c.received(0, k, 10.0 + k + (0.001 if k < 98 else 0.5))  # two answers after the deadline
    c.received(0, 5, 99.0)  # a second answer to one instant counts once
    c.received(3, 7, 99.0)  # an answer to an instant never sent is ignored
    s = c.stats(now=200.0)
    assert s["control_instants"] == 100 and s["late_ticks"] == 2
    assert s["reference_latency_p50_ms"] == pytest.approx(1.0, abs=1e-6)
    assert s["reference_latency_p99_ms"] > 1.0


def test_unanswered_instants_are_late_once_their_deadline_has_passed():
    c = ReplyClock(deadline_s=0.2)
    for i in range(100):
        c.sent(i, 1, 0.0)
    c.sent(100, 2, 9.95)  # sent just before the end: not late yet
    for i in range(50):
        c.received(i, 1, 0.05)
    c.expire(now=5.0)
    c.received(60, 1, 5.1)  # came after it was expired: not counted again
    s = c.stats(now=10.0)
    assert s["late_ticks"] == 50 and s["control_instants"] == 101


def test_in_lockstep_the_wall_clock_makes_no_tick_late_only_the_world_giving_up_does():
    """lockstep: the world waits, so a reference 5 s late on the wall clock (a loaded
    machine) is on time in sim time; an instant the world stopped waiting for without
    its reference (tick timeout, agent gone) is late, once, whatever comes after."""
    c = ReplyClock(deadline_s=0.2, lockstep=True)
    for k in range(10):
        c.sent(0, k, float(k))
        c.sent(1, k, float(k))
        c.received(0, k, k + 5.0)  # slow, but waited for
    for k in range(3):
        c.unanswered(1, k)  # agent 1 silent past the tick timeout at ticks 0-2
    c.unanswered(1, 2)  # the same instant given up twice: counted once
    c.unanswered(0, 4)  # answered already: not late
    for k in range(3, 10):
        c.received(1, k, k + 0.01)
    c.received(1, 1, 20.0)  # an answer after the world gave up: not counted again
    s = c.stats(now=1000.0)
    assert s["late_ticks"] == 3 and s["control_instants"] == 20
    assert s["reference_latency_p99_ms"] == pytest.approx(5000.0)  # the latency is still the wall clock's
    # real time, the same answers: every one past its deadline is late
    r = ReplyClock(deadline_s=0.2)
    for k in range(10):
        r.sent(0, k, float(k))
        r.received(0, k, k + 5.0)
    assert r.stats(now=1000.0)["late_ticks"] == 10
