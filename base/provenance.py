"""What produced a run: the zswarm version and git commit, the versions of the libraries
that shape its results, and the machine. Written into ``summary.json``, the run folder's
``scenario.json`` and ``report.md``; ``zswarm --version`` prints it.

Cheap on purpose: versions come from the installed distributions' metadata
(:mod:`importlib.metadata`), never by importing rerun or pybullet (agents have no rerun,
and importing pybullet costs a world's start-up); the commit is one ``git`` call with a
short timeout, made once per process.
"""

from __future__ import annotations

import functools
import os
import platform
import socket
import subprocess
from importlib import metadata
from pathlib import Path

#: Distributions whose versions are reported, by the key they get (None if not installed).
LIBRARIES = {
    "zenoh": "eclipse-zenoh",
    "pybullet": "pybullet",
    "numpy": "numpy",
    "rerun": "rerun-sdk",
    "msgspec": "msgspec",
}

GIT_TIMEOUT_S = 2.0


def source_dir() -> Path:
    """The folder zswarm is imported from (symlinks resolved: a symlink farm points into a checkout)."""
    return Path(__file__).resolve().parent  # this file lives in the package root


def _git(cwd: Path, *args: str) -> subprocess.CompletedProcess:
    """``git ARGS`` in ``cwd``, bounded by GIT_TIMEOUT_S (OSError/SubprocessError if git is missing or slow)."""
    return subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, timeout=GIT_TIMEOUT_S, check=False)


def git_commit(path: Path | None = None) -> tuple[str | None, bool | None]:
    """(commit, dirty) of the git checkout holding ``path`` (default: zswarm's source);
    (None, None) when it is not in a checkout, git is missing or too slow. ``dirty``:
    tracked files differ from the commit (untracked files do not count)."""
    cwd = path or source_dir()
    try:
        head = _git(cwd, "rev-parse", "HEAD")
        if head.returncode != 0:
            return None, None
        # zswarm installed (not editable) into a venv that sits inside some other checkout:
        # that checkout's commit is not zswarm's. Ours tracks this very file.
        if path is None and _git(cwd, "ls-files", "--error-unmatch", "__init__.py").returncode != 0:
            return None, None
        status = _git(cwd, "status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.SubprocessError):
        return None, None
    dirty = bool(status.stdout.strip()) if status.returncode == 0 else None
    return head.stdout.strip() or None, dirty


def library_version(dist: str) -> str | None:
    """Installed version of distribution ``dist``, or None."""
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def machine() -> dict:
    """The host: OS and architecture, hostname, logical CPUs, physical memory [MB]."""
    try:
        mem_mb = round(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**20)
    except (ValueError, OSError, AttributeError):
        mem_mb = None
    return {
        "platform": platform.platform(),
        "machine": platform.machine(),
        "hostname": socket.gethostname(),
        "cpu_count": os.cpu_count(),
        "memory_mb": mem_mb,
    }


@functools.lru_cache(maxsize=1)
def _provenance() -> dict:
    commit, dirty = git_commit()
    return {
        "zswarm": library_version("zswarm"),
        "git_commit": commit,
        "git_dirty": dirty,
        "python": platform.python_version(),
        **{key: library_version(dist) for key, dist in LIBRARIES.items()},
        "machine": machine(),
    }


def provenance() -> dict:
    """zswarm version, git commit and dirty flag (None outside a checkout), library
    versions (None if not installed), Python version and the machine. JSON-ready; a fresh
    copy each call, computed once per process."""
    p = _provenance()
    return {**p, "machine": dict(p["machine"])}


def format_provenance(p: dict | None = None) -> str:
    """``p`` (default: this process's) as a few human lines, as ``zswarm --version`` prints it."""
    p = provenance() if p is None else p
    commit = p.get("git_commit")
    if commit:
        commit = commit + (" (with uncommitted changes)" if p.get("git_dirty") else "")
    libs = ", ".join(f"{k} {p.get(k) or '-'}" for k in LIBRARIES)
    m = p.get("machine") or {}
    return "\n".join(
        [
            f"zswarm {p.get('zswarm')}" + (f", git {commit}" if commit else ""),
            f"python {p.get('python')}, {libs}",
            f"machine {m.get('hostname')}: {m.get('platform')}, {m.get('cpu_count')} CPUs, {m.get('memory_mb')} MB",
        ]
    )
