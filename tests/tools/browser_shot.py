"""Screenshot a page in headless Chromium after it had time to render (CDP over a websocket).

    python tests/tools/browser_shot.py URL OUT.png [--wait 25]

Run it inside ``unshare -rn`` (loopback only): Chromium starts with every background
networking feature off and a fresh profile.
"""

from __future__ import annotations

import argparse
import base64
import json
import shutil
import subprocess
import tempfile
import time
import urllib.request

import websocket  # websocket-client


def shot(
    url: str, out: str, wait: float = 25.0, size=(1280, 800), hover: tuple[int, int] | None = None, click: bool = False
) -> None:
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        raise SystemExit("chromium is not installed (apt-get install chromium)")
    profile = tempfile.mkdtemp(prefix="zswarm-chromium-")
    port = 9333
    proc = subprocess.Popen(
        [
            chromium,
            "--headless",
            "--no-sandbox",
            "--enable-unsafe-swiftshader",
            "--use-angle=swiftshader",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            f"--user-data-dir={profile}",
            f"--window-size={size[0]},{size[1]}",
            f"--remote-debugging-port={port}",
            "--remote-allow-origins=*",
            "about:blank",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 30
        while True:
            try:
                tabs = json.load(urllib.request.urlopen(f"http://127.0.0.1:{port}/json", timeout=2))
                page = next(t for t in tabs if t.get("type") == "page")
                break
            except Exception:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.3)
        ws = websocket.create_connection(page["webSocketDebuggerUrl"], timeout=240)  # software rendering is slow
        ids = iter(range(1, 10_000))

        def call(method, **params):
            mid = next(ids)
            ws.send(json.dumps({"id": mid, "method": method, "params": params}))
            while True:
                msg = json.loads(ws.recv())
                if msg.get("id") == mid:
                    return msg.get("result", {})

        call("Page.enable")
        call("Emulation.setDeviceMetricsOverride", width=size[0], height=size[1], deviceScaleFactor=1, mobile=False)
        call("Page.navigate", url=url)
        time.sleep(wait)  # the web viewer is WebAssembly: give it real time to start and draw
        if hover is not None:  # e.g. over a warning icon, to read its tooltip
            call("Input.dispatchMouseEvent", type="mouseMoved", x=hover[0], y=hover[1])
            if click:
                for kind in ("mousePressed", "mouseReleased"):
                    call("Input.dispatchMouseEvent", type=kind, x=hover[0], y=hover[1], button="left", clickCount=1)
            time.sleep(5)
        data = call("Page.captureScreenshot", format="png")["data"]
        with open(out, "wb") as f:
            f.write(base64.b64decode(data))
        ws.close()
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
        shutil.rmtree(profile, ignore_errors=True)


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("url")
    ap.add_argument("out")
    ap.add_argument("--wait", type=float, default=25.0)
    ap.add_argument("--hover", type=int, nargs=2, metavar=("X", "Y"), help="move the mouse here before the shot")
    ap.add_argument("--click", action="store_true", help="and click there")
    a = ap.parse_args()
    shot(a.url, a.out, a.wait, hover=tuple(a.hover) if a.hover else None, click=a.click)
