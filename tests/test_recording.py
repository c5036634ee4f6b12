"""The recorder's pure geometry: airframe orientation, link arrows, the flock's box."""

import numpy as np
import pytest

from zswarm.world.recording import FLOCK_MARGIN_M, flock_box, link_segments, yaw_quaternions


def test_yaw_quaternions_rotate_about_z():
    q = yaw_quaternions([0.0, np.pi / 2, np.pi])
    assert q.shape == (3, 4)
    np.testing.assert_allclose(q[0], [0, 0, 0, 1], atol=1e-7)
    np.testing.assert_allclose(q[1], [0, 0, np.sqrt(0.5), np.sqrt(0.5)], atol=1e-7)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-6)
    # rotating +x by the quaternion of heading h gives (cos h, sin h, 0)
    h = 0.7
    x, y, z, w = yaw_quaternions([h])[0]
    rot = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w)], [2 * (x * y + z * w), 1 - 2 * (x * x + z * z)]])
    np.testing.assert_allclose(rot @ [1, 0], [np.cos(h), np.sin(h)], atol=1e-6)


def test_link_segments_run_from_the_sender_half_way_to_the_receiver():
    pos = np.array([[0, 0, 10], [10, 0, 10], [0, 20, 12]], dtype=float)
    seg = link_segments(pos, [(0, 1), (1, 0), (0, 2)])  # (receiver, sender)
    np.testing.assert_allclose(seg[0], [[10, 0, 10], [5, 0, 10]])
    np.testing.assert_allclose(seg[1], [[0, 0, 10], [5, 0, 10]])  # heard both ways: they meet
    np.testing.assert_allclose(seg[2], [[0, 20, 12], [0, 10, 11]])
    assert link_segments(pos, np.zeros((0, 2), dtype=int)).shape == (0, 2, 3)


def test_flock_box_is_centred_on_the_flying_uavs():
    pos = np.array([[0, 0, 5], [10, 0, 5], [0, 4, 7], [300, 300, 0]], dtype=float)
    flying = np.array([True, True, True, False])  # the landed one far away does not count
    c, half = flock_box(pos, flying)
    np.testing.assert_allclose(c, [10 / 3, 4 / 3, 17 / 3])
    assert half[0] == half[1] == pytest.approx(20 / 3 + FLOCK_MARGIN_M)  # square in plan
    assert half[2] == pytest.approx(4 / 3 + FLOCK_MARGIN_M)
    assert flock_box(pos, np.zeros(4, dtype=bool)) is None


def test_a_plot_range_keeps_every_value_off_the_frame_and_below_the_legend():
    from zswarm.world.recording import LEGEND_ROW_SHARE, PLOTS, panel_range, plot_ranges

    lo, hi = panel_range(1.0, 1.0, 2)  # a constant (one subgroup all flight)
    assert lo < 1.0 < hi - 2 * LEGEND_ROW_SHARE * (hi - lo)
    lo, hi = panel_range(0.0, 9.0, 2)
    assert lo < 0.0 and 9.0 < hi - 2 * LEGEND_ROW_SHARE * (hi - lo)
    # known bounds before any data: ψ 0..1, subgroups/alive 0..n; distances and speed: not yet
    before = plot_ranges(9)
    assert before[0] is not None and before[0][0] < 0.0 and before[1] is not None and before[1][1] > 9.0
    assert before[2:] == [None, None]
    # with the data seen: every panel fitted, each value inside
    seen = {path: (0.5, 30.0) for _, series, _ in PLOTS for path, _, _ in series}
    for (lo, hi), (_, series, _) in zip(plot_ranges(9, seen), PLOTS):
        assert lo < 0.5 and 30.0 < hi - min(0.5, LEGEND_ROW_SHARE * len(series)) * (hi - lo)
