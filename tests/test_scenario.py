"""The typed scenario tree: defaults, round trips, the schema, and errors people can act on."""

import re
from pathlib import Path

import jsonschema
import msgspec
import pytest

from zswarm.config import (
    FlockingParams,
    GnssParams,
    Scenario,
    ScenarioError,
    WifiParams,
    from_json,
    load_file,
    resolve,
    schema,
    to_json,
)

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"


def test_defaults_resolve_and_round_trip_exactly():
    sc = resolve({})
    assert (sc.agents, sc.mode, sc.pace, sc.sensing) == (9, "3d", "lockstep", "gnss")
    assert sc.terrain.seed == sc.seed and sc.start.spacing_m == sc.flocking.d_des
    assert sc.flocking.d_lim == pytest.approx(10.8)  # the code's λ·d_des (Table 2's D_p 7.2 m is a preset)
    assert (sc.takeoff_altitude_m, sc.gnss.sigma, sc.gnss.common_sigma) == (3.0, 0.75, 0.0)  # docs/fidelity.md's rule
    assert resolve({"flocking": {"lambda": 2.0}}).flocking.d_lim == pytest.approx(12.0)  # asked: λ·d_des
    assert resolve({"flocking": {"d_des": 5.0, "d_lim": 8.0}}).flocking.d_lim == 8.0
    assert sc.replace(**{"flocking.d_des": 5.0}).flocking.d_lim == pytest.approx(9.0)
    assert sc.replace(**{"flocking.b_s": 0.2}).flocking.d_lim == pytest.approx(10.8)
    table2 = resolve({"flocking": {"d_lim": 7.2}})
    assert table2.flocking.d_lim == 7.2 and table2.replace(**{"flocking.b_s": 0.2}).flocking.d_lim == 7.2
    assert sc.wifi.distance_loss_ref_m == WifiParams().distance_loss_ref_m == 80.0  # one default, one place
    assert from_json(to_json(sc)) == sc
    assert resolve(sc) == sc  # idempotent
    assert resolve({"sensing": "uvdar"}).mode == "2d"


@pytest.mark.parametrize("path", sorted(SCENARIOS.glob("*.toml")), ids=lambda p: p.name)
def test_every_shipped_scenario_validates_against_the_schema_and_resolves(path):
    tables = load_file(path)
    jsonschema.validate(tables, schema())
    sc = resolve(tables)
    assert from_json(to_json(sc)) == sc
    # the resolved file validates too (what the launcher writes as scenario.json)
    jsonschema.validate(msgspec.json.decode(to_json(sc)), schema())


def test_the_printed_schema_spells_out_each_sensor_table_as_the_registry_checks_it():
    """`zswarm schema`'s [sensors.<name>] tables: the sensor's own fields, no other name."""
    from zswarm.sensors.registry import check, scenario_schema

    s = scenario_schema()
    assert set(s["$defs"]["BarometerParams"]["properties"]) == {"noise_m", "bias_sigma_m", "bias_tau_s"}
    for path in sorted(SCENARIOS.glob("*.toml")):
        jsonschema.validate(load_file(path), s)
    jsonschema.validate({"sensors": {"barometer": {"noise_m": 0.5}}}, s)
    for bad in ({"sensors": {"baromter": {}}}, {"sensors": {"barometer": {"noise_m": -1}}}, {"sensors": {"barometer": {"x": 1}}}):
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.validate(bad, s)
        with pytest.raises(ScenarioError):
            check(resolve(bad))


def test_the_schema_rejects_what_resolve_rejects():
    s = schema()
    for bad in ({"wifi": {"loss": 1.5}}, {"duraton_s": 3}, {"mode": "4d"}, {"faults": [{"t": 1, "action": "boom"}]}):
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.validate(bad, s)
        with pytest.raises(ScenarioError):
            resolve(bad)


@pytest.mark.parametrize(
    "tables, needles",
    [
        ({"wifi": {"loss": 1.5}}, ["wifi.loss", "1.5", "<= 1"]),
        ({"duraton_s": 3}, ["duraton_s", "did you mean 'duration_s'"]),
        ({"wifi": {"los": 0.3}}, ["wifi.los", "did you mean 'loss'"]),
        ({"wifi": {"partitions": [[0, 1], [1, 2]]}}, ["wifi.partitions", "agent 1 is in two groups"]),
        ({"wifi": {"partitions": [[0, 12]]}}, ["wifi.partitions", "12"]),
        ({"gnss": {"sigma": float("nan")}}, ["gnss.sigma", "finite", "nan"]),
        ({"wind": {"direction_deg": float("inf")}}, ["wind.direction_deg", "finite"]),
        ({"agents": True}, ["agents", "True"]),
        ({"mode": "4d"}, ["mode", "2d, 3d", "'4d'"]),
        ({"start": {"jitter_m": 5.0}}, ["start.jitter_m", "5.0"]),
        ({"physics_hz": 1.0}, ["physics_hz", "control_hz"]),
        ({"flocking": {"lam": 2.0, "lambda": 2.0}}, ["flocking", "both"]),
        ({"faults": [{"t": 1, "action": "kill"}]}, ["faults[0]", "needs agent"]),
        ({"faults": [{"t": 1, "action": "kill", "agent": 77}]}, ["faults[0].agent", "0..8", "77"]),
        ({"faults": [{"t": 1, "action": "kill", "agent": 1, "speed": 2}]}, ["faults[0].speed", "not a parameter of kill"]),
        ({"faults": [{"t": 1, "action": "boom"}]}, ["faults[0].action", "gnss-outage", "'boom'"]),
    ],
)
def test_errors_name_the_key_the_value_and_what_is_allowed(tables, needles):
    with pytest.raises(ScenarioError) as e:
        resolve(tables)
    msg = str(e.value)
    assert "\n" not in msg
    for needle in needles:
        assert needle in msg, msg


def test_lambda_is_accepted_as_the_cli_spells_it():
    assert resolve({"flocking": {"lambda": 2.0}}).flocking.lam == 2.0
    assert resolve({"flocking": {"lambda": 2.0}}).flocking.d_lim == pytest.approx(12.0)
    assert "lambda" in schema()["$defs"]["FlockingParams"]["properties"]


def test_sections_built_in_code_are_checked_like_files():
    with pytest.raises(ValueError, match="sigma"):
        GnssParams(sigma=-1.0)
    with pytest.raises(ValueError, match="gamma"):
        FlockingParams(gamma=1.0)
    with pytest.raises(ValueError, match="two groups"):
        WifiParams(partitions=((0, 1), (1,)))


def test_a_file_that_is_not_utf8_is_one_line(tmp_path):
    f = tmp_path / "bin.toml"
    f.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(ScenarioError, match="not UTF-8") as e:
        load_file(f)
    assert str(f) in str(e.value)


def test_faults_are_typed_sorted_and_described_as_before():
    sc = resolve(
        {
            "faults": [
                {"t": 50, "action": "freeze", "agent": 5, "duration": 4.0},
                {"t": 40.0, "action": "kill", "agent": 3},
                {"t": 90, "action": "partition", "groups": [[0, 1, 2, 3], [4, 5, 6, 7, 8]]},
            ]
        }
    )
    assert [f.t for f in sc.faults] == [40.0, 50.0, 90.0]
    assert [f.describe() for f in sc.faults] == [
        "kill agent=3",
        "freeze duration=4.0 agent=5",
        "partition groups=[[0, 1, 2, 3], [4, 5, 6, 7, 8]]",
    ]
    assert [f.by for f in sc.faults] == ["launcher", "launcher", "world"]
    assert isinstance(sc, Scenario)


def test_scenario_files_ship_and_resolve():
    g = resolve(load_file(SCENARIOS / "desert-gnss.toml"))
    u = resolve(load_file(SCENARIOS / "desert-uvdar.toml"))
    assert g.duration_s == 1200 and u.duration_s == 1200  # both: until the border, at most the code's 1200 s
    assert (g.takeoff_altitude_m, u.takeoff_altitude_m) == (3.0, 4.0)  # the flight days' uav_manager.yaml
    assert u.uvdar.cameras_deg == (70.0, -70.0)  # test_rw_two_sided.launch
    assert u.arena.polygon_m != g.arena.polygon_m  # the UVDAR days flew the extended safety area
    assert u.terrain.extent_m / 2 > max(max(abs(x), abs(y)) for x, y in u.arena.polygon_m)  # terrain under all of it
    for sc in (g, u):
        assert sc.agents == 9 and sc.hover_s == 10
        assert sc.terrain.dune_height_m == 2.5 and sc.start.heading_spread_deg == 15
        assert sc.wind.speed * (1 + 2 * sc.wind.gust_intensity) * 3.6 <= 13.0  # gusts (2σ) to ≈ 12 km/h
    assert (g.sensing, g.mode, u.sensing, u.mode) == ("gnss", "3d", "uvdar", "2d")


def test_a_scenario_for_a_run():
    import msgspec

    from zswarm.config import Scenario, ScenarioError, for_run

    sc = Scenario()
    assert for_run(sc, "r1").run_id == "r1"
    own = msgspec.structs.replace(sc, run_id="r1")
    assert for_run(own, None).run_id == "r1" and for_run(own, "r1").run_id == "r1"
    for bad, run in ((sc, None), (own, "r2"), (sc, "no spaces")):
        with pytest.raises(ScenarioError):
            for_run(bad, run)


def test_presets_extend_their_experiment_and_state_their_sources(tmp_path):
    flown = resolve(load_file(SCENARIOS / "desert-gnss-flown.toml"))
    fixed = resolve(load_file(SCENARIOS / "desert-gnss-fixed.toml"))
    uv = resolve(load_file(SCENARIOS / "desert-uvdar.toml"))
    turning = resolve(load_file(SCENARIOS / "desert-uvdar-turning.toml"))
    uv_eq = resolve(load_file(SCENARIOS / "desert-uvdar-equations.toml"))
    base = resolve(load_file(SCENARIOS / "desert-gnss.toml"))
    assert (flown.flocking.heading_law, flown.flocking.d_lim) == ("flown", 10.8)
    assert (fixed.flocking.heading_law, fixed.flocking.d_lim) == ("fixed", 7.2)
    assert (uv.flocking.heading_law, uv.flocking.kappa1, uv.flocking.kappa2, uv.flocking.d_lim) == ("fixed", 0.6, 0.05, 18.0)
    assert (turning.flocking.heading_law, turning.flocking.kappa2, turning.flocking.d_lim) == ("flown", 0.2, 18.0)
    assert (uv_eq.flocking.heading_law, uv_eq.flocking.kappa1, uv_eq.flocking.d_lim, uv_eq.duration_s) == ("paper", 0.5, 7.2, 160)
    assert resolve(load_file(SCENARIOS / "desert-uvdar-flown.toml")).duration_s == 160
    assert (base.flocking.heading_law, base.flocking.d_lim, base.tracker.response) == ("fixed", 10.8, "mpc")
    eq = resolve(load_file(SCENARIOS / "desert-gnss-equations.toml"))
    assert eq.flocking.heading_law == "paper" and (eq.duration_s, fixed.duration_s, flown.duration_s) == (1200, 160, 160)
    assert flown.arena == base.arena and flown.gnss == base.gnss and uv.sensing == "uvdar"  # the rest is inherited
    for name in ("desert-gnss", "desert-gnss-flown", "desert-uvdar", "desert-uvdar-turning"):
        text = (SCENARIOS / f"{name}.toml").read_text()
        assert "tiagopn/flocking_behavior" in text and re.search(r"\b[0-9a-f]{7}\b", text), name  # repository and commit
    # a file that extends itself (through another) is one line of error, not a recursion
    (tmp_path / "a.toml").write_text('extends = "b.toml"\n')
    (tmp_path / "b.toml").write_text('extends = "a.toml"\n')
    with pytest.raises(ScenarioError, match="extends"):
        load_file(tmp_path / "a.toml")


def _leaves(tables: dict, prefix: str = ""):
    for k, v in tables.items():
        if isinstance(v, dict):
            yield from _leaves(v, f"{prefix}{k}.")
        else:
            yield f"{prefix}{k}", v


def _at(tree, dotted: str):
    for k in dotted.split("."):
        tree = tree.get(k) if isinstance(tree, dict) else None
    return tree


@pytest.mark.parametrize("preset", sorted(p.name for p in SCENARIOS.glob("*.toml")))
def test_a_preset_is_its_base_with_only_its_changes_over_it(preset):
    """A preset that extends another resolves to the base's tables with its own merged over
    them, and states only what it changes: no value of its own equals what the base already
    gives (a copied line would be the same fact written twice)."""
    import tomllib

    from zswarm.config import apply_aliases, merge
    from zswarm.config.scenario import extends_path

    path = SCENARIOS / preset
    own = tomllib.loads(path.read_text())
    base = own.pop("extends", None)
    if base is None:
        assert preset in ("desert-gnss.toml",), f"{preset}: extends no preset (only desert-gnss is a root)"
        return
    base_path = extends_path(path, base)
    assert base_path.parent == SCENARIOS and base_path.is_file()
    assert resolve(load_file(path)) == resolve(merge(load_file(base_path), own))
    inherited = msgspec.to_builtins(resolve(load_file(base_path)))
    restated = [k for k, v in _leaves(apply_aliases(own)) if _at(inherited, k) == v]
    assert not restated, f"{preset} restates its base's {restated}"


def test_no_preset_writes_the_default_safety_area():
    """The flown desert safety area is written once (config/sections.py): desert-gnss and what
    extends it take it from the tree; desert-uvdar has its own (the extended area)."""
    import tomllib

    from zswarm.config import ArenaParams
    from zswarm.config.sections import DESERT_SAFETY_AREA_M

    assert ArenaParams().polygon_m == DESERT_SAFETY_AREA_M
    for path in SCENARIOS.glob("*.toml"):
        own = tomllib.loads(path.read_text()).get("arena", {}).get("polygon_m")
        assert own is None or [tuple(c) for c in own] != list(DESERT_SAFETY_AREA_M), path.name
        assert "-86.9" not in path.read_text(), path.name
    assert resolve(load_file(SCENARIOS / "desert-gnss.toml")).arena.polygon_m == DESERT_SAFETY_AREA_M
    assert resolve(load_file(SCENARIOS / "desert-uvdar.toml")).arena.polygon_m != DESERT_SAFETY_AREA_M


def test_the_tree_defaults_are_the_default_presets():
    """The tree's defaults are desert-gnss (``zswarm run`` with no file flies it) but for its
    name; desert-uvdar changes exactly what its file writes (and the cut-off its λ derives),
    never a [uvdar] setting: the tree's UVDAR sections are the flown ones (docs/fidelity.md's
    rule: the UVDAR authors' emulator's range error, two cameras at ±70°)."""
    import tomllib

    from zswarm.config import UvdarParams

    tree = msgspec.to_builtins(Scenario.load(None))
    gnss = msgspec.to_builtins(Scenario.load(SCENARIOS / "desert-gnss.toml"))
    uv = msgspec.to_builtins(Scenario.load(SCENARIOS / "desert-uvdar.toml"))

    def differ(a: dict, b: dict) -> set[str]:
        return {k for k, v in _leaves(a) if _at(b, k) != v}

    assert differ(tree, gnss) == {"name", "description"}
    own = tomllib.loads((SCENARIOS / "desert-uvdar.toml").read_text())
    documented = {k for k, _ in _leaves(own)} - {"extends"} | {"flocking.d_lim"}  # d_lim = λ·d_des, derived
    assert differ(tree, uv) == documented
    assert not any(k.startswith("uvdar.") for k in documented)
    assert Scenario.load(SCENARIOS / "desert-uvdar.toml").uvdar == UvdarParams() == Scenario.load(None).uvdar
    assert (UvdarParams().cameras_deg, UvdarParams().range_model) == ((70.0, -70.0), "uvdar_sim")


def test_extends_by_name_or_path_and_a_missing_or_circular_base_is_one_line(tmp_path, capsys):
    (tmp_path / "base.toml").write_text("agents = 4\nseed = 7\n[wifi]\nloss = 0.1\n")
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "by-path.toml").write_text('extends = "../base.toml"\nseed = 3\n[wifi]\ndelay_ms = 5.0\n')
    (tmp_path / "by-name.toml").write_text('extends = "base"\nagents = 5\n')
    by_path = resolve(load_file(tmp_path / "sub" / "by-path.toml"))
    assert (by_path.agents, by_path.seed, by_path.wifi.loss, by_path.wifi.delay_ms) == (4, 3, 0.1, 5.0)
    by_name = resolve(load_file(tmp_path / "by-name.toml"))
    assert (by_name.agents, by_name.seed) == (5, 7)
    (tmp_path / "missing.toml").write_text('extends = "nowhere"\n')
    (tmp_path / "self.toml").write_text('extends = "self"\n')
    for name, words in (("missing.toml", "no scenario file"), ("self.toml", "extends it back"), ("a.toml", "extends it back")):
        if name == "a.toml":
            (tmp_path / "a.toml").write_text('extends = "b"\n')
            (tmp_path / "b.toml").write_text('extends = "a.toml"\n')
        with pytest.raises(ScenarioError, match=words):
            load_file(tmp_path / name)
        code, err = _scenario_cli(capsys, tmp_path / name)
        assert code == 2 and words in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    (tmp_path / "bad.toml").write_text("extends = 3\n")
    with pytest.raises(ScenarioError, match="extends: a file name"):
        load_file(tmp_path / "bad.toml")


def _scenario_cli(capsys, *args) -> tuple[int, str]:
    """``zswarm scenario ARGS`` through the real entry point, in this process (nothing is
    flown): its exit code and what it printed on stderr."""
    from zswarm.cli.main import main

    with pytest.raises(SystemExit) as e:
        main(["scenario", *map(str, args)])
    return int(e.value.code or 0), capsys.readouterr().err


def _overridable() -> list[tuple[str, str, object, list[str]]]:
    """Every setting a flag replaces: (flag, its setting, a bad value for the file, the flag's good arguments)."""
    from zswarm.cli.flags import TREE_FLAGS
    from zswarm.config import field_info

    none_default = {"mode": "3d", "flocking.d_lim": "10"}
    rows = []
    for names, path, _ in TREE_FLAGS:
        default = field_info(path)[0]
        good = none_default.get(path, str(default))
        rows.append((names[0], path, [1, 2], [names[0], good]))  # a list: the wrong type for every one of them
    return rows + [
        ("--wifi-burst", "wifi.burst", "often", ["--wifi-burst", "0.1,0.5"]),
        ("--wifi-burst", "wifi.burst.p_enter", 2.0, ["--wifi-burst", "0.1,0.5"]),
        ("--wifi-partition", "wifi.partitions", "halves", ["--wifi-partition", "0,1|2"]),
        ("--uvdar-cameras", "uvdar.cameras_deg", "two", ["--uvdar-cameras", "2"]),
        ("--no-record", "record", "yes", ["--no-record"]),
        ("--set", "wifi.loss", 3.0, ["--set", "wifi.loss=0.1"]),
        ("--set", "flocking.lambda", "big", ["--set", "flocking.lambda=2"]),  # an alias in the file and the flag
        ("--lambda", "flocking.lambda", float("nan"), ["--lambda", "2"]),
        ("--duration", "duration_s", float("inf"), ["--duration", "5"]),
        ("--controller", "controller", 7, ["--controller", "zswarm.agent.vasarhelyi:Vasarhelyi"]),
    ]


def _toml(path: str, value) -> str:
    import math

    def lit(v):
        if isinstance(v, float) and not math.isfinite(v):
            return "nan" if math.isnan(v) else "inf"
        return repr(v).replace("'", '"') if not isinstance(v, bool) else str(v).lower()

    *sections, leaf = path.split(".")
    return (f"[{'.'.join(sections)}]\n" if sections else "") + f"{leaf} = {lit(value)}\n"


@pytest.mark.parametrize("flag, path, bad, args", _overridable(), ids=lambda x: str(x) if isinstance(x, str) else "")
def test_a_file_value_is_checked_even_when_a_flag_replaces_it(tmp_path, capsys, flag, path, bad, args):
    f = tmp_path / "bad.toml"
    f.write_text(_toml(path, bad))
    rc_alone, err_alone = _scenario_cli(capsys, f)
    assert rc_alone == 2 and err_alone.startswith(f"zswarm: error: {f}: "), err_alone
    rc, err = _scenario_cli(capsys, f, *args)
    assert rc == 2 and err == err_alone, f"{flag}: {err!r} against {err_alone!r} without it"
    assert len(err.strip().splitlines()) == 1


def test_a_flag_still_wins_over_a_good_file_value_and_fixes_what_only_the_mix_decides(tmp_path, capsys):
    import json

    f = tmp_path / "ok.toml"
    # alone: direct radio needs real time, and 300 UAVs start beyond the arena's border
    f.write_text('agents = 300\ncomms = "direct"\n[flocking]\nlambda = 2.0\n')
    rc, err = _scenario_cli(capsys, f)
    assert rc == 2 and "needs pace = 'realtime'" in err
    rc, err = _scenario_cli(capsys, f, "--pace", "realtime")
    assert rc == 2 and "arena" in err
    # the flags put the mix right: each file value is fine on its own
    from zswarm.cli.main import main

    with pytest.raises(SystemExit) as e:
        main(["scenario", str(f), "-n", "4", "--pace", "realtime", "--lambda", "3", "-o", str(tmp_path / "s.json")])
    assert e.value.code in (0, None), capsys.readouterr().err
    sc = json.loads((tmp_path / "s.json").read_text())
    assert (sc["agents"], sc["pace"], sc["comms"], sc["flocking"]["lam"]) == (4, "realtime", "direct", 3.0)


def test_a_scenario_json_zswarm_wrote_reads_back_as_a_scenario_file(tmp_path):
    """``zswarm scenario -o x.json`` (or a run folder's scenario.json) is a scenario file:
    the same tree back, without the run's own keys, and its derived values follow a change."""
    from zswarm.config import PROVENANCE_KEY, merge

    resolved = resolve(load_file(SCENARIOS / "desert-uvdar.toml"))
    x = tmp_path / "x.json"
    tree = msgspec.json.decode(to_json(resolved))
    tree.update(run_id="r1234", endpoint="tcp/127.0.0.1:7447", **{PROVENANCE_KEY: {"commit": "abc"}})
    x.write_bytes(msgspec.json.encode(tree))
    assert resolve(load_file(x)) == resolved  # the run's keys and the provenance left out
    # derived values follow their sources, as Scenario.replace makes them
    moved = resolve(merge(load_file(x), {"seed": 5, "flocking": {"d_des": 8.0}}))
    assert moved == resolved.replace(seed=5, **{"flocking.d_des": 8.0})
    assert (moved.terrain.seed, moved.start.spacing_m, moved.flocking.d_lim) == (5, 8.0, pytest.approx(3.0 * 8.0))
    # what is not a scenario is one line naming the file
    for text, needle in (("[1]", "a JSON object"), ("{x", "not valid JSON"), ('{"agents": "nine"}', None)):
        x.write_text(text)
        with pytest.raises(ScenarioError, match=needle or "agents: expected int") as e:
            resolve(load_file(x))
        assert "\n" not in str(e.value)
