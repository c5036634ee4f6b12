"""Docs that cannot go stale: docs/usage.md's table of `zswarm run`'s options against the
click command and the scenario tree it is built from (every option in it, every default
the one `--help` prints)."""

import re
from pathlib import Path

import click

from zswarm.cli.flags import TREE_FLAGS, _default_text
from zswarm.cli.main import cli
from zswarm.config import field_info

DOCS = Path(__file__).resolve().parent.parent / "docs"
FLAG = re.compile(r"(-{1,2}[a-z0-9][a-z0-9-]*(?:/-{1,2}[a-z0-9][a-z0-9-]*)*)")


def _table() -> list[tuple[list[list[str]], list[str]]]:
    """The options table's rows: each its flags (aliases together) and its default cell split
    at ", " (one default per flag, in order, where a row has several)."""
    text = (DOCS / "usage.md").read_text()
    sec = text[text.index("## Options of `zswarm run`") :]
    sec = sec[: sec.index("\n### ")]
    rows = []
    for line in sec.splitlines():
        if not line.startswith("| `"):
            continue
        opt, default = (c.strip() for c in line.replace("\\|", "¦").strip("|").split("|")[:2])
        flags = [g.split("/") for g in FLAG.findall(opt.split("`")[1] if opt.count("`") == 2 else opt.replace("`", " "))]
        rows.append((flags, [d.strip().strip("`") for d in default.split(", ")] if len(flags) > 1 else [default.strip("`")]))
    return rows


def _documented_defaults() -> dict[str, str]:
    out = {}
    for flags, defaults in _table():
        for k, aliases in enumerate(flags):
            for a in aliases:
                out[a] = defaults[k] if k < len(defaults) else ""
    return out


def test_every_option_of_zswarm_run_is_in_the_options_table_and_nothing_else():
    run = cli.commands["run"]
    assert isinstance(run, click.Command)
    opts = {o for p in run.params for o in p.opts if o.startswith("-")}
    documented = _documented_defaults()
    assert opts - set(documented) == set(), "options of zswarm run missing from docs/usage.md"
    assert set(documented) - opts == set(), "docs/usage.md's table names options zswarm run does not have"


def test_every_default_in_the_options_table_is_the_tree_s_or_the_command_s():
    documented = _documented_defaults()
    for names, path, _ in TREE_FLAGS:
        want = _default_text(path, field_info(path)[0])
        assert documented[names[-1]] == want, f"{names[-1]}: docs/usage.md says {documented[names[-1]]!r}, the tree {want!r}"
    run = cli.commands["run"]
    for p in run.params:
        if (
            isinstance(p, click.Option)
            and not p.is_flag
            and isinstance(p.default, (int, float, str))
            and p.opts[-1] in documented
        ):
            assert documented[p.opts[-1]] == str(p.default), f"{p.opts[-1]}: docs/usage.md says {documented[p.opts[-1]]!r}"


def test_the_cli_readme_names_every_command():
    text = (DOCS.parent / "cli" / "README.md").read_text()
    missing = [name for name in sorted(cli.commands) if f"`{name}`" not in text]
    assert not missing, f"cli/README.md does not name the commands {missing}"


#: a path that names one machine's layout (a work tree, a home, a user's temp folder)
MACHINE_PATH = re.compile(r"(?<![\w.$\\])/(?:work|root|home|Users)/[A-Za-z0-9_.-]+")


#: paths inside the container images (compose/Dockerfile's user, the debootstrap root's cache)
IMAGE_PATHS = {"/home/zswarm", "/root/.cache"}


def test_no_file_names_a_path_of_the_machine_it_was_written_on():
    root = DOCS.parent
    # .pyflyt: bench/scale.py's PyFlyt interpreter (git-ignored, made on this machine by its docstring's command)
    skip = {".git", ".venv", ".pyflyt", "build", "runs", "node_modules", "__pycache__"}
    found = []
    for p in root.rglob("*"):
        if p.is_dir() or any(part in skip or part.endswith(".egg-info") for part in p.relative_to(root).parts):
            continue
        if (
            p.suffix not in {".md", ".py", ".toml", ".yaml", ".yml", ".json5", ".sh", ".cfg", ".txt", ""}
            or p.stat().st_size > 2_000_000
        ):
            continue
        try:
            text = p.read_text()
        except (UnicodeDecodeError, OSError):
            continue
        found += [f"{p.relative_to(root)}: {m.group(0)}" for m in MACHINE_PATH.finditer(text) if m.group(0) not in IMAGE_PATHS]
    assert not found, found
