"""Recording, reports and the web viewer, on a real run."""

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import processes_mentioning, read_summary, wait_for, zswarm

pytestmark = pytest.mark.integration

TOOLS = Path(__file__).resolve().parent / "tools"


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("viz") / "run"
    res = zswarm(
        "run",
        "-n",
        3,
        "--duration",
        8,
        "--hover",
        1,
        "--report",
        "--fault",
        "t=9 gust speed=4 duration=2",
        "--out",
        run_dir,
        "-q",
    )
    assert res.returncode == 0, res.stderr
    assert "report:" in res.stdout
    return run_dir


def test_recording_reads_back(recorded):
    from rerun.chunk import RrdReader

    s = read_summary(recorded)
    store = RrdReader(recorded / "recording.rrd").store()
    paths = set(store.schema().entity_paths())
    assert {
        "/world/terrain",
        "/world/uav",
        "/world/uav_heading",
        "/world/trail",
        "/metrics/order",
        "/metrics/groups",
        "/metrics/min_pair_distance",
        "/events",
    } <= paths
    times, counts, texts, terrain_static = [], set(), [], None
    for chunk in store.stream().to_chunks():
        rb = chunk.to_record_batch()
        if chunk.entity_path == "/world/terrain":
            terrain_static = chunk.is_static
        if chunk.entity_path == "/world/uav":
            times += [t.value / 1e9 for t in rb.column("sim_time")]
            counts |= {len(p) for p in rb.column("Points3D:positions").to_pylist()}
        if chunk.entity_path == "/events":
            texts += rb.column("TextLog:text").to_pylist()
    assert terrain_static is True
    assert counts == {3}  # three UAVs in every tick's batch
    assert min(times) == pytest.approx(0.2) and max(times) == pytest.approx(s["sim_time_s"])
    assert len(times) == s["ticks"]
    flat = " ".join(str(t) for t in texts)
    assert "takeoff_complete" in flat and "fault: gust" in flat


def test_report_figures_and_markdown(recorded):
    from PIL import Image

    md = (recorded / "report.md").read_text()
    expected = {
        "trajectories_xy.png": (960, 840),
        "flock_3d.png": (1080, 840),
        "order.png": (1080, 480),
        "distances.png": (1080, 480),
        "altitude.png": (1080, 480),
        "speed.png": (1080, 480),
    }
    for name, size in expected.items():
        img = Image.open(recorded / name)
        assert img.size == size, name
        px = np.asarray(img.convert("L"), dtype=float)
        assert px.std() > 10 and len(np.unique(px)) > 50, f"{name} looks blank"
        assert f"]({name})" in md
    assert "order_steady_state" in md and "| fault | gust" in md
    assert "## Provenance" in md and "did not finish" not in md


def test_report_of_a_multi_seed_folder(tmp_path):
    out = tmp_path / "multi"
    res = zswarm("run", "-n", 2, "--duration", 3, "--hover", 1, "--seeds", 2, "--no-record", "--report", "--out", out, "-q")
    assert res.returncode == 0, res.stderr
    assert (out / "order_per_seed.png").stat().st_size > 5000
    assert "order_per_seed.png" in (out / "report.md").read_text()
    assert not (out / "seed-1" / "recording.rrd").exists()  # --no-record


def test_report_and_view_reject_a_folder_that_is_no_run(tmp_path):
    for cmd in (("report", tmp_path), ("view", tmp_path)):
        res = zswarm(*cmd)
        assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1, res.stderr


def test_web_viewer_renders_in_headless_chromium(recorded, tmp_path):
    """The web viewer on 127.0.0.1 in a network namespace with only loopback; one command:
    unshare -n sh -c 'ip link set lo up; zswarm view RUN --web --port 9290 & ...'"""
    assert shutil.which("chromium"), "chromium is not installed (.ci/run installs Debian's package)"
    shot = tmp_path / "viewer.png"
    script = f"""
set -e
ip link set lo up
{sys.executable} -m zswarm.cli.main view {recorded} --web --port 9290 > {tmp_path}/view.out 2>&1 &
VIEWER=$!
for i in $(seq 1 100); do curl -s -o /dev/null http://127.0.0.1:9290/ && break; sleep 0.2; done
URL=$(grep -o 'http://127.0.0.1:9290[^ ]*' {tmp_path}/view.out)
{sys.executable} {TOOLS / "browser_shot.py"} "$URL" {shot} --wait 30
kill $VIEWER 2>/dev/null || true
"""
    res = subprocess.run(["unshare", "-n", "sh", "-c", script], capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    # the viewer binary (a child of `python -m rerun`) went with `zswarm view`
    assert wait_for(lambda: not processes_mentioning("--bind 127.0.0.1 --web-viewer-port 9290"), 15), "rerun viewer left running"
    from PIL import Image

    img = Image.open(shot)
    assert img.size == (1280, 800)
    px = np.asarray(img.convert("RGB"), dtype=float)
    # not blank: the viewer's panels, the sand-coloured terrain and the plots are drawn
    assert px.std() > 15 and len(np.unique(px.reshape(-1, 3), axis=0)) > 500
    sand = (px[..., 0] > 150) & (px[..., 1] > 110) & (px[..., 2] < 150) & (px[..., 0] > px[..., 2] + 40)
    assert sand.mean() > 0.02, "the terrain mesh is not in the picture"
