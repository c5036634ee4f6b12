"""Screenshot a page in headless Chromium after it had time to render, with the mouse
somewhere first if asked (a tooltip): what ``zswarm view --screenshot`` cannot do.

    python tests/tools/browser_shot.py URL OUT.png [--wait 25] [--hover X Y [--click]]

Chromium is driven by the package's own DevTools session (:func:`zswarm.cli.viewer.devtools_page`:
the pipe, a fresh profile, every background networking feature off). Run it inside
``unshare -rn`` (loopback only).
"""

from __future__ import annotations

import argparse
import base64
import time

from zswarm.cli.viewer import devtools_page


def shot(
    url: str, out: str, wait: float = 25.0, size=(1280, 800), hover: tuple[int, int] | None = None, click: bool = False
) -> None:
    with devtools_page(size) as cdp:
        cdp.call("Page.navigate", url=url)
        time.sleep(wait)  # the web viewer is WebAssembly: give it real time to start and draw
        if hover is not None:  # e.g. over a warning icon, to read its tooltip
            cdp.call("Input.dispatchMouseEvent", type="mouseMoved", x=hover[0], y=hover[1])
            if click:
                for kind in ("mousePressed", "mouseReleased"):
                    cdp.call("Input.dispatchMouseEvent", type=kind, x=hover[0], y=hover[1], button="left", clickCount=1)
            time.sleep(5)
        data = cdp.call("Page.captureScreenshot", timeout=240.0, format="png")["data"]  # software rendering is slow
        with open(out, "wb") as f:
            f.write(base64.b64decode(data))


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("url")
    ap.add_argument("out")
    ap.add_argument("--wait", type=float, default=25.0)
    ap.add_argument("--hover", type=int, nargs=2, metavar=("X", "Y"), help="move the mouse here before the shot")
    ap.add_argument("--click", action="store_true", help="and click there")
    a = ap.parse_args()
    shot(a.url, a.out, a.wait, hover=tuple(a.hover) if a.hover else None, click=a.click)
