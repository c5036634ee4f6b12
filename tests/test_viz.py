"""Recording, reports and the web viewer, on a real run."""

import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import processes_mentioning, read_summary, require, wait_for, zswarm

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


def _rows(rrd: Path) -> dict[str, list[tuple[float | None, dict]]]:
    """Every entity's rows, each as (sim time [s] or None when static, {column: value})."""
    from rerun.chunk import RrdReader

    out: dict[str, list] = {}
    for chunk in RrdReader(rrd).store().stream().to_chunks():
        rb = chunk.to_record_batch()
        names = [c for c in rb.schema.names if ":" in c]  # the components (Archetype:field)
        times = [None] * rb.num_rows if chunk.is_static else [t.value / 1e9 for t in rb.column("sim_time")]
        cols = {c: rb.column(c).to_pylist() for c in names}
        for k, t in enumerate(times):
            out.setdefault(chunk.entity_path, []).append((t, {c: v[k] for c, v in cols.items() if v[k] is not None}))
    return out


def _rgb(packed: int) -> tuple[int, int, int]:
    return (packed >> 24) & 255, (packed >> 16) & 255, (packed >> 8) & 255  # rerun packs RGBA as u32


def test_recording_reads_back(recorded):
    from rerun.chunk import RrdReader

    from zswarm.palette import uav_colours

    s = read_summary(recorded)
    rows = _rows(recorded / "recording.rrd")
    paths = set(RrdReader(recorded / "recording.rrd").store().schema().entity_paths())
    per_uav = {f"/world/uav/{i}{sub}" for i in range(3) for sub in ("", "/gnss", "/reference")}
    metrics = {f"/metrics/{k}" for k in ("order", "groups", "min_pair_distance", "mean_nn_distance", "speed")}
    metrics |= {"/metrics/min_clearance", "/metrics/alive"}
    assert {"/world/terrain", "/world/flock", "/world/links", "/events", "/failsafe"} | per_uav | metrics <= paths
    assert "/world/uvdar" not in paths  # GNSS mode: the link graph instead
    assert [r[0] for r in rows["/world/terrain"]] == [None]  # static
    ticks = s["ticks"]
    true = {}
    for i in range(3):
        temporal = [(t, c) for t, c in rows[f"/world/uav/{i}"] if t is not None]
        centres = [(t, c["Boxes3D:centers"][0]) for t, c in temporal if "Boxes3D:centers" in c]
        # the true position: once per tick, in one place
        assert len(centres) == ticks and len({t for t, _ in centres}) == ticks
        assert min(t for t, _ in centres) == pytest.approx(0.2) and max(t for t, _ in centres) == pytest.approx(s["sim_time_s"])
        true[i] = dict(centres)
        colours = {_rgb(c["Boxes3D:colors"][0]) for _, c in temporal if "Boxes3D:colors" in c}
        assert colours == {tuple(int(x) for x in uav_colours(3)[i])}, f"UAV {i} is not drawn in its palette colour"
        # what the agent believed: a GNSS fix every tick, metres (not tens of metres) off the truth
        believed = {t: c["Points3D:positions"][0] for t, c in rows[f"/world/uav/{i}/gnss"] if c.get("Points3D:positions")}
        assert len(believed) == ticks
        off = [np.linalg.norm(np.subtract(believed[t], true[i][t])) for t in true[i]]
        assert 0.01 < np.median(off) < 10, "the believed position should sit beside the true one"
        refs = [c for t, c in rows[f"/world/uav/{i}/reference"] if c.get("Points3D:positions")]
        assert len(refs) > ticks / 3  # the agent's references while flocking
    # no position logged twice: no other entity carries per-tick copies of the airframes
    assert not {"/world/uav_heading", "/world/trail"} & paths
    # the link graph: arrows from sender half way to receiver, in the sender's colour
    links = [c for t, c in rows["/world/links"] if t is not None]
    assert len(links) == ticks  # a graph every tick (often empty: each agent transmits at 1 Hz)
    senders = {_rgb(x) for c in links for x in c.get("Arrows3D:colors", [])}
    assert senders == {tuple(int(x) for x in rgb) for rgb in uav_colours(3)}  # every UAV was heard
    for c in links:  # each arrow reaches half way from its sender towards a receiver
        for v in c.get("Arrows3D:vectors", []):
            assert 0.5 < np.linalg.norm(v) < 60
    # events at their exact sim time (not at the end of the tick that saw them)
    logged = {(c["TextLog:text"][0], round(t, 3)) for t, c in rows["/events"]}
    expected = {(f"{e['kind']}: {e['detail']}", e["t"]) for e in s["events"]}
    assert expected == logged
    kinds = " ".join(k for k, _ in logged)
    assert "takeoff_complete" in kinds and "fault: gust" in kinds
    # compacted at close: about one chunk per entity and kind of row, not one per send
    n_chunks = sum(1 for _ in RrdReader(recorded / "recording.rrd").store().stream().to_chunks())
    assert n_chunks <= 2 * len(paths), n_chunks


def _layout(path: Path) -> dict[str, dict]:
    """The time-series panels of the one layout in ``path`` (.rrd or .rbl): {name: {contents, range}}."""
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    (store,) = reader.blueprints()  # one layout: rrd optimize would make every one of several active
    views: dict[str, dict] = {}
    for chunk in reader.store(store=store).stream().to_chunks():
        rb = chunk.to_record_batch()
        parts = chunk.entity_path.strip("/").split("/")
        if parts[0] != "view":
            continue
        v = views.setdefault(parts[1], {})
        cols = {c: rb.column(c).to_pylist()[-1] for c in rb.schema.names if ":" in c}
        if len(parts) == 2:
            v["kind"] = cols.get("ViewBlueprint:class_identifier", [v.get("kind")])[0]
            v["name"] = cols.get("ViewBlueprint:display_name", [v.get("name")])[0]
        elif parts[2:] == ["ViewContents"]:
            v["contents"] = cols["ViewContents:query"]
        elif parts[2:] == ["ScalarAxis"]:
            v["range"] = tuple(cols["ScalarAxis:range"][0])
    return {v["name"]: v for v in views.values() if v.get("kind") == "TimeSeries"}


def test_every_panel_of_the_layout_shows_its_series_inside_its_axis(recorded):
    """The viewer's plots: each panel's entities carry a scalar every tick, and its y-axis
    holds them all clear of the frame and of the legend's corner (a constant one subgroup or
    three UAVs alive lay on the frame of rerun's own fit, min to max, and did not show)."""
    from zswarm.world.recording import LEGEND_ROW_SHARE, PLOTS

    rrd = recorded / "recording.rrd"
    rows = _rows(rrd)
    panels = _layout(rrd)
    assert set(panels) == {name for name, _, _ in PLOTS}
    ticks = read_summary(recorded)["ticks"]
    for name, series, _ in PLOTS:
        panel = panels[name]
        assert panel["contents"] == ["/" + path for path, _, _ in series], name
        lo, hi = panel["range"]
        legend_bottom = hi - min(0.5, LEGEND_ROW_SHARE * len(series)) * (hi - lo)
        for path, label, colour in series:
            at = rows["/" + path]
            values = [(t, c["Scalars:scalars"][0]) for t, c in at if t is not None and "Scalars:scalars" in c]
            assert len({t for t, _ in values}) > 1 and len(values) >= ticks - 1, f"{path}: {len(values)} scalars"
            v = np.array([x for _, x in values])
            assert lo < v.min() and v.max() < legend_bottom, f"{name}: {path} in [{v.min()}, {v.max()}], axis {lo}..{hi}"
            style = [c for t, c in at if t is None and "SeriesLines:names" in c]
            assert style and style[0]["SeriesLines:names"] == [label], path
            assert _rgb(style[0]["SeriesLines:colors"][0]) == colour, path
    # the run's constants: one subgroup and three UAVs alive, every tick (drawn inside the plot)
    alive = {c["Scalars:scalars"][0] for t, c in rows["/metrics/alive"] if t is not None}
    assert alive == {3.0}


def test_a_recording_cut_short_is_opened_with_the_default_layout(tmp_path, recorded):
    """A world killed before it closed recording.rrd left no layout in it: `zswarm view` gives
    the viewer the default one (the closed recording's own layout is the only one it opens)."""
    from zswarm.cli.viewer import default_layout, viewer_command
    from zswarm.config import resolve, to_json
    from zswarm.launch.inprocess import run_inprocess
    from zswarm.world.recording import PLOTS, Recorder

    assert default_layout(recorded / "recording.rrd") is None
    out = tmp_path / "cut"
    out.mkdir()
    sc = resolve({"agents": 2, "duration_s": 1, "hover_s": 0.5, "seed": 3, "run_id": "cut", "record": False})
    (out / "scenario.json").write_bytes(to_json(sc))
    box = {}

    def on_tick(core, link, row):
        box.setdefault("r", Recorder(out / "recording.rrd", core.terrain, core.n, sc.run_id)).tick(core.view(row))

    run_inprocess(sc, out, on_tick=on_tick)
    rec = box["r"]
    rec.send()
    rec.rec.flush()
    rec.rec.disconnect()  # as a SIGKILL leaves it: no close, no layout
    layout = default_layout(out / "recording.rrd")
    assert layout is not None and layout.suffix == ".rbl"
    assert set(_layout(layout)) == {name for name, _, _ in PLOTS}
    assert viewer_command(out / "recording.rrd", True, 1, 2, layout)[-2:] == [str(out / "recording.rrd"), str(layout)]


@pytest.fixture(scope="module")
def recorded_uvdar(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("viz-uvdar") / "run"
    res = zswarm("run", "-n", 3, "--sensing", "uvdar", "--duration", 4, "--hover", 1, "--out", run_dir, "-q")
    assert res.returncode == 0, res.stderr
    return run_dir


def test_recording_of_a_uvdar_run_has_the_rays(recorded_uvdar):
    from zswarm.palette import uav_colours

    rows = _rows(recorded_uvdar / "recording.rrd")
    assert "/world/links" not in rows  # no radio in UVDAR mode
    rays = [c for t, c in rows["/world/uvdar"] if c.get("LineStrips3D:strips")]
    assert rays, "no UVDAR ray in the recording"
    colours = {_rgb(x) for c in rays for x in c["LineStrips3D:colors"]}
    assert colours <= {tuple(int(x) for x in rgb) for rgb in uav_colours(3)}  # each in its observer's colour
    assert len(colours) >= 2


def test_compaction_merges_chunks_and_keeps_the_original_when_it_fails(tmp_path):
    import rerun as rr
    from rerun.chunk import RrdReader

    from zswarm.world.recording import compact

    path = tmp_path / "many.rrd"
    rec = rr.RecordingStream("zswarm-test", recording_id="compaction")
    rec.set_sinks(rr.FileSink(str(path)))
    for k in range(200):
        rec.set_time("sim_time", duration=0.2 * k)
        rec.log("metrics/order", rr.Scalars(float(k)))
        rec.flush()  # a chunk per row, as a long live run produces
    rec.disconnect()

    def chunks(p):
        return sum(1 for _ in RrdReader(p).store().stream().to_chunks())

    before = chunks(path)
    assert before > 50
    assert compact(path)
    assert chunks(path) <= 2 and not list(tmp_path.glob("*.compacting"))
    rows = _rows(path)["/metrics/order"]
    assert sorted(r[1]["Scalars:scalars"][0] for r in rows) == [float(k) for k in range(200)]  # nothing lost
    broken = tmp_path / "broken.rrd"
    broken.write_bytes(b"not an rrd file")
    assert not compact(broken)
    assert broken.read_bytes() == b"not an rrd file" and not list(tmp_path.glob("*.compacting"))


def test_report_figures_and_markdown(recorded):
    from PIL import Image

    md = (recorded / "report.md").read_text()
    expected = {  # results/report.py SIZE_* × DPI
        "trajectories_xy.png": (1080, 900),
        "flock_3d.png": (1140, 900),
        "order.png": (1080, 600),
        "distances.png": (1080, 600),
        "altitude.png": (1080, 600),
        "speed.png": (1080, 600),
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


def test_view_screenshot_without_chromium_is_one_line_exit_2(recorded, tmp_path):
    import os

    env = os.environ | {"PATH": str(Path(sys.executable).parent)}  # python, and no chromium on the PATH
    res = zswarm("view", recorded, "--screenshot", tmp_path / "shot.png", env=env, timeout=60)
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert "Chromium" in res.stderr and not (tmp_path / "shot.png").exists()


def _palette_pixels(img, colour) -> int:
    """Pixels of ``img`` with the hue of ``colour`` and most of its saturation (shading changes the rest)."""
    from PIL import Image

    hsv = np.asarray(img.convert("HSV"), dtype=float)
    h = np.asarray(Image.fromarray(np.uint8([[colour]])).convert("HSV"), dtype=float)[0, 0]
    dh = np.abs((hsv[..., 0] - h[0] + 128) % 256 - 128)
    return int(((dh < 12) & (hsv[..., 1] > 0.6 * h[1]) & (hsv[..., 2] > 60)).sum())


def test_web_viewer_renders_in_headless_chromium(recorded, tmp_path):
    """The web viewer on 127.0.0.1 in a network namespace with only loopback; one command:
    unshare -rn sh -c 'ip link set lo up && zswarm view RUN --screenshot PNG --port 9290'
    (tests/tools/viewer_shot.py, which also makes docs/figures/viewer.png)."""
    sys.path.insert(0, str(TOOLS))
    from viewer_shot import loopback_namespace_possible, viewer_shot

    chromium = bool(shutil.which("chromium") or shutil.which("chromium-browser"))  # .ci/run installs Debian's
    require("the web viewer in headless Chromium", tools=("ip", "unshare"), given={"chromium": chromium})
    require("the web viewer in a loopback-only namespace", given={"unshare -rn (user namespaces)": loopback_namespace_possible()})

    shot = tmp_path / "viewer.png"
    res = viewer_shot(recorded, shot, port=9290)  # zswarm view RUN --screenshot PNG, inside unshare -rn
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == f"screenshot: {shot}", res.stdout  # it waited until the viewer had drawn
    # the viewer binary (a child of `python -m rerun`) went with `zswarm view`
    assert wait_for(lambda: not processes_mentioning("--bind 127.0.0.1 --web-viewer-port 9290"), 15), "rerun viewer left running"
    from PIL import Image

    from zswarm.palette import uav_colours

    img = Image.open(shot).convert("RGB")
    assert img.size == (1280, 800)
    px = np.asarray(img, dtype=float)
    # not blank: the viewer's panels, the sand-coloured terrain and the plots are drawn
    assert px.std() > 15 and len(np.unique(px.reshape(-1, 3), axis=0)) > 500
    sand = (px[..., 0] > 150) & (px[..., 1] > 110) & (px[..., 2] < 150) & (px[..., 0] > px[..., 2] + 40)
    assert sand.mean() > 0.02, "the terrain mesh is not in the picture"
    # the UAVs in their own colours, large enough to be seen (the 3-D views, left)
    views = img.crop((0, 40, 765, 770))
    for i, rgb in enumerate(uav_colours(3)):
        assert _palette_pixels(views, rgb) > 50, f"UAV {i}'s colour is not in the 3-D views"
    # every plot (right, the layout's bands at 1280 × 800) shows its lines, not a legend alone:
    # far more pixels of each series' colour than its legend dot has
    from zswarm.world.recording import PLOTS

    rgb = np.asarray(img, dtype=int)
    bands = [(40, 185), (185, 332), (332, 480), (480, 627)]
    for (top, bottom), (name, series, _) in zip(bands, PLOTS):
        plot = rgb[top:bottom, 775:]
        for path, _, colour in series:
            if len(set(colour)) == 1:
                continue  # a grey: the viewer's own frames and text are grey too
            n = int((np.abs(plot - np.array(colour)).max(axis=2) < 30).sum())
            assert n > 100, f"{name}: {path} drawn with {n} pixels of its colour"
