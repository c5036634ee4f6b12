"""Did the swarm flock? The run's verdict from its outcome, by thresholds stated before any
run was judged by them (docs/fidelity.md, *The headline: ψ of the velocities, and what "flocked" means*). Pure, no I/O.

A flock is aligned (its UAVs move the same way), one group (each reaches every other
through neighbours within the law's cut-off) and travelling (its centre went somewhere).
Each is read from the truth, never from what the law is: a law that holds its heading and
hovers is not aligned, whatever its headings' ψ.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: Aligned: the headline ψ (``order_steady_state_moving``: unit velocities, a UAV slower
#: than 5 cm/s counting as 0) is at least this over the last 100 s. The paper calls its
#: weakest flight (UVDAR, μ̄ 0.8619) a success; nine UAVs in random directions give ≈ 0.3.
ALIGNED_MIN = 0.8

#: Travelled: the flock centre moved at least this many desired distances d_des over the
#: flocking (12 m at Table 2's 6 m): more than the start lattice's own spacing twice over,
#: so that drift in the wind and GNSS error is not read as travel.
TRAVEL_MIN_D_DES = 2.0

#: Heading held: at the end, the flying UAVs' physical headings are within this RMS [deg]
#: of their values when flocking began. Then ψ over the physical headings is still the start
#: alignment, whatever the law is called: a law that holds its heading (1–3° here), or one
#: that re-sends its noisy measured heading and lets it wander a little (the README's
#: Centroid: ≈ 9° in 160 s); a flock that turns to align from a spread start turns by tens of
#: degrees. A heading that wanders far enough from its start is no longer its start either.
HEADING_HELD_MAX_DEG = 10.0


#: Controller failed: its agents' failed flocking instants (the controller raised or gave a
#: non-finite command, the world took no reference by the next instant, or refused the one it
#: got) are more than this share of all their flocking instants. One in ten is a law that
#: does not fly the swarm, whatever the swarm's ψ (a held UAV keeps its place in the flock).
CONTROLLER_FAILED_MAX_SHARE = 0.10


def failed_share(errors: list[int], missed: list[int], refused: list[int], instants: list[int]) -> float | None:
    """The share of all agents' flocking instants that failed (each agent's failures capped at
    its instants: a held UAV's reference may be refused too); None without an instant."""
    total = sum(instants)
    if total == 0:
        return None
    failed = sum(min(e + m + r, k) for e, m, r, k in zip(errors, missed, refused, instants))
    return failed / total


def controller_health(world, errors: dict[int, int]) -> dict:
    """The summary's ``failed_instant_share`` and ``controller_failed`` from the world's
    summary ``world`` (its ``agent_flock_instants``, ``agent_missed_instants``,
    ``agent_refused_references``) and each agent's controller errors, by agent id."""
    instants = world.agent_flock_instants
    if instants is None:
        return {}
    n = len(instants)
    share = failed_share(
        [errors.get(i, 0) for i in range(n)],
        world.agent_missed_instants or [0] * n,
        world.agent_refused_references or [0] * n,
        instants,
    )
    return {
        "failed_instant_share": None if share is None else round(share, 4),
        "controller_failed": share is not None and share > CONTROLLER_FAILED_MAX_SHARE,
    }


@dataclass(frozen=True)
class Verdict:
    """aligned, one_group, travelled and flocked (all three); ``text`` says it in one line."""

    aligned: bool
    one_group: bool
    travelled: bool
    flocked: bool
    text: str


def heading_held(heading_turn_rms_deg: float | None) -> bool:
    """True when the headings ended within :data:`HEADING_HELD_MAX_DEG` [deg] RMS of their start values."""
    return heading_turn_rms_deg is not None and heading_turn_rms_deg <= HEADING_HELD_MAX_DEG


def judge(order_moving: float | None, groups_final: int, centre_moved_m: float | None, d_des_m: float) -> Verdict:
    """The verdict from the headline ψ (None: no order value), the groups at the end, the
    centre's displacement [m] over the flocking (None: unknown) and the law's d_des [m]."""
    travel_min = TRAVEL_MIN_D_DES * d_des_m
    psi_ok = order_moving is not None and math.isfinite(order_moving)
    aligned = psi_ok and order_moving >= ALIGNED_MIN  # type: ignore[operator]
    one_group = groups_final == 1
    moved = centre_moved_m if centre_moved_m is not None and math.isfinite(centre_moved_m) else None
    travelled = moved is not None and moved >= travel_min
    flocked = aligned and one_group and travelled
    parts = [
        ("no order value" if not psi_ok else f"{'aligned' if aligned else 'not aligned'} (psi {order_moving:.2f} "
         f"{'>=' if aligned else '<'} {ALIGNED_MIN:g})"),
        "one group" if one_group else (f"split into {groups_final} groups" if groups_final > 1 else "no group flying"),
        "centre did not move" if moved is None else (
            f"travelled {moved:.1f} m" + ("" if travelled else f" (< {travel_min:g} m)")
        ),
    ]  # fmt: skip
    return Verdict(aligned, one_group, travelled, flocked, f"{'flocked' if flocked else 'did not flock'}: {', '.join(parts)}")


#: A real-time run that falls further behind the wall clock than this [s], or whose real-time
#: factor is below REALTIME_MIN_RTF, says so (summary warning, progress, world log, report.md)
REALTIME_SLACK_S = 0.5
REALTIME_MIN_RTF = 0.98


def summary_warnings(s: dict) -> list[str]:
    """Lines that say what makes a run's numbers suspect (crashes, collisions, no order, real time
    not kept, agents stopped or missing), from its summary as a dict; the terminal and report.md show them."""
    out = []
    crashed = s.get("crashed_agents") or []
    if crashed or s.get("collisions"):
        out.append(f"warning: {s.get('collisions', 0)} collision(s); crashed agents {crashed}: the flight lost UAVs")
    if s.get("order_valid") is False:
        out.append(f"warning: no order value: {s.get('order_invalid_reason')}")
    behind = s.get("realtime_behind_s") or 0.0
    if s.get("pace") == "realtime" and (behind > REALTIME_SLACK_S or (s.get("real_time_factor") or 1.0) < REALTIME_MIN_RTF):
        out.append(
            f"warning: real time not kept: the world fell {behind:.1f} s behind the wall clock "
            f"(real-time factor {s.get('real_time_factor')}); timings in this run are not real time"
        )
    if s.get("agents_stopped"):
        out.append(f"warning: agents {s['agents_stopped']} had to be stopped after the run (they did not exit on their own)")
    if s.get("agent_records_missing"):
        out.append(f"warning: no exit record from agents {s['agent_records_missing']}: the summary lacks their data")
    return out


def controller_warnings(s: dict) -> list[str]:
    """The summary's first line when the controller failed at any flocking instant: an error
    above CONTROLLER_FAILED_MAX_SHARE of them (the run's numbers are not the law's), else a warning."""
    share = s.get("failed_instant_share") or 0.0
    if share <= 0.0:
        return []
    parts = []
    for key, what in (
        ("controller_errors", "raised or gave a non-finite command"),
        ("agent_missed_instants", "went without a reference"),
        ("agent_refused_references", "had their reference refused"),
    ):
        v = s.get(key)
        count = sum(v) if isinstance(v, list) else (v or 0)
        if count:
            parts.append(f"{count} {what}")
    text = f"the controller failed at {share:.1%} of the flocking instants ({', '.join(parts)}; see logs/)"
    if s.get("controller_failed"):
        return [f"error: {text}: above {CONTROLLER_FAILED_MAX_SHARE:.0%}, this run did not fly its law (exit code 4)"]
    return [f"warning: {text}"]
