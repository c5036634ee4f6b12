"""The summary in words, rendered in one place: the terminal's text at the end of ``zswarm
run`` and report.md's *Summary* section show the same facts (:func:`summary_rows`), each
line from :func:`summary_lines` (``fmt``: ``"text"`` or ``"markdown"``), and the same
warnings (:func:`warning_lines`, world/verdict.py's). Pure functions of a summary dict
(``msgspec.to_builtins`` of a :class:`zswarm.records.Summary`)."""

from __future__ import annotations

from pathlib import Path

from zswarm.world.verdict import controller_warnings, summary_warnings

#: the renderings: the terminal's aligned text, report.md's table and block quotes
FORMATS = ("text", "markdown")
LABEL_WIDTH = 20
RULE = "-" * 60


def _f(v, nd: int = 3) -> str:
    return "n/a" if v is None else (f"{v:.{nd}f}" if isinstance(v, float) else str(v))


def summary_rows(s: dict) -> list[tuple[str, str]]:
    """The summary's facts as (label, text) pairs, in the order they are shown."""
    f = _f
    return [
        ("agents", f"{s['agents']}  ({s['sensing']}, {s['mode']}, {s['pace']}), seed {s['seed']}"),
        ("controller", f"{s.get('controller') or 'n/a'}{heading_law_text(s)}"),
        (
            "flight",
            f"{f(s.get('flight_time_s'), 1)} s flocking (at most {f(s['duration_s'], 1)}) after take-off and hover; "
            f"{f(s.get('sim_time_s'), 1)} s simulated",
        ),
        ("order (flock)", order_text(s)),
        ("verdict", s.get("flocking_verdict") or "n/a"),
        ("order (heading)", heading_order_text(s)),
        ("order (motion)", f"{f(s.get('order_steady_state_motion'), 4)}   over the headings the UAVs move along"),
        (
            "order (velocity)",
            f"{f(s.get('order_steady_state_velocity'), 4)}   over the directions of their velocities (heading below 5 cm/s)",
        ),
        ("order (final)", f"{f(s.get('order_final_moving'), 4)}   psi of the velocities at the end"),
        ("subgroups (final)", f"{s['groups_final']}{split_text(s)}"),
        (
            "flock centre",
            f"moved {f(s.get('centre_displacement_m'), 1)} m, {f(s.get('centre_speed_mps'), 2)} m/s; {ended_line(s)}",
        ),
        ("min pair distance", f"{f(s['min_pair_distance_m'], 2)} m"),
        ("min clearance", f"{f(s['min_terrain_clearance_m'], 2)} m above terrain"),
        ("collisions", f"{s['collisions']}   crashed agents: {s['crashed_agents'] or 'none'}{climbs_text(s)}"),
        ("radio", f"{s.get('radio_delivered', 0)} of {s.get('radio_sent', 0)} receptions delivered"),
        ("rejected messages", f"{s.get('rejected_messages', 0)}   silent agent-ticks: {s.get('silent_agent_ticks', 0)}"),
        ("wall time", f"{f(s['wall_time_s'], 1)} s   real-time factor {f(s['real_time_factor'], 2)}"),
    ]


def summary_lines(s: dict, fmt: str = "text") -> list[str]:
    """The facts of :func:`summary_rows`, one line each: ``text`` aligned for the terminal,
    ``markdown`` a table (its header first)."""
    rows = summary_rows(s)
    if fmt == "text":
        return [f"{label:<{LABEL_WIDTH}}{text}" for label, text in rows]
    if fmt == "markdown":
        return ["| fact | value |", "|---|---|", *[f"| {label} | {_md(text)} |" for label, text in rows]]
    raise ValueError(f"fmt: {fmt!r} is none of {FORMATS}")


def warning_lines(s: dict, fmt: str = "text", *, controller: bool = True, run: bool = True) -> list[str]:
    """What makes the run's numbers suspect: the controller's failure (``controller``) and
    the run's warnings (``run``; world/verdict.py). ``text``: a line each; ``markdown``: a
    block quote each, its first word bold, a blank line after it."""
    said = (controller_warnings(s) if controller else []) + (summary_warnings(s) if run else [])
    if fmt == "text":
        return said
    if fmt == "markdown":
        return [line for w in said for line in (f"> **{w.split(':', 1)[0]}**:{w.split(':', 1)[1]}", "")]
    raise ValueError(f"fmt: {fmt!r} is none of {FORMATS}")


def terminal_text(s: dict, out: Path) -> str:
    """The summary ``zswarm run`` prints at the end (run folder ``out``)."""
    return "\n".join(
        [
            "",
            *warning_lines(s, run=False),
            f"zswarm run summary  ({out})",
            RULE,
            *summary_lines(s, "text"),
            RULE,
            f"summary.json, metrics.csv, scenario.json and logs/ are in {out}",
            *warning_lines(s, controller=False),
        ]
    )


def _md(text: str) -> str:
    return text.replace("|", "\\|")


def split_text(s: dict) -> str:
    """Whether the flock split, when it first did, and how far apart its groups ended against
    the distance that links two UAVs into one group (absent when it never split)."""
    t, gap, link = s.get("first_split_t_s"), s.get("group_gap_m"), s.get("group_link_m")
    groups = s.get("groups_final") or 0
    if t is None and gap is None:
        return f"   (one group: each UAV within {link:.1f} m of another of it)" if groups == 1 and link else ""
    text = f"   the flock split into {groups} groups" if groups > 1 else "   the flock split, and joined again"
    text += "" if t is None else f", first at t={t:.1f} s"
    if gap is not None:
        text += f"; the nearest UAVs of two groups {gap:.1f} m apart"
        text += "" if link is None else f" (one group: closer than {link:.1f} m)"
    return text


def climbs_text(s: dict) -> str:
    """How often the MPC's collision avoidance lifted a UAV over another (absent when it was off)."""
    n = s.get("avoidance_climbs")
    return "" if n is None else f"; avoidance climbs: {n} (times the collision avoidance lifted a UAV over another)"


def heading_law_text(s: dict) -> str:
    """The heading law the controller flew, where it has one (flocking.heading_law)."""
    law = s.get("heading_law")
    return "" if not law else f"   heading law: {law}"


def order_text(s: dict) -> str:
    """The headline: ψ of the velocities (order_steady_state_moving), or why there is none."""
    if s.get("order_valid") is False:
        return f"n/a      {s.get('order_invalid_reason') or 'too few UAVs flying'}"
    mu = s.get("order_steady_state_moving")
    return (
        f"{'n/a' if mu is None else f'{mu:.4f}'}   psi of the velocities, mean over the last "
        f"{s.get('order_window_s', 100):g} s (a UAV under 5 cm/s counts as 0)"
    )


def order_line(s: dict) -> str:
    """The summary's headline line, labelled as the terminal shows it."""
    return f"{'order (flock)':<{LABEL_WIDTH}}{order_text(s)}"


def heading_order_line(s: dict) -> str:
    """ψ over the physical headings, labelled as the terminal shows it."""
    return f"{'order (heading)':<{LABEL_WIDTH}}{heading_order_text(s)}"


def heading_order_text(s: dict) -> str:
    """ψ over the physical headings, labelled the start alignment when no heading turned
    (decided from the flight: ``heading_held``, whatever the law is called)."""
    mu = s.get("order_steady_state")
    line = f"{'n/a' if mu is None else f'{mu:.4f}'}   over the physical headings"
    if s.get("heading_held"):
        start = s.get("order_start")
        line += (
            f": the start alignment (the headings ended {s.get('heading_turn_rms_deg', 0):.1f} deg RMS from their start"
            + ("" if start is None else f"; {start:.4f} at the start")
            + ")"
        )
    return line


def ended_line(s: dict) -> str:
    """How the run ended: the border (who, which edge, when) or its ``ended_by``."""
    if s.get("ended_by") == "arena":
        who = ", ".join(str(a) for a in s.get("arena_exit_agents") or [])
        edge = s.get("arena_exit_edge")
        return f"border reached at t={s.get('arena_exit_t_s')} s (agent {who}, edge {edge})"
    return f"ended by {s.get('ended_by')}"
