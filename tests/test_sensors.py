"""Each sensor and link model alone, against the statistics it is configured with."""

import numpy as np
import pytest

from zswarm.sensors import rangefinder, uvdar
from zswarm.sensors.gnss import Gnss, GnssParams
from zswarm.sensors.medium import Burst, Medium, WifiParams
from zswarm.world.airframe import Airframe
from zswarm.world.bullet import Scene
from zswarm.world.terrain import Terrain
from zswarm.world.wind import Wind, WindParams

# --- GNSS ------------------------------------------------------------------------------


def test_gnss_error_statistics_match_the_configuration():
    params = GnssParams(sigma=0.3, common_sigma=1.5, tau=10.0, common_tau=300.0, vertical_ratio=0.0)
    g = Gnss(200, params, seed=4)
    errs = np.array([g.step(0.2) for _ in range(3000)])  # 600 s at 5 Hz
    # independent part: differences between receivers see only it (σ√2 per axis)
    rel = errs[:, 1:, :2] - errs[:, :1, :2]
    assert rel.std() == pytest.approx(0.3 * np.sqrt(2), rel=0.05)
    # the common part is the same for every receiver
    common = errs[:, :, :2].mean(axis=1)
    assert (errs[:, :, :2] - common[:, None, :]).std() == pytest.approx(0.3, rel=0.05)
    # total per-axis σ over receivers and time: √(σ² + σ_c²) (σ_c from one slow path: loose)
    assert errs[:, :, :2].std() == pytest.approx(np.hypot(0.3, 1.5), rel=0.35)
    assert np.all(errs[:, :, 2] == 0)  # heights come from the rangefinder/baro, as MRS
    # correlation time of the independent part: autocorrelation e^-1 at lag τ
    x = errs[:, :, 0] - common[:, None, 0]
    lag = int(10.0 / 0.2)
    r = np.mean(x[:-lag] * x[lag:]) / np.mean(x * x)
    assert r == pytest.approx(np.exp(-1), abs=0.06)


def test_gnss_zero_sigma_is_exact_and_vertical_ratio_scales_heights():
    g = Gnss(5, GnssParams(sigma=0.0, common_sigma=0.0, heading_sigma_deg=0.0), seed=1)
    assert np.all(g.step(0.2) == 0) and np.all(g.heading_noise() == 0)
    g = Gnss(50, GnssParams(sigma=0.5, common_sigma=0.0, vertical_ratio=2.0), seed=1)
    e = np.array([g.step(0.2) for _ in range(2000)])
    assert e[..., 2].std() / e[..., :2].std() == pytest.approx(2.0, rel=0.1)
    h = Gnss(1000, GnssParams(heading_sigma_deg=1.0), seed=2).heading_noise()
    assert np.degrees(h.std()) == pytest.approx(1.0, rel=0.1)


def test_gnss_is_seeded():
    a = Gnss(3, GnssParams(), seed=7)
    b = Gnss(3, GnssParams(), seed=7)
    assert np.array_equal(a.step(0.2), b.step(0.2))
    assert not np.array_equal(Gnss(3, GnssParams(), seed=8).error, a.error)


# --- rangefinder over a known bump -------------------------------------------------------


def _bump_terrain():
    n, res = 41, 1.0
    h = np.zeros((n, n))
    h[18:23, 18:23] = 2.0  # a 2 m block around the origin (x, y in [-2, 2])
    return Terrain(h, res)


def test_rangefinder_over_a_bump():
    ter = _bump_terrain()
    af = Airframe()
    starts = np.array([[0.0, 0.0, 7.0], [10.0, 10.0, 7.0], [-10.0, 0.0, 45.0]])
    scene = Scene(ter, af, starts, np.zeros(3))
    try:
        true = scene.rangefinder(starts, 40.0)
    finally:
        scene.close()
    assert true[0] == pytest.approx(5.0, abs=1e-3)  # over the bump
    assert true[1] == pytest.approx(7.0, abs=1e-3)  # over flat ground
    assert true[2] == pytest.approx(40.0)  # out of range: no return
    rng = np.random.default_rng(0)
    params = rangefinder.RangefinderParams(sigma=0.02, max_range=40.0)
    readings = np.array([rangefinder.measure(true, params, rng) for _ in range(2000)])
    assert readings[:, 0].mean() == pytest.approx(5.0, abs=0.003)
    assert readings[:, 0].std() == pytest.approx(0.02, rel=0.1)
    assert np.all(readings[:, 2] == 40.0) and np.all(readings >= 0)


# --- wind --------------------------------------------------------------------------------


def test_wind_mean_and_gusts():
    w = Wind(WindParams(speed=2.5, direction_deg=90.0), seed=3)
    v = np.array([w.step(0.01) for _ in range(200_000)])  # 2000 s
    assert v[:, 1].mean() == pytest.approx(2.5, abs=0.15)
    assert v[:, 0].mean() == pytest.approx(0.0, abs=0.15)
    assert v[:, 0].std() == pytest.approx(0.5, rel=0.2)  # 0.2 · 2.5 m/s
    assert v[:, 2].std() == pytest.approx(0.25, rel=0.2)
    assert np.linalg.norm(v, axis=1).max() < 5.0
    assert np.all(Wind(WindParams(speed=0.0), seed=3).step(0.01) == 0)


# --- the Wi-Fi medium --------------------------------------------------------------------


def _flood(medium, positions, rounds, dt=0.2):
    for k in range(rounds):
        for s in range(medium.n):
            medium.transmit(s, (s, k), k * dt, positions)
        medium.deliver(k * dt)
    medium.deliver(1e9)
    return medium.stats()


def test_medium_loss_and_delay_match_the_configuration():
    pos = np.zeros((5, 3))
    m = Medium(5, WifiParams(delay_ms=200.0, jitter_ms=30.0, loss=0.3, distance_loss_ref_m=0.0), seed=1)
    st = _flood(m, pos, 600)  # 12,000 receptions
    assert st["radio_sent"] == 12000
    assert st["radio_loss_measured"] == pytest.approx(0.3, abs=0.015)
    assert st["radio_delay_p50_ms"] == pytest.approx(200.0, abs=2.0)
    d = np.array(m.delays) * 1000
    assert d.std() == pytest.approx(30.0, rel=0.05) and d.min() >= 0
    assert np.percentile(d, 99) == pytest.approx(200 + 2.326 * 30, abs=4)


def test_medium_delay_is_in_sim_time_and_jitter_never_goes_negative():
    m = Medium(2, WifiParams(delay_ms=300.0), seed=0)
    m.transmit(0, "a", 1.0, np.zeros((2, 3)))
    assert m.deliver(1.2) == {}
    assert m.deliver(1.3) == {1: ["a"]}
    m = Medium(2, WifiParams(delay_ms=1.0, jitter_ms=50.0), seed=0)
    _flood(m, np.zeros((2, 3)), 2000)
    assert min(m.delays) == 0.0


def test_distance_loss_and_range_cut_off():
    # receivers at 40 m (loss (40/80)² = 0.25), 70 m (0.766) and 120 m (beyond 100 m)
    pos = np.array([[0, 0, 0], [40, 0, 0], [70, 0, 0], [120, 0, 0]], dtype=float)
    m = Medium(4, WifiParams(range_m=100.0, distance_loss_ref_m=80.0), seed=2)
    got = {1: 0, 2: 0, 3: 0}
    for k in range(10000):
        m.transmit(0, k, 0.0, pos)
    for r, msgs in m.deliver(0.0).items():
        got[r] = len(msgs)
    assert got[1] / 10000 == pytest.approx(0.75, abs=0.02)
    assert got[2] / 10000 == pytest.approx(1 - (70 / 80) ** 2, abs=0.02)
    assert got[3] == 0


def test_a_partition_delivers_nothing_across_it_and_heals():
    m = Medium(4, WifiParams(partitions=((0, 1), (2, 3))), seed=0)
    pos = np.zeros((4, 3))
    for s in range(4):
        m.transmit(s, s, 0.0, pos)
    out = m.deliver(0.0)
    assert out[0] == [1] and out[1] == [0] and out[2] == [3] and out[3] == [2]
    m.set_partitions(())
    for s in range(4):
        m.transmit(s, s, 1.0, pos)
    assert sorted(m.deliver(1.0)[0]) == [1, 2, 3]


def test_gilbert_elliott_bursts():
    burst = Burst(p_enter=0.05, p_exit=0.25, loss_bad=1.0, loss_good=0.0)
    m = Medium(2, WifiParams(burst=burst, distance_loss_ref_m=0.0), seed=5)
    lost = []
    for k in range(20000):
        before = m.delivered
        m.transmit(0, k, 0.0, np.zeros((2, 3)))
        m.deliver(0.0)
        lost.append(m.delivered == before)
    lost = np.array(lost)
    # stationary P(bad) = p_enter / (p_enter + p_exit) = 1/6; losses come in runs of mean 1/p_exit
    assert lost.mean() == pytest.approx(1 / 6, abs=0.02)
    runs = np.diff(np.flatnonzero(np.diff(np.r_[0, lost.astype(int), 0])))[::2]
    assert runs.mean() == pytest.approx(4.0, rel=0.15)


def test_medium_is_seeded():
    a = _flood(Medium(3, WifiParams(loss=0.5, jitter_ms=10), seed=9), np.zeros((3, 3)), 100)
    b = _flood(Medium(3, WifiParams(loss=0.5, jitter_ms=10), seed=9), np.zeros((3, 3)), 100)
    assert a == b


def test_the_seed_stream_tags_are_one_table_of_unique_values():
    """Every seeded stream of the package is default_rng([seed, TAG]) with a TAG from
    zswarm.seeds: the tags are unique, and no module writes a tag of its own (a literal in
    a default_rng list), so no two components can draw from one stream unnoticed."""
    import ast

    from zswarm import seeds

    from conftest import ROOT_DIR

    assert len(set(seeds.TAGS.values())) == len(seeds.TAGS) >= 12
    assert seeds.TAGS["GNSS"] == 0x6E55 and seeds.TAGS["START"] == 1  # contracts: the flights are drawn from them
    used, own = set(), []
    for folder in ("base", "world", "sensors", "agent", "env", "launch", "config", "wire", "results"):
        for path in (ROOT_DIR / folder).glob("*.py"):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.Assign) and [getattr(t, "id", None) for t in node.targets] == ["stream"]:
                    # a registered sensor declares its stream (sensors/sensor.py draws from it)
                    v = node.value
                    if isinstance(v, ast.Attribute) and isinstance(v.value, ast.Name) and v.value.id == "seeds":
                        used.add(v.attr)
                    else:
                        own.append(f"{path.relative_to(ROOT_DIR)}:{node.lineno}")
                if isinstance(node, ast.Call) and getattr(node.func, "attr", None) == "default_rng" and node.args:
                    arg = node.args[0]
                    if isinstance(arg, ast.List) and len(arg.elts) == 2:
                        tag = arg.elts[1]
                        if isinstance(tag, ast.Attribute) and isinstance(tag.value, ast.Name) and tag.value.id == "seeds":
                            used.add(tag.attr)
                        elif isinstance(tag, ast.Attribute) and tag.attr == "stream" and path.name == "sensor.py":
                            pass  # the Sensor base draws from its class's declared stream (below)
                        else:
                            own.append(f"{path.relative_to(ROOT_DIR)}:{node.lineno}")
    assert not own, f"a seed-stream tag written outside zswarm.seeds: {own}"
    assert used == set(seeds.TAGS), f"tags nobody uses: {set(seeds.TAGS) - used}; unknown: {used - set(seeds.TAGS)}"


# --- UVDAR ---------------------------------------------------------------------------------

P = uvdar.UvdarParams(range_model="visible_leds")  # the LED-geometry model these tests check (the default is uvdar_sim)


def _see(positions, headings, los=None, params=P):
    positions = np.asarray(positions, dtype=float)
    if los is None:
        los = np.ones((len(positions), len(positions)), dtype=bool)
    return uvdar.visible(positions, np.asarray(headings, dtype=float), los, params)


def test_uvdar_plain_view_range_and_fov():
    v = _see([[0, 0, 5], [6, 0, 5], [16, 0, 5]], [0, 0, 0])
    assert v[0, 1]  # 6 m ahead in plain view
    assert not v[1, 0]  # straight behind: the two cameras at ±70° (180° each) leave ±20° blind
    assert _see([[0, 0, 5], [6, 0, 5]], [0, 0], params=uvdar.UvdarParams(cameras_deg=(70.0, -70.0, 180.0)))[1, 0]
    assert not v[0, 2]  # beyond 15 m
    one_camera = uvdar.UvdarParams(cameras_deg=(90.0,))  # looking left only
    v = _see([[0, 0, 5], [0, 6, 5], [0, -6, 5]], [0, 0, 0], params=one_camera)
    assert v[0, 1] and not v[0, 2]  # left seen, right outside the FOV
    # straight above: outside the 115° vertical FOV and the 120° LED cone
    assert not _see([[0, 0, 5], [0.5, 0, 11]], [0, 0])[0, 1]


def test_uvdar_terrain_occlusion_by_ray_cast():
    n = 61
    h = np.zeros((n, n))
    h[:, 29:32] = 8.0  # a ridge along y at x ≈ 0, 8 m high
    ter = Terrain(h, 1.0)
    pos = np.array([[-5.0, 0.0, 5.0], [5.0, 0.0, 5.0], [-5.0, 8.0, 5.0]])
    scene = Scene(ter, Airframe(), pos, np.zeros(3))
    try:
        pairs = np.array([[0, 1], [0, 2]])
        los = scene.line_of_sight(pos, pairs)
    finally:
        scene.close()
    assert not los[0] and los[1]  # behind the ridge: hidden; beside us: clear
    full = np.ones((3, 3), dtype=bool)
    full[0, 1] = full[1, 0] = False
    v = _see(pos, [0, 0, 0], full)
    assert not v[0, 1] and v[0, 2]


def test_uvdar_noise_grows_with_range_and_matches_the_geometry():
    rng = np.random.default_rng(1)
    errs = {}
    for d in (3.0, 10.0):
        rel = np.tile([[0.0, d, 0.0]], (4000, 1))
        meas, cov, bearing_only = uvdar.measure(rel, P, rng)
        rng_err = np.linalg.norm(meas, axis=1) - d
        errs[d] = rng_err.std()
        assert rng_err.std() / d == pytest.approx(2.0 * d / (240.0 * 0.49), rel=0.1)
        bearing = np.arctan2(meas[:, 0], meas[:, 1])
        assert bearing.std() == pytest.approx(2.0 / 240.0, rel=0.1)
        assert not bearing_only.any()
        assert np.sqrt(cov[0, 1, 1]) == pytest.approx(uvdar.range_sigma(P, d), rel=0.1)
    assert errs[10.0] > 5 * errs[3.0]  # ∝ d²
    # LEDs too close together in the image: bearing only, long covariance along the bearing
    blur = uvdar.UvdarParams(min_separation_px=20.0, range_model="visible_leds")  # 240·0.49/20 ≈ 5.9 m
    meas, cov, bo = uvdar.measure(np.array([[0.0, 10.0, 0.0]]), blur, rng)
    assert bo[0] and np.linalg.norm(meas[0]) == pytest.approx(blur.d_guess)
    assert cov[0, 1, 1] > 100 * cov[0, 0, 0]


def test_uvdar_decode_delay_and_track_timeout():
    tr = uvdar.UvdarTracker(2, P)
    vis = np.array([[False, True], [False, False]])
    off = np.zeros((2, 2, 3))
    off[0, 1] = [5.0, 0.0, 0.0]
    cov = np.zeros((2, 2, 3, 3))
    for k in range(3):  # 0.0, 0.1, 0.2 s: not yet decoded
        tr.update(0.1 * k, vis, off, cov)
        assert len(tr.tracks(0, 0.1 * k)[0]) == 0
    tr.update(0.3, vis, off, cov)
    ids, o, _, age = tr.tracks(0, 0.3)
    assert list(ids) == [1] and o[0] == pytest.approx([5, 0, 0]) and age[0] == 0
    hidden = np.zeros((2, 2), dtype=bool)
    tr.update(2.0, hidden, off, cov)
    ids, _, _, age = tr.tracks(0, 2.0)
    assert list(ids) == [1] and age[0] == pytest.approx(1.7)  # held while unseen
    tr.update(3.4, hidden, off, cov)
    assert len(tr.tracks(0, 3.4)[0]) == 0  # dropped after 3 s


def test_uvdar_visible_led_pair_is_foreshortened():
    p = P
    sep = uvdar.led_separation(np.radians([0.0, 45.0, 60.0, 180.0, -90.0]), p)
    assert sep == pytest.approx([0.346, 0.346 * np.cos(np.radians(45)), 0.346 * np.cos(np.radians(30)), 0.346, 0.346])


@pytest.mark.parametrize("d, view_deg", [(3.0, 0.0), (6.0, 45.0), (10.0, 20.0)])
def test_uvdar_range_error_matches_the_visible_led_geometry(d, view_deg):
    p = P
    rng = np.random.default_rng(3)
    b = uvdar.led_separation(np.radians(view_deg), p)
    rel = np.tile([[0.0, d, 0.0]], (4000, 1))
    meas, cov, bo = uvdar.measure(rel, p, rng, np.full(4000, b))
    expected = np.sqrt(2.0) * p.pixel_noise * d * d / (p.focal_px_per_rad * b)
    assert not bo.any()
    assert np.std(np.linalg.norm(meas, axis=1)) == pytest.approx(expected, rel=0.08)
    assert np.sqrt(cov[0, 1, 1]) == pytest.approx(expected, rel=0.02)  # along the (noisy) bearing
    # noisier than the old fixed 0.49 m diagonal with one blob's noise
    assert expected > uvdar.range_sigma(p, d) * 1.9


@pytest.mark.parametrize("d, view_deg, k, k_rep", [(3.0, 0.0, 0.072, 0.20), (6.0, 45.0, 0.036, 0.10), (10.0, 10.0, 0.072, 0.20)])
def test_uvdar_sim_range_error_is_the_authors_emulator_model(d, view_deg, k, k_rep):
    """uvdar_multirobot_simulator's uvdar_sim.cpp: error ∝ d, 3 markers in view (20°–70°
    off a facing) half the error of 2; it reports 0.1·d / 0.2·d; bearing only from 12 m."""
    from msgspec.structs import replace

    p = replace(P, range_model="uvdar_sim")
    rng = np.random.default_rng(5)
    b = uvdar.led_separation(np.radians(view_deg), p)
    rel = np.tile([[0.0, d, 0.0]], (4000, 1))
    meas, cov, bo = uvdar.measure(rel, p, rng, np.full(4000, b))
    assert not bo.any()
    assert np.std(np.linalg.norm(meas, axis=1)) == pytest.approx(k * d, rel=0.08)
    assert np.sqrt(cov[0, 1, 1]) == pytest.approx(k_rep * d, rel=0.02)
    far = uvdar.measure(np.array([[0.0, 13.0, 0.0]]), p, rng, np.array([b]))[2]
    assert far.all()  # one marker beyond 12 m: bearing only


def test_uvdar_filter_smooths_validates_and_decays():
    from zswarm.agent.uvdar_filter import UvdarFilter
    from zswarm.wire.messages import DET_DTYPE

    rng = np.random.default_rng(4)
    f = UvdarFilter()
    truth = np.array([6.0, 1.0, 0.0])
    errs = []
    for k in range(30):
        d = np.zeros(1, dtype=DET_DTYPE)
        d["id"], d["t"], d["position"], d["cov"] = 2, 0.1 * k, truth + rng.normal(0, 0.5, 3), np.eye(3) * 0.25
        d["origin_heading"] = 0.0
        f.update(d)
        ids, pos = f.positions(0.1 * k)
        assert (len(ids) == 1) is (k >= 9)  # validated after 10 measurements
        if len(ids):
            errs.append(np.linalg.norm(pos[0] - truth))
    assert np.mean(errs) < 0.5 * np.sqrt(3)  # better than one measurement's error
    assert len(f.positions(2.9 + 3.05)[0]) == 0  # dropped 3 s after the last one


def test_uvdar_bias_scales_the_range_and_turns_the_bearing():
    p = uvdar.UvdarParams(range_noise_scale=0.0, pixel_noise=0.0)
    rel = np.array([[6.0, 0.0, 0.0], [0.0, 4.0, 1.0]])
    bias = np.array([[0.1, np.radians(2.0), 0.0], [-0.05, 0.0, np.radians(-1.0)]])
    b = np.full(2, p.led_pair_m)
    meas, _, _ = uvdar.measure(rel, p, np.random.default_rng(0), b, bias)
    assert np.linalg.norm(meas, axis=1) == pytest.approx(np.linalg.norm(rel, axis=1) * (1 + bias[:, 0]))
    assert np.arctan2(meas[0, 1], meas[0, 0]) == pytest.approx(np.radians(2.0))
    el = np.arctan2(meas[1, 2], np.hypot(meas[1, 0], meas[1, 1]))
    assert el == pytest.approx(np.arctan2(1.0, 4.0) - np.radians(1.0))


def test_uvdar_visible_pair_index_follows_the_view():
    p = uvdar.UvdarParams()
    _, pair = uvdar.visible_pair(np.radians([5.0, 85.0, 179.0, -100.0]), p)
    assert pair.tolist() == [0, 1, 2, 3]


def test_uvdar_phantoms_lie_in_the_camera_field_of_view():
    p = uvdar.UvdarParams(cameras_deg=(70.0, -70.0, 180.0), hfov_deg=120.0)
    rng = np.random.default_rng(5)
    cams = rng.integers(3, size=3000)
    rel = uvdar.phantoms(cams, p, rng)
    d = np.linalg.norm(rel, axis=1)
    az = np.arctan2(rel[:, 1], rel[:, 0])
    off = np.abs(np.angle(np.exp(1j * (az - np.radians(np.array(p.cameras_deg))[cams]))))
    el = np.arcsin(rel[:, 2] / d)
    assert d.min() >= 1.0 and d.max() <= p.max_range
    assert off.max() <= np.radians(60.0) + 1e-9 and np.abs(el).max() <= np.radians(p.vfov_deg) / 2 + 1e-9
    assert off.max() > np.radians(55.0)  # the whole field of view, not a part
