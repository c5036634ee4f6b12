"""The run's summary, built in one place (pure): :func:`build_summary` from the scenario and
what the world measured (:class:`Flight`), or from the scenario alone for a run that flew
nothing (the launcher's summary when the world left no record).

Every key and its meaning is :class:`zswarm.records.Summary`'s (a contract: docs/usage.md);
this module only says how each is computed. Units: metres, seconds (sim time unless a key
says wall), degrees where a key ends in ``_deg``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from zswarm.config import Scenario
from zswarm.records import EventRecord, Summary
from zswarm.world.metrics import group_gap
from zswarm.world.runlog import STEADY_WINDOW_S, Aggregates, rounded
from zswarm.world.verdict import heading_held, judge

#: the built-in flocking law, the one controller with a heading law
BUILT_IN_LAW = "zswarm.agent.flocking:ProximalFlocking"


def heading_law(sc: Scenario) -> str | None:
    """The built-in law's heading law as the agents fly it (a ``[controller.params]`` key
    overrides ``[flocking]``); None for any other controller."""
    if sc.controller.name != BUILT_IN_LAW:
        return None
    return str(sc.controller.params.get("heading_law", sc.flocking.heading_law))


@dataclass(frozen=True)
class Flight:
    """What the world measured of a run, up to sim time ``t`` [s] (read at the end of a tick)."""

    t: float  # sim time [s]
    ticks: int
    done: bool  # the run reached its end (duration or an early ending)
    ended: tuple[str, float] | None  # (why, sim time [s]) when it ended early (FlightPhases.ended)
    flight_time_s: float  # flocking time flown [s]
    takeoff_end_t: float | None  # when take-off completed [s]
    acc: Aggregates  # metrics.csv's running aggregates (the world's RunLog)
    d_lim: float  # two UAVs closer than this are in one group [m]
    flock_instants: list[int]  # per agent
    missed_instants: list[int]
    refused_references: list[int]
    gate: dict[str, int]  # ReferenceGate counts: rejected, below_terrain, clamped
    arena_exit_agents: list[int]
    arena_exit_t: float | None  # [s]
    arena_exit_edge: int | None
    commands_applied: int
    commands_rejected: dict[str, int]
    avoidance_climbs: int | None  # None: avoidance off
    collisions: int
    crashed: list[int]
    landed: list[int]
    control_final: dict[str, str]  # agent id → who flies it
    silent_ticks: int  # agent-ticks without a reference (lockstep)
    radio: dict[str, Any]  # Medium.stats()
    ages: tuple[float | None, float | None, float | None]  # neighbour data age: mean, p50, p90 [s]
    uvdar: dict[str, Any]  # detections, id_swaps, reported, phantoms, detections_by_agent
    events: list[EventRecord]
    wall: dict[str, float]  # wall time [s] by part


def build_summary(
    sc: Scenario,
    flight: Flight | None,
    *,
    wall_time_s: float = 0.0,
    rejected_by_kind: dict[str, int] | None = None,
    wall_breakdown: bool = True,
    max_rss_mb: float = 0.0,
    kernels: str | None = None,
) -> Summary:
    """The summary of a run of ``sc`` that measured ``flight`` (None: it flew no tick; not
    complete, ``ended_by`` ``stopped`` until the caller says how). ``wall_time_s``: the world's
    wall time [s]; ``rejected_by_kind``: the node's decode rejects; ``max_rss_mb``: its memory;
    ``kernels``: the per-step path it flew (world/kernels.py)."""
    if flight is None:
        return Summary(**_settings(sc), **_nothing_flown(sc))
    rejected = {
        **(rejected_by_kind or {}),
        "reference_out_of_bounds": flight.gate["rejected"],
        "reference_below_terrain": flight.gate["below_terrain"],
    }
    return Summary(
        **_settings(sc),
        **_order(sc, flight),
        **_flight(flight),
        **_exchange(flight),
        heading_law=heading_law(sc),
        external_control=list(sc.external_control) or None,
        commands_applied=flight.commands_applied if sc.external_control else None,
        commands_rejected=dict(flight.commands_rejected) if sc.external_control else None,
        rejected_messages=sum(rejected.values()),
        rejected_by_kind=rejected,
        wall_time_s=round(wall_time_s, 3),
        real_time_factor=round(flight.t / wall_time_s, 3) if wall_time_s > 0 else None,
        wall_breakdown_s={k: round(v, 3) for k, v in flight.wall.items()} if wall_breakdown else {},
        world_max_rss_mb=max_rss_mb,
        world_kernels=kernels,
        complete=flight.done,
    )


def _settings(sc: Scenario) -> dict[str, Any]:
    """What the scenario set, flown or not."""
    return dict(
        agents=sc.agents,
        sensing=sc.sensing,
        mode=sc.resolved_mode,
        pace=sc.pace,
        duration_s=sc.duration_s,
        seed=sc.seed,
        controller=sc.controller.name,
    )


def _nothing_flown(sc: Scenario) -> dict[str, Any]:
    """Every measured key of a run that flew no tick: zero, empty or None."""
    return dict(
        order_steady_state=None, order_window_s=0.0, ended_by="stopped", arena_exit_agents=[], order_final=None,
        groups_final=0, min_pair_distance_m=None, collisions=0, crashed_agents=[], min_terrain_clearance_m=None,
        wall_time_s=0.0, real_time_factor=None, sim_time_s=0.0, flight_time_s=0.0, takeoff_time_s=None, ticks=0,
        landed_agents=[], references_clamped=0, control_final={}, silent_agent_ticks=0, radio_sent=0, radio_delivered=0,
        radio_in_flight=0, radio_loss_measured=None, radio_delay_p50_ms=None, radio_delay_p99_ms=None,
        neighbour_age_mean_s=None, neighbour_age_p50_s=None, neighbour_age_p90_s=None, uvdar_detections=0,
        uvdar_id_swaps=0, uvdar_reported=0, uvdar_phantoms=0, uvdar_detections_by_agent=[0] * sc.agents, events=[],
        rejected_messages=0, rejected_by_kind={}, wall_breakdown_s={}, world_max_rss_mb=0.0, complete=False,
        order_valid=False, order_invalid_reason="the run flew no tick",
        flocked=False, flocking_verdict="did not flock: the run flew no tick",
    )  # fmt: skip


def _order(sc: Scenario, f: Flight) -> dict[str, Any]:
    """ψ (the order) in its variants, the headings' turn, the groups and the verdict."""
    acc, t = f.acc, f.t
    last = acc.last or {}
    valid, why = acc.order_validity(t)
    c0, c1 = acc.centre_start, acc.centre_last
    moved = None if c0 is None or c1 is None else math.hypot(c1[0] - c0[0], c1[1] - c0[1])
    moving = acc.steady_state_order(t, acc.order_moving) if valid else None
    groups_final = int(last.get("groups", 0))
    turned = None if acc.heading_start is None else math.degrees(acc.heading_change_max)
    turn_rms = None if acc.heading_start is None else math.degrees(acc.heading_turn_rms)
    verdict = judge(moving, groups_final, moved, sc.flocking.d_des)
    gap = None if acc.last_positions is None else group_gap(acc.last_positions, f.d_lim)
    return dict(
        order_steady_state_moving=rounded(moving),
        order_final_moving=rounded(last.get("order_moving", float("nan"))),
        order_start=rounded(acc.order_start),
        heading_change_max_deg=rounded(turned, 3),
        heading_turn_rms_deg=rounded(turn_rms, 3),
        heading_held=None if turn_rms is None else heading_held(turn_rms),
        flocked=verdict.flocked if acc.heading_start is not None else False,
        flocking_verdict=verdict.text if acc.heading_start is not None else "did not flock: the swarm never flocked",
        first_split_t_s=rounded(acc.first_split_t, 3),
        group_gap_m=rounded(gap, 3),
        group_link_m=rounded(f.d_lim, 3),
        order_steady_state_motion=rounded(acc.steady_state_order(t, acc.order_motion)) if valid else None,
        order_steady_state_velocity=rounded(acc.steady_state_order(t, acc.order_velocity)) if valid else None,
        order_final_motion=rounded(last.get("order_motion", float("nan"))),
        order_valid=valid,
        order_invalid_reason=why,
        centre_displacement_m=None if moved is None else rounded(moved, 3),
        centre_speed_mps=rounded(acc.window_mean(acc.centre_speed, t), 4),
        mean_nn_distance_m=rounded(acc.window_mean(acc.nn, t), 3),
        order_steady_state=rounded(acc.steady_state_order(t)) if valid else None,
        order_window_s=round(min(STEADY_WINDOW_S, f.flight_time_s), 3),
        order_final=rounded(last.get("order", float("nan"))),
        groups_final=groups_final,
        min_pair_distance_m=rounded(acc.min_pair),
        min_terrain_clearance_m=rounded(acc.min_clearance),
        flying_final=int(last.get("flying", 0)),
    )


def _flight(f: Flight) -> dict[str, Any]:
    """How the flight went and ended: time, crashes, landings, who flew each UAV, events."""
    return dict(
        arena_exit_t_s=f.arena_exit_t,
        arena_exit_edge=f.arena_exit_edge,
        arena_exit_agents=f.arena_exit_agents,
        ended_by=f.ended[0] if f.ended else ("duration" if f.done else "stopped"),
        avoidance_climbs=f.avoidance_climbs,
        collisions=f.collisions,
        crashed_agents=f.crashed,
        landed_agents=f.landed,
        sim_time_s=round(f.t, 3),
        flight_time_s=round(f.flight_time_s, 3),
        takeoff_time_s=None if f.takeoff_end_t is None else round(f.takeoff_end_t, 3),
        ticks=f.ticks,
        control_final=f.control_final,
        events=f.events,
    )


def _exchange(f: Flight) -> dict[str, Any]:
    """What passed between the agents and the world: instants, references, radio, UVDAR."""
    mean, p50, p90 = f.ages
    return dict(
        agent_flock_instants=f.flock_instants,
        agent_missed_instants=f.missed_instants,
        agent_refused_references=f.refused_references,
        references_clamped=f.gate["clamped"],
        silent_agent_ticks=f.silent_ticks,
        **f.radio,
        neighbour_age_mean_s=mean,
        neighbour_age_p50_s=p50,
        neighbour_age_p90_s=p90,
        uvdar_detections=f.uvdar["detections"],
        uvdar_id_swaps=f.uvdar["id_swaps"],
        uvdar_reported=f.uvdar["reported"],
        uvdar_phantoms=f.uvdar["phantoms"],
        uvdar_detections_by_agent=f.uvdar["detections_by_agent"],
    )


def ids_where(mask: np.ndarray) -> list[int]:
    """The ids where ``mask`` is true, as plain ints (the summary's lists)."""
    return [int(i) for i in np.nonzero(mask)[0]]
