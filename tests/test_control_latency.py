"""control_latency_s: an agent's answer takes effect exactly that long after its control
instant, in lockstep (waited for, while physics steps) and in real time (held until then),
with every agent's brain in process (no Zenoh; the process graph's lockstep equality with
in process is tests/test_swarm_integration.py's)."""

import numpy as np
import pytest

from zswarm.config import Scenario, ScenarioError, resolve
from zswarm.launch.inprocess import InProcessLink
from zswarm.wire.messages import RadioPacket, Reference
from zswarm.world.core import WorldCore


def small(**over) -> Scenario:
    return resolve(
        {"agents": 4, "seed": 5, "duration_s": 6.0, "hover_s": 1.0, "terrain": {"extent_m": 60.0}, "record": False, **over}
    )


class AnswersOnArrival(InProcessLink):
    """The in-process brains, as a real-time link: what they answer to the frames sent comes
    back at the next arrivals() (right after the physics step that followed the instant)."""

    lockstep = False

    def __init__(self, sc: Scenario):
        super().__init__(sc)
        self._sent: list[int] = []

    def send(self, frames, radio, detections) -> None:
        super().send(frames, radio, detections)
        self._sent += [f.agent for f in frames]

    def arrivals(self) -> tuple[list[Reference], list[RadioPacket]]:
        agents, self._sent = self._sent, []
        refs, pkts, _ = self.replies(-1, agents, set(agents) if self.radio else set())
        return refs, pkts


def fly_and_time_effects(sc: Scenario, link) -> tuple[WorldCore, list[float]]:
    """Each applied reference's delay after its control instant [s], but those answered
    after the last physics step (collected so that every frame is answered)."""
    core = WorldCore(sc)
    delays: list[float] = []
    apply = core.apply_reference

    def timed(ref: Reference) -> bool:
        dt = core.swarm.dt
        instant = ref.tick * core.control_dt + int(core.schedule.control_step[ref.sender]) * dt
        if not core.done:
            delays.append(core.swarm.t - instant)
        return apply(ref)

    core.apply_reference = timed  # type: ignore[method-assign]
    try:
        while not core.done:
            core.tick(link)
    finally:
        core.close()
    return core, delays


@pytest.mark.integration
@pytest.mark.parametrize("latency", [0.0, 0.01, 0.03])
def test_in_lockstep_every_answer_takes_effect_its_latency_after_its_instant(latency):
    sc = small(control_latency_s=latency)
    core, delays = fly_and_time_effects(sc, InProcessLink(sc))
    assert core.latency_steps == round(latency * 100)
    answered = core.schedule.control_step.size * core.tick_count  # every instant's reference applied ...
    last = int((core.schedule.control_step + core.latency_steps >= core.substeps).sum())  # ... but those due after the end
    assert len(delays) == answered - last
    np.testing.assert_allclose(delays, latency, atol=1e-9)


@pytest.mark.integration
def test_in_real_time_an_answer_that_arrives_early_is_held_until_its_latency_has_passed():
    sc = small(control_latency_s=0.03, pace="realtime")
    core, delays = fly_and_time_effects(sc, AnswersOnArrival(sc))
    assert delays and min(delays) == pytest.approx(0.03, abs=1e-9)  # arrived after one step, held for three
    assert max(delays) == pytest.approx(0.03, abs=1e-9)


@pytest.mark.integration
def test_in_real_time_a_late_answer_takes_effect_when_it_arrives():
    sc = small(control_latency_s=0.0, pace="realtime")
    _, delays = fly_and_time_effects(sc, AnswersOnArrival(sc))
    np.testing.assert_allclose(delays, 0.01, atol=1e-9)  # no latency to wait for: the step after the instant


@pytest.mark.integration
def test_the_latency_changes_the_flight_but_not_its_determinism():
    runs = {}
    for latency in (0.0, 0.02, 0.02):
        sc = small(control_latency_s=latency)
        core, _ = fly_and_time_effects(sc, InProcessLink(sc))
        runs.setdefault(latency, []).append(core.swarm.state.position.copy())
    np.testing.assert_array_equal(runs[0.02][0], runs[0.02][1])
    assert not np.array_equal(runs[0.0][0], runs[0.02][0])


def test_a_latency_of_a_control_period_or_more_is_refused():
    with pytest.raises(ScenarioError, match="control_latency_s"):
        small(control_latency_s=0.2)
    with pytest.raises(ScenarioError, match="control_latency_s"):
        small(control_latency_s=-0.01)
