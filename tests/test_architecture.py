"""The architecture as the code has it: which package may import which, and who spells keys.

Drawn from the source with :mod:`ast` (every ``import``, at module level or inside a
function), with the folders mapped to ``zswarm.*`` names as pyproject's ``package-dir``
maps them. The layers, bottom up (docs/design.md §1)::

    zswarm (base/) < wire < config < sensors < world, agent < results < launch < compose < cli

and beside them ``ros2`` (the ROS 2 encoding layer), which stands on the root alone: above
wire and config in that neither may import it, below launch and cli, the only ones that may.
"""

import ast
import re
import tomllib

import pytest

from conftest import ROOT_DIR

MAPPING: dict[str, str] = tomllib.loads((ROOT_DIR / "pyproject.toml").read_text())["tool"]["setuptools"]["package-dir"]
#: package -> the zswarm packages it may import (besides itself); "zswarm" is the root's modules
MAY_IMPORT = {
    "zswarm": set(),
    "zswarm.wire": {"zswarm"},
    "zswarm.config": {"zswarm", "zswarm.wire"},
    # pure ROS 2 formats (rmw_zenoh keys, tokens, attachments; CDR messages): the root and rosbags only
    "zswarm.ros2": {"zswarm"},
    "zswarm.sensors": {"zswarm", "zswarm.wire", "zswarm.config"},
    "zswarm.world": {"zswarm", "zswarm.wire", "zswarm.config", "zswarm.sensors"},
    "zswarm.agent": {"zswarm", "zswarm.wire", "zswarm.config", "zswarm.sensors"},
    "zswarm.results": {"zswarm", "zswarm.wire", "zswarm.config", "zswarm.sensors", "zswarm.world"},
    "zswarm.launch": {
        "zswarm",
        "zswarm.wire",
        "zswarm.config",
        "zswarm.sensors",
        "zswarm.world",
        "zswarm.agent",
        "zswarm.results",
        "zswarm.ros2",
    },
    # the learning env: over the world core and the brains (in process) or the launcher (processes)
    "zswarm.env": {
        "zswarm",
        "zswarm.wire",
        "zswarm.config",
        "zswarm.sensors",
        "zswarm.world",
        "zswarm.agent",
        "zswarm.results",
        "zswarm.launch",
    },
    "zswarm.compose": {"zswarm", "zswarm.wire", "zswarm.config"},
    "zswarm.cli": {
        "zswarm",
        "zswarm.wire",
        "zswarm.config",
        "zswarm.sensors",
        "zswarm.world",
        "zswarm.agent",
        "zswarm.results",
        "zswarm.launch",
        "zswarm.compose",
        "zswarm.ros2",
    },
}
#: the root's façade: ``zswarm.run``, ``zswarm.Scenario`` … imported on first use (PEP 562), never at import
FACADE = ROOT_DIR / MAPPING["zswarm"] / "__init__.py"


def _package_of(module: str) -> str:
    """The zswarm package a dotted module name belongs to (``zswarm.world.core`` -> ``zswarm.world``)."""
    best = max((p for p in MAPPING if module == p or module.startswith(p + ".")), key=len)
    return best


def _is_module(name: str) -> bool:
    """Whether ``name`` is a module or package of zswarm (not an attribute of one)."""
    if name in MAPPING:
        return True
    package = _package_of(name)
    rest = name[len(package) + 1 :].split(".")[0]
    return bool(rest) and (ROOT_DIR / MAPPING[package] / f"{rest}.py").exists()


def _imports(path) -> list[tuple[int, str]]:
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names if a.name.split(".")[0] == "zswarm"]
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "zswarm" and node.level == 0:
            for a in node.names:  # `from zswarm import records` imports the module zswarm.records
                sub = f"{node.module}.{a.name}"
                out.append((node.lineno, sub if _is_module(sub) else node.module))
    return out


def _modules():
    for package, folder in MAPPING.items():
        for path in sorted((ROOT_DIR / folder).glob("*.py")):
            yield package, path


def test_every_package_folder_is_in_the_layer_rules():
    assert set(MAPPING) == set(MAY_IMPORT)


@pytest.mark.parametrize("package", sorted(MAY_IMPORT))
def test_a_package_imports_only_what_is_below_it(package):
    wrong = []
    for pkg, path in _modules():
        if pkg != package or path == FACADE:
            continue
        for line, name in _imports(path):
            target = _package_of(name)
            if name == "zswarm":  # `import zswarm`: the façade reaches every layer
                wrong.append(f"{path.relative_to(ROOT_DIR)}:{line} imports the zswarm façade")
            elif target != package and target not in MAY_IMPORT[package]:
                wrong.append(f"{path.relative_to(ROOT_DIR)}:{line} imports {name}")
    assert not wrong, "\n".join(wrong)


def test_the_facade_imports_nothing_at_import_time():
    """``import zswarm`` (what every agent process does) loads no layer above the root."""
    tree = ast.parse(FACADE.read_text())
    top = [n for n in tree.body if isinstance(n, ast.Import | ast.ImportFrom)]
    assert all((getattr(n, "module", None) or "").split(".")[0] != "zswarm" for n in top)


def test_world_and_agent_never_import_each_other_and_nothing_imports_cli():
    for pkg, path in _modules():
        for _, name in _imports(path):
            target = _package_of(name)
            assert not (pkg == "zswarm.world" and target == "zswarm.agent"), path
            assert not (pkg == "zswarm.agent" and target == "zswarm.world"), path
            assert not (pkg == "zswarm.results" and target == "zswarm.launch"), path
            assert pkg == "zswarm.cli" or target != "zswarm.cli", path


_KEY = re.compile(r"^zswarm/[^/\s]*/")  # zswarm/<run>/...: a key expression (not a label such as "zswarm/run")


def test_no_module_outside_wire_spells_a_key():
    wrong = []
    for pkg, path in _modules():
        if pkg == "zswarm.wire":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            text = None
            if isinstance(node, ast.JoinedStr) and node.values and isinstance(node.values[0], ast.Constant):
                text = str(node.values[0].value) + ("{}/" if len(node.values) > 1 else "")
            elif isinstance(node, ast.Constant) and isinstance(node.value, str) and "\n" not in node.value:
                text = node.value
            if text and (_KEY.match(text) or text.startswith("zswarm/{")):
                wrong.append(f"{path.relative_to(ROOT_DIR)}:{node.lineno}: {text!r}")
    assert not wrong, "key expressions belong in wire/keys.py:\n" + "\n".join(wrong)


def test_the_key_table_in_the_design_doc_is_the_one_in_wire_keys():
    """docs/design.md §2 lists exactly the keys wire/keys.py's docstring documents."""
    from zswarm.wire import keys

    documented = set(re.findall(r"``(zswarm/<run>/[^`]+)``", keys.__doc__ or ""))
    design = (ROOT_DIR / "docs" / "design.md").read_text()
    listed = set(re.findall(r"^\| `(zswarm/<run>/[^`]+)` \|", design, re.M))
    assert documented and documented == listed, (
        f"only in keys.py: {documented - listed}; only in design.md: {listed - documented}"
    )


@pytest.mark.parametrize("package", sorted(MAPPING))
def test_every_package_folder_has_a_readme_naming_its_modules(package):
    folder = ROOT_DIR / MAPPING[package]
    readme = folder / "README.md"
    assert readme.exists(), f"{folder.name}/README.md: what lives here and what it may import"
    text = readme.read_text()
    missing = [p.name for p in sorted(folder.glob("*.py")) if p.name != "__init__.py" and f"`{p.name}`" not in text]
    assert not missing, f"{folder.name}/README.md does not name {missing}"
    assert "import" in text.lower()  # says what it may import
