"""Provenance: what produced a run (zswarm version and commit, library versions, the machine)."""

import json
import os
import subprocess
from importlib import metadata

import msgspec
import pytest

import zswarm
from zswarm.config import ScenarioError, from_json, resolve, to_json
from zswarm.provenance import LIBRARIES, format_provenance, git_commit, provenance, source_dir

from conftest import zswarm as zswarm_cli


def _head(path) -> str | None:
    res = subprocess.run(["git", "rev-parse", "HEAD"], cwd=path, capture_output=True, text=True)
    return res.stdout.strip() if res.returncode == 0 else None


def test_provenance_names_the_version_the_libraries_and_the_machine():
    p = provenance()
    assert {"zswarm", "git_commit", "git_dirty", "python", *LIBRARIES, "machine"} <= set(p)
    assert p["zswarm"] == zswarm.__version__
    assert p["numpy"] == metadata.version("numpy") and p["msgspec"] == metadata.version("msgspec")
    assert p["zenoh"] == metadata.version("eclipse-zenoh")
    m = p["machine"]
    assert m["cpu_count"] == os.cpu_count() and m["hostname"] and m["memory_mb"] > 100
    json.dumps(p)  # JSON-ready as it is
    p["machine"]["hostname"] = "changed"  # a copy: the cached one is untouched
    assert provenance()["machine"]["hostname"] != "changed"


@pytest.mark.integration
def test_the_commit_is_the_checkout_zswarm_is_imported_from():
    head = _head(source_dir())
    p = provenance()
    assert p["git_commit"] == head  # None when zswarm is installed outside a checkout
    if head is not None:
        assert len(head) == 40 and isinstance(p["git_dirty"], bool)


@pytest.mark.integration
def test_outside_a_checkout_there_is_no_commit(tmp_path):
    assert git_commit(tmp_path) == (None, None)


@pytest.mark.integration
def test_a_copy_inside_another_checkout_does_not_take_its_commit(tmp_path):
    """zswarm installed (not editable) into a venv that sits inside someone else's git
    checkout: that checkout's commit is not zswarm's."""
    import shutil
    import sys

    from conftest import ROOT_DIR

    repo = tmp_path / "their-project"
    site = repo / ".venv" / "site"
    import tomllib

    # lay the package out as an install does: the mapping pyproject's package-dir gives
    mapping = tomllib.loads((ROOT_DIR / "pyproject.toml").read_text())["tool"]["setuptools"]["package-dir"]
    for name, folder in sorted(mapping.items()):
        shutil.copytree(ROOT_DIR / folder, site / name.replace(".", "/"), dirs_exist_ok=True)
    env = {
        **os.environ,
        "GIT_AUTHOR_NAME": "t",
        "GIT_AUTHOR_EMAIL": "t@t",
        "GIT_COMMITTER_NAME": "t",
        "GIT_COMMITTER_EMAIL": "t@t",
    }
    for cmd in (["git", "init", "-q"], ["git", "commit", "-q", "--allow-empty", "-m", "theirs"]):
        subprocess.run(cmd, cwd=repo, check=True, env=env)
    code = "import zswarm, json; from zswarm.provenance import git_commit; print(json.dumps([zswarm.__file__, git_commit()]))"
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env={**env, "PYTHONPATH": str(site)},
        cwd=tmp_path,
        check=True,
    )
    where, (commit, dirty) = json.loads(out.stdout)
    assert where.startswith(str(site)) and commit is None and dirty is None


def test_a_library_that_is_not_installed_is_none():
    from zswarm import provenance as prov

    assert prov.library_version("no-such-distribution-zswarm") is None


def test_format_names_what_is_missing():
    p = {**provenance(), "rerun": None, "git_commit": "abc", "git_dirty": True}
    text = format_provenance(p)
    assert "rerun -" in text and "git abc (with uncommitted changes)" in text
    assert f"zswarm {zswarm.__version__}" in text


def test_scenario_json_with_provenance_still_loads():
    sc = resolve({"agents": 3, "run_id": "r1"})
    data = to_json(sc, provenance())
    assert json.loads(data)["provenance"]["zswarm"] == zswarm.__version__
    assert from_json(data) == sc
    assert to_json(sc) == to_json(from_json(data))  # what the world serves to agents: no provenance
    assert b"provenance" not in to_json(sc)
    # a bad setting is still an error when the file carries provenance
    tree = json.loads(data)
    tree["agents"] = "three"
    with pytest.raises(ScenarioError, match="agents"):
        from_json(msgspec.json.encode(tree))
    tree["agents"] = 3
    tree["provenance2"] = {}
    with pytest.raises(ScenarioError, match="provenance2"):
        from_json(msgspec.json.encode(tree))


@pytest.mark.integration
def test_version_flag_prints_the_provenance():
    res = zswarm_cli("--version")
    assert res.returncode == 0, res.stderr
    out = res.stdout
    assert f"zswarm {zswarm.__version__}" in out
    assert f"numpy {metadata.version('numpy')}" in out and f"zenoh {metadata.version('eclipse-zenoh')}" in out
    assert f"{os.cpu_count()} CPUs" in out
    head = _head(source_dir())
    if head is not None:
        assert head in out
