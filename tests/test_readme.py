"""The README as a new user reads it: a front door whose links resolve, the quick start
is two commands with the venv step, the ten-line controller runs as shown."""

import re

import pytest

from zswarm.config import Scenario
from zswarm.launch.inprocess import run_inprocess

from conftest import ROOT_DIR, read_summary, zswarm

README = (ROOT_DIR / "README.md").read_text()


def _section(title: str) -> str:
    start = README.index(f"## {title}\n")
    end = README.find("\n## ", start + 3)
    return README[start : end if end > 0 else None]


def _anchor(title: str) -> str:
    """GitHub's anchor for a heading: lower case, punctuation dropped, spaces to hyphens."""
    return re.sub(r"[^\w\- ]", "", title.strip().lower()).replace(" ", "-")


def test_the_readme_is_a_front_door():
    assert len(README.splitlines()) <= 300
    assert "**Contents**" in README and "docs/figures/viewer.png" in README


def test_every_link_in_the_readme_resolves():
    """Relative links name files that exist, and #anchors headings that exist (in the README
    or in the linked markdown file); outside links are only the few named here."""
    wrong = []
    for target in re.findall(r"\]\(([^)\s]+)\)", README):
        if target.startswith(("http://", "https://")):
            continue
        path, _, anchor = target.partition("#")
        doc = README if not path else None
        if path:
            file = ROOT_DIR / path
            if not file.exists():
                wrong.append(f"{target}: no such file")
                continue
            doc = file.read_text() if file.is_file() and file.suffix == ".md" else None
        if anchor and doc is not None:
            anchors = {_anchor(h) for h in re.findall(r"^#+ (.+)$", doc, re.M)}
            if anchor not in anchors:
                wrong.append(f"{target}: no heading with anchor #{anchor}")
    assert not wrong, "\n".join(wrong)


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


def _cpu_model() -> str:
    try:
        return next(line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo") if line.startswith("model name"))
    except (OSError, StopIteration):
        return ""


@pytest.mark.integration
def test_the_quick_start_summary_is_what_the_main_job_prints():
    """The README's quick-start summary (bench/experiments.py --parts main) against the
    main job flown now, in process (lockstep in process flies what the process graph flies).

    Digit for digit on the CPU model the README names; on another CPU a chaotic flight may
    part after a minute or so (the last bit of a transcendental function differs), so there
    the flight is checked for what any CPU must give: a valid order, one flock, no crash."""
    block = README[README.index("<!-- main-job:begin -->") : README.index("<!-- main-job:end -->")]
    # the headline line as the block's commit printed it: "order (flock)" (ψ of the velocities)
    # since the headline measures the outcome, "order (steady)" (ψ over the headings) before
    label, key = (
        ("order (flock)", "order_steady_state_moving") if "order (flock)" in block else ("order (steady)", "order_steady_state")
    )
    shown = {
        k: re.search(rf"^{re.escape(k)}\s+(\S+)", block, re.M).group(1) for k in (label, "subgroups (final)", "min pair distance")
    }  # type: ignore[union-attr]
    machine = re.search(r"at commit `[\w+]+` \(([^,]+),", block)
    assert machine is not None, "the README's summary names the machine it was flown on"
    _, s = run_inprocess(Scenario.load(agents=9, seed=1, record=False))
    headline = getattr(s, key)
    if machine.group(1) == _cpu_model():
        assert shown[label] == f"{headline:.4f}"
        assert shown["subgroups (final)"] == str(s.groups_final)
        assert shown["min pair distance"] == f"{s.min_pair_distance_m:.2f}"
    else:
        assert s.order_valid and headline is not None
        assert s.complete and s.ended_by == "arena"  # the default flock travels to the border, as the paper's did
        assert abs(headline - float(shown[label])) < 0.15


@pytest.mark.integration
def test_the_readme_controller_command_flies_nine_uavs_as_written(tmp_path):
    """`zswarm run --controller path/to/mylaw.py:Centroid --set controller.params.gain=0.3`,
    the README's own command, with the README's own file: nine UAVs fly it to the end. Its
    --duration 160 is cut to 30 s here (a later --duration wins): what the summary shows of
    this law (closed up, aligned by its start, not flocking) holds from 30 s on, in a quarter
    of the time."""
    code = re.search(
        r"```python\n(import numpy as np\nfrom zswarm.agent.controller import Command, Controller\n.*?)```", README, re.S
    )
    cmd = re.search(r"^zswarm run (--controller path/to/mylaw.py:Centroid .*?)\s+#", README, re.M)
    assert code is not None and cmd is not None
    law = tmp_path / "mylaw.py"
    law.write_text(code.group(1))
    args = cmd.group(1).replace("path/to/mylaw.py", str(law)).split()
    assert "--duration" in args  # the README's, overridden by the one after it
    r = zswarm("run", *args, "--duration", 30, "-q", "--no-record", "--out", tmp_path / "run", timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    s = read_summary(tmp_path / "run")
    assert s["agents"] == 9 and s["duration_s"] == 30 and s["complete"] and s["collisions"] == 0 and s["crashed_agents"] == []
    assert s["order_valid"] and s["controller_errors"] == 0
    assert "warning" not in r.stdout
    # a law that holds its heading and closes up without moving on: the headline says it did not flock
    assert s["order_steady_state"] > 0.9  # the start alignment (the heading wanders a few degrees), not the law's doing
    assert s["order_steady_state_moving"] < 0.6 and s["flocked"] is False
