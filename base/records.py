"""Records that processes leave behind, typed: the run summary and each agent's exit record.

``summary.json`` is one :class:`Summary`. The world fills in everything it knows and
writes it as its exit record; the launcher (``zswarm run``) adds what only it knows
(process ids, exit codes, the agents' reject counts, its own fault events) and writes
``summary.json`` once. A world run on its own writes its record as ``summary.json``.
Each agent writes an :class:`AgentRecord` when it exits, so nobody scrapes a log.
Keys are contracts for scripts: add fields, never rename them.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import msgspec
from msgspec import Struct

#: The summary's headline, in the order it is shown: what a run is judged by. The report's
#: summary table, the seeds table (less the keys every seed shares) and the tests read it.
HEADLINE_KEYS: tuple[str, ...] = (
    "agents",
    "sensing",
    "mode",
    "pace",
    "duration_s",
    "seed",
    "order_steady_state_moving",
    "flocked",
    "flocking_verdict",
    "order_steady_state",
    "order_steady_state_motion",
    "order_steady_state_velocity",
    "order_valid",
    "order_window_s",
    "order_final",
    "ended_by",
    "arena_exit_t_s",
    "centre_displacement_m",
    "centre_speed_mps",
    "mean_nn_distance_m",
    "groups_final",
    "min_pair_distance_m",
    "collisions",
    "crashed_agents",
    "min_terrain_clearance_m",
    "radio_loss_measured",
    "wall_time_s",
    "real_time_factor",
)

#: Every value of ``Summary.ended_by``: the flight's own ends first (the world's), then how a
#: run stopped early (the launcher's, or ``zswarm report``'s when it rebuilds a summary).
#: ``in_flight`` is only ever in the world's periodic record, while it flies.
ENDINGS: dict[str, str] = {
    "duration": "the flocking flew its whole --duration",
    "arena": "a UAV reached the arena's border",
    "stopped": "the world was stopped (SIGTERM or Ctrl-C to the world process itself)",
    "interrupted": "SIGINT (Ctrl-C) to zswarm run",
    "terminated": "SIGTERM to zswarm run",
    "router_died": "the Zenoh router died (or did not start)",
    "world_died": "the world process died or exited with an error",
    "disk_full": "the run folder's disk filled up",
    "launcher_died": "zswarm run itself died (SIGKILL, a crash); zswarm report rebuilt the summary",
    "in_flight": "the world's periodic record: the flight was still going when it was written",
}

#: headline keys that describe the run rather than its outcome (one value for all seeds)
RUN_KEYS: tuple[str, ...] = ("agents", "sensing", "mode", "pace", "duration_s", "seed")


class EventRecord(Struct, frozen=True, forbid_unknown_fields=True):
    t: float  # sim time [s]
    kind: str
    detail: str


class Summary(Struct, kw_only=True, omit_defaults=True, forbid_unknown_fields=True):
    """The run's summary (metres, seconds; None where a value does not exist, e.g. no pair)."""

    agents: int
    sensing: str
    mode: str
    pace: str
    duration_s: float
    seed: int
    order_steady_state: float | None  # μ̄: mean order over the last 100 s of flocking (all of it if shorter)
    order_window_s: float  # the flocking time μ̄ covers [s]: 100, or less when the run ended early
    ended_by: str  # how the run ended: one of ENDINGS (docs/usage.md, *How a run ends*)
    arena_exit_agents: list[int]  # who reached the arena's border
    order_final: float | None
    groups_final: int
    min_pair_distance_m: float | None
    collisions: int
    crashed_agents: list[int]
    min_terrain_clearance_m: float | None
    wall_time_s: float
    real_time_factor: float | None
    sim_time_s: float
    flight_time_s: float
    takeoff_time_s: float | None
    ticks: int
    landed_agents: list[int]
    references_clamped: int
    control_final: dict[str, str]
    silent_agent_ticks: int
    radio_sent: int
    radio_delivered: int
    radio_in_flight: int
    radio_loss_measured: float | None
    radio_delay_p50_ms: float | None
    radio_delay_p99_ms: float | None
    neighbour_age_mean_s: float | None  # age of the neighbour data held at control instants (GNSS sensing)
    neighbour_age_p50_s: float | None
    neighbour_age_p90_s: float | None
    uvdar_detections: int
    uvdar_id_swaps: int  # measurements that reached an agent with another neighbour's ID
    uvdar_reported: int  # measurements with a decoded ID that reached an agent
    uvdar_phantoms: int  # phantom detections (no UAV behind them) that reached an agent
    uvdar_detections_by_agent: list[int]
    events: list[EventRecord]
    rejected_messages: int
    rejected_by_kind: dict[str, int]
    wall_breakdown_s: dict[str, float]
    world_max_rss_mb: float
    complete: bool
    provenance: dict[str, Any] | None = None  # who made the run: zswarm.provenance.provenance() of the world process
    # measured by the world process on its wall clock (world/latency.py); absent in process
    late_ticks: int | None = None  # real time: reference after reference_deadline_s, or never; lockstep: gone on without it
    control_instants: int | None = None
    reference_latency_p50_ms: float | None = None  # sensor frame published → reference received
    reference_latency_p99_ms: float | None = None
    world_cpu_s: float | None = None  # user + system CPU of the world process [s]
    world_kernels: str | None = None  # the world's per-step path flown: numpy (the reference) or numba (ZSWARM_WORLD_KERNELS)
    controller: str | None = None  # the agents' controller, MODULE:CLASS or file.py:CLASS
    controller_errors: int | None = None  # control instants whose controller raised or gave a non-finite command (all agents)
    # ψ over the headings the UAVs move along (the virtual heading where the law keeps one,
    # else the velocity's), beside ψ over the physical headings (order_steady_state)
    order_steady_state_motion: float | None = None
    order_final_motion: float | None = None
    # ψ over the directions the UAVs actually move (their horizontal velocities), whatever the law
    order_steady_state_velocity: float | None = None
    order_valid: bool | None = None  # False: fewer than two UAVs flew at some tick of μ̄'s window; μ̄ is then null
    order_invalid_reason: str | None = None  # why not, in words
    flying_final: int | None = None  # UAVs in the air at the end (neither crashed nor landed)
    centre_displacement_m: float | None = None  # the flock centre from the start of flocking to the end [m]
    centre_speed_mps: float | None = None  # the flock centre's mean horizontal speed over μ̄'s window [m/s]
    mean_nn_distance_m: float | None = None  # mean nearest-neighbour distance over μ̄'s window [m]
    arena_exit_t_s: float | None = None  # when a UAV reached the arena's border [s sim time]
    arena_exit_edge: int | None = None  # which border edge (arena.polygon_m corner k → k+1) it reached
    avoidance_climbs: int | None = None  # times a UAV began to climb over another (the MPC's collision avoidance); None: off
    heading_law: str | None = None  # flocking.heading_law: with "fixed", order_steady_state is the start alignment
    # UAVs flown from outside the swarm (external_control: the ROS 2 bridge's --ros2-control)
    external_control: list[int] | None = None
    commands_applied: int | None = None  # outside references the flight stack took
    commands_rejected: dict[str, int] | None = (
        None  # dropped by the world, by reason (rate, out_of_bounds, not_flown, not_external)
    )
    # The headline (docs/fidelity.md, *The headline*): ψ over the unit horizontal velocities, a UAV
    # slower than 5 cm/s counting as 0, mean over μ̄'s window; it moves only with what the flock does
    order_steady_state_moving: float | None = None
    order_final_moving: float | None = None
    order_start: float | None = None  # ψ over the physical headings when flocking began (the start alignment)
    heading_change_max_deg: float | None = None  # the largest turn of a flying UAV's heading from its start value [deg]
    heading_turn_rms_deg: float | None = None  # at the end, the RMS over the flying UAVs of heading − its start value [deg]
    # True: the headings ended within 10° RMS of where flocking began: order_steady_state is then the start
    # alignment, whatever the law (world/verdict.py)
    heading_held: bool | None = None
    flocked: bool | None = None  # aligned and one group and travelled (world/verdict.py's thresholds)
    flocking_verdict: str | None = None  # the same in one line: aligned or not, one group or split, travelled m
    first_split_t_s: float | None = None  # when the flock first split into groups for ≥ 10 s [s sim time]; None: never
    group_gap_m: float | None = None  # at the end, the smallest distance between two UAVs of different groups [m]
    group_link_m: float | None = None  # two UAVs closer than this are in one group (flocking.d_lim) [m]
    # each agent's flocking instants (row i = agent i): how many it flew, how many went without
    # a reference taken (silent, or late past the next instant), how many of its references
    # the gate refused (off the terrain, under it): with the agents' controller_errors, the
    # share the controller failed at (world/verdict.py's CONTROLLER_FAILED_MAX_SHARE)
    agent_flock_instants: list[int] | None = None
    agent_missed_instants: list[int] | None = None
    agent_refused_references: list[int] | None = None
    # added by the launcher
    processes: dict[str, int | list[int]] | None = None
    agent_exit_codes: dict[str, int | None] | None = None
    rejected_by_process: dict[str, int] | None = None
    agent_max_rss_mb: dict[str, float] | None = None
    launcher_wall_time_s: float | None = None
    startup_s: float | None = None  # launch → every agent's liveliness token seen
    agent_cpu_s: dict[str, float] | None = None  # user + system CPU per agent process [s]
    agent_pss_mb: dict[str, float] | None = None  # proportional set size per agent at exit [MB]
    agent_uss_mb: dict[str, float] | None = None  # private memory per agent at exit [MB]
    agent_instant_cpu_us: dict[str, float] | None = (
        None  # CPU per control instant, median over agents [µs]: receive, decode, hear, law, encode, send, process
    )
    agent_radio_sent: dict[str, int] | None = None  # radio packets each agent put on air
    agent_radio_heard: dict[str, dict[str, int]] | None = None  # direct radio: what each agent received, by sender
    agent_controller_errors: dict[str, int] | None = None  # controller_errors of each agent that had any
    # (controller errors + missed instants + refused references) / flocking instants, over all
    # agents; controller_failed: above CONTROLLER_FAILED_MAX_SHARE (zswarm run exits 4)
    failed_instant_share: float | None = None
    controller_failed: bool | None = None
    faults_not_done: list[str] | None = None  # scripted faults timed after the run ended ("t=190 kill agent=3")
    realtime_behind_s: float | None = None  # realtime: the most the world's sim time fell behind the wall clock [s]
    agents_stopped: list[int] | None = None  # agents the launcher had to stop: still running well after the world exited
    agent_records_missing: list[int] | None = None  # agents that left no exit record (and were not killed by a scripted fault)
    ros2_bridge: dict[str, Any] | None = None  # the ROS 2 bridge's exit record (zswarm run --ros2): what it published and dropped
    ended_detail: str | None = None  # how the run ended, in words (who stopped it, which process died, at what sim time)


class AgentRecord(Struct, kw_only=True, forbid_unknown_fields=True):
    """What one agent process reports when it exits."""

    agent: int
    exit_code: int
    rejected: int  # messages rejected in all
    rejected_by_kind: dict[str, int]
    max_rss_mb: float
    references_sent: int
    cpu_s: float | None = None  # user + system CPU time of the process [s]
    pss_mb: float | None = None  # proportional set size at exit: shared pages (libraries) split among their users [MB]
    uss_mb: float | None = None  # unique (private) set size at exit: what this process alone costs [MB]
    radio_sent: int | None = None  # radio packets this agent put on air
    radio_heard: dict[str, int] | None = None  # direct radio: packets received, by sender id
    controller_errors: int | None = None  # control instants whose controller raised or gave a non-finite command
    instant_cpu_us: dict[str, float] | None = None  # CPU per answered instant [µs]: zswarm.agent.costs.PARTS and "process"


def write(path: Path, record: Struct) -> None:
    """Write a record as indented JSON, atomically (a reader never sees half a file).

    OSError when it cannot be written (a full disk, a folder that is not writable): the
    file is then as it was, and no ``.tmp`` is left behind."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        tmp.write_bytes(encode(record))
        tmp.replace(path)
    except BaseException:  # broad: whatever cut the write short (a full disk, Ctrl-C) is re-raised below
        # a full disk leaves an empty or cut .tmp: nobody must mistake it for a record
        try:
            tmp.unlink(missing_ok=True)
        except OSError:
            pass
        raise


def encode(record: Struct) -> bytes:
    """A record as the indented JSON :func:`write` puts in its file."""
    return msgspec.json.format(msgspec.json.encode(record), indent=2) + b"\n"


def read_summary(path: Path) -> Summary:
    return msgspec.json.decode(Path(path).read_bytes(), type=Summary)


def read_agent(path: Path) -> AgentRecord | None:
    """An agent's exit record, or None if it never wrote one (killed, say)."""
    try:
        return msgspec.json.decode(Path(path).read_bytes(), type=AgentRecord)
    except (OSError, msgspec.DecodeError, msgspec.ValidationError):
        return None


def cpu_seconds() -> float:
    """User + system CPU time of this process so far [s]."""
    import resource

    ru = resource.getrusage(resource.RUSAGE_SELF)
    return round(ru.ru_utime + ru.ru_stime, 3)


def memory_mb() -> tuple[float | None, float | None]:
    """(PSS, USS) of this process now [MB], from /proc/self/smaps_rollup (None elsewhere).

    RSS counts every shared library page in full in every process; PSS splits shared
    pages among the processes mapping them, USS counts only private ones: N agents cost
    the machine about N × PSS."""
    try:
        fields = {}
        for line in open("/proc/self/smaps_rollup"):
            parts = line.split()
            if len(parts) >= 2 and parts[1].isdigit():
                fields[parts[0].rstrip(":")] = int(parts[1])
    except OSError:
        return None, None
    pss = fields.get("Pss")
    uss = fields.get("Private_Clean", 0) + fields.get("Private_Dirty", 0)
    return (None if pss is None else round(pss / 1024, 1)), round(uss / 1024, 1)


#: Run-folder files of a world started on its own (``zswarm world --out DIR``, no ``--record``):
#: its marker, left when it starts (one JSON object: run, pid, host, started_at [s since the epoch], starts)
WORLD_STARTED = "logs/world.started"
#: the record a world started again into a folder where its run already flew leaves when it refuses to fly it twice
WORLD_REFUSED = "logs/world.refused.json"


class WorldRefusal(Struct, kw_only=True, forbid_unknown_fields=True):
    """Why a world refused to fly its run (``logs/world.refused.json``): the run had already
    flown into this folder, and a world flies a run once (a crash and a restart must not fly
    it again from t = 0 over what the first flight wrote)."""

    run: str
    refused_at: float  # when [s since the epoch]
    exit_code: int  # the refusing world's (zswarm.world.node.EXIT_ALREADY_FLOWN)
    detail: str  # the log line, in words
    crashed: bool  # the earlier flight left no summary.json: its world ended without one (SIGKILL, the OOM killer)
    flown_until_s: float | None  # the last sim time in metrics.csv [s]; None: no row
    earlier_start: dict[str, Any] | None  # the marker (WORLD_STARTED) the earlier start left


def read_refusal(path: Path) -> WorldRefusal | None:
    """A world's refusal record, or None if there is none (or it cannot be read)."""
    try:
        return msgspec.json.decode(Path(path).read_bytes(), type=WorldRefusal)
    except (OSError, msgspec.DecodeError, msgspec.ValidationError):
        return None
