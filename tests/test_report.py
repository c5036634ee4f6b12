"""``zswarm report`` on real run folders flown in process (the world core and the agents'
brains, PyBullet included): every figure in every format, the μ̄ window, provenance, and
runs that did not finish."""

import json
import re
import shutil
import xml.etree.ElementTree as ET

import msgspec
import numpy as np
import pytest

from zswarm import records
from zswarm.config import resolve, to_json
from zswarm.launch.inprocess import run_inprocess
from zswarm.palette import uav_colours
from zswarm.provenance import provenance
from zswarm.results.report import (
    FIGURES,
    FORMATS,
    figure_names,
    horizontal_speed,
    nn_distance_stats,
    phase_spans,
    read_run,
    steady_state,
    write_report,
)

from conftest import zswarm

N = 3


def _scenario():
    return resolve({"agents": N, "duration_s": 8, "hover_s": 1, "seed": 2, "run_id": "report", "record": False})


def _fly(out, until_s=None):
    """A run folder as the launcher leaves it: scenario.json first, then what the world writes."""
    out.mkdir(parents=True)
    sc = _scenario()
    (out / "scenario.json").write_bytes(to_json(sc, provenance()))
    _, summary = run_inprocess(sc, out, until_s=until_s)
    return summary


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / "run"
    s = _fly(out)
    records.write(out / "summary.json", msgspec.structs.replace(s, provenance=provenance()))
    return out


def test_figure_names_keep_the_png_contract():
    assert FIGURES[:4] == ("trajectories_xy.png", "flock_3d.png", "order.png", "distances.png")
    assert figure_names("svg")[4:] == ("altitude.svg", "speed.svg", "centre_xy.svg")
    with pytest.raises(ValueError, match="format"):
        figure_names("jpg")


@pytest.mark.integration
@pytest.mark.parametrize("fmt", FORMATS)
def test_every_figure_in_every_format(finished, fmt):
    md = write_report(finished, fmt).read_text()
    for name in figure_names(fmt):
        data = (finished / name).read_bytes()
        assert f"]({name})" in md, name
        if fmt == "png":
            from PIL import Image

            px = np.asarray(Image.open(finished / name).convert("L"), dtype=float)
            assert px.std() > 10 and len(np.unique(px)) > 50, f"{name} looks blank"
        elif fmt == "svg":
            assert ET.fromstring(data).tag.endswith("svg") and len(data) > 10_000, name
        else:
            assert data.startswith(b"%PDF") and len(data) > 5_000, name
    if fmt == "pdf":  # PDFs are linked, not embedded as images
        assert "![" not in md


@pytest.mark.integration
def test_each_uav_has_the_recording_colour_in_the_figures(finished):
    write_report(finished, "svg")
    hexes = ["#" + "".join(f"{int(c):02x}" for c in rgb) for rgb in uav_colours(N)]
    for name in ("trajectories_xy.svg", "flock_3d.svg", "altitude.svg", "speed.svg"):
        svg = (finished / name).read_text()
        assert all(h in svg for h in hexes), name
    # a fourth tab10 colour (no UAV 3 here) is in none of the per-UAV views
    assert "#d62728" not in (finished / "trajectories_xy.svg").read_text()


@pytest.mark.integration
def test_the_steady_state_window_is_the_one_used(finished):
    s = json.loads((finished / "summary.json").read_text())
    assert s["order_window_s"] == 8.0  # a short run: all of its flocking, not 100 s
    md = write_report(finished).read_text()
    assert "order_steady_state_moving (the headline: μ̄ of ψ over the velocities, all 8 s of flocking (shorter than 100 s))" in md
    assert "over all 8 s of flocking" in md
    # the report's own μ̄ from metrics.csv (for runs without a summary) is the world's
    run = read_run(finished)
    assert run.metrics is not None
    mu, window = steady_state(run.metrics["t"], run.metrics["order"], run.metrics["phase"])
    assert window == s["order_window_s"] and mu == pytest.approx(s["order_steady_state"], abs=1e-6)
    mu, _ = steady_state(run.metrics["t"], run.metrics["order_moving"], run.metrics["phase"])
    assert mu == pytest.approx(s["order_steady_state_moving"], abs=1e-6)


@pytest.mark.integration
def test_report_md_carries_the_provenance_and_says_the_run_finished(finished):
    md = write_report(finished).read_text()
    p = json.loads((finished / "summary.json").read_text())["provenance"]
    assert "## Provenance" in md and f"| zswarm | {p['zswarm']} |" in md and f"| numpy | {p['numpy']} |" in md
    if p["git_commit"]:
        assert p["git_commit"] in md
    assert "did not finish" not in md and "What the logs say" not in md


@pytest.mark.integration
def test_distances_and_speed_from_the_trajectory_match_metrics_csv(finished):
    run = read_run(finished)
    m, tr = run.metrics, run.traj
    assert m is not None and tr is not None
    xyz = np.stack([tr["x"], tr["y"], tr["z"]], axis=1)
    t, lo, mean, hi = nn_distance_stats(tr["t"], tr["id"], xyz, np.ones(tr["t"].size, dtype=bool))
    assert np.allclose(t, m["t"], atol=1e-3)
    assert np.allclose(lo, m["min_pair_distance"], atol=5e-3) and np.allclose(mean, m["mean_nn_distance"], atol=5e-3)
    assert np.all(hi >= mean - 1e-9) and np.all(mean >= lo - 1e-9) and np.any(hi > lo + 0.05)
    # horizontal speed by finite differences of the positions: 1 m/s over 0.2 s steps
    tt = np.arange(6) * 0.2
    tm, v = horizontal_speed(tt, tt * 0.6, tt * 0.8)
    assert np.allclose(v, 1.0) and np.allclose(tm, tt[:-1] + 0.1)


def test_phase_spans_cover_each_tick():
    t = np.round(np.arange(1, 9) * 0.2, 6)
    phase = np.array(["takeoff"] * 3 + ["hover"] * 2 + ["flock"] * 3)
    spans = phase_spans(t, phase)
    assert [p for p, _, _ in spans] == ["takeoff", "hover", "flock"]
    assert spans[0][1] == pytest.approx(0.0) and spans[1][1] == pytest.approx(0.6) and spans[2][2] == pytest.approx(1.6)
    assert all(a[2] == pytest.approx(b[1]) for a, b in zip(spans, spans[1:]))  # no gaps


@pytest.mark.integration
def test_a_run_that_did_not_finish_is_reported_from_what_is_there(tmp_path):
    out = tmp_path / "killed"
    _fly(out, until_s=9.0)  # stopped a few seconds into its 8 s of flocking
    # as a SIGKILL leaves it: no summary.json, the buffered trajectory cut mid-line, the world's log
    traj = out / "trajectory.csv"
    traj.write_bytes(traj.read_bytes()[:-25])
    (out / "logs").mkdir()
    (out / "logs" / "world.log").write_text(
        "zswarm.world INFO t=5.0 s phase=flock order=0.990 groups=1 alive=3\n"
        "Traceback (most recent call last):\n"
        '  File "world/node.py", line 1, in run\n'
        "RuntimeError: the physics server went away\n"
    )
    (out / "logs" / "agent-0.log").write_text("zswarm.agent INFO up\n")
    md = write_report(out).read_text()
    first = md.split("\n\n")[1]
    assert first.startswith("> **This run did not finish**") and "t = 9 s" in first
    assert "RuntimeError: the physics server went away" in md and "logs/world.log: Traceback" in md
    assert "| sim_time_s | 9.0 |" in md and "| phase_reached | flock |" in md
    assert re.search(r"all [1-7]\.\d s of flocking \(shorter than 100 s\)", md)
    for name in figure_names("png"):
        assert (out / name).stat().st_size > 10_000, name
    # the cut last tick is dropped: only whole ticks of N UAVs remain
    run = read_run(out)
    assert run.traj is not None
    assert run.traj["t"].size % N == 0 and run.traj["t"].max() < 9.0


def test_a_run_killed_before_its_first_tick(tmp_path):
    from zswarm.world.core import WorldCore

    out = tmp_path / "early"
    out.mkdir()
    sc = _scenario()
    (out / "scenario.json").write_bytes(to_json(sc, provenance()))
    WorldCore(sc, out).close()  # metrics.csv and trajectory.csv with only their headers
    md = write_report(out).read_text()
    assert "did not finish" in md and "no tick at all" in md and "There is no logs/world.log" in md
    assert not any((out / f).exists() for f in FIGURES)


@pytest.mark.integration
def test_a_stale_figure_is_removed(tmp_path, finished):
    out = tmp_path / "copy"
    shutil.copytree(finished, out)
    (out / "summary.json").unlink()
    (out / "trajectory.csv").write_text("t,id,x,y,z,heading,control\n")  # lost: no trajectory figures this time
    write_report(out)
    assert not (out / "trajectories_xy.png").exists() and not (out / "altitude.png").exists()
    assert (out / "order.png").exists() and (out / "speed.png").exists()


@pytest.mark.integration
def test_cli_format_option(finished):
    res = zswarm("report", finished, "--format", "svg")
    assert res.returncode == 0, res.stderr
    assert (finished / "speed.svg").exists()
    bad = zswarm("report", finished, "--format", "jpg")
    assert bad.returncode == 2 and "jpg" in bad.stderr


@pytest.mark.integration
def test_report_wait_waits_for_a_summary_written_after_it_started(finished, tmp_path):
    """`zswarm report RUN --wait S`, as the compose and Kubernetes report jobs run it: a
    summary older than the command and than the folder's scenario.json (a previous flight
    into the same folder) is not taken; one written while it waits is; none within S is
    exit 1 with one line."""
    import os
    import subprocess
    import sys
    import time

    run = tmp_path / "run"
    shutil.copytree(finished, run)
    old = (run / "scenario.json").stat().st_mtime - 60  # a complete summary newer than it would be this run's
    os.utime(run / "summary.json", (old, old))
    proc = subprocess.Popen(
        [sys.executable, "-m", "zswarm.cli.main", "report", str(run), "--wait", "60"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    time.sleep(3.0)
    assert proc.poll() is None  # the stale summary is not the run it waits for
    (run / "summary.json").touch()  # the world writes its summary
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    assert (run / "report.md").exists() and out.strip().endswith("report.md")
    r = zswarm("report", tmp_path / "nothing-yet", "--wait", "1.5")
    assert r.returncode == 1 and r.stderr.strip().count("\n") == 0 and "did not finish within 1.5 s" in r.stderr
