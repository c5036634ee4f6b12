"""The README as a new user reads it: the code map names every module, the quick start
is two commands with the venv step, the ten-line controller runs as shown."""

import re

import pytest

from zswarm.cli.inprocess import run_inprocess
from zswarm.scenario import Scenario

from conftest import ROOT_DIR

README = (ROOT_DIR / "README.md").read_text()


def _section(title: str) -> str:
    start = README.index(f"## {title}\n")
    end = README.find("\n## ", start + 3)
    return README[start : end if end > 0 else None]


@pytest.mark.parametrize("folder", ["common", "agent", "world", "sensors", "wire", "cli", "examples"])
def test_the_code_map_names_every_module(folder):
    rows = [line for line in _section("Code map").splitlines() if line.startswith(f"| `{folder}/`")]
    assert len(rows) == 1, f"no code-map row for {folder}/"
    modules = sorted(p.name for p in (ROOT_DIR / folder).glob("*.py") if p.name != "__init__.py")
    missing = [m for m in modules if f"`{m}`" not in rows[0]]
    assert not missing, f"the code map's {folder}/ row misses {missing}"


def test_the_quick_start_is_two_commands_from_a_venv_on_linux():
    quick = _section("Quick start")
    block = re.search(r"```bash\n(.*?)```", quick, re.S)
    assert block is not None
    commands = [line for line in block.group(1).splitlines() if line.strip() and not line.startswith("#")]
    assert len(commands) == 2
    assert "python3 -m venv .venv" in commands[0] and "zswarm run -n 9" in commands[0]
    assert commands[1].split("#")[0].strip() == "python -m pytest -q"  # the command CI runs
    assert "Linux only" in quick and "git clone" in quick


def test_the_readme_controller_flies(tmp_path):
    code = re.search(
        r"```python\n(import numpy as np\nfrom zswarm.agent.controller import Command, Controller\n.*?)```", README, re.S
    )
    assert code is not None
    lines = [line for line in code.group(1).splitlines() if line.strip()]
    assert len(lines) <= 11  # "ten lines" (and a docstring)
    law = tmp_path / "readme_law.py"
    law.write_text(code.group(1))
    sc = Scenario.load(agents=3, duration_s=3.0, hover_s=1.0, record=False)
    _, s = run_inprocess(sc.replace(controller=f"{law}:Centroid"))
    assert s.complete and s.controller_errors == 0 and s.collisions == 0


@pytest.mark.integration
def test_the_quick_start_summary_is_what_the_main_job_prints():
    """The README's quick-start summary (bench/experiments.py --parts main) against the
    main job flown now, in process (lockstep in process flies what the process graph flies)."""
    block = README[README.index("<!-- main-job:begin -->") : README.index("<!-- main-job:end -->")]
    shown = {
        k: re.search(rf"^{k}\s+(\S+)", block, re.M).group(1)
        for k in ("order \\(steady\\)", "subgroups \\(final\\)", "min pair distance")
    }  # type: ignore[union-attr]
    _, s = run_inprocess(Scenario.load(agents=9, seed=1, record=False))
    assert shown["order \\(steady\\)"] == f"{s.order_steady_state:.4f}"
    assert shown["subgroups \\(final\\)"] == str(s.groups_final)
    assert shown["min pair distance"] == f"{s.min_pair_distance_m:.2f}"
