"""The rerun recording of a run: ``recording.rrd`` in the run folder, optionally live.

Imported only by the world (never by an agent: rerun-sdk is large). On a ``sim_time``
timeline it logs the terrain as a static mesh, every UAV's position and heading arrow as
one batch per tick, trails through a visible time range (nothing is re-logged), UVDAR
detections as rays from observer to detected position, the order ψ, subgroups and the
closest pair as scalars, and events (crash, agent lost, fault) as text.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from zswarm.world.terrain import Terrain

#: Entity paths, a contract for readers of recording.rrd.
TERRAIN, UAVS, HEADINGS, TRAIL, UVDAR_RAYS, EVENTS = (
    "world/terrain",
    "world/uav",
    "world/uav_heading",
    "world/trail",
    "world/uvdar",
    "events",
)
SCALARS = ("metrics/order", "metrics/groups", "metrics/min_pair_distance")
TRAIL_S = 30.0  # the trail shows the last 30 s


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
    def __init__(self, path: Path, terrain: Terrain, n: int, run_id: str, live: str | None = None):
        import rerun as rr
        import rerun.blueprint as rrb

        self.rr = rr
        self.n = n
        self.rec = rr.RecordingStream("zswarm", recording_id=run_id)
        sinks: list = [rr.FileSink(str(path))]
        if live:
            sinks.append(rr.GrpcSink(live))
        self.rec.set_sinks(*sinks)
        trail_range = rrb.VisibleTimeRange(
            "sim_time",
            start=rrb.TimeRangeBoundary.cursor_relative(seconds=-TRAIL_S),
            end=rrb.TimeRangeBoundary.cursor_relative(),
        )
        blueprint = rrb.Blueprint(
            rrb.Horizontal(
                rrb.Vertical(
                    rrb.Spatial3DView(name="flock", origin="/world", contents=["/world/**", "- /world/trail"]),
                    rrb.Spatial3DView(
                        name=f"trails (last {TRAIL_S:.0f} s)",
                        origin="/world",
                        contents=["/world/terrain", "/world/trail"],
                        time_ranges=[trail_range],
                    ),
                ),
                rrb.Vertical(
                    rrb.TimeSeriesView(name="order ψ", origin="/metrics/order"),
                    rrb.TimeSeriesView(name="subgroups", origin="/metrics/groups"),
                    rrb.TimeSeriesView(name="closest pair [m]", origin="/metrics/min_pair_distance"),
                    rrb.TextLogView(name="events", origin="/events"),
                ),
                column_shares=[3, 2],
            ),
            collapse_panels=True,
        )
        self.rec.send_blueprint(blueprint)
        step = max(1, int(round(2.0 / terrain.resolution)))  # a 2 m mesh is plenty to look at
        verts, tris, colors = _terrain_mesh(terrain, step)
        self.rec.log(TERRAIN, rr.Mesh3D(vertex_positions=verts, triangle_indices=tris, vertex_colors=colors), static=True)
        self.labels = [str(i) for i in range(n)]
        self.colors = (np.array([[31, 119, 180]] * n)).astype(np.uint8)

    def tick(self, t: float, positions, headings, flying, metrics: dict, rays=None, events=()) -> None:
        """One control tick: positions (N,3) [m], headings (N,) [rad], flying (N,) bool,
        metrics (order, groups, min_pair_distance), rays: (m, 2, 3) observer→detection [m]."""
        rr, rec = self.rr, self.rec
        rec.set_time("sim_time", duration=float(t))
        pos = np.asarray(positions, dtype=np.float32)
        colors = np.where(np.asarray(flying)[:, None], self.colors, np.array([[200, 40, 40]], dtype=np.uint8))
        rec.log(UAVS, rr.Points3D(pos, radii=0.3, colors=colors, labels=self.labels))
        vec = np.stack([np.cos(headings), np.sin(headings), np.zeros(len(headings))], axis=1) * 1.5
        rec.log(HEADINGS, rr.Arrows3D(origins=pos, vectors=vec.astype(np.float32), colors=colors))
        rec.log(TRAIL, rr.Points3D(pos, radii=0.06, colors=colors))
        if rays is not None:
            rec.log(UVDAR_RAYS, rr.LineStrips3D(np.asarray(rays, dtype=np.float32), radii=0.02, colors=[255, 0, 255]))
        for name, key in zip(SCALARS, ("order", "groups", "min_pair_distance")):
            v = metrics.get(key)
            if v is not None and np.isfinite(v):
                rec.log(name, rr.Scalars(float(v)))
        for kind, detail in events:
            level = "ERROR" if kind == "crash" else "WARN" if kind.startswith(("fault", "failsafe", "agent_lost")) else "INFO"
            rec.log(EVENTS, rr.TextLog(f"{kind}: {detail}", level=level))

    def close(self) -> None:
        self.rec.flush()
        self.rec.disconnect()
