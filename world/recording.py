"""The rerun recording of a run: ``recording.rrd`` in the run folder, optionally live.

Imported only by the world (never by an agent: rerun-sdk is large). On a ``sim_time``
timeline it logs the terrain as a static mesh and, per UAV ``i`` in its own colour (the
report's, :func:`zswarm.palette.uav_colours`), its airframe at ``world/uav/<i>`` (a box
along its heading, a few metres long so that it shows at flock scale, the only place its
true position is logged), the GNSS fix its agent was sent (``world/uav/<i>/gnss``) and the
reference its agent sent (``world/uav/<i>/reference``); the radio link graph of the tick
(GNSS) or the UVDAR rays (UVDAR); the flock's extent (``world/flock``, which the 3-D views
follow); every metric of metrics.csv as a scalar; who flies each UAV when it changes
(``failsafe``); and the events at their own sim time. The file is compacted when the
recorder closes.
"""

from __future__ import annotations

import logging
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from zswarm.palette import uav_colours
from zswarm.world.core import TickView
from zswarm.world.terrain import Terrain

log = logging.getLogger(__name__)

#: Entity paths, a contract for readers of recording.rrd. ``world/uav`` is the parent of
#: the per-UAV entities :func:`uav_path`; the heading is the airframe's orientation and the
#: trails are the airframes' own history (nothing is logged twice).
TERRAIN, UAVS, UVDAR_RAYS, EVENTS = ("world/terrain", "world/uav", "world/uvdar", "events")
APP_ID = "zswarm"  # the recording's application id: a blueprint applies to the recordings of its own
LINKS, FLOCK, FAILSAFE = "world/links", "world/flock", "failsafe"
#: one scalar per metric of metrics.csv (the first three are the older contract)
SCALARS = (
    "metrics/order",
    "metrics/groups",
    "metrics/min_pair_distance",
    "metrics/mean_nn_distance",
    "metrics/speed",
    "metrics/min_clearance",
    "metrics/alive",
    "metrics/order_moving",  # the headline: ψ of the velocities (world/metrics.py moving_order)
)
#: The time-series panels of the default layout: (panel name, its series as (entity path, legend
#: label, colour), the range every value of it lies in when known: (low, high), None for a high
#: bound only the data give; "n" for the number of UAVs). Each panel's y-axis is fitted to that
#: range, or to the data seen (:func:`blueprint`), with room for the legend above the lines: a
#: constant series (one subgroup, all UAVs alive) would otherwise lie on the plot's frame,
#: where rerun's own fit (the data's min to max) draws it, half hidden.
PLOTS: tuple[tuple[str, tuple[tuple[str, str, tuple[int, int, int]], ...], tuple[float, float | str | None]], ...] = (
    (
        "order ψ: velocities (the headline), headings",
        (
            ("metrics/order_moving", "ψ of the velocities (headline)", (31, 119, 180)),
            ("metrics/order", "ψ of the physical headings", (120, 120, 120)),
        ),
        (0.0, 1.0),
    ),
    (
        "subgroups, alive",
        (("metrics/groups", "subgroups", (255, 127, 14)), ("metrics/alive", "alive (UAVs not crashed)", (44, 160, 44))),
        (0.0, "n"),
    ),
    (
        "distances [m]",
        (
            ("metrics/min_pair_distance", "closest pair", (255, 127, 14)),
            ("metrics/mean_nn_distance", "mean nearest neighbour", (31, 119, 180)),
            ("metrics/min_clearance", "lowest height above terrain", (60, 60, 60)),
        ),
        (0.0, None),
    ),
    ("speed [m/s]", (("metrics/speed", "flock mean horizontal speed", (148, 103, 189)),), (0.0, None)),
)
PLOT_PAD = 0.05  # the share of the data's span kept free below and above it
LEGEND_ROW_SHARE = 0.16  # the share of a panel's height left above the data per legend row (at most half)
TRAIL_S = 30.0  # the trail shows the last 30 s
AIRFRAME_HALF = (1.4, 0.8, 0.3)  # [m] drawn larger than the 0.5 m frame: visible among UAVs ~6–10 m apart
FLOCK_MARGIN_M = 3.0  # the flock box reaches this far beyond the outermost UAV
SEND_EVERY = 25  # ticks buffered before they are sent to the file (5 s of sim time at 5 Hz)
SEND_EVERY_LIVE = 5  # ... when a viewer watches live (1 s)
DOWN = np.array([200, 40, 40], dtype=np.uint8)  # a crashed or landed UAV


def uav_path(i: int) -> str:
    """``world/uav/<i>``: UAV i's airframe (true pose)."""
    return f"{UAVS}/{i}"


def gnss_path(i: int) -> str:
    """``world/uav/<i>/gnss``: the GNSS fix agent i was sent (what it believed)."""
    return f"{UAVS}/{i}/gnss"


def reference_path(i: int) -> str:
    """``world/uav/<i>/reference``: the last position reference agent i sent."""
    return f"{UAVS}/{i}/reference"


def yaw_quaternions(heading) -> np.ndarray:
    """(n, 4) xyzw quaternions of yaw ``heading`` (n,) [rad] about +z."""
    h = np.asarray(heading, dtype=float) / 2
    z = np.zeros_like(h)
    return np.stack([z, z, np.sin(h), np.cos(h)], axis=1).astype(np.float32)


def link_segments(position, links) -> np.ndarray:
    """(m, 2, 3) [m]: for each (receiver, sender) link, a segment from the sender half way
    to the receiver (drawn as an arrow in the sender's colour); a link heard both ways
    draws as two arrows meeting in the middle."""
    pos = np.asarray(position, dtype=np.float32)
    lk = np.asarray(links, dtype=int).reshape(-1, 2)
    rx, tx = pos[lk[:, 0]], pos[lk[:, 1]]
    return np.stack([tx, (rx + tx) / 2], axis=1)


def flock_box(position, flying) -> tuple[np.ndarray, np.ndarray] | None:
    """(centre = centroid of the flying UAVs, half size) [m] of the flock's box, or None."""
    pos = np.asarray(position, dtype=float)[np.asarray(flying, dtype=bool)]
    if len(pos) == 0:
        return None
    c = pos.mean(axis=0)
    half = np.abs(pos - c).max(axis=0) + FLOCK_MARGIN_M
    half[:2] = half[:2].max()  # square in plan: the box does not turn with the flock
    return c, half


def compact(path: Path, timeout: float = 300.0) -> bool:
    """Rewrite ``path`` with its chunks merged (``rerun rrd optimize``); True if it was.

    The optimised copy replaces the original only once it is complete: if anything fails,
    the original stays as it was."""
    tmp = path.with_name(path.name + ".compacting")
    try:
        res = subprocess.run(
            [sys.executable, "-m", "rerun", "rrd", "optimize", str(path), "-o", str(tmp)],
            stdin=subprocess.DEVNULL,
            capture_output=True,
            text=True,
            timeout=timeout,
        )
        if res.returncode != 0 or not tmp.exists() or tmp.stat().st_size == 0:
            log.warning("could not compact %s (kept as written): %s", path, res.stderr.strip()[-500:])
            return False
        os.replace(tmp, path)  # atomic: the reader sees the old file or the new one
        return True
    except (OSError, subprocess.SubprocessError) as e:
        log.warning("could not compact %s (kept as written): %r", path, e)
        return False
    finally:
        tmp.unlink(missing_ok=True)


def _terrain_mesh(terrain: Terrain, step: int):
    h = terrain.heights[::step, ::step]
    n = h.shape[0]
    res = terrain.resolution * step
    coords = (np.arange(n) - (n - 1) / 2) * res
    x, y = np.meshgrid(coords, coords)  # x along columns, y along rows, as the heightfield
    verts = np.stack([x.ravel(), y.ravel(), h.ravel()], axis=1).astype(np.float32)
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    tris = np.concatenate([np.stack([a, b, c], 1), np.stack([b, d, c], 1)]).astype(np.uint32)
    shade = (0.75 + 0.25 * (h.ravel() / max(terrain.max_height, 1e-6)))[:, None]
    colors = (np.array([[222, 184, 135]]) * shade).clip(0, 255).astype(np.uint8)  # sand
    return verts, tris, colors


class Recorder:
    """Writes ``path`` (and streams to ``live``, a gRPC URL) for ``n`` UAVs.

    The per-tick state is buffered and sent in columns every :data:`SEND_EVERY` ticks (:data:`SEND_EVERY_LIVE`
    when streaming live) and at close: one call per entity instead of one per entity and tick keeps the world's loop
    fast and the chunks few. Changes of colour or label and the events go out at once."""

    def __init__(self, path: Path, terrain: Terrain, n: int, run_id: str, live: str | None = None):
        import rerun as rr

        self.rr = rr
        self.n = n
        self.path = Path(path)
        self.rec = rr.RecordingStream(APP_ID, recording_id=run_id)
        sinks: list = [rr.FileSink(str(path))]
        if live:
            sinks.append(rr.GrpcSink(live))
        self.rec.set_sinks(*sinks)
        if live:  # the live viewer's layout from the first tick, straight to it; the file gets one, at close
            blueprint(n).connect_grpc(APP_ID, url=live, make_active=True, make_default=True)
        step = max(1, int(round(2.0 / terrain.resolution)))  # a 2 m mesh is plenty to look at
        verts, tris, colors = _terrain_mesh(terrain, step)
        self.rec.log(TERRAIN, rr.Mesh3D(vertex_positions=verts, triangle_indices=tris, vertex_colors=colors), static=True)
        self.colours = uav_colours(n)
        # what does not change is logged once, statically; the state of each UAV per tick
        light = (self.colours.astype(int) + 255) // 2  # the belief: the UAV's colour, paler
        for i in range(n):
            self.rec.log(uav_path(i), rr.Boxes3D.from_fields(half_sizes=[AIRFRAME_HALF], fill_mode="solid"), static=True)
            self.rec.log(gnss_path(i), rr.Points3D.from_fields(radii=0.5, colors=light[i : i + 1]), static=True)
            self.rec.log(reference_path(i), rr.Points3D.from_fields(radii=0.25, colors=self.colours[i : i + 1]), static=True)
        self.rec.log(FLOCK, rr.Boxes3D.from_fields(colors=[[120, 120, 120]], radii=0.04), static=True)
        for _, series, _ in PLOTS:  # each plotted series' name and colour, once (the scalars come per tick)
            for entity, label, colour in series:
                self.rec.log(entity, rr.SeriesLines(colors=[colour], names=[label], widths=[1.5]), static=True)
        self.extent: dict[str, tuple[float, float]] = {}  # each scalar's (min, max) so far
        self._shown: list[tuple[str, bool] | None] = [None] * n  # (control, flying) last drawn
        self._rows: list[TickView] = []  # buffered ticks (copies of their arrays)
        self.send_every = SEND_EVERY_LIVE if live else SEND_EVERY

    def tick(self, v: TickView) -> None:
        """One control tick, at the end of it (``v.t``); its events at their own times."""
        rr, rec = self.rr, self.rec
        for i in range(self.n):
            shown = (v.control[i], bool(v.flying[i]))
            if shown != self._shown[i]:  # colour and label only when they change
                self._shown[i] = shown
                rec.set_time("sim_time", duration=float(v.t))
                label = str(i) if v.control[i] == "agent" else f"{i} {v.control[i]}"
                colour = self.colours[i] if v.flying[i] else DOWN
                rec.log(uav_path(i), rr.Boxes3D.from_fields(colors=[colour], labels=[label]))
                level = "INFO" if v.control[i] == "agent" else "WARN"
                rec.log(FAILSAFE, rr.TextLog(f"agent {i}: {v.control[i]}", level=level))
        for e in v.events:  # at the sim time it happened (a crash: its physics step)
            rec.set_time("sim_time", duration=float(e.t))
            kind = str(e.kind)
            level = "ERROR" if kind == "crash" else "WARN" if kind.startswith(("fault", "failsafe", "agent_lost")) else "INFO"
            rec.log(EVENTS, rr.TextLog(f"{kind}: {e.detail}", level=level))
        self._rows.append(
            TickView(
                t=v.t,
                position=np.array(v.position, dtype=np.float32),
                heading=np.array(v.heading, dtype=float),
                flying=np.array(v.flying, dtype=bool),
                control=v.control,
                believed=np.array(v.believed, dtype=np.float32),
                reference=np.array(v.reference, dtype=np.float32),
                links=np.array(v.links, dtype=int),
                rays=None if v.rays is None else np.array(v.rays, dtype=np.float32),
                ray_observers=None if v.ray_observers is None else np.array(v.ray_observers, dtype=int),
                metrics=v.metrics,
                events=[],
            )
        )
        if len(self._rows) >= self.send_every:
            self.send()

    def send(self) -> None:
        """Send the buffered ticks, one column batch per entity."""
        rows, self._rows = self._rows, []
        if not rows:
            return
        rr, rec = self.rr, self.rec
        times = [rr.TimeColumn("sim_time", duration=np.array([r.t for r in rows]))]
        pos = np.stack([r.position for r in rows])  # (k, n, 3)
        quats = np.stack([yaw_quaternions(r.heading) for r in rows])
        believed = np.stack([r.believed for r in rows])
        reference = np.stack([r.reference for r in rows])
        for i in range(self.n):
            rec.send_columns(uav_path(i), times, rr.Boxes3D.columns(centers=pos[:, i], quaternions=quats[:, i]))
            for path, p in ((gnss_path(i), believed[:, i]), (reference_path(i), reference[:, i])):
                ok = np.isfinite(p).all(axis=1)  # an outage, or no reference yet: an empty row
                rec.send_columns(path, times, rr.Points3D.columns(positions=p[ok]).partition(ok.astype(int)))
        boxes = [flock_box(r.position, r.flying) for r in rows]
        have = np.array([b is not None for b in boxes])
        if have.any():
            c = np.array([b[0] for b in boxes if b is not None])
            h = np.array([b[1] for b in boxes if b is not None])
            rec.send_columns(FLOCK, times, rr.Boxes3D.columns(centers=c, half_sizes=h).partition(have.astype(int)))
        if rows[0].rays is None:  # GNSS: who heard whom
            segs = [link_segments(r.position, r.links) for r in rows]
            seg = np.concatenate(segs).reshape(-1, 2, 3)
            rec.send_columns(
                LINKS,
                times,
                rr.Arrows3D.columns(
                    origins=seg[:, 0],
                    vectors=seg[:, 1] - seg[:, 0],
                    colors=np.concatenate([self.colours[r.links[:, 1]] for r in rows]).reshape(-1, 3),
                    radii=np.full(len(seg), 0.08, dtype=np.float32),
                ).partition([len(x) for x in segs]),
            )
        else:
            # UVDAR: every buffered tick has its rays (an empty array when nothing was seen)
            rays = [r.rays if r.rays is not None else np.zeros((0, 2, 3), np.float32) for r in rows]
            cols = [self.colours[r.ray_observers if r.ray_observers is not None else np.zeros(0, int)] for r in rows]
            rec.send_columns(
                UVDAR_RAYS,
                times,
                rr.LineStrips3D.columns(
                    strips=list(np.concatenate(rays)), colors=np.concatenate(cols), radii=np.full(sum(map(len, rays)), 0.05)
                ).partition([len(x) for x in rays]),
            )
        for name in SCALARS:
            key = name.split("/", 1)[1]
            val = np.array([float(r.metrics.get(key, np.nan)) for r in rows])
            ok = np.isfinite(val)
            if ok.any():
                t_ok = [rr.TimeColumn("sim_time", duration=np.array([r.t for r in rows])[ok])]
                rec.send_columns(name, t_ok, rr.Scalars.columns(scalars=val[ok]))
                lo, hi = self.extent.get(name, (np.inf, -np.inf))
                self.extent[name] = (min(lo, float(val[ok].min())), max(hi, float(val[ok].max())))

    def close(self, compact_file: bool = True) -> None:
        """Send what is buffered and the layout, every plot fitted to the data it shows, close
        the file and compact it (kept as written if that fails).

        The file holds this one layout only: ``rerun rrd optimize`` makes every blueprint of a
        file active, in no set order, so one sent at the start too would win half the time. A
        recording cut short (the world killed) has none; ``zswarm view`` then gives the viewer
        :func:`blueprint` (n) itself."""
        self.send()
        self.rec.send_blueprint(blueprint(self.n, self.extent), make_active=True, make_default=True)
        self.rec.flush()
        self.rec.disconnect()
        if compact_file and self.path.exists():
            compact(self.path)


def panel_range(lo: float, hi: float, legend_rows: int) -> tuple[float, float]:
    """A plot's y-range [low, high] for data in [``lo``, ``hi``]: :data:`PLOT_PAD` of their span
    free below and above them (a constant series is drawn inside the plot, not on its frame),
    and :data:`LEGEND_ROW_SHARE` of the height per legend row on top, where the legend sits."""
    span = max(hi - lo, 0.05 * max(abs(lo), abs(hi), 1.0))
    low, high = lo - PLOT_PAD * span, hi + PLOT_PAD * span
    share = min(0.5, LEGEND_ROW_SHARE * legend_rows)
    return low, low + (high - low) / (1.0 - share)


def plot_ranges(n: int, extent: dict[str, tuple[float, float]] | None = None) -> list[tuple[float, float] | None]:
    """Each :data:`PLOTS` panel's y-range (:func:`panel_range`) from its known bounds and the
    data seen (``extent``: entity path → (min, max)); None when its high bound is not known yet
    (rerun fits that plot itself)."""
    out: list[tuple[float, float] | None] = []
    for _, series, (low, high) in PLOTS:
        seen = [(extent or {}).get(path) for path, _, _ in series]
        seen = [e for e in seen if e is not None and np.isfinite(e).all()]
        top = float(n) if high == "n" else high
        lo = min([low, *[e[0] for e in seen]])
        his = [e[1] for e in seen] + ([float(top)] if top is not None else [])
        out.append(panel_range(lo, max(his), len(series)) if his else None)
    return out


def blueprint(n: int, extent: dict[str, tuple[float, float]] | None = None):
    """The default layout: two 3-D views following the flock (an oblique one, a top-down
    one with the last 30 s of trails) and the metrics (:data:`PLOTS`, each over the whole
    flight, its y-axis from :func:`plot_ranges`; ``extent``: the data seen, at the end of
    a run), failsafes and events."""
    import rerun as rr
    import rerun.blueprint as rrb
    import rerun.blueprint.encodings as rrb_encodings

    trail_range = rrb.VisibleTimeRange(
        "sim_time",
        start=rrb.TimeRangeBoundary.cursor_relative(seconds=-TRAIL_S),
        end=rrb.TimeRangeBoundary.cursor_relative(),
    )
    # the trail view draws every airframe's history as dots in its colour: a Points3D
    # visualizer that reads the airframe's own centres (nothing is logged twice)
    centres = [
        rrb_encodings.VisualizerComponentMapping("Points3D:positions", "SourceComponent", source_component="Boxes3D:centers")
    ]
    colours = uav_colours(n)
    now = rrb.VisibleTimeRange(
        "sim_time", start=rrb.TimeRangeBoundary.cursor_relative(), end=rrb.TimeRangeBoundary.cursor_relative()
    )
    trail_overrides: dict = {
        uav_path(i): rr.Points3D.from_fields(radii=0.3, colors=colours[i : i + 1], show_labels=False).visualizer(mappings=centres)
        for i in range(n)
    }
    trail_overrides[FLOCK] = rrb.VisibleTimeRanges([now])  # the box it follows: only the current one
    every = rrb.TimeRangeBoundary.infinite()
    whole_flight = rrb.TimeAxis(view_range=rr.encodings.TimeRange(start=every, end=every))  # not a window round the cursor
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(
                    name="flock",
                    origin="/world",
                    contents=["/world/**"],
                    eye_controls=rrb.EyeControls3D(
                        position=[-24.0, -24.0, 20.0], look_target=[0.0, 0.0, 0.0], tracking_entity=FLOCK
                    ),
                ),
                rrb.Spatial3DView(
                    name=f"trails (last {TRAIL_S:.0f} s, from above)",
                    origin="/world",
                    contents=["/world/terrain", FLOCK, *[uav_path(i) for i in range(n)]],
                    time_ranges=[trail_range],
                    overrides=trail_overrides,
                    eye_controls=rrb.EyeControls3D(
                        position=[0.0, -0.5, 38.0], look_target=[0.0, 0.0, 0.0], eye_up=[0.0, 1.0, 0.0], tracking_entity=FLOCK
                    ),
                ),
                row_shares=[3, 2],
            ),
            rrb.Vertical(
                *[
                    rrb.TimeSeriesView(
                        name=name,
                        contents=["/" + path for path, _, _ in series],
                        axis_x=whole_flight,
                        axis_y=None if yr is None else rrb.ScalarAxis(range=yr),
                        plot_legend=rrb.PlotLegend(corner=rrb.Corner2D.RightTop),
                    )
                    for (name, series, _), yr in zip(PLOTS, plot_ranges(n, extent))
                ],
                rrb.TextLogView(name="events, failsafes", contents=["/events", "/failsafe"]),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )
