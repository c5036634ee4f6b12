"""The Python API and the examples, with real processes: zswarm.run / run_seeds as
``zswarm run`` does it, --controller with a file and the built-ins, the example scripts."""

import textwrap

import numpy as np
import pytest

import zswarm

from conftest import COARSE_TERRAIN_SET, ROOT_DIR, read_summary
from conftest import zswarm as zswarm_cli

pytestmark = pytest.mark.integration

GNSS = ROOT_DIR / "scenarios" / "desert-gnss.toml"


def tiny(**more):
    """A short flight of the file's, on the coarse terrain (these runs are not about it)."""
    base = {"agents": 3, "duration_s": 4.0, "hover_s": 1.0, "record": False, **COARSE_TERRAIN_SET}
    return zswarm.Scenario.load(GNSS).replace(**{**base, **more})


def test_run_from_python_writes_the_run_folder_and_returns_its_metrics(tmp_path, capfd):
    res = zswarm.run(tiny(), out=tmp_path / "try1", quiet=True)
    assert capfd.readouterr().out == ""  # quiet: nothing printed
    assert res.exit_code == 0 and res.complete and res.out == tmp_path / "try1"
    for name in ("scenario.json", "summary.json", "metrics.csv", "logs"):
        assert (res.out / name).exists()
    assert res.summary == read_summary(res.out) and res.summary["agents"] == 3
    m = res.metrics
    assert m.dtype.names is not None and {"t", "order", "groups", "phase"} <= set(m.dtype.names)
    assert len(m) > 10 and np.all(np.diff(m["t"]) > 0) and m["phase"][-1] == "flock"
    assert 0.0 <= res.summary["order_steady_state"] <= 1.0
    # the same folder again: refused, as on the command line
    with pytest.raises(zswarm.ScenarioError, match="exists and is not empty") as e:
        zswarm.run(tiny(), out=res.out)
    assert "--overwrite" in str(e.value) and "overwrite=True" in str(e.value)
    # ... and replaced with overwrite: a new run, nothing of the first left
    (res.out / "logs" / "left-over.log").write_text("from the first run")
    again = zswarm.run(tiny(seed=2), out=res.out, overwrite=True, quiet=True)
    assert again.complete and again.summary["seed"] == 2 and not (res.out / "logs" / "left-over.log").exists()


def test_bad_input_raises_the_one_line_message():
    with pytest.raises(zswarm.ScenarioError, match=r"^agents: expected") as e:
        tiny().replace(agents=0)
    assert "\n" not in str(e.value)
    with pytest.raises(zswarm.ScenarioError, match="controller.*no_such_module"):
        zswarm.run(tiny(controller="no_such_module:Law"))


def test_run_seeds_tabulates_like_the_flag(tmp_path):
    table = zswarm.run_seeds(tiny(), seeds=[3, 4], out=tmp_path / "seeds", quiet=True)
    assert [r.summary["seed"] for r in table.runs] == [3, 4] and table.exit_code == 0
    assert (tmp_path / "seeds" / "seed-3" / "summary.json").exists() and "2 seeds" in table.table
    lines = (tmp_path / "seeds" / "seeds.csv").read_text().splitlines()
    assert len(lines) == 3 and lines[0].startswith("seed,order_steady_state")
    # a seed changes the terrain too (a derived default follows its source)
    import json

    terrain = [json.loads((r.out / "scenario.json").read_text())["terrain"]["seed"] for r in table.runs]
    assert terrain == [3, 4] and table.exit_codes == {3: 0, 4: 0}


def test_controller_from_a_file_on_the_command_line(tmp_path):
    law = tmp_path / "laws.py"
    law.write_text(
        textwrap.dedent(
            """
            from zswarm.agent.controller import Command, Controller

            class HoldThenFail(Controller):
                '''Holds; agent 2 raises at every instant.'''

                def decide(self, obs):
                    if self.id == 2:
                        raise RuntimeError("agent two's law is broken")
                    return Command.hold(obs)
            """
        )
    )
    out = tmp_path / "run"
    r = zswarm_cli(
        "run", "-n", "3", "--duration", "3", "--hover", "1", "--no-record", "-q", "--out", str(out),
        "--controller", f"{law}:HoldThenFail", cwd=tmp_path,
    )  # fmt: skip
    assert r.returncode == 4, r.stderr  # one agent of three failed at every instant: the controller failed
    s = read_summary(out)
    assert s["controller"] == f"{law}:HoldThenFail" and s["complete"] and s["controller_failed"]
    assert s["controller_errors"] == s["agent_controller_errors"]["agent-2"] > 5 and set(s["agent_controller_errors"]) == {
        "agent-2"
    }
    log = (out / "logs" / "agent-2.log").read_text()
    assert log.count("controller HoldThenFail failed") == 1 and "RuntimeError: agent two's law is broken" in log


def test_a_bad_controller_is_exit_2_before_anything_starts(tmp_path):
    r = zswarm_cli("run", "-n", "2", "--controller", "zswarm.agent.flocking:Nope", "--out", str(tmp_path / "x"))
    assert r.returncode == 2 and "has no Nope" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "x").exists() or not any((tmp_path / "x").iterdir())


def test_the_second_builtin_law_flies(tmp_path):
    res = zswarm.run(tiny(controller="zswarm.agent.vasarhelyi:Vasarhelyi", duration_s=8.0), out=tmp_path / "v", quiet=True)
    s = res.summary
    assert s["controller"] == "zswarm.agent.vasarhelyi:Vasarhelyi" and s["controller_errors"] == 0
    assert s["collisions"] == 0 and s["groups_final"] == 1
    # it flies on: the flock's speed once flocking rises towards the tracker's 1 m/s
    flocking = res.metrics["phase"] == "flock"
    assert np.nanmax(res.metrics["speed"][flocking]) > 0.3


def test_bad_controller_parameters_stop_the_run_before_it_starts(tmp_path):
    with pytest.raises(zswarm.ScenarioError, match="unknown parameter"):
        zswarm.run(tiny(controller={"name": "zswarm.agent.vasarhelyi:Vasarhelyi", "params": {"vflock": 1.0}}), out=tmp_path / "x")
    assert not (tmp_path / "x").exists()
    r = zswarm_cli("run", "-n", "2", "--set", "controller.params.mode=4d", "--out", str(tmp_path / "y"))
    assert r.returncode == 2 and "mode must be one of" in r.stderr and "Traceback" not in r.stderr


def test_overwrite_replaces_only_a_folder_a_run_left(tmp_path):
    """The rule of run_folder (zswarm.run, run_seeds, zswarm run --out): new or empty; with
    overwrite, a run's folder is emptied and any other folder that is not empty is refused."""
    from zswarm.launch.api import is_run_folder, run_folder

    sc = tiny()
    assert run_folder(tmp_path / "new" / "deeper", sc) == tmp_path / "new" / "deeper" and (tmp_path / "new" / "deeper").is_dir()
    home = tmp_path / "home"  # what a typo could name: somebody's files, no run in them
    (home / "thesis").mkdir(parents=True)
    (home / "thesis" / "draft.tex").write_text("years of work")
    (home / "scenario.json").write_text("{}")  # a compose folder has one too, but no logs/
    for overwrite in (False, True):
        with pytest.raises(zswarm.ScenarioError, match="not empty") as e:
            run_folder(home, sc, overwrite=overwrite)
        assert "\n" not in str(e.value)
    assert (home / "thesis" / "draft.tex").read_text() == "years of work" and not is_run_folder(home)
    # a run's folder (scenario.json beside logs/, as a run that was stopped early leaves it), a finished one,
    # a --seeds folder (only a seed-N/ run in it, or its table)
    run = tmp_path / "run"
    (run / "logs").mkdir(parents=True)
    (run / "scenario.json").write_text("{}")
    (tmp_path / "done").mkdir()
    (tmp_path / "done" / "summary.json").write_text("{}")
    (tmp_path / "seeds" / "seed-3" / "logs").mkdir(parents=True)
    (tmp_path / "seeds" / "seed-3" / "scenario.json").write_text("{}")
    (tmp_path / "table").mkdir()
    (tmp_path / "table" / "seeds.csv").write_text("seed\n")
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "keep.txt").write_text("kept")
    (run / "link").symlink_to(outside)  # a link inside is removed, never followed
    for name in ("run", "done", "seeds", "table"):
        folder = tmp_path / name
        assert is_run_folder(folder)
        with pytest.raises(zswarm.ScenarioError, match="exists and is not empty"):
            run_folder(folder, sc)
        assert run_folder(folder, sc, overwrite=True) == folder and list(folder.iterdir()) == []
    assert (outside / "keep.txt").read_text() == "kept"


def test_the_lower_calls_refuse_a_folder_that_is_not_empty(tmp_path):
    from zswarm.launch import api

    sc = api.prepare(tiny())
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "x").write_text("")
    with pytest.raises(zswarm.ScenarioError, match="not empty"):
        api.run_in(sc, tmp_path / "a")
    (tmp_path / "s" / "seed-2").mkdir(parents=True)
    (tmp_path / "s" / "seed-2" / "x").write_text("")
    with pytest.raises(zswarm.ScenarioError, match="seed-2 exists and is not empty"):
        next(api.fly_seeds([sc.replace(seed=1), sc.replace(seed=2)], tmp_path / "s", quiet=True))
    assert not (tmp_path / "s" / "seed-1").exists()  # refused before the first seed flew
