"""The sensor registry: every sensor's declaration holds, the frame, the observation, the
env's space and the scenario follow the registry, and a sensor added to it (the barometer)
changes no flight."""

import json
import math
from typing import Annotated

import msgspec
import numpy as np
import pytest
from msgspec import Meta

from zswarm import seeds
from zswarm.config import Scenario, ScenarioError, from_json, to_json
from zswarm.config.section import _Section
from zswarm.env import spaces
from zswarm.sensors import registry
from zswarm.sensors.barometer import ALTITUDE_RANGE_M, Barometer
from zswarm.sensors.sensor import GroundTruth, Sensor
from zswarm.wire.messages import FIX_VALID, DecodeError, Phase
from zswarm.wire.readings import Layout, Reading

from conftest import zswarm

N = 6


def _truth(rng, m, max_range=40.0):
    """Ground truth of m UAVs anywhere a run may put them (and at the edges of the world)."""
    pos = np.column_stack([rng.uniform(-500, 500, m), rng.uniform(-500, 500, m), rng.uniform(-50, 400, m)])
    return GroundTruth(pos, rng.normal(0, 3, (m, 3)), rng.uniform(-np.pi, np.pi, m), lambda mr: np.minimum(np.abs(pos[:, 2]), mr))


def _readings_of(sensor_cls, seed, ticks=40):
    sc = Scenario.load(None, agents=N, seed=seed)
    s = sensor_cls(N, sensor_cls.params_from(sc), seed)
    rng = np.random.default_rng(11)  # the same truth for every seed
    out = []
    for k in range(ticks):
        s.advance(k, 0.2)
        idx = np.sort(rng.choice(N, size=int(rng.integers(1, N + 1)), replace=False))
        out.append((idx, s.read(idx, _truth(rng, len(idx)))))
    return out


@pytest.mark.parametrize("sensor", registry.SENSORS, ids=lambda s: s.name)
def test_every_registered_sensor_declares_its_readings_and_keeps_them(sensor):
    """Each reading has a unit, finite bounds and a dtype; every value read fits its dtype
    and bounds; the same seed reads the same bits, another seed other values."""
    assert sensor.readings and isinstance(sensor.stream, int) and sensor.name.isidentifier()
    assert (sensor.section is None) != (sensor.Params is None), "settings: a built-in section or its own Params"
    for r in sensor.readings:
        assert r.unit and math.isfinite(r.low) and math.isfinite(r.high) and r.low < r.high, r
        assert r.about in ("self", "neighbours") and np.dtype(r.dtype).kind in "fiub", r
        assert r.what, f"{r.name}: say what it is"
    runs = _readings_of(sensor, seed=3)
    for idx, values in runs:
        assert set(values) == {r.name for r in sensor.readings}
        for r in sensor.readings:
            v = np.asarray(values[r.name])
            assert v.shape == (len(idx), *r.shape), r.name
            assert np.array_equal(v.astype(r.dtype), v), f"{r.name}: not of its dtype {r.dtype}"
            assert np.all(np.isfinite(v)) and np.all((v >= r.low) & (v <= r.high)), r.name
    again = _readings_of(sensor, seed=3)
    other = _readings_of(sensor, seed=4)
    for (i1, a), (i2, b) in zip(runs, again):
        assert np.array_equal(i1, i2)
        for name in a:
            assert np.asarray(a[name]).tobytes() == np.asarray(b[name]).tobytes(), name
    assert any(not np.array_equal(a[name], c[name]) for (_, a), (_, c) in zip(runs, other) for name in a)


def test_every_sensor_has_its_own_seed_stream():
    """A sensor's draws are its own: its tag is one of the seed table's (zswarm.seeds, where every
    tag is written once and unique) and no two registered sensors share one."""
    tags = [s.stream for s in registry.SENSORS]
    assert len(set(tags)) == len(tags)
    assert set(tags) <= set(seeds.TAGS.values()), "a sensor's stream is not in zswarm.seeds"


def test_the_frame_is_one_record_of_the_registry_and_round_trips():
    lay = registry.layout()
    assert lay.names == tuple(r.name for s in registry.SENSORS for r in s.readings if r.about == "self")
    # the built-ins' part is the frame's old fixed struct, byte for byte (<3d3ddd)
    assert lay.names[:4] == ("position", "velocity", "heading", "height_above_ground") and lay.dtype.itemsize == 8 * 9
    f = registry.frame(
        2, 9, 1.8, Phase.FLOCK, FIX_VALID, position=(1.0, -2.0, 5.0), velocity=(0.5, 0, 0), heading=0.3,
        height_above_ground=4.0, baro_altitude=5.25,
    )  # fmt: skip
    g = registry.decode_frame(f.encode())
    assert g == f and hash(g) == hash(f)
    assert g.position == (1.0, -2.0, 5.0) and g.heading == 0.3 and g.readings["baro_altitude"] == 5.25
    assert dict(g.readings) == {
        "position": (1.0, -2.0, 5.0), "velocity": (0.5, 0.0, 0.0), "heading": 0.3, "height_above_ground": 4.0,
        "baro_altitude": 5.25,
    }  # fmt: skip


@pytest.mark.parametrize(
    "bad, why",
    [
        ({"baro_altitude": 1.0e6}, "baro_altitude out of range"),
        ({"baro_altitude": math.nan}, "baro_altitude not finite"),
        ({"height_above_ground": -0.5}, "height_above_ground out of range"),
        ({"position": (math.inf, 0.0, 0.0)}, "position not finite"),
        ({"velocity": (0.0, 2.0e3, 0.0)}, "velocity out of range"),
    ],
)
def test_a_frame_with_a_reading_out_of_its_declared_bounds_is_refused(bad, why):
    f = registry.frame(1, 1, 0.2, Phase.FLOCK, **bad)
    with pytest.raises(DecodeError, match=why):
        registry.decode_frame(f.encode())


def test_a_frame_of_another_layout_is_refused_by_its_size():
    small = Layout([r for s in registry.SENSORS[:2] for r in s.readings])  # without the barometer
    f = registry.frame(1, 1, 0.2, Phase.FLOCK)
    short = f.encode()[: -registry.layout().itemsize] + small.pack({}).raw
    with pytest.raises(DecodeError, match="bytes"):
        registry.decode_frame(short)


# --- a sensor added to the registry: the frame, the observation, the env and the scenario follow


class ToyParams(_Section, frozen=True, kw_only=True):
    offset: Annotated[float, Meta(ge=0, le=400, description="what it reads [K]")] = 300.0


class Toy(Sensor):
    """A thermometer and a 2-vector, defined here only."""

    name = "toy"
    Params = ToyParams
    stream = 0x7070
    readings = (
        Reading("toy_temperature", "K", 0.0, 400.0, what="a temperature"),
        Reading("toy_tilt", "rad", -1.0, 1.0, (2,), what="a 2-vector"),
    )

    def read(self, idx, truth):
        m = len(idx)
        return {"toy_temperature": np.full(m, self.p.offset), "toy_tilt": np.tile([0.25, -0.5], (m, 1))}


@pytest.fixture
def with_toy(monkeypatch):
    monkeypatch.setattr(registry, "SENSORS", (*registry.SENSORS, Toy))


def test_a_sensor_added_to_the_registry_reaches_frame_observation_env_and_scenario(with_toy):
    from zswarm.launch.inprocess import InProcessLink
    from zswarm.world.core import WorldCore

    assert {"toy_temperature", "toy_tilt"} <= set(registry.layout().dtype.names)
    sc = Scenario.load(None, agents=2, hover_s=1.0, duration_s=2.0, record=False, sensors={"toy": {"offset": 250.0}})
    core, link = WorldCore(sc), InProcessLink(sc)
    try:
        for _ in range(3):
            core.tick(link)
    finally:
        core.close()
    frame = registry.decode_frame(link._frames[0].encode())  # as an agent process takes it
    obs = link.brains[0].observe(frame)
    assert obs.reading("toy_temperature") == 250.0 and np.array_equal(obs.reading("toy_tilt"), [0.25, -0.5])
    assert obs.reading("height_above_ground") == obs.height_above_ground  # the built-ins by name too
    # the env: at the end of the vector, within its declared bounds in the box
    k = 2
    v = spaces.flatten(obs, k)
    low, high = spaces.observation_box(k, spaces.ObservationBounds())
    assert v.shape == low.shape == (spaces.OWN + spaces.PER_NEIGHBOUR * k + 1 + 1 + 2,)  # + baro + toy's 3
    assert np.array_equal(v[-3:], np.array([250.0, 0.25, -0.5], dtype=np.float32))
    assert np.array_equal(low[-3:], [0.0, -1.0, -1.0]) and np.array_equal(high[-3:], [400.0, 1.0, 1.0])
    # its settings: checked by its own section
    with pytest.raises(ScenarioError, match="sensors.toy"):
        registry.check(sc.replace(sensors={"toy": {"offset": 900.0}}))


def test_observation_reading_by_name_and_its_error():
    f = registry.frame(0, 1, 0.2, Phase.FLOCK, position=(1.0, 2.0, 3.0), baro_altitude=7.5)
    from zswarm.agent.brain import Brain
    from zswarm.agent.controller import build

    sc = Scenario.load(None, agents=2)
    obs = Brain(0, build(0, sc), "3d").observe(f)
    assert obs.reading("baro_altitude") == 7.5 and np.array_equal(obs.reading("position"), obs.position)
    with pytest.raises(KeyError, match="baro_altitude"):
        obs.reading("baro")


# --- the barometer's settings in a scenario -------------------------------------------------


@pytest.mark.integration
def test_a_sensor_section_in_a_scenario_file(tmp_path):
    f = tmp_path / "baro.toml"
    f.write_text("agents = 3\n[sensors.barometer]\nnoise_m = 0.5\nbias_tau_s = 60\n")
    sc = Scenario.load(f)
    p = Barometer.params_from(sc)
    assert (p.noise_m, p.bias_tau_s, p.bias_sigma_m) == (0.5, 60.0, 3.5)
    assert Barometer.params_from(from_json(to_json(sc))) == p
    assert Barometer.params_from(Scenario.load(None)) == Barometer.Params()  # no table: the defaults
    res = zswarm("scenario", f, "--set", "sensors.barometer.bias_sigma_m=1.0")
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["sensors"] == {"barometer": {"noise_m": 0.5, "bias_tau_s": 60, "bias_sigma_m": 1.0}}


@pytest.mark.integration
@pytest.mark.parametrize(
    "table, needle",
    [
        ("[sensors.barometr]\nnoise_m = 1\n", "unknown sensor 'sensors.barometr' (did you mean 'barometer'?"),
        ("[sensors.barometer]\nnoise_m = -1\n", "sensors.barometer: Expected `float` >= 0"),
        ("[sensors.barometer]\nnoise = 1\n", "sensors.barometer: Object contains unknown field `noise`"),
    ],
)
def test_a_bad_sensor_section_is_one_line_exit_2(tmp_path, table, needle):
    f = tmp_path / "bad.toml"
    f.write_text(table)
    res = zswarm("scenario", f)
    assert res.returncode == 2 and needle in res.stderr and len(res.stderr.strip().splitlines()) == 1, res.stderr


def test_the_barometer_model():
    """Bias: stationary σ and correlation time as set; white noise σ as set; saturates at its range."""
    p = Barometer.Params(noise_m=0.0, bias_sigma_m=2.0, bias_tau_s=20.0)
    b = Barometer(400, p, seed=5)
    idx = np.arange(400)
    zeros = np.zeros((400, 3))
    truth = GroundTruth(zeros, zeros, np.zeros(400), lambda mr: np.zeros(400))
    errs = []
    for k in range(1500):  # 300 s at 5 Hz
        b.advance(k, 0.2)
        errs.append(b.read(idx, truth)["baro_altitude"])
    e = np.array(errs)
    assert e.std() == pytest.approx(2.0, rel=0.05)
    lag = int(20.0 / 0.2)
    assert np.mean(e[:-lag] * e[lag:]) / np.mean(e * e) == pytest.approx(math.exp(-1), abs=0.06)
    white = Barometer(2000, Barometer.Params(noise_m=0.3, bias_sigma_m=0.0), seed=5)
    big = np.zeros((2000, 3))
    big[:, 2] = 1.0e5
    t2 = GroundTruth(big, big, np.zeros(2000), lambda mr: np.zeros(2000))
    assert white.read(np.arange(2000), t2)["baro_altitude"].max() == ALTITUDE_RANGE_M[1]
    big[:, 2] = 10.0
    assert (white.read(np.arange(2000), t2)["baro_altitude"] - 10.0).std() == pytest.approx(0.3, rel=0.05)


# --- flights: the barometer draws from its own stream and changes nothing -----------------------


@pytest.mark.integration
@pytest.mark.parametrize("preset", ["desert-gnss", "desert-uvdar"])
def test_a_flight_is_the_same_bits_with_and_without_the_barometer(tmp_path, monkeypatch, preset):
    from zswarm.launch.inprocess import run_inprocess

    from conftest import ROOT_DIR

    sc = Scenario.load(ROOT_DIR / "scenarios" / f"{preset}.toml").replace(
        agents=3, hover_s=1.0, duration_s=2.0, record=False, seed=2
    )
    for d in ("with", "without"):
        (tmp_path / d).mkdir()
    run_inprocess(sc, tmp_path / "with")
    monkeypatch.setattr(registry, "SENSORS", tuple(s for s in registry.SENSORS if s is not Barometer))
    assert "baro_altitude" not in registry.layout().names
    run_inprocess(sc, tmp_path / "without")
    for name in ("trajectory.csv", "metrics.csv"):
        a, b = (tmp_path / "with" / name).read_bytes(), (tmp_path / "without" / name).read_bytes()
        assert len(a.splitlines()) > 20 and a == b, name


def test_msgspec_sections_of_sensors_are_strict():
    with pytest.raises(msgspec.ValidationError):
        msgspec.convert({"noise_m": math.inf}, Barometer.Params, strict=True)


def test_a_layout_with_other_dtypes_packs_reads_and_checks_by_name():
    lay = Layout([Reading("count", "1", 0, 10, dtype="<u2", what="a count"), Reading("v", "m", -1, 1, (2,), "<f4", what="v")])
    r = lay.pack({"count": 7, "v": (0.5, -0.25)})
    assert dict(r) == {"count": 7, "v": (0.5, -0.25)} and lay.unpack(r.raw) == r
    assert lay.check(lay.pack({"count": 11}).raw) == "count out of range"
    assert lay.check(lay.pack({"v": (np.nan, 0.0)}).raw) == "v not finite"
    with pytest.raises(KeyError, match="no such reading"):
        lay.pack({"x": 1})
    with pytest.raises(ValueError, match="declared twice"):
        Layout([Reading("a", "m", 0, 1), Reading("a", "m", 0, 1)])
