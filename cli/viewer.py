"""Opening recordings in the rerun viewer: native, or the web viewer on 127.0.0.1 only;
and a picture of the web viewer from headless Chromium (``zswarm view --screenshot``).

rerun's analytics are turned off before any viewer starts. The viewer is a separate
process (the ``rerun`` binary that rerun-sdk ships), never an agent's business. A
recording whose world was killed before it closed the file holds no layout: the viewer is
given the default one (:func:`zswarm.world.recording.blueprint`) beside it.

The screenshot drives Chromium over the DevTools protocol on a pipe (``--remote-debugging-pipe``:
no port, no websocket library): it waits for the viewer's canvas to show, then for two
frames a few seconds apart to be the same (software rendering takes tens of seconds), and
saves that frame. Chromium and the viewer's page reach for outside hosts (fonts, updates):
run it inside ``unshare -n`` with only loopback up (docs/usage.md).
"""

from __future__ import annotations

import atexit
import base64
import contextlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import urllib.parse
import urllib.request
from collections.abc import Iterator
from pathlib import Path

from zswarm.launch.processes import die_with_parent

#: The screenshot's size [px], and how long it waits for the viewer to draw [s].
SHOT_SIZE = (1280, 800)
SHOT_TIMEOUT_S = 180.0
SHOT_SETTLE_S = 4.0  # two frames this far apart alike: the viewer has drawn
#: Chromium's switches for a shot: software WebGL, no background networking, a fresh profile.
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--enable-unsafe-swiftshader",
    "--use-angle=swiftshader",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--remote-debugging-pipe",
)
#: True once rerun's page shows its canvas (the app started); other pages: once loaded.
_DRAWN_JS = (
    "(() => { const c = document.getElementById('the_canvas_id');"
    " return c ? c.classList.contains('visible') : document.readyState === 'complete'; })()"
)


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

    from zswarm.config import ScenarioError
    from zswarm.results.reader import read_scenario
    from zswarm.world.recording import APP_ID, blueprint

    try:
        if RrdReader(rrd).blueprints():
            return None
        n = read_scenario(rrd.parent).agents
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


def wait_for_http(url: str, timeout: float = 30.0) -> None:
    """Until ``url`` answers (the web viewer is up); ViewerError after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            with urllib.request.urlopen(url, timeout=2):
                return
        except OSError:
            if time.monotonic() > deadline:
                raise ViewerError(f"the web viewer did not answer at {url} within {timeout:g} s") from None
            time.sleep(0.2)


class _DevTools:
    """Chromium's DevTools protocol over ``--remote-debugging-pipe``: JSON messages ended by
    NUL, Chromium reading fd 3 and writing fd 4."""

    def __init__(self, chromium: str, profile: str, size: tuple[int, int]):
        to_r, self._w = os.pipe()
        self._r, from_w = os.pipe()

        def child() -> None:  # the pipe ends at fds 3 and 4 of Chromium, inheritable
            w = os.dup(from_w) if from_w == 3 else from_w
            os.dup2(to_r, 3)
            os.dup2(w, 4)
            os.set_inheritable(3, True)
            os.set_inheritable(4, True)
            die_with_parent()

        self.proc = subprocess.Popen(
            [chromium, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", f"--window-size={size[0]},{size[1]}", "about:blank"],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            close_fds=False,  # only what is inheritable passes: fds 3 and 4 (Python's own are not)
            preexec_fn=child,
        )
        os.close(to_r)
        os.close(from_w)
        self._buf = b""
        self._id = 0
        self.session: str | None = None

    def _read(self, deadline: float) -> dict:
        import select

        while b"\0" not in self._buf:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self._r], [], [], left)[0]:
                raise ViewerError("headless Chromium did not answer in time")
            chunk = os.read(self._r, 1 << 20)
            if not chunk:
                raise ViewerError("headless Chromium ended (is it installed and working? try: chromium --headless --version)")
            self._buf += chunk
        msg, _, self._buf = self._buf.partition(b"\0")
        return json.loads(msg)

    def call(self, method: str, timeout: float = 120.0, **params) -> dict:
        self._id += 1
        msg: dict = {"id": self._id, "method": method, "params": params}
        if self.session is not None and not method.startswith("Target."):
            msg["sessionId"] = self.session
        os.write(self._w, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + timeout
        while True:
            reply = self._read(deadline)
            if reply.get("id") == self._id:
                if "error" in reply:
                    raise ViewerError(f"Chromium: {method}: {reply['error'].get('message')}")
                return reply.get("result", {})

    def close(self) -> None:
        for fd in (self._r, self._w):
            try:
                os.close(fd)
            except OSError:
                pass
        self.proc.terminate()
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


def chromium_path() -> str:
    """Chromium's executable; ViewerError when there is none."""
    for name in ("chromium", "chromium-browser", "google-chrome"):
        found = shutil.which(name)
        if found:
            return found
    raise ViewerError("--screenshot needs Chromium (Debian: apt-get install chromium)")


@contextlib.contextmanager
def devtools_page(size: tuple[int, int] = SHOT_SIZE, chromium: str | None = None) -> Iterator[_DevTools]:
    """A blank page of ``size`` [px] in headless Chromium (a fresh profile, removed after),
    driven over the DevTools protocol: ``call(method, **params)``. ViewerError when
    Chromium is missing or fails."""
    chromium = chromium or chromium_path()
    profile = tempfile.mkdtemp(prefix="zswarm-chromium-")
    cdp = _DevTools(chromium, profile, size)
    try:
        target = cdp.call("Target.createTarget", url="about:blank")["targetId"]
        cdp.session = cdp.call("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]
        cdp.call("Emulation.setDeviceMetricsOverride", width=size[0], height=size[1], deviceScaleFactor=1, mobile=False)
        yield cdp
    finally:
        cdp.close()
        shutil.rmtree(profile, ignore_errors=True)


def screenshot(
    url: str, out: Path, timeout: float = SHOT_TIMEOUT_S, size: tuple[int, int] = SHOT_SIZE, chromium: str | None = None
) -> bool:
    """Save a PNG of the page at ``url`` (the web viewer) to ``out`` from headless Chromium,
    once it has drawn: its canvas shown, then two frames :data:`SHOT_SETTLE_S` apart alike.
    True if it settled; False if ``timeout`` s passed first (the last frame is saved: a
    live view never stands still). ViewerError when Chromium is missing or fails."""
    with devtools_page(size, chromium) as cdp:
        cdp.call("Page.navigate", url=url)
        deadline = time.monotonic() + timeout
        while not cdp.call("Runtime.evaluate", expression=_DRAWN_JS, returnByValue=True).get("result", {}).get("value"):
            if time.monotonic() > deadline:
                raise ViewerError(f"the web viewer at {url} did not start within {timeout:g} s")
            time.sleep(0.5)
        last, settled = None, False
        while True:
            time.sleep(SHOT_SETTLE_S)
            frame = cdp.call("Page.captureScreenshot", format="png")["data"]
            if frame == last:
                settled = True
                break
            last = frame
            if time.monotonic() > deadline:
                break
        Path(out).write_bytes(base64.b64decode(frame))
        return settled
