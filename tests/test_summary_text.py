"""The terminal summary's words (results/summary_text.py, launch/launcher.py format_summary): what a split, the
avoidance's climbs and the controller say, built from summary dicts (pure functions)."""

from pathlib import Path

from zswarm.launch.launcher import climbs_text, heading_law_text, split_text


def test_a_split_flock_says_so_and_how_far_apart_against_the_link_distance():
    s = {"groups_final": 3, "first_split_t_s": 212.4, "group_gap_m": 11.6, "group_link_m": 7.2}
    text = split_text(s)
    assert "split into 3 groups" in text and "t=212.4 s" in text
    assert "11.6 m apart" in text and "closer than 7.2 m" in text


def test_one_group_says_what_one_group_means_and_a_rejoined_flock_says_it_split():
    assert "one group" in split_text({"groups_final": 1, "group_link_m": 7.2})
    rejoined = split_text({"groups_final": 1, "first_split_t_s": 40.0, "group_link_m": 7.2})
    assert "split, and joined again" in rejoined and "t=40.0 s" in rejoined


def test_climbs_and_the_heading_law_are_explained_or_absent():
    assert "lifted a UAV over another" in climbs_text({"avoidance_climbs": 15})
    assert climbs_text({"avoidance_climbs": None}) == ""
    assert "heading law: fixed" in heading_law_text({"heading_law": "fixed"})
    assert heading_law_text({"heading_law": None}) == ""


def test_the_terminal_and_report_md_render_the_same_facts_from_one_renderer():
    """results/summary_text.py: one row per fact, aligned text for the terminal, a markdown
    table for report.md; the warnings the same in both."""
    import msgspec

    from zswarm.config import Scenario
    from zswarm.launch.launcher import empty_summary, format_summary
    from zswarm.results.summary_text import summary_lines, summary_rows, warning_lines

    s = msgspec.to_builtins(empty_summary(Scenario().replace(agents=3)))
    s |= {"pace": "realtime", "realtime_behind_s": 2.4, "real_time_factor": 0.93, "avoidance_climbs": 2}
    rows = summary_rows(s)
    text, md = summary_lines(s, "text"), summary_lines(s, "markdown")
    assert len(text) == len(rows) == len(md) - 2 and md[:2] == ["| fact | value |", "|---|---|"]
    for (label, value), t, m in zip(rows, text, md[2:], strict=True):
        assert t.startswith(label) and t.endswith(value) and m == f"| {label} | {value} |"
    assert "3  (gnss, 3d, realtime), seed 1" in dict(rows)["agents"]
    assert "n/a      the run flew no tick" == dict(rows)["order (flock)"]
    terminal = format_summary(msgspec.convert(s, type=type(empty_summary(Scenario()))), Path("runs/x"))
    assert all(line in terminal.splitlines() for line in text)
    said = warning_lines(s, "text")
    assert said and said[-1] == terminal.splitlines()[-1]
    assert warning_lines(s, "markdown")[0].startswith("> **warning**:") and warning_lines(s, "markdown")[1] == ""
