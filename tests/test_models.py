"""Pure models: terrain look-ups against Bullet's rays, metrics, the ideal medium."""

import numpy as np
import pybullet as p
import pytest

from zswarm.sensors.medium import Medium, WifiParams
from zswarm.world.metrics import order, pair_distances, steady_state_order, subgroups, tick_metrics
from zswarm.world.terrain import generate_dunes, height_at


def test_dunes_are_seeded_and_bounded():
    a = generate_dunes(7, extent_m=100, resolution=1.0, max_height=2.5)
    b = generate_dunes(7, extent_m=100, resolution=1.0, max_height=2.5)
    c = generate_dunes(8, extent_m=100, resolution=1.0, max_height=2.5)
    assert np.array_equal(a.heights, b.heights) and not np.array_equal(a.heights, c.heights)
    assert a.heights.shape == (101, 101) and a.extent_m == 100
    assert a.heights.min() == pytest.approx(0.0) and a.heights.max() == pytest.approx(2.5)
    assert np.all(generate_dunes(1, extent_m=50, max_height=0).heights == 0)


def test_dunes_are_kept_in_a_cache_file_that_gives_the_same_bits(tmp_path, monkeypatch):
    """The heights computed once come back from the cache file bit for bit; a broken or
    foreign file is computed afresh, an unwritable cache folder only costs the time."""
    from zswarm.world import terrain

    monkeypatch.setenv(terrain.ENV_CACHE, str(tmp_path / "cache"))
    args = (11, 60.0, 1.0, 2.5)
    fresh = terrain._dunes(11, 61, 1.0, 2.5)
    terrain.generate_dunes.cache_clear()
    first = terrain.generate_dunes(*args)
    path = terrain._cache_file(*args)
    assert path is not None and path.is_file() and path.parent == tmp_path / "cache"
    assert first.heights.tobytes() == fresh.tobytes() and not first.heights.flags.writeable
    terrain.generate_dunes.cache_clear()
    assert terrain.generate_dunes(*args).heights.tobytes() == fresh.tobytes()  # read back
    for broken in (b"not a numpy file", None):
        if broken is None:
            np.save(path, np.ones((3, 3)))  # a file of another shape under the name
        else:
            path.write_bytes(broken)
        terrain.generate_dunes.cache_clear()
        assert terrain.generate_dunes(*args).heights.tobytes() == fresh.tobytes()
    assert terrain._cache_file(12, *args[1:]) != path  # another seed, another file
    (tmp_path / "ro").write_text("a file where the cache folder would be")
    monkeypatch.setenv(terrain.ENV_CACHE, str(tmp_path / "ro"))
    terrain.generate_dunes.cache_clear()
    assert terrain.generate_dunes(*args).heights.tobytes() == fresh.tobytes()
    terrain.generate_dunes.cache_clear()


def test_the_reference_gate_refuses_a_goal_under_the_terrain_and_counts_it():
    """A reference whose goal is less than MIN_CLEARANCE_M above the ground under it is
    refused (counted ``below_terrain``); one above the ceiling is capped (``clamped``)."""
    from zswarm.wire.messages import Reference
    from zswarm.world.references import MIN_CLEARANCE_M, ReferenceGate

    gate = ReferenceGate(400.0, ceiling_z=20.0, ground=lambda xy: np.full(len(xy), 2.0))
    no_error = np.zeros(3)
    ref = lambda z: Reference(0, 1, 0.2, (3.0, -4.0, z), 0.0)  # noqa: E731
    assert gate.target(ref(-5.0), no_error) is None and gate.target(ref(2.0 + MIN_CLEARANCE_M - 0.01), no_error) is None
    assert gate.below_terrain == 2 and gate.rejected == 0
    assert gate.target(ref(3.0), no_error).tolist() == [3.0, -4.0, 3.0]
    assert gate.target(ref(50.0), no_error)[2] == 20.0 and gate.clamped == 1
    assert gate.target(Reference(0, 1, 0.2, (1e6, 0.0, 3.0), 0.0), no_error) is None and gate.rejected == 1
    assert gate.below_terrain == 2


def test_default_terrain_meets_the_size_contract():
    t = generate_dunes(1)
    assert t.extent_m >= 400 and t.resolution <= 1.0 and t.max_height <= 2.5 + 1e-9


def test_height_lookup_matches_bullet_ray_casts():
    ter = generate_dunes(3, extent_m=80, resolution=0.8, max_height=2.5)
    cid = p.connect(p.DIRECT)
    try:
        h = ter.heights
        shape = p.createCollisionShape(
            p.GEOM_HEIGHTFIELD,
            meshScale=[ter.resolution, ter.resolution, 1.0],
            heightfieldData=h.ravel().tolist(),
            numHeightfieldRows=ter.size,
            numHeightfieldColumns=ter.size,
            physicsClientId=cid,
        )
        p.createMultiBody(0, shape, basePosition=[0, 0, (h.max() + h.min()) / 2], physicsClientId=cid)
        xy = np.random.default_rng(0).uniform(-39, 39, (3000, 2))
        hits = p.rayTestBatch([[x, y, 10] for x, y in xy], [[x, y, -10] for x, y in xy], physicsClientId=cid)
    finally:
        p.disconnect(cid)
    z_ray = np.array([hit[3][2] for hit in hits])
    assert np.abs(height_at(ter, xy) - z_ray).max() < 1e-5
    assert height_at(ter, np.array([[1000.0, 0.0]]))[0] == 0.0  # outside the field


def test_order_parameter():
    assert order([0.3] * 5) == pytest.approx(1.0)
    assert order([0.0, np.pi]) == pytest.approx(0.0, abs=1e-12)
    assert order([0.0, np.pi / 2]) == pytest.approx(np.sqrt(2) / 2)
    assert order([]) == 0.0


def test_subgroups_and_distances():
    pos = np.array([[0, 0, 0], [5, 0, 0], [10, 0, 0], [40, 0, 0], [45, 0, 0]], dtype=float)
    assert subgroups(pos, 6.0) == 2
    assert subgroups(pos, 4.0) == 5
    assert subgroups(pos, 100.0) == 1
    d = pair_distances(pos)
    assert d[0, 1] == 5 and np.isinf(d[0, 0])
    m = tick_metrics(pos, np.zeros((5, 3)), np.zeros(5), np.full(5, 3.0), 6.0)
    assert m["min_pair_distance"] == 5 and m["mean_nn_distance"] == 5 and m["groups"] == 2 and m["alive"] == 5


def test_steady_state_is_the_mean_of_the_last_100_s():
    t = np.arange(0, 160.01, 0.2)
    psi = np.where(t < 60, 0.5, 1.0)
    assert steady_state_order(t, psi, 160.0) == pytest.approx(1.0, abs=0.002)
    assert steady_state_order(t, psi, 110.0) == pytest.approx(np.mean(psi[t >= 10]))


def test_ideal_medium_broadcasts_to_all_but_the_sender():
    m = Medium(4)
    m.transmit(1, "hello", 0.0, np.zeros((4, 3)))
    out = m.deliver(0.0)
    assert sorted(out) == [0, 2, 3] and out[0] == ["hello"]
    assert m.sent == 3 and m.delivered == 3
    assert m.deliver(1.0) == {}


def test_medium_delay_is_in_sim_time():
    m = Medium(2, WifiParams(delay_ms=300.0))
    m.transmit(0, "a", 1.0, np.zeros((2, 3)))
    assert m.deliver(1.2) == {}
    assert m.deliver(1.3) == {1: ["a"]}


def test_uav_colours_are_stable_and_match_matplotlib_tab10():
    import matplotlib

    from zswarm.palette import uav_colours, uav_colours_float

    c = uav_colours(12)
    assert c.shape == (12, 3) and c.dtype == np.uint8
    assert (c[10] == c[0]).all() and len({tuple(x) for x in c[:10]}) == 10
    tab10 = np.array(matplotlib.colormaps["tab10"].colors)
    assert np.allclose(uav_colours_float(10), tab10, atol=1 / 255)
