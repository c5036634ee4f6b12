"""The code's shape, read from the source with :mod:`ast`: no function longer than
:data:`MAX_LINES`, and no broad ``except`` that swallows silently.

A broad ``except`` (bare, ``Exception``, ``BaseException``, or a tuple naming one) passes when
its handler re-raises, logs what it caught (a call on ``log``/``logger``/``logging``/``traceback``,
a ``warnings.warn``, an ``echo`` or a ``print`` to a file), passes the exception it caught to a
call (a counter of rejects, another thread's queue), or carries a ``# broad:`` comment on the
``except`` line (or the handler's first line) saying why swallowing is right there.
"""

import ast
import tomllib
from pathlib import Path

import pytest

from conftest import ROOT_DIR

MAPPING: dict[str, str] = tomllib.loads((ROOT_DIR / "pyproject.toml").read_text())["tool"]["setuptools"]["package-dir"]
MAX_LINES = 80

#: functions over MAX_LINES that another branch is splitting right now (the merger empties this)
LONG_ALLOWED: set[str] = set()  # empty: a function over the limit is split, not listed
#: files whose broad excepts another branch owns (the merger empties this)
BROAD_ALLOWED: set[str] = set()  # empty: a broad except says why with '# broad:'

BROAD_NAMES = {"Exception", "BaseException"}
LOG_OWNERS = {"log", "logger", "logging", "_log", "warnings"}
LOG_CALLS = {"echo"}


def _sources() -> list[Path]:
    return sorted(p for folder in set(MAPPING.values()) for p in (ROOT_DIR / folder).rglob("*.py"))


def _rel(p: Path) -> str:
    return p.relative_to(ROOT_DIR).as_posix() if p.is_relative_to(ROOT_DIR) else p.name


def functions(tree: ast.AST) -> list[tuple[str, ast.FunctionDef | ast.AsyncFunctionDef]]:
    """Every function and method with its dotted name inside the module (``Class.method``, ``outer.inner``)."""
    out = []

    def walk(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                out.append((prefix + child.name, child))
                walk(child, prefix + child.name + ".")
            elif isinstance(child, ast.ClassDef):
                walk(child, prefix + child.name + ".")
            else:
                walk(child, prefix)

    walk(tree, "")
    return out


def long_functions(path: Path, limit: int = MAX_LINES) -> dict[str, int]:
    """``file:name`` → lines (the ``def`` line to the last; decorators, a click command's
    options, are declarations and not counted) of each function over ``limit``."""
    tree = ast.parse(path.read_text(), str(path))
    out = {}
    for name, fn in functions(tree):
        assert fn.end_lineno is not None
        lines = fn.end_lineno - fn.lineno + 1
        if lines > limit:
            out[f"{_rel(path)}:{name}"] = lines
    return out


def _is_broad(handler: ast.ExceptHandler) -> bool:
    t = handler.type
    if t is None:
        return True
    names = t.elts if isinstance(t, ast.Tuple) else [t]
    return any(isinstance(n, ast.Name) and n.id in BROAD_NAMES for n in names)


def _speaks(handler: ast.ExceptHandler) -> bool:
    """The handler re-raises or logs what it caught."""
    for node in ast.walk(ast.Module(body=handler.body, type_ignores=[])):
        if isinstance(node, ast.Raise):
            return True
        if isinstance(node, ast.Call):
            f = node.func
            if isinstance(f, ast.Attribute) and isinstance(f.value, ast.Name) and f.value.id in {*LOG_OWNERS, "traceback"}:
                return True
            if isinstance(f, ast.Name) and f.id in LOG_CALLS:
                return True
            if isinstance(f, ast.Name) and f.id == "print" and any(k.arg == "file" for k in node.keywords):
                return True
    return False


def _hands_on(handler: ast.ExceptHandler) -> bool:
    """The handler passes the exception it caught to a call (counts it, logs it, hands it to another thread)."""
    if handler.name is None:
        return False
    for node in ast.walk(ast.Module(body=handler.body, type_ignores=[])):
        if isinstance(node, ast.Call):
            args = [*node.args, *(k.value for k in node.keywords)]
            if any(isinstance(n, ast.Name) and n.id == handler.name for a in args for n in ast.walk(a)):
                return True
    return False


def silent_broad_excepts(path: Path) -> list[str]:
    """``file:line`` of each broad except that neither re-raises, logs, nor says ``# broad:`` why."""
    text = path.read_text()
    lines = text.splitlines()
    out = []
    for node in ast.walk(ast.parse(text, str(path))):
        if not isinstance(node, ast.ExceptHandler) or not _is_broad(node):
            continue
        said = "# broad:" in lines[node.lineno - 1] or "# broad:" in lines[node.body[0].lineno - 1]
        if not (said or _speaks(node) or _hands_on(node)):
            out.append(f"{_rel(path)}:{node.lineno}")
    return out


def test_no_function_is_longer_than_80_lines():
    found = {k: v for p in _sources() for k, v in long_functions(p).items()}
    over = {k: v for k, v in found.items() if k not in LONG_ALLOWED}
    assert not over, f"functions over {MAX_LINES} lines (split them): {over}"
    gone = LONG_ALLOWED - set(found)
    assert not gone, f"allowed long functions that are no longer long (drop them from LONG_ALLOWED): {gone}"


def test_no_broad_except_swallows_silently():
    found = [hit for p in _sources() if _rel(p) not in BROAD_ALLOWED for hit in silent_broad_excepts(p)]
    assert not found, f"broad excepts that neither re-raise, log, nor carry a '# broad:' reason: {found}"


@pytest.mark.parametrize(
    "code, silent",
    [
        ("try:\n    f()\nexcept Exception:\n    pass\n", True),
        ("try:\n    f()\nexcept:\n    pass\n", True),
        ("try:\n    f()\nexcept (OSError, BaseException):\n    x = 1\n", True),
        ("try:\n    f()\nexcept Exception:  # broad: a reason\n    pass\n", False),
        ("try:\n    f()\nexcept Exception:\n    cleanup()\n    raise\n", False),
        ("try:\n    f()\nexcept Exception as e:\n    log.warning('x %s', e)\n", False),
        ("try:\n    f()\nexcept OSError:\n    pass\n", False),
        ("try:\n    f()\nexcept Exception as e:\n    reject('kind', repr(e))\n", False),
        ("try:\n    f()\nexcept Exception as e:\n    x = e\n", True),
    ],
)
def test_the_broad_except_check_sees_each_form(tmp_path, code, silent):
    p = tmp_path / "m.py"
    p.write_text(code)
    assert bool(silent_broad_excepts(p)) is silent


def test_the_length_check_counts_methods_and_nested_functions_from_their_def_line(tmp_path):
    p = tmp_path / "m.py"
    body = "".join(f"        x{i} = {i}\n" for i in range(79))
    p.write_text(f"class C:\n    @staticmethod\n    def m():\n{body}\n\ndef g():\n    def inner():\n        pass\n")
    assert long_functions(p) == {}  # the def line and 79 lines of body (the decorator is not counted)
    p.write_text(p.read_text().replace("x0 = 0", "x0 = 0\n        x0 = -1"))
    assert long_functions(p) == {"m.py:C.m": 81}
    assert set(long_functions(p, limit=1)) == {"m.py:C.m", "m.py:g", "m.py:g.inner"}
