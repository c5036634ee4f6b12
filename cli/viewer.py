"""Opening recordings in the rerun viewer: native, or the web viewer on 127.0.0.1 only.

rerun's analytics are turned off before any viewer starts. The viewer is a separate
process (the ``rerun`` binary that rerun-sdk ships), never an agent's business. A
recording whose world was killed before it closed the file holds no layout: the viewer is
given the default one (:func:`zswarm.world.recording.blueprint`) beside it.
"""

from __future__ import annotations

import atexit
import os
import shutil
import subprocess
import sys
import tempfile
import urllib.parse
from pathlib import Path

from zswarm.launch.processes import die_with_parent


class ViewerError(RuntimeError):
    pass


def _exe() -> list[str]:
    try:
        import rerun  # noqa: F401
    except ImportError:
        raise ViewerError("rerun-sdk is not installed (pip install 'zswarm[viz]')") from None
    binary = _binary()
    return [binary] if binary is not None else [sys.executable, "-m", "rerun"]


def _binary() -> str | None:
    """The viewer binary that rerun-sdk ships (``rerun_cli/rerun``, or ``RERUN_CLI_PATH`` as
    ``python -m rerun`` honours it), started directly: ``python -m rerun`` runs it as a child
    of its own, which a parent-death signal does not reach, so a launcher killed hard left
    the viewer running. None: not found (then ``python -m rerun``)."""
    path = os.environ.get("RERUN_CLI_PATH")
    if not path:
        try:
            import rerun_cli
        except ImportError:
            return None
        path = os.path.join(os.path.dirname(rerun_cli.__file__), "rerun")
    return path if os.path.isfile(path) and os.access(path, os.X_OK) else None


def disable_analytics() -> None:
    subprocess.run([*_exe(), "analytics", "disable"], stdin=subprocess.DEVNULL, capture_output=True, timeout=30)


def has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def web_url(web_port: int, grpc_port: int) -> str:
    data = urllib.parse.quote(f"rerun+http://127.0.0.1:{grpc_port}/proxy", safe="")
    return f"http://127.0.0.1:{web_port}/?url={data}"


def viewer_command(rrd: Path | None, web: bool, web_port: int, grpc_port: int, layout: Path | None = None) -> list[str]:
    """The command that starts a viewer (on ``rrd`` and the ``layout`` .rbl, or waiting for a live stream)."""
    if web:
        cmd = [*_exe(), "--web-viewer", "--bind", "127.0.0.1", "--web-viewer-port", str(web_port), "--port", str(grpc_port)]
    else:
        if not has_display():
            raise ViewerError("no display for the native viewer: use --web (serves on 127.0.0.1)")
        cmd = [*_exe(), "--port", str(grpc_port)]
    return cmd + [str(p) for p in (rrd, layout) if p is not None]


def default_layout(rrd: Path) -> Path | None:
    """A .rbl of the default layout for ``rrd`` when it holds none (its world was killed before
    it closed the file), for the scenario.json beside it; None when it has one (or no scenario
    says how many UAVs). The file lives in a temporary folder removed when this process ends."""
    from rerun.chunk import RrdReader

    from zswarm.config import ScenarioError, from_json
    from zswarm.world.recording import APP_ID, blueprint

    try:
        if RrdReader(rrd).blueprints():
            return None
        n = from_json((rrd.parent / "scenario.json").read_bytes()).agents
    except (OSError, ValueError, ScenarioError):
        return None
    folder = tempfile.mkdtemp(prefix="zswarm-layout-")
    atexit.register(shutil.rmtree, folder, True)
    path = Path(folder) / "layout.rbl"
    blueprint(n).save(APP_ID, path)
    return path


def grpc_sink_url(grpc_port: int) -> str:
    return f"rerun+http://127.0.0.1:{grpc_port}/proxy"


def start(rrd: Path | None, web: bool, web_port: int, grpc_port: int) -> subprocess.Popen:
    """Start the viewer (analytics off) on ``rrd``, or waiting for a live stream when None.

    It dies with us (SIGTERM, Ctrl-C; SIGKILL through the parent-death signal, which the
    binary, started directly, gets itself). It runs in a process group of its own and the
    caller stops the whole group (with ``python -m rerun``, the fallback, the binary is that
    wrapper's child). ViewerError when the viewer is not installed."""
    disable_analytics()
    layout = default_layout(rrd) if rrd is not None else None
    return subprocess.Popen(
        viewer_command(rrd, web, web_port, grpc_port, layout),
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
        preexec_fn=die_with_parent,
    )
