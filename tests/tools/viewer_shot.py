"""Screenshot the web viewer on a run folder, in a network namespace with only loopback.

    python tests/tools/viewer_shot.py RUN_DIR OUT.png [--port 9290] [--wait 30]

One command, as a user would run it: ``unshare -rn sh -c 'ip link set lo up; zswarm view
RUN --web --port P & ...; browser_shot.py URL OUT'`` (the web viewer page reaches for
outside hosts: here it cannot). ``-r``: a user namespace of its own, so that it needs no
root where unprivileged user namespaces are allowed. docs/figures/viewer.png is made with it.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

TOOLS = Path(__file__).resolve().parent


def viewer_shot(run_dir: Path, out: Path, port: int = 9290, wait: float = 30.0, extra: str = "") -> subprocess.CompletedProcess:
    """Serve ``run_dir`` with ``zswarm view --web`` and screenshot it to ``out`` (1280×800)."""
    with tempfile.TemporaryDirectory(prefix="zswarm-view-") as tmp:
        script = f"""
set -e
ip link set lo up
{sys.executable} -m zswarm.cli.main view {run_dir} --web --port {port} > {tmp}/view.out 2>&1 &
VIEWER=$!
for i in $(seq 1 100); do curl -s -o /dev/null http://127.0.0.1:{port}/ && break; sleep 0.2; done
URL=$(grep -o 'http://127.0.0.1:{port}[^ ]*' {tmp}/view.out)
{sys.executable} {TOOLS / "browser_shot.py"} "$URL" {out} --wait {wait} {extra}
kill $VIEWER 2>/dev/null || true
"""
        return subprocess.run(["unshare", "-rn", "sh", "-c", script], capture_output=True, text=True, timeout=600)


def loopback_namespace_possible() -> bool:
    """Can this user make the network namespace viewer_shot runs in (``unshare -rn``)?"""
    try:
        return subprocess.run(["unshare", "-rn", "true"], capture_output=True, timeout=30).returncode == 0
    except (OSError, subprocess.SubprocessError):
        return False


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--port", type=int, default=9290)
    ap.add_argument("--wait", type=float, default=30.0)
    ap.add_argument("--hover", type=int, nargs=2, metavar=("X", "Y"))
    a = ap.parse_args()
    extra = f"--hover {a.hover[0]} {a.hover[1]}" if a.hover else ""
    res = viewer_shot(a.run_dir.resolve(), a.out.resolve(), a.port, a.wait, extra)
    sys.stderr.write(res.stderr)
    raise SystemExit(res.returncode)
