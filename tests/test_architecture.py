"""The architecture as the code has it: which package may import which, and who spells keys.

Drawn from the source with :mod:`ast`, with the folders mapped to ``zswarm.*`` names as
pyproject's ``package-dir`` maps them. Every import form counts: ``import`` and ``from …
import`` at module level or inside a function, relative imports (resolved against the file's
own package: ``from ..world import core`` in agent/ is ``zswarm.world.core``),
``importlib.import_module`` and ``__import__`` with a literal name; a dynamic import whose
name is not a literal (or ``exec``/``eval``) fails unless :data:`DYNAMIC_IMPORTS` lists it
with its reason. The layers, bottom up (docs/design.md §1)::

    zswarm (base/) < wire < config < sensors < world, agent < results < launch < compose < cli

and beside them ``ros2`` (the ROS 2 encoding layer), which stands on the root alone: above
wire and config in that neither may import it, below launch and cli, the only ones that may.

Keys are spelled by construction: outside wire/ no string holds ``zswarm/`` or a fragment of
the key layout (``/alive/``, ``/agent/`` …, read from wire/keys.py itself), and no code joins
or splits on ``"/"``, unless :data:`KEY_EXCEPTIONS` lists it with its reason.

The check functions take the root folder of a source tree, so that
``test_an_injected_violation_fails_the_check`` runs them on a temporary copy with one
violation of each kind put in.
"""

from __future__ import annotations

import ast
import functools
import re
import shutil
import tomllib
from collections.abc import Iterator
from pathlib import Path

import pytest

from conftest import ROOT_DIR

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

#: (file, the call as ast.unparse writes it) -> why a dynamic import with a name that is not a literal is right there
DYNAMIC_IMPORTS = {
    ("base/__init__.py", "importlib.import_module(_LAZY[name])"): (
        "the façade's names (zswarm.run, zswarm.Scenario …), imported on first use (PEP 562): the façade may reach every layer"
    ),
    ("agent/controller.py", "importlib.import_module(where)"): (
        "the controller the scenario names (module:Class): the agent's plug-in point, chosen by the user"
    ),
    ("agent/controller.py", "importlib.util.spec_from_file_location(mod_name, path)"): (
        "a controller file the user names (path/to/file.py:Class), outside the package"
    ),
    ("launch/api.py", "importlib.import_module(name)"): (
        "the extras' third-party modules (EXTRAS: rerun, matplotlib, rosbags …), tried before a run starts"
    ),
    ("env/__init__.py", "__import__(module)"): "the rl extra's gymnasium and pettingzoo, named in one line when missing",
}

#: (file, the expression as ast.unparse writes it) -> why it spells something with "/" that is not a zswarm key
KEY_EXCEPTIONS = {
    ("ros2/rmw.py", "'/'.join(_node_parts(domain_id, zid, node_id, node_id, NODE, node, namespace, enclave))"): (
        "rmw_zenoh's liveliness token of a ROS node: ROS 2's key layout, the ros2 layer's subject"
    ),
    ("ros2/rmw.py", "'/'.join(parts)"): "rmw_zenoh's liveliness token of a ROS entity: ROS 2's key layout",
    ("ros2/rmw.py", "token.split('/')"): "parsing an rmw_zenoh liveliness token: ROS 2's key layout",
    ("world/recording.py", "name.split('/', 1)"): "a rerun entity path (metrics/order), not a Zenoh key",
    ("compose/deploy.py", "'zswarm/run'"): "a Kubernetes label (zswarm/run: <run id>), not a Zenoh key",
}


# -- the source tree, from any root ------------------------------------------------------------


def package_dirs(root: Path) -> dict[str, str]:
    """Package -> folder, as ``root``'s pyproject.toml maps them (``zswarm.agent`` -> ``agent``)."""
    return tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]["package-dir"]


def source_files(root: Path) -> Iterator[tuple[str, Path]]:
    """(package, path) of every .py of the package under ``root``."""
    for package, folder in package_dirs(root).items():
        for path in sorted((root / folder).glob("*.py")):
            yield package, path


@functools.lru_cache(maxsize=512)
def _nodes(text: str) -> tuple[ast.AST, ...]:
    """Every node of a source text (by its text: a copy's unchanged files are parsed once)."""
    return tuple(ast.walk(ast.parse(text)))


def _rel(root: Path, path: Path) -> str:
    return path.relative_to(root).as_posix()


def _facade(root: Path) -> Path:
    return root / package_dirs(root)["zswarm"] / "__init__.py"


def _package_of(mapping: dict[str, str], module: str) -> str | None:
    """The zswarm package a dotted module name belongs to (``zswarm.world.core`` -> ``zswarm.world``)."""
    found = [p for p in mapping if module == p or module.startswith(p + ".")]
    return max(found, key=len) if found else None


def _is_module(root: Path, mapping: dict[str, str], name: str) -> bool:
    """Whether ``name`` is a module or package of zswarm (not an attribute of one)."""
    if name in mapping:
        return True
    package = _package_of(mapping, name)
    if package is None:
        return False
    rest = name[len(package) + 1 :].split(".")[0]
    return bool(rest) and (root / mapping[package] / f"{rest}.py").exists()


def _resolve(base: str, level: int, module: str | None) -> str | None:
    """``from <level dots><module>`` in package ``base``; None when it climbs above the top."""
    parts = base.split(".")
    if level - 1 >= len(parts):
        return None
    parts = parts[: len(parts) - (level - 1)]
    return ".".join([*parts, *([module] if module else [])])


def _literal(node: ast.AST | None):
    return node.value if isinstance(node, ast.Constant) else None


def _dynamic_names(nodes: tuple[ast.AST, ...]) -> set[str]:
    """The names a file calls to import by name: ``__import__``, ``import_module`` and
    ``spec_from_file_location``, ``pkgutil.resolve_name`` (and what it binds them to: ``from
    importlib import import_module as im``), ``exec`` and ``eval``."""
    names = {"__import__", "import_module", "spec_from_file_location", "resolve_name", "exec", "eval"}
    for node in nodes:
        if isinstance(node, ast.ImportFrom) and node.module in ("importlib", "importlib.util", "builtins", "pkgutil"):
            names |= {a.asname or a.name for a in node.names if a.name in names}
    return names


def imports_of(
    root: Path, package: str, path: Path, mapping: dict[str, str] | None = None
) -> tuple[list[tuple[int, str]], list[str]]:
    """The zswarm modules a file imports, in every form, as (line, dotted name); and what is
    wrong on the way (a relative import above the top, a dynamic import whose name is not a
    literal and not in :data:`DYNAMIC_IMPORTS`)."""
    mapping = mapping or package_dirs(root)
    base = package  # a module's relative imports resolve against its package, as __init__'s do
    rel = _rel(root, path)
    nodes = _nodes(path.read_text())
    dynamic = _dynamic_names(nodes)
    found: list[tuple[int, str]] = []
    wrong: list[str] = []

    def add(line: int, name: str | None, what: str) -> None:
        if name is None:
            wrong.append(f"{rel}:{line}: {what} climbs above the package")
        elif name.split(".")[0] == "zswarm":
            found.append((line, name))

    for node in nodes:
        if isinstance(node, ast.Import):
            for a in node.names:
                add(node.lineno, a.name, "import")
        elif isinstance(node, ast.ImportFrom):
            module = _resolve(base, node.level, node.module) if node.level else node.module
            if module is None:
                add(node.lineno, None, ast.unparse(node))
                continue
            for a in node.names:  # `from zswarm import records` imports the module zswarm.records
                sub = f"{module}.{a.name}"
                add(node.lineno, sub if _is_module(root, mapping, sub) else module, ast.unparse(node))
        elif isinstance(node, ast.Call):
            f = node.func
            called = f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else None
            if called == "getattr" and len(node.args) > 1 and _literal(node.args[1]) in dynamic:
                wrong.append(f"{rel}:{node.lineno}: {ast.unparse(node)}: an import function reached by getattr")
                continue
            if called not in dynamic:
                continue
            text = ast.unparse(node)
            first = node.args[0] if node.args else None
            name = _literal(first)
            if called == "resolve_name" and isinstance(name, str):  # pkgutil.resolve_name("pkg.mod:attr")
                name = name.partition(":")[0]
            if called in ("exec", "eval", "spec_from_file_location") or not isinstance(name, str):
                if (rel, text) not in DYNAMIC_IMPORTS:
                    wrong.append(f"{rel}:{node.lineno}: {text}: a dynamic import that this test cannot read")
                continue
            kw = {k.arg: k.value for k in node.keywords}
            if called == "__import__":  # __import__(name, globals, locals, fromlist, level)
                level = _literal(node.args[4] if len(node.args) > 4 else kw.get("level")) or 0
                add(node.lineno, _resolve(base, level, name) if level else name, text)
            else:  # import_module(name, package): ".x" is relative to package
                level = len(name) - len(name.lstrip("."))
                if not level:
                    add(node.lineno, name, text)
                    continue
                anchor = node.args[1] if len(node.args) > 1 else kw.get("package")
                if isinstance(anchor, ast.Name) and anchor.id == "__package__":
                    start = base
                elif isinstance(anchor, ast.Name) and anchor.id == "__name__":  # the module's own name, taken as a package
                    start = base if path.name == "__init__.py" else f"{base}.{path.stem}"
                elif isinstance(_literal(anchor), str):
                    start = _literal(anchor)
                else:
                    wrong.append(f"{rel}:{node.lineno}: {text}: a relative import_module with no readable package")
                    continue
                add(node.lineno, _resolve(start, level, name[level:] or None), text)
    return found, wrong


def import_violations(root: Path, package: str | None = None) -> list[str]:
    """Every import that breaks the layers (or of ``package`` alone): upward, the façade from
    inside, world <-> agent, results -> launch, anything -> cli; and every unreadable import."""
    mapping = package_dirs(root)
    facade = _facade(root)
    wrong: list[str] = []
    for pkg, path in source_files(root):
        if package is not None and pkg != package:
            continue
        found, bad = imports_of(root, pkg, path, mapping)
        wrong += bad
        if path == facade:  # the façade reaches every layer, on first use (test_the_facade_imports_nothing_at_import_time)
            continue
        for line, name in found:
            target = _package_of(mapping, name)
            where = f"{_rel(root, path)}:{line}"
            if name == "zswarm":  # `import zswarm`: the façade reaches every layer
                wrong.append(f"{where} imports the zswarm façade")
            elif target is None:
                wrong.append(f"{where} imports {name}, which is no zswarm package")
            elif target != pkg and target not in MAY_IMPORT.get(pkg, set()):
                wrong.append(f"{where} imports {name}")
            elif {pkg, target} == {"zswarm.world", "zswarm.agent"}:
                wrong.append(f"{where} imports {name}: world and agent never import each other")
    return wrong


def key_fragments(root: Path) -> set[str]:
    """The inner pieces of the key layout, as wire/keys.py spells them (``/agent/``, ``/alive/``,
    ``/radio/tx/`` …): the literal parts of its f-strings that sit between two fields."""
    tree = ast.parse((root / package_dirs(root)["zswarm.wire"] / "keys.py").read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.JoinedStr) and _literal(node.values[0]) == "zswarm/":
            for prev, part, nxt in zip(node.values, node.values[1:], node.values[2:]):
                if (
                    isinstance(prev, ast.FormattedValue)
                    and isinstance(nxt, ast.FormattedValue)
                    and str(_literal(part)).strip("/")
                ):
                    out.add(str(_literal(part)))
    return out


#: ``zswarm/`` where a key would start it (not inside a path such as /etc/zswarm/)
_PREFIX = re.compile(r"(?<![\w./-])zswarm/")


def _docstrings(nodes: tuple[ast.AST, ...]) -> set[int]:
    """ids of the string statements (docstrings, bare strings): prose, not code."""
    return {
        id(n.value)
        for n in nodes
        if isinstance(n, ast.Expr) and isinstance(n.value, ast.Constant) and isinstance(n.value.value, str)
    }


def key_violations(root: Path) -> list[str]:
    """Every place outside wire/ that spells or parses a key: a string holding ``zswarm/`` or a
    fragment of the key layout, a ``"/".join(…)``, a ``….split("/")`` (rsplit, partition,
    rpartition), unless :data:`KEY_EXCEPTIONS` names it."""
    fragments = key_fragments(root)
    wrong: list[str] = []
    for pkg, path in source_files(root):
        if pkg == "zswarm.wire":
            continue
        rel = _rel(root, path)
        nodes = _nodes(path.read_text())
        prose = _docstrings(nodes)
        for node in nodes:
            why = None
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in prose:
                if _PREFIX.search(node.value):
                    why = "spells the zswarm/ prefix"
                elif any(f in node.value for f in fragments):
                    why = "spells a piece of the key layout"
            elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
                f = node.func
                if f.attr == "join" and _literal(f.value) == "/":
                    why = 'joins on "/"'
                elif f.attr in ("split", "rsplit", "partition", "rpartition") and node.args and _literal(node.args[0]) == "/":
                    why = 'splits on "/"'
            if why is None:
                continue
            text = ast.unparse(node)
            if (rel, text) not in KEY_EXCEPTIONS:
                wrong.append(f"{rel}:{node.lineno}: {text[:80]}: {why}")
    return wrong


# -- the tree as it is -----------------------------------------------------------------------------

MAPPING = package_dirs(ROOT_DIR)
FACADE = _facade(ROOT_DIR)


def test_every_package_folder_is_in_the_layer_rules():
    assert set(MAPPING) == set(MAY_IMPORT)


@pytest.mark.parametrize("package", sorted(MAY_IMPORT))
def test_a_package_imports_only_what_is_below_it(package):
    wrong = import_violations(ROOT_DIR, package)
    assert not wrong, "\n".join(wrong)


def test_the_facade_imports_nothing_at_import_time():
    """``import zswarm`` (what every agent process does) loads no layer above the root."""
    tree = ast.parse(FACADE.read_text())
    top = [n for n in tree.body if isinstance(n, ast.Import | ast.ImportFrom)]
    assert all((getattr(n, "module", None) or "").split(".")[0] != "zswarm" and not getattr(n, "level", 0) for n in top)


def test_world_and_agent_never_import_each_other_and_nothing_imports_cli():
    for pkg, path in source_files(ROOT_DIR):
        for _, name in imports_of(ROOT_DIR, pkg, path, MAPPING)[0]:
            target = _package_of(MAPPING, name)
            assert not (pkg == "zswarm.world" and target == "zswarm.agent"), path
            assert not (pkg == "zswarm.agent" and target == "zswarm.world"), path
            assert not (pkg == "zswarm.results" and target == "zswarm.launch"), path
            assert pkg == "zswarm.cli" or target != "zswarm.cli", path


def test_every_allowed_exception_is_still_there():
    """An exception whose code went away is removed from the list (it would let the next one in)."""
    calls = {
        (_rel(ROOT_DIR, p), ast.unparse(n))
        for _, p in source_files(ROOT_DIR)
        for n in _nodes(p.read_text())
        if isinstance(n, ast.Call | ast.Constant)
    }
    stale = [k for k in [*DYNAMIC_IMPORTS, *KEY_EXCEPTIONS] if k not in calls]
    assert not stale, f"no longer in the code: {stale}"


def test_no_module_outside_wire_spells_a_key():
    wrong = key_violations(ROOT_DIR)
    assert not wrong, "key expressions belong in wire/keys.py:\n" + "\n".join(wrong)


def test_the_key_layout_fragments_are_read_from_wire_keys():
    assert {"/agent/", "/alive/", "/radio/tx/", "/command/", "/env/obs/"} <= key_fragments(ROOT_DIR)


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


# -- the check against violations put into a copy ------------------------------------------------

#: kind -> (file, code appended to it): one violation each, as the issue found them passing
INJECTED = {
    "relative upward import": ("world/core.py", "from ..launch import api as _api\n"),
    "relative import of world from agent": ("agent/brain.py", "from ..world import core as _core\n"),
    "relative import of agent from world": ("world/core.py", "from ..agent import brain as _brain\n"),
    "relative import above the package": ("base/geometry.py", "from .. import something\n"),
    "function-level import": ("sensors/gnss.py", "def _later():\n    import zswarm.launch.api\n"),
    "function-level from-import": ("config/__init__.py", "def _later():\n    from zswarm.world import core\n"),
    "importlib.import_module": ("agent/brain.py", "import importlib\n_w = importlib.import_module('zswarm.world')\n"),
    "import_module under another name": (
        "wire/messages.py",
        "from importlib import import_module as _im\n_l = _im('zswarm.launch')\n",
    ),
    "importlib relative": ("agent/brain.py", "import importlib\n_w = importlib.import_module('..world', __package__)\n"),
    "__import__": ("agent/brain.py", "_w = __import__('zswarm.world.core')\n"),
    "__import__ with a name built at run time": ("results/reader.py", "_n = 'zswarm.' + 'launch'\n_m = __import__(_n)\n"),
    "exec": ("agent/brain.py", "exec('import zswarm.world')\n"),
    "pkgutil.resolve_name": ("agent/brain.py", "import pkgutil\n_c = pkgutil.resolve_name('zswarm.world.core:WorldCore')\n"),
    "import_module by getattr": ("agent/brain.py", "import importlib\n_f = getattr(importlib, 'import_module')\n"),
    "the façade from inside": ("world/core.py", "def _later():\n    import zswarm\n"),
    "anything importing cli": ("launch/api.py", "def _later():\n    from zswarm.cli import main\n"),
    "a key built with '/'.join": (
        "launch/readiness.py",
        "def _key(run, i):\n    return '/'.join(['zs' + 'warm', run, 'x', str(i)])\n",
    ),
    "a key parsed with split": ("world/node.py", "def _id(sample):\n    return int(str(sample.key_expr).split('/')[-1])\n"),
    "a key parsed with rpartition": ("env/parallel.py", "def _id(key):\n    return key.rpartition('/')[2]\n"),
    "a zswarm/ literal": ("launch/router.py", "_KEY = 'zswarm/' + 'run' + '/truth'\n"),
    "a zswarm/ f-string": ("agent/node.py", "def _key(run):\n    return f'zswarm/{run}/truth'\n"),
    "a key-layout fragment": ("launch/router.py", "def _is_world(key):\n    return '/alive/world/' in key\n"),
}
CHECKS = {"import": import_violations, "key": key_violations}


def _copy(tmp_path: Path) -> Path:
    """A copy of the package's source (every package folder and pyproject.toml)."""
    root = tmp_path / "src"
    root.mkdir()
    shutil.copy(ROOT_DIR / "pyproject.toml", root)
    for folder in set(MAPPING.values()):
        shutil.copytree(ROOT_DIR / folder, root / folder, ignore=shutil.ignore_patterns("__pycache__"))
    return root


def test_the_check_passes_on_an_unmodified_copy(tmp_path):
    root = _copy(tmp_path)
    assert import_violations(root) == [] and key_violations(root) == []


@pytest.mark.parametrize("kind", sorted(INJECTED))
def test_an_injected_violation_fails_the_check(tmp_path, kind):
    root = _copy(tmp_path)
    file, code = INJECTED[kind]
    path = root / file
    path.write_text(path.read_text() + "\n\n" + code)
    found = import_violations(root) + key_violations(root)
    assert found, f"{kind} in {file} passed the architecture check"
    assert all(f.startswith(f"{file}:") for f in found), found  # and only it is reported
