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
from zswarm.palette import REPEAT_NOTE, uav_colour, uav_colours, uav_key
from zswarm.provenance import provenance
from zswarm.results.report import (
    FIGURES,
    FORMATS,
    build_figures,
    figure_names,
    fit_limits,
    horizontal_speed,
    nn_distance_stats,
    phase_spans,
    read_run,
    run_label,
    steady_state,
    write_report,
)

from conftest import zswarm

N = 3


def _scenario(**kw):
    return resolve({"agents": N, "duration_s": 8, "hover_s": 1, "seed": 2, "run_id": "report", "record": False} | kw)


def _fly(out, until_s=None, record=False, **kw):
    """A run folder as the launcher leaves it: scenario.json first, then what the world writes
    (``record``: and recording.rrd, by the world's own recorder fed every tick)."""
    out.mkdir(parents=True)
    sc = _scenario(**kw)
    (out / "scenario.json").write_bytes(to_json(sc, provenance()))
    rec = {}

    def on_tick(core, link, row):
        if "r" not in rec:
            from zswarm.world.recording import Recorder

            rec["r"] = Recorder(out / "recording.rrd", core.terrain, core.n, sc.run_id)
        rec["r"].tick(core.view(row))

    _, summary = run_inprocess(sc, out, until_s=until_s, on_tick=on_tick if record else None)
    if rec:
        rec["r"].close()
    return summary


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / "run"
    s = _fly(out, record=True)
    records.write(out / "summary.json", msgspec.structs.replace(s, provenance=provenance()))
    return out


@pytest.fixture(scope="module")
def figures(finished):
    """The report's figures of the finished run, drawn (so that legends and axes have their places)."""
    figs = build_figures(read_run(finished))
    for fig, _ in figs.values():
        fig.canvas.draw()
    yield {name: fig for name, (fig, _) in figs.items()}
    import matplotlib.pyplot as plt

    for fig, _ in figs.values():
        plt.close(fig)


def _data_of(ax):
    """What ``ax`` draws in data coordinates: [(x or None, y, z or None)] of its lines (x only
    where x is data too: not for a horizontal reference line) and of its line and fill collections."""
    out = []
    for line in ax.lines:
        if hasattr(line, "get_data_3d"):
            out.append(tuple(np.asarray(v, dtype=float) for v in line.get_data_3d()))
            continue
        x = np.asarray(line.get_xdata(), dtype=float) if line.get_transform() == ax.transData else None
        out.append((x, np.asarray(line.get_ydata(), dtype=float), None))
    if ax.name != "3d":
        for c in ax.collections:
            if c.get_transform() == ax.transData:  # the fills, μ̄'s segment (not the quiver's arrows)
                for p in c.get_paths():
                    out.append((p.vertices[:, 0], p.vertices[:, 1], None))
    return out


def _inside(values, lim) -> bool:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return bool(v.size == 0 or (lim[0] <= v.min() and v.max() <= lim[1]))


def _uav_lines(ax, n):
    """UAV i's data lines: the thickest non-marker line per palette colour (its track)."""
    out = {}
    for line in ax.lines:
        if line.get_linestyle() in ("None", "none", " ", "") or len(line.get_xdata()) < 3:
            continue
        for i in range(n):
            if np.allclose(mcolors_rgb(line.get_color()), np.array(uav_colour(i)) / 255, atol=1e-6):
                out.setdefault(i, []).append(line)
    return out


def mcolors_rgb(c):
    from matplotlib import colors

    return np.array(colors.to_rgb(c))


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


def test_every_figure_has_a_title_units_every_point_in_view_and_its_legends_outside(figures, finished):
    sc = read_run(finished).sc
    assert set(figures) == set(FIGURES)
    label = run_label(sc, json.loads((finished / "summary.json").read_text()))
    assert "seed 2" in label and "run report" in label and f"{N} UAVs" in label
    for name, fig in figures.items():
        title = fig.get_suptitle()
        assert title.strip() and label in title, name  # what it shows, then which run
        assert len(title.splitlines()[0]) > 10, name
        for ax in fig.axes:
            labels = [ax.get_xlabel(), ax.get_ylabel()] + ([ax.get_zlabel()] if ax.name == "3d" else [])
            assert all(re.search(r"\[.+\]", lab) for lab in labels), (name, labels)  # units
            assert ax.get_legend() is None, f"{name}: a legend inside the axes"
            lims = (ax.get_xlim(), ax.get_ylim(), ax.get_zlim() if ax.name == "3d" else None)
            data = _data_of(ax)
            assert data, name
            for x, y, z in data:
                assert x is None or _inside(x, lims[0]), f"{name}: x outside {lims[0]}"
                assert _inside(y, lims[1]), f"{name}: y {np.nanmin(y)}..{np.nanmax(y)} outside {lims[1]}"
                assert z is None or _inside(z, lims[2]), f"{name}: z outside {lims[2]}"
        # every legend outside every axes (below or right of them), none over the data
        assert fig.legends, name
        for leg in fig.legends:
            box = leg.get_window_extent()
            for ax in fig.axes:
                assert not box.overlaps(ax.get_window_extent()), f"{name}: a legend over the axes"
            assert box.y1 <= fig.axes[0].get_window_extent().y0 + 1 or box.x0 >= fig.axes[0].get_window_extent().x1 - 1


def test_the_order_axis_shows_every_psi_from_zero_to_above_one(figures, finished):
    m = read_run(finished).metrics
    assert m is not None
    lo, hi = figures["order.png"].axes[0].get_ylim()
    psi = np.concatenate([m["order_moving"], m["order"], m["order_motion"]])
    assert lo <= min(0.0, np.nanmin(psi)) and hi >= 1.02
    assert np.nanmin(m["order_moving"]) < 0.5  # this run's headline dips below 0.5 (take-off): in view
    # the fit: floor and ceiling kept, widened only by data beyond them
    assert fit_limits([[0.3, 0.9]], floor=0.0, ceiling=1.02) == (0.0, 1.02)
    lo, hi = fit_limits([[-0.5, 2.0]], floor=0.0, ceiling=1.02)
    assert lo < -0.5 and hi > 2.0
    assert fit_limits([[5.0, 5.0]])[0] < 5.0 < fit_limits([[5.0, 5.0]])[1]  # a constant off the frame


def test_uav_i_has_one_colour_in_every_figure_its_key_and_the_recording(figures, finished):
    from rerun.chunk import RrdReader

    tr = read_run(finished).traj
    assert tr is not None
    # the recording: UAV i's airframe colour (rerun packs RGBA as u32)
    recorded = {}
    for chunk in RrdReader(finished / "recording.rrd").store().stream().to_chunks():
        rb = chunk.to_record_batch()
        if (
            chunk.entity_path.startswith("/world/uav/")
            and chunk.entity_path.count("/") == 3
            and "Boxes3D:colors" in rb.schema.names
        ):
            for v in rb.column("Boxes3D:colors").to_pylist():
                if v:
                    recorded.setdefault(int(chunk.entity_path.rsplit("/", 1)[1]), set()).add(
                        ((v[0] >> 24) & 255, (v[0] >> 16) & 255, (v[0] >> 8) & 255)
                    )
    assert recorded == {i: {uav_colour(i)} for i in range(N)}
    for name in ("trajectories_xy.png", "flock_3d.png", "altitude.png", "speed.png"):
        fig = figures[name]
        (key,) = [leg for leg in fig.legends if leg.get_title().get_text().startswith("UAV colours")]
        entries = {
            t.get_text(): mcolors_rgb(h.get_color())
            for t, h in zip(key.get_texts(), key.legend_handles)
            if t.get_text().startswith("UAV")
        }
        assert list(entries) == [f"UAV {i}" for i in range(N)], name
        lines = _uav_lines(fig.axes[0], N)
        for i in range(N):
            want = np.array(uav_colour(i)) / 255
            assert np.allclose(entries[f"UAV {i}"], want, atol=1e-6), (name, i)
            assert lines.get(i), f"{name}: no line in UAV {i}'s colour"
    # and those lines are UAV i's own data: its track in plan, its altitude
    sel = {i: tr["id"].astype(int) == i for i in range(N)}
    xy, alt = _uav_lines(figures["trajectories_xy.png"].axes[0], N), _uav_lines(figures["altitude.png"].axes[0], N)
    for i in range(N):
        assert any(
            np.allclose(line.get_xdata(), tr["x"][sel[i]]) and np.allclose(line.get_ydata(), tr["y"][sel[i]]) for line in xy[i]
        )
        assert any(np.allclose(line.get_ydata(), tr["z"][sel[i]]) for line in alt[i])


def test_the_uav_key_stays_short_for_many_uavs(tmp_path):
    assert [k for k, _ in uav_key(9)] == [f"UAV {i}" for i in range(9)]
    assert uav_key(25)[0] == ("UAV 0, 10, 20", 0) and uav_key(25)[9] == ("UAV 9, 19", 9)
    assert len(uav_key(1000)) == 10 and uav_key(1000)[3] == ("UAV 3, 13, …, 993", 3)
    assert uav_colour(13) == uav_colour(3) == tuple(int(c) for c in uav_colours(14)[13])
    # a real run of twelve: ten entries, and the note that colours repeat
    out = tmp_path / "twelve"
    _fly(out, agents=12, duration_s=1, hover_s=0.5, run_id="twelve")
    figs = build_figures(read_run(out))
    try:
        fig, _ = figs["altitude.png"]
        (key,) = [leg for leg in fig.legends if leg.get_title().get_text().startswith("UAV colours")]
        texts = [t.get_text() for t in key.get_texts()]
        assert texts == [f"UAV {i}, {i + 10}" if i < 2 else f"UAV {i}" for i in range(10)]
        assert REPEAT_NOTE in key.get_title().get_text()
    finally:
        import matplotlib.pyplot as plt

        for f, _ in figs.values():
            plt.close(f)


@pytest.mark.integration
def test_the_steady_state_window_is_the_one_used(finished):
    s = json.loads((finished / "summary.json").read_text())
    assert s["order_window_s"] == 8.0  # a short run: all of its flocking, not 100 s
    md = write_report(finished).read_text()
    assert "order_steady_state_moving (the headline: μ̄ of ψ over the velocities, all 8 s of flocking (shorter than 100 s))" in md
    assert "over all 8 s of flocking" in md
    # the flight's own length stands right after the longest allowed, not only the latter
    rows = [line for line in md.splitlines() if line.startswith("| duration_s") or line.startswith("| flight_time_s")]
    assert len(rows) == 2 and rows[0].startswith("| duration_s (the longest") and rows[1].endswith(f"| {s['flight_time_s']} |"), (
        rows
    )
    # the report's own μ̄ from metrics.csv (for runs without a summary) is the world's
    run = read_run(finished)
    assert run.metrics is not None
    mu, window = steady_state(run.metrics["t"], run.metrics["order"], run.metrics["phase"])
    assert window == s["order_window_s"] and mu == pytest.approx(s["order_steady_state"], abs=1e-6)
    mu, _ = steady_state(run.metrics["t"], run.metrics["order_moving"], run.metrics["phase"])
    assert mu == pytest.approx(s["order_steady_state_moving"], abs=1e-6)


@pytest.mark.integration
def test_report_md_says_what_the_terminal_warns_of(finished, tmp_path):
    """A real-time run that fell behind and had no order value: report.md carries the same
    warnings as the terminal's summary (world/verdict.py's summary_warnings)."""
    run = tmp_path / "run"
    shutil.copytree(finished, run)
    s = json.loads((run / "summary.json").read_text())
    s |= {"pace": "realtime", "realtime_behind_s": 2.4, "real_time_factor": 0.93}
    s |= {"order_valid": False, "order_invalid_reason": "only 1 UAV flying in the window"}
    (run / "summary.json").write_text(json.dumps(s))
    md = write_report(run).read_text()
    assert "> **warning**: real time not kept: the world fell 2.4 s behind" in md
    assert "> **warning**: no order value: only 1 UAV flying in the window" in md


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
    assert "| sim_time_s (simulated time, take-off and hover included [s]) | 9.0 |" in md and "| phase_reached | flock |" in md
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


# --- the one run-folder reader ----------------------------------------------------------------

#: the files a run folder holds, which only results/reader.py reads
RUN_FILES = ("summary.json", "scenario.json", "metrics.csv", "trajectory.csv", "seeds.csv")
#: readers left beside it, each with its reason (none: the report reads through it too)
OTHER_READERS: set[str] = set()


def _reads(node) -> bool:
    import ast

    for n in ast.walk(node):
        if isinstance(n, ast.Call):
            f = n.func
            name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", None)
            if name in ("read_text", "read_bytes", "loads", "load"):
                return True
            modes = [a.value for a in n.args[1:] if isinstance(a, ast.Constant) and isinstance(a.value, str)]
            if name == "open" and not any("w" in m or "a" in m for m in modes):
                return True
    return False


def _names_run_file(node) -> bool:
    import ast

    return any(isinstance(c, ast.Constant) and isinstance(c.value, str) and c.value.endswith(RUN_FILES) for c in ast.walk(node))


def _header(node) -> list:
    """A compound statement's own expressions, without its body: a with's items, a for's
    target and iterable, an if's or while's test, a match's subject."""
    import ast

    if isinstance(node, (ast.With, ast.AsyncWith)):
        return [i.context_expr for i in node.items]
    if isinstance(node, (ast.For, ast.AsyncFor)):
        return [node.target, node.iter]
    if isinstance(node, (ast.If, ast.While)):
        return [node.test]
    return [node.subject] if isinstance(node, ast.Match) else []


def test_every_run_folder_file_is_read_through_the_reader():
    """No statement outside results/reader.py both names a run-folder file and reads one
    (``json.loads((out / "summary.json").read_text())``, a CSV opened by hand): the
    launcher, the env, the viewer, the wait and the benches read through the reader."""
    import ast

    from conftest import ROOT_DIR

    folders = ("base", "wire", "config", "sensors", "world", "agent", "results", "launch", "env", "compose", "cli")
    defs = (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef, ast.Try)
    compound = (ast.If, ast.For, ast.AsyncFor, ast.While, ast.With, ast.AsyncWith, ast.Match)
    hits = []
    for folder in (*folders, "ros2", "bench", "examples"):
        for path in sorted((ROOT_DIR / folder).rglob("*.py")):
            rel = str(path.relative_to(ROOT_DIR))
            if rel == "results/reader.py" or rel in OTHER_READERS:
                continue
            for node in ast.walk(ast.parse(path.read_text())):
                if not isinstance(node, ast.stmt) or isinstance(node, defs):
                    continue
                # a compound statement names the file in its header (``with open(run / "metrics.csv")``,
                # ``for p in (run / "summary.json", ...)``) and reads it there or in its body; the
                # simple statements of its body are visited on their own
                header = _header(node) if isinstance(node, compound) else [node]
                if any(_names_run_file(h) for h in header) and _reads(node if isinstance(node, compound) else header[0]):
                    hits.append(f"{rel}:{node.lineno}")
    assert not hits, f"run-folder files read beside results/reader.py: {hits}"


def test_the_reader_reads_rows_as_they_are_appended_and_the_scenario_and_summary_strictly(tmp_path):
    from zswarm.config import ScenarioError
    from zswarm.results.reader import read_new_rows, read_scenario, read_summary_dict

    cols = ("t", "order", "phase", "events")
    path = tmp_path / "metrics.csv"
    path.write_text('t,order,phase,events\n0.2,0.99,takeoff,\n0.4,0.98,flocking,"kill agent=3, respawn"\n0.6,0.9')
    rows, offset = read_new_rows(path, 0, cols)
    assert [r["t"] for r in rows] == ["0.2", "0.4"] and rows[1]["events"] == "kill agent=3, respawn"  # quoted: one field
    assert offset == len(path.read_bytes()) - len("0.6,0.9")  # the row being written waits
    with open(path, "a") as f:
        f.write("7,flocking,\n")
    rows, offset = read_new_rows(path, offset, cols)
    assert rows == [{"t": "0.6", "order": "0.97", "phase": "flocking", "events": ""}] and offset == len(path.read_bytes())
    assert read_new_rows(tmp_path / "none.csv", 5, cols) == ([], 5)
    sc = resolve({"agents": 3, "run_id": "r1"})
    (tmp_path / "scenario.json").write_bytes(to_json(sc, provenance()))
    assert read_scenario(tmp_path) == sc == read_scenario(tmp_path / "scenario.json")
    (tmp_path / "scenario.json").write_text('{"agents": "three"}')
    with pytest.raises(ScenarioError):
        read_scenario(tmp_path)
    (tmp_path / "summary.json").write_text('{"complete": true, "no_such_key": 1}')
    with pytest.raises(msgspec.ValidationError):
        read_summary_dict(tmp_path / "summary.json")
