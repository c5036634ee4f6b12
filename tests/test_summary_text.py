"""The terminal summary's words (launch/launcher.py format_summary): what a split, the
avoidance's climbs and the controller say, built from summary dicts (pure functions)."""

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
