"""Every ``zswarm run`` flag reaches every runner (issue 32, item 2).

``zswarm run`` builds one frozen RunOptions (launch/options.py) from its flags and hands it
whole to the launcher (one per seed), the seeds runner, the in-process runner and the env.
The flags are read off the click command itself, so a flag added without being wired (or
without a value here) fails the first test; each runner either carries out each field, seen in
the real object it builds, or refuses it naming the flag; and one short real run per runner
shows the options arriving in what the run leaves.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import click
import msgspec
import pytest
from click.testing import CliRunner

from zswarm.cli import main as cli_main
from zswarm.cli.flags import TREE_FLAGS
from zswarm.config import Scenario, ScenarioError, field_info
from zswarm.launch import api
from zswarm.launch.inprocess import INPROCESS_OPTIONS, run_inprocess
from zswarm.launch.launcher import Launcher
from zswarm.launch.options import FIELD_FLAGS, Ros2Options, RunOptions

from conftest import ROOT_DIR, read_summary, zswarm

#: a flag's value other than its default, for the flags not generated from the scenario tree
#: (each with the flags it needs); a flag of ``zswarm run`` missing here and from TREE_FLAGS fails
HAND_MADE: dict[str, list[str]] = {
    "--seeds": ["--seeds", "2"],
    "--out": ["--out", "{tmp}/elsewhere"],  # (every other call gives --out {tmp}/run)
    "--overwrite": ["--overwrite"],
    "--report": ["--report"],
    "--view": ["--view"],
    "--quiet": ["--quiet"],
    "--auth": ["--auth"],
    "--tls": ["--tls"],
    "--agents-start": ["--agents-start", "exec"],
    "--ros2": ["--ros2"],
    "--ros2-domain": ["--ros2", "--ros2-domain", "3"],
    "--ros2-control": ["--ros2", "--ros2-control", "0,2"],
    "--ros2-belief": ["--ros2", "--ros2-belief"],
    "--ros2-connect": ["--ros2", "--ros2-connect", "tcp/127.0.0.1:7448"],
    "--ros2-strict-publishers": ["--ros2", "--ros2-strict-publishers"],
    "--wifi-burst": ["--wifi-burst", "0.1,0.3"],
    "--wifi-partition": ["--wifi-partition", "0,1|2"],
    "--uvdar-cameras": ["--uvdar-cameras", "3"],
    "--set": ["--set", "wifi.loss=0.3"],
    "--no-record": ["--no-record"],
    "--fault": ["--fault", "t=5 kill agent=1"],
}
#: what the sub-flags of --ros2 are compared with: --ros2 alone
NEEDS = {"--ros2-domain": ["--ros2"], "--ros2-control": ["--ros2"], "--ros2-belief": ["--ros2"]}
NEEDS |= {"--ros2-connect": ["--ros2"], "--ros2-strict-publishers": ["--ros2"]}
#: tree flags whose generated value would be out of range or the default
TREE_VALUES = {"--controller": "zswarm.agent.vasarhelyi:Vasarhelyi", "--mode": "2d", "--pace": "realtime"}


def _run_options() -> list[click.Option]:
    return [p for p in cli_main.run.params if isinstance(p, click.Option) and p.name != "help"]


def _name(opt: click.Option) -> str:
    return max(opt.opts, key=len)


def _tree_value(opt: click.Option) -> str:
    name = _name(opt)
    if name in TREE_VALUES:
        return TREE_VALUES[name]
    path = next(p for names, p, _ in TREE_FLAGS if name in names)
    default = field_info(path)[0]
    if isinstance(opt.type, click.Choice):
        return next(c for c in opt.type.choices if c != str(default))
    if opt.type is click.INT:
        return str((default or 0) + 1)
    return f"{(default or 0.5) * 0.8 + 0.05:g}"


def _flag_args(opt: click.Option) -> list[str]:
    name = _name(opt)
    if name in HAND_MADE:
        return HAND_MADE[name]
    if any(name in names for names, _, _ in TREE_FLAGS):
        return [name, _tree_value(opt)]
    raise AssertionError(f"zswarm run {name}: no test value; add one to HAND_MADE (and wire it into RunOptions)")


def cli_options(args: list[str], tmp: Path, monkeypatch) -> RunOptions:
    """The RunOptions ``zswarm run ARGS`` builds (ready: folder made), caught where it is handed on."""
    got: list[RunOptions] = []

    def caught(options: RunOptions) -> int:
        got.append(options)
        return 0

    monkeypatch.setattr(cli_main, "_fly", caught)
    monkeypatch.chdir(tmp)
    args = [a.replace("{tmp}", str(tmp)) for a in args]
    out = [] if "--out" in args else ["--out", str(tmp / "run")]
    res = CliRunner().invoke(cli_main.cli, ["run", "-n", "4", *out, *args], catch_exceptions=False)
    assert res.exit_code == 0, (args, res.output)
    assert len(got) == 1
    return got[0]


def _comparable(options: RunOptions, tmp: Path) -> RunOptions:
    """Folders made under each test's own tmp dir compared by where they are in it."""
    return options.replace(out=options.folder.relative_to(tmp))


def test_every_run_flag_changes_the_options_the_cli_hands_on(tmp_path, monkeypatch):
    opts = _run_options()
    assert len(opts) > 40  # every flag of zswarm run, read off the command
    seen = set()
    for k, opt in enumerate(opts):
        name = _name(opt)
        base_dir, flag_dir = tmp_path / f"{k}-base", tmp_path / f"{k}-flag"
        base_dir.mkdir(), flag_dir.mkdir()
        base = _comparable(cli_options(NEEDS.get(name, []), base_dir, monkeypatch), base_dir)
        with_flag = _comparable(cli_options(_flag_args(opt), flag_dir, monkeypatch), flag_dir)
        assert with_flag != base, f"zswarm run {name} does not reach the RunOptions it builds"
        seen.add(name)
    assert seen >= set(FIELD_FLAGS.values())  # every field a flag sets was set by it here


def test_the_scenario_file_reaches_the_options(tmp_path, monkeypatch):
    options = cli_options([str(ROOT_DIR / "scenarios" / "desert-uvdar.toml")], tmp_path, monkeypatch)
    assert options.scenario.sensing == "uvdar" and options.scenario.agents == 4


# -- each runner, given everything at once --------------------------------------------------------

#: every run flag but --ros2's (which refuses --auth/--tls), non-default; and --ros2's
EVERYTHING = ["--seeds", "3", "--overwrite", "--report", "--view", "-q", "--auth", "--tls", "--agents-start", "exec"]
EVERYTHING += ["--seed", "7", "--duration", "2", "--set", "wifi.loss=0.3", "--no-record", "--fault", "t=1 kill agent=1"]
ROS2 = ["--seeds", "2", "--ros2", "--ros2-domain", "3", "--ros2-control", "0,2", "--ros2-belief"]
ROS2 += ["--ros2-connect", "tcp/127.0.0.1:7448", "--ros2-strict-publishers"]


def _launchers(monkeypatch) -> list[Launcher]:
    """Every Launcher the runners build from here on, built for real, its flight not flown."""
    built: list[Launcher] = []

    def caught(self: Launcher) -> int:
        built.append(self)
        return 0

    monkeypatch.setattr(Launcher, "run", caught)
    return built


def _same_but_the_run(launched: RunOptions, given: RunOptions, seed: int) -> None:
    """The launcher's options are the given ones for this seed: the run id and the viewer's url
    set, the folder its own, no seeds."""
    assert launched.seeds is None and launched.scenario.run_id
    assert launched.scenario.view_url == given.view_url
    expected = given.for_seed(given.scenario.replace(seed=seed))
    assert launched.replace(scenario=expected.scenario, out=given.out) == expected
    run = {"run_id": launched.scenario.run_id, "view_url": given.view_url}
    assert msgspec.to_builtins(launched.scenario) == {**msgspec.to_builtins(expected.scenario), **run}


@pytest.mark.parametrize("flags", [EVERYTHING, ROS2], ids=["everything", "ros2"])
def test_the_seeds_runner_and_each_launcher_get_every_field(flags, tmp_path, monkeypatch):
    options = cli_options(flags, tmp_path, monkeypatch).replace(view_url="rerun+http://127.0.0.1:9/proxy")
    assert options.changed().keys() >= {"seeds", "out"}
    built = _launchers(monkeypatch)
    done = list(api.fly_each(options))
    assert [seed for seed, _, _ in done] == list(options.seeds or ())
    assert len(built) == len(done)
    for launcher, (seed, _, sub) in zip(built, done):
        assert launcher.out == sub
        _same_but_the_run(launcher.options, options, seed)
        # what the launcher acts on, from the options it holds
        o = launcher.options
        assert (launcher.auth, launcher.tls, launcher.quiet, launcher.agents_start) == (o.auth, o.tls, o.quiet, o.agents_start)
        assert launcher.show_summary == o.show_summary and launcher.ros2 == o.ros2
        if o.ros2 is not None:  # the bridge's own command line carries every --ros2-* flag
            assert Ros2Options.from_argv(launcher.ros2.argv()) == options.ros2
            assert launcher.sc.external_control == options.ros2.control


def test_a_single_run_gets_every_field(tmp_path, monkeypatch):
    flags = [f for f in EVERYTHING if f not in ("--seeds", "3")]
    options = cli_options(flags, tmp_path, monkeypatch)
    built = _launchers(monkeypatch)
    assert api.fly_one(options) == 0
    (launcher,) = built
    _same_but_the_run(launcher.options, options, options.scenario.seed)
    with pytest.raises(ScenarioError, match="fly_each"):
        api.fly_one(options.replace(seeds=(1, 2)))


def _each_field_alone(options: RunOptions) -> list[tuple[str, RunOptions]]:
    """Each field of ``options`` that is not its default, alone on a RunOptions of its scenario."""
    return [(name, RunOptions(options.scenario, **{name: value})) for name, value in options.changed().items()]


@pytest.mark.parametrize("flags", [EVERYTHING, ROS2], ids=["everything", "ros2"])
def test_the_in_process_runner_carries_out_or_refuses_each_field(flags, tmp_path, monkeypatch):
    options = cli_options(flags, tmp_path, monkeypatch)
    for name, alone in _each_field_alone(options):
        if name in INPROCESS_OPTIONS:
            continue  # carried out: flown in test_a_real_run_in_process
        with pytest.raises(ScenarioError, match=FIELD_FLAGS[name]):
            run_inprocess(alone)


@pytest.mark.parametrize("flags", [EVERYTHING, ROS2], ids=["everything", "ros2"])
@pytest.mark.parametrize("in_process", [False, True])
def test_the_env_carries_out_or_refuses_each_field(flags, in_process, tmp_path, monkeypatch):
    pytest.importorskip("pettingzoo")
    from zswarm.env.parallel import ENV_IN_PROCESS_OPTIONS, ENV_OPTIONS, SwarmParallelEnv

    options = cli_options(flags, tmp_path, monkeypatch)
    carried = ENV_IN_PROCESS_OPTIONS if in_process else ENV_OPTIONS
    for name, alone in _each_field_alone(options):
        if name in carried:
            env = SwarmParallelEnv(alone, in_process=in_process)
            assert getattr(env.options, name) == getattr(options, name)
        else:
            with pytest.raises(ScenarioError, match=FIELD_FLAGS[name]):
                SwarmParallelEnv(alone, in_process=in_process)
    env = SwarmParallelEnv(RunOptions(options.scenario), in_process=in_process)
    # the scenario arrives whole, but for what the env sets (lockstep, aligned, no recording)
    assert env.scenario == options.scenario.replace(pace="lockstep", control_phases="aligned", record=False)


def test_options_round_trip_through_the_file_the_env_episode_reads(tmp_path, monkeypatch):
    for flags in (EVERYTHING, ROS2):
        sub = tmp_path / str(len(flags))
        sub.mkdir()
        options = cli_options(flags, sub, monkeypatch)
        assert RunOptions.from_json(options.to_json(), options.scenario) == options


def test_a_field_a_runner_cannot_carry_out_names_its_flag():
    sc = Scenario.load(None, agents=3)
    with pytest.raises(ScenarioError, match="--ros2 does not work with --auth"):
        RunOptions(sc, auth=True, ros2=Ros2Options())
    with pytest.raises(ScenarioError, match="agents_start"):
        RunOptions(sc, agents_start="spawn")
    with pytest.raises(ScenarioError, match="twice"):
        RunOptions(sc, seeds=(1, 1))
    with pytest.raises(ScenarioError, match=r"--auth, --tls \(auth, tls\)"):
        RunOptions(sc, auth=True, tls=True).refuse("quiet", runner="this runner")
    assert dataclasses.is_dataclass(RunOptions) and RunOptions.__dataclass_params__.frozen  # type: ignore[attr-defined]
    with pytest.raises(dataclasses.FrozenInstanceError):
        RunOptions(sc).quiet = True  # type: ignore[misc]


# -- one real run per runner ----------------------------------------------------------------------

SHORT = ["-n", "3", "--duration", "2", "--hover", "1", "--no-record", "-q"]


@pytest.mark.integration
def test_a_real_single_run_and_seeds_run_fly_what_the_flags_say(tmp_path):
    one = tmp_path / "one"
    res = zswarm("run", *SHORT, "--seed", "4", "--agents-start", "exec", "--set", "wifi.loss=0.2", "--out", one)
    assert res.returncode == 0, res.stderr
    sc = json.loads((one / "scenario.json").read_text())
    assert (sc["agents"], sc["duration_s"], sc["record"], sc["wifi"]["loss"], sc["seed"]) == (3, 2.0, False, 0.2, 4)
    assert read_summary(one)["complete"]
    assert not (one / "logs" / "zygote.log").exists()  # exec: no fork server

    # --seeds with the bridge: each seed's world gets its bridge, with every --ros2-* flag
    many = tmp_path / "many"
    res = zswarm(
        "run", *SHORT, "--seed", "4", "--seeds", "2", "--ros2", "--ros2-control", "0", "--ros2-domain", "3", "--out", many
    )
    assert res.returncode == 0, res.stderr
    for seed in (4, 5):
        sub = many / f"seed-{seed}"
        sc = json.loads((sub / "scenario.json").read_text())
        assert (sc["seed"], sc["external_control"], sc["agents"], sc["duration_s"]) == (seed, [0], 3, 2.0)
        s = read_summary(sub)
        assert s["complete"] and s["ros2_bridge"] is not None and s["ros2_bridge"]["exit_code"] == 0
        log = (sub / "logs" / "ros2.log").read_text()
        assert "ROS 2 domain 3" in log and "ROS references for UAVs [0]" in log


def test_a_real_run_in_process(tmp_path, monkeypatch):
    options = cli_options([*SHORT, "--seed", "6", "--set", "wifi.loss=0.2"], tmp_path, monkeypatch)
    core, summary = run_inprocess(options)
    assert core.sc == options.scenario and summary.seed == 6 and summary.agents == 3
    assert (options.folder / "metrics.csv").exists()  # into the options' folder


@pytest.mark.integration
def test_a_real_env_episode_starts_its_agents_as_the_options_say(tmp_path, monkeypatch):
    pytest.importorskip("pettingzoo")
    from zswarm.env.parallel import SwarmParallelEnv

    options = cli_options([*SHORT, "--agents-start", "exec"], tmp_path, monkeypatch).replace(out=None)  # (the env's own)
    env = SwarmParallelEnv(options)
    try:
        env.reset(seed=3)
        run = env._run
        assert run is not None
        episode = Path(run.dir)  # type: ignore[union-attr]
        assert RunOptions.from_json((episode / "options.json").read_bytes(), options.scenario).agents_start == "exec"
        logs = episode / "run" / "logs"
        assert (logs / "agent-0.log").exists() and not (logs / "zygote.log").exists()
    finally:
        env.close()
