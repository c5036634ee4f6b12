"""CONTRIBUTING.md's recipes hold: each names as many code files as its heading says, the
files exist and hold what the recipe says to add to, and the sensor recipe, carried out in a
copy of the package with only its three files edited, gives a sensor the frame, the
observation, the env's space and the scenario's settings follow."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

import pytest

from conftest import ROOT_DIR

PAGE = ROOT_DIR / "CONTRIBUTING.md"
#: the kinds of change issue 32 asked a recipe for
KINDS = ("sensor", "setting", "fault", "law", "metric")
_HEADING = re.compile(r"^### (?P<title>.+?) — (?P<n>\d+) code files?\b", re.M)
_BULLET = re.compile(r"^- `(?P<path>[^`]+)` — `(?P<symbol>[^`]+)`", re.M)


def recipes() -> dict[str, list[tuple[str, str]]]:
    """{heading: [(code file, what to add to)]}, from CONTRIBUTING.md's "Code:" lists."""
    text = PAGE.read_text()
    heads = list(_HEADING.finditer(text))
    out = {}
    for h, nxt in zip(heads, [*heads[1:], None]):
        body = text[h.end() : nxt.start() if nxt else len(text)]
        code = body.split("Code:\n", 1)[1].split("\n\n", 1)[0] if "Code:\n" in body else ""
        out[h.group(0)] = [(m.group("path"), m.group("symbol")) for m in _BULLET.finditer(code)]
    return out


def test_every_kind_of_change_has_a_recipe():
    heads = " ".join(recipes()).lower()
    assert all(kind in heads for kind in KINDS), f"missing recipes: {[k for k in KINDS if k not in heads]}"


def test_each_recipe_names_as_many_code_files_as_it_says_and_they_hold_what_it_names():
    for head, files in recipes().items():
        n = int(_HEADING.match(head).group("n"))  # type: ignore[union-attr]
        assert len(files) == n, f"{head!r} lists {len(files)} code files"
        for path, symbol in files:
            word = re.compile(rf"\b{re.escape(symbol)}\b")
            if "<" not in path:
                f = ROOT_DIR / path
                assert f.is_file(), f"{head!r}: {path} does not exist"
                assert word.search(f.read_text()), f"{head!r}: {path} has no {symbol}"
            else:  # a new file: what it builds on exists in the package
                folder = (ROOT_DIR / path).parent
                where = [folder] if folder.is_dir() and folder != ROOT_DIR else [ROOT_DIR / d for d in _folders()]
                assert any(word.search(p.read_text()) for d in where for p in d.glob("*.py")), f"{head!r}: no {symbol}"


def _folders() -> dict[str, str]:
    """{package: folder} from pyproject.toml's package-dir."""
    with open(ROOT_DIR / "pyproject.toml", "rb") as f:
        return {v: k for k, v in tomllib.load(f)["tool"]["setuptools"]["package-dir"].items()}


def _copy_package(site: Path) -> Path:
    """The package laid out as installed (folder → package per package-dir), under ``site``."""
    for folder, package in sorted(_folders().items(), key=lambda kv: kv[1].count(".")):
        dest = site.joinpath(*package.split("."))
        shutil.copytree(ROOT_DIR / folder, dest, ignore=shutil.ignore_patterns("__pycache__", "*.md"))
    return site / "zswarm"


THERMOMETER = '''\
"""A toy air thermometer: the recipe's new sensor (tests/test_contributing.py)."""

from __future__ import annotations

from typing import Annotated

import numpy as np
from msgspec import Meta

from zswarm import seeds
from zswarm.config.section import _Section
from zswarm.sensors.sensor import GroundTruth, Sensor
from zswarm.wire.readings import Reading


class ThermometerParams(_Section, frozen=True, kw_only=True):
    """[sensors.thermometer]"""

    lapse_k_per_m: Annotated[float, Meta(ge=0, le=0.1, description="temperature lapse rate [K/m]")] = 0.0065


class Thermometer(Sensor):
    name = "thermometer"
    Params = ThermometerParams
    stream = seeds.THERMOMETER
    readings = (Reading("air_temperature", "K", 150.0, 350.0, what="air temperature"),)

    def read(self, idx: np.ndarray, truth: GroundTruth) -> dict[str, np.ndarray]:
        return {"air_temperature": 288.15 - self.p.lapse_k_per_m * truth.position[:, 2] + 0.0 * self.rng.random(len(idx))}
'''

CHECK = """
import numpy as np
from zswarm.config import Scenario, ScenarioError
from zswarm.env import spaces
from zswarm.launch.inprocess import InProcessLink
from zswarm.sensors import registry
from zswarm.world.core import WorldCore

assert "air_temperature" in registry.layout().dtype.names
sc = Scenario.load(SCENARIO)  # [sensors.thermometer] from a scenario file
core, link = WorldCore(sc), InProcessLink(sc)
try:
    for _ in range(3):
        core.tick(link)
finally:
    core.close()
frame = registry.decode_frame(link._frames[0].encode())  # as an agent process takes it
obs = link.brains[0].observe(frame)
z = obs.position[2]
assert abs(obs.reading("air_temperature") - (288.15 - 0.01 * z)) < 1e-9, obs.reading("air_temperature")
v = spaces.flatten(obs, 2)
low, high = spaces.observation_box(2, spaces.ObservationBounds())
assert v.shape == low.shape and v[-1] == np.float32(obs.reading("air_temperature")) and (low[-1], high[-1]) == (150.0, 350.0)
try:
    registry.check(sc.replace(sensors={"thermometer": {"lapse_k_per_m": 5.0}}))
    raise SystemExit("an out-of-range setting was taken")
except ScenarioError as e:
    assert "sensors.thermometer" in str(e)
print("recipe ok")
"""


@pytest.mark.integration
def test_the_sensor_recipe_carried_out_in_its_three_files(tmp_path):
    (files,) = [f for h, f in recipes().items() if "sensor" in h.lower()]
    paths = [p for p, _ in files]
    assert paths == ["sensors/<name>.py", "sensors/registry.py", "base/seeds.py"]
    pkg = _copy_package(tmp_path / "site")
    before = {p: p.read_bytes() for p in pkg.rglob("*.py")}
    # 1. the sensor's module
    (pkg / "sensors" / "thermometer.py").write_text(THERMOMETER)
    # 2. its registry entry, appended
    reg = pkg / "sensors" / "registry.py"
    text, k = re.subn(r"(SENSORS: tuple\[type\[Sensor\], \.\.\.\] = \()([^)]*)\)", r"\1\2, Thermometer)", reg.read_text())
    assert k == 1
    reg.write_text(
        text.replace(
            "from zswarm.sensors.sensor import Sensor\n",
            "from zswarm.sensors.sensor import Sensor\nfrom zswarm.sensors.thermometer import Thermometer\n",
        )
    )
    # 3. its seed-stream tag, beside the others
    seeds = pkg / "seeds.py"
    text = seeds.read_text()
    assert "#: every tag by name" in text
    seeds.write_text(
        text.replace("#: every tag by name", "THERMOMETER = 0x7E40  # the recipe's sensor\n\n#: every tag by name", 1)
    )
    changed = sorted(str(p.relative_to(pkg)) for p in pkg.rglob("*.py") if before.get(p) != p.read_bytes())
    assert changed == ["seeds.py", "sensors/registry.py", "sensors/thermometer.py"]
    scenario = tmp_path / "thermo.toml"
    scenario.write_text(
        "agents = 2\nhover_s = 1.0\nduration_s = 2.0\nrecord = false\n[sensors.thermometer]\nlapse_k_per_m = 0.01\n"
    )
    code = f"SCENARIO = {str(scenario)!r}\n" + textwrap.dedent(CHECK)
    env = {"PYTHONPATH": str(tmp_path / "site"), "PATH": "/usr/bin:/bin", "PYTHONDONTWRITEBYTECODE": "1"}
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert r.returncode == 0 and "recipe ok" in r.stdout, r.stderr[-3000:]
    # and the copy, not this checkout, was the one imported
    r = subprocess.run([sys.executable, "-c", "import zswarm; print(zswarm.__file__)"], env=env, capture_output=True, text=True)
    assert r.stdout.strip().startswith(str(tmp_path)), r.stdout
