"""Screenshot the web viewer on a run folder, in a network namespace with only loopback.

    python tests/tools/viewer_shot.py RUN_DIR OUT.png [--port 9290]

One command, as a user would run it (docs/usage.md): ``unshare -rn sh -c 'ip link set lo
up && zswarm view RUN --screenshot OUT.png --port P'`` (the web viewer's page reaches for
outside hosts: here it cannot; ``-r``: a user namespace of its own, so that it needs no root
where unprivileged user namespaces are allowed). docs/figures/viewer.png is made with it. For a shot with
the mouse somewhere (a tooltip), browser_shot.py on a ``zswarm view --web`` URL.
"""

from __future__ import annotations

import argparse
import shlex
import subprocess
import sys
from pathlib import Path


def viewer_shot(run_dir: Path, out: Path, port: int = 9290) -> subprocess.CompletedProcess:
    """``zswarm view RUN_DIR --screenshot OUT --port PORT`` inside ``unshare -rn`` (1280×800)."""
    view = [sys.executable, "-m", "zswarm.cli.main", "view", str(run_dir), "--screenshot", str(out), "--port", str(port)]
    script = f"ip link set lo up && {shlex.join(view)}"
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
    a = ap.parse_args()
    res = viewer_shot(a.run_dir.resolve(), a.out.resolve(), a.port)
    sys.stdout.write(res.stdout)
    sys.stderr.write(res.stderr)
    raise SystemExit(res.returncode)
