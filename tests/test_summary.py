"""The run's summary has one builder (world/summary.py build_summary, pure): the world's
summary and the launcher's for a run that flew nothing both come from it."""

import msgspec

from zswarm.config import Scenario
from zswarm.launch.launcher import empty_summary
from zswarm.world.runlog import Aggregates
from zswarm.world.summary import Flight, build_summary


def _flight(**kw) -> Flight:
    facts = dict(
        t=12.0, ticks=60, done=False, ended=None, flight_time_s=0.0, takeoff_end_t=4.2, acc=Aggregates(), d_lim=7.2,
        flock_instants=[0, 0, 0], missed_instants=[0, 0, 0], refused_references=[0, 1, 0],
        gate={"rejected": 2, "below_terrain": 1, "clamped": 5}, arena_exit_agents=[], arena_exit_t=None,
        arena_exit_edge=None, commands_applied=0, commands_rejected={}, avoidance_climbs=None, collisions=0,
        crashed=[], landed=[1], control_final={"0": "agent", "1": "landed", "2": "agent"}, silent_ticks=3,
        radio={"radio_sent": 4, "radio_delivered": 3, "radio_in_flight": 0, "radio_loss_measured": 0.25,
               "radio_delay_p50_ms": 1.0, "radio_delay_p99_ms": 2.0},
        ages=(0.1, 0.1, 0.2), uvdar={"detections": 0, "id_swaps": 0, "reported": 0, "phantoms": 0,
                                     "detections_by_agent": [0, 0, 0]},
        events=[], wall={"physics_s": 1.23456},
    )  # fmt: skip
    facts.update(kw)
    return Flight(**facts)


def test_a_run_that_flew_nothing_is_the_launchers_empty_summary_from_the_same_builder():
    sc = Scenario().replace(agents=3)
    s = build_summary(sc, None)
    assert msgspec.json.encode(s) == msgspec.json.encode(empty_summary(sc))
    assert (s.complete, s.ended_by, s.ticks, s.uvdar_detections_by_agent) == (False, "stopped", 0, [0, 0, 0])
    assert s.flocking_verdict == "did not flock: the run flew no tick" and s.controller == sc.controller.name


def test_the_world_summary_counts_the_gate_with_the_nodes_rejects_and_says_how_the_run_ended():
    sc = Scenario().replace(agents=3)
    s = build_summary(sc, _flight(), wall_time_s=6.0, rejected_by_kind={"reference": 4})
    assert s.rejected_by_kind == {"reference": 4, "reference_out_of_bounds": 2, "reference_below_terrain": 1}
    assert s.rejected_messages == 7 and s.references_clamped == 5 and s.real_time_factor == 2.0
    assert s.ended_by == "stopped" and not s.complete and s.landed_agents == [1]
    assert s.flocking_verdict == "did not flock: the swarm never flocked" and s.flocked is False
    assert s.wall_breakdown_s == {"physics_s": 1.235} and s.takeoff_time_s == 4.2
    assert build_summary(sc, _flight(done=True)).ended_by == "duration"
    arena = build_summary(sc, _flight(done=True, ended=("arena", 30.0), arena_exit_agents=[2], arena_exit_edge=1))
    assert (arena.ended_by, arena.arena_exit_agents, arena.arena_exit_edge, arena.complete) == ("arena", [2], 1, True)
    assert build_summary(sc, _flight(), wall_breakdown=False).wall_breakdown_s == {}
    # the per-step path the world flew is the one it was given, and absent where nothing flew
    assert build_summary(sc, _flight(), kernels="numba").world_kernels == "numba" and s.world_kernels is None
