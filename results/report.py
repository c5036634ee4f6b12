"""``zswarm report RUN_DIR``: figures like the paper's, and a report.md embedding them.

Reads the run folder only (scenario.json, summary.json, metrics.csv, trajectory.csv,
logs/): XY trajectories with heading marks, the flock over the terrain in 3D, order ψ(t)
with μ̄ over the window it was taken on, nearest-neighbour distances (min, mean, max)
against d_des and d_lim, altitude and speed over time. Every time plot shades the flight
phases; every view marks each UAV's start (open circle) and end (filled square) the same
way, in the UAV's colour of the recording (:mod:`zswarm.palette`). Figures are PNG, SVG
or PDF (``--format``).

A run that did not finish (no summary.json: the world or the launcher was killed) is
reported from metrics.csv, trajectory.csv and the logs, and report.md says so at the top.
For a multi-seed folder (seeds.csv), a plot of μ̄ per seed.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import msgspec
import numpy as np

from zswarm import records
from zswarm.config import Scenario, ScenarioError
from zswarm.palette import uav_colours_float
from zswarm.results import summary_text
from zswarm.results.reader import read_columns, read_scenario, read_scenario_provenance, read_summary, summary_dict
from zswarm.world.runlog import rounded

#: The report's figures (PNG names; with ``--format svg|pdf`` only the extension changes).
#: The first four are the original contract; add names, never rename them.
FIGURES = ("trajectories_xy.png", "flock_3d.png", "order.png", "distances.png", "altitude.png", "speed.png", "centre_xy.png")
FORMATS = ("png", "svg", "pdf")

#: μ̄ is the mean order over this last stretch of flocking [s] (world/runlog.py STEADY_WINDOW_S).
STEADY_WINDOW_S = 100.0
#: Shading of the flight phases in the time plots (flocking is left white).
PHASE_SHADES = {"takeoff": ("#f3e2c3", "take-off"), "hover": ("#d9e6f2", "hover")}
#: The same start and end marks in every view.
START: dict[str, Any] = dict(marker="o", markerfacecolor="white", markersize=6, markeredgewidth=1.5, linestyle="none")
END: dict[str, Any] = dict(marker="s", markersize=5, linestyle="none")
#: Lines of the logs quoted for a run that did not finish.
LOG_TAIL_LINES = 15
LOG_ERRORS_PER_FILE = 8
_ERROR = re.compile(r"Traceback|\b(ERROR|CRITICAL|FATAL)\b|\w+(Error|Exception)\b|error:")


class ReportError(ValueError):
    pass


def figure_names(fmt: str = "png") -> tuple[str, ...]:
    """The figures' file names for format ``fmt`` (png, svg or pdf)."""
    if fmt not in FORMATS:
        raise ReportError(f"--format: one of {', '.join(FORMATS)}, not {fmt!r}")
    return tuple(str(Path(f).with_suffix("." + fmt)) for f in FIGURES)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _read_csv(path: Path) -> dict[str, np.ndarray] | None:
    """Columns of a run folder's CSV file (:func:`zswarm.results.reader.read_columns`); None
    when it is missing or has no data rows."""
    if not path.exists():
        return None
    header, cols = read_columns(path)
    return cols if header and len(cols[header[0]]) else None


# -- pure helpers (numpy in, numpy out) --------------------------------------------------


def phase_spans(t: np.ndarray, phase: np.ndarray) -> list[tuple[str, float, float]]:
    """Contiguous stretches (phase, start, end) [s] of the metrics rows; the row at ``t``
    covers the tick (t - dt, t]."""
    t = np.asarray(t, dtype=float)
    if t.size == 0:
        return []
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.2
    spans = []
    start = 0
    for k in range(1, t.size + 1):
        if k == t.size or phase[k] != phase[start]:
            spans.append((str(phase[start]), float(t[start]) - dt, float(t[k - 1])))
            start = k
    return spans


def steady_state(t: np.ndarray, psi: np.ndarray, phase: np.ndarray, window: float = STEADY_WINDOW_S) -> tuple[float, float]:
    """(μ̄, window used [s]) from metrics rows, as the world computes them: the mean ψ
    over the last ``window`` s of flocking, or all of it when the flocking was shorter."""
    from zswarm.world.metrics import steady_state_order

    flock = np.asarray(phase) == "flock"
    if not np.any(flock):
        return float("nan"), 0.0
    tf = np.asarray(t, dtype=float)[flock]
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.2
    flight = tf[-1] - (tf[0] - dt)  # flocking starts a tick before its first row
    return steady_state_order(tf, np.asarray(psi)[flock], float(tf[-1]), window), round(min(window, flight), 3)


def nn_distance_stats(t: np.ndarray, ids: np.ndarray, xyz: np.ndarray, flying: np.ndarray) -> tuple[np.ndarray, ...]:
    """Per tick of trajectory rows: (times [s], min, mean, max nearest-neighbour distance
    [m]) over the flying UAVs; NaN with fewer than two flying."""
    from zswarm.world.metrics import pair_distances

    times = np.unique(t)
    out = np.full((3, times.size), np.nan)
    for k, tk in enumerate(times):
        sel = (t == tk) & flying
        if sel.sum() > 1:
            nn = pair_distances(xyz[sel]).min(axis=1)
            out[:, k] = nn.min(), nn.mean(), nn.max()
    return times, out[0], out[1], out[2]


def horizontal_speed(t: np.ndarray, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One UAV's horizontal speed [m/s] between consecutive samples, at their midpoints [s]."""
    dt = np.diff(t)
    ok = dt > 0
    v = np.hypot(np.diff(x), np.diff(y))[ok] / dt[ok]
    return (t[:-1] + dt / 2)[ok], v


def complete_ticks(tr: dict[str, np.ndarray], n: int, drop_last: bool) -> dict[str, np.ndarray]:
    """Trajectory rows of the ticks that hold all ``n`` UAVs; ``drop_last``: also drop the
    last tick (a killed run's buffered file may end anywhere in it)."""
    t = tr["t"]
    times, counts = np.unique(t, return_counts=True)
    keep = times[counts == n]
    if drop_last and keep.size:
        keep = keep[:-1]
    sel = np.isin(t, keep)
    return {k: v[sel] for k, v in tr.items()}


# -- reading the run folder --------------------------------------------------------------


@dataclass
class Run:
    folder: Path
    sc: Scenario
    provenance: dict | None  # of the run (the world's, else the launcher's); None for older runs
    summary: dict | None  # summary.json, or the world's own record when only that exists
    summary_source: str | None  # the file it came from
    metrics: dict[str, np.ndarray] | None  # None: no data rows
    traj: dict[str, np.ndarray] | None

    @property
    def finished(self) -> bool:
        return self.summary_source == "summary.json"


def read_run(run_dir: Path) -> Run:
    run_dir = Path(run_dir)
    for need in ("scenario.json", "metrics.csv"):
        if not (run_dir / need).exists():
            raise ReportError(f"{run_dir}: no {need} (is this a zswarm run folder?)")
    try:
        sc = read_scenario(run_dir)
    except ScenarioError as e:
        raise ReportError(f"{run_dir}: {e}") from None
    summary = source = None
    for name in ("summary.json", "logs/world.record.json"):  # the world's record: the launcher died before copying it
        try:
            summary, source = summary_dict(read_summary(run_dir / name)), name
            break
        except OSError:
            continue
        except msgspec.DecodeError as e:  # ValidationError too: a key this version does not know
            raise ReportError(f"{run_dir / name}: {e}") from None
    if source == "summary.json" and not (run_dir / "trajectory.csv").exists():
        raise ReportError(f"{run_dir}: no trajectory.csv (is this a zswarm run folder?)")
    prov = (summary or {}).get("provenance") or read_scenario_provenance(run_dir)
    m = _read_csv(run_dir / "metrics.csv")
    tr = _read_csv(run_dir / "trajectory.csv")
    if tr is not None and "id" in tr:
        tr = complete_ticks(tr, sc.agents, drop_last=source != "summary.json")
        if tr["t"].size == 0:
            tr = None
    if m is None and source == "summary.json":
        raise ReportError(f"{run_dir}/metrics.csv: no data rows")
    return Run(run_dir, sc, prov, summary, source, m, tr)


# -- the figures ---------------------------------------------------------------------------
#
# Every figure is built as a matplotlib Figure first (:func:`build_figures`; tests read them)
# and saved after. Each has a title saying what it shows and which run; its axes fitted to
# every point drawn (:func:`fit_limits`); its legends outside the axes, below them (the
# series) or right of them (the UAV colour key, :func:`zswarm.palette.uav_key`), on a
# constrained layout that keeps the figure's size.

#: Figure sizes [in] at DPI: the PNG sizes are these times DPI.
DPI = 120
SIZE_TIME = (9.0, 5.0)
SIZE_PLAN = (9.0, 7.5)
SIZE_3D = (9.5, 7.5)
#: The share of the data's span left free above and below it (never a point on the frame).
PAD = 0.04


def _save(plt, fig, path: Path) -> None:
    fig.savefig(path)
    plt.close(fig)


def run_label(sc: Scenario, summary: dict | None = None) -> str:
    """Which run a figure shows, for its title: scenario name (or the defaults), UAVs,
    sensing and mode, seed, run id."""
    s = summary or {}
    name = sc.name or "defaults"
    return f"{name}: {sc.agents} UAVs, {s.get('sensing', sc.sensing)} {s.get('mode', sc.resolved_mode)}, seed {sc.seed}, run {sc.run_id}"


def fit_limits(values, floor: float | None = None, ceiling: float | None = None, pad: float = PAD) -> tuple[float, float]:
    """(low, high) that hold every finite value with ``pad`` of their span to spare; ``floor``
    and ``ceiling`` are kept in view when the data stay within them (ψ: 0 to 1.02), widened
    when they do not. (0, 1) when there is nothing finite."""
    v = np.concatenate([np.ravel(np.asarray(x, dtype=float)) for x in values]) if len(values) else np.zeros(0)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return (0.0 if floor is None else floor), (1.0 if ceiling is None else ceiling)
    lo, hi = float(v.min()), float(v.max())
    span = max(hi - lo, 1e-9 + 0.05 * max(abs(hi), abs(lo), 1.0))
    lo, hi = lo - pad * span, hi + pad * span
    if floor is not None:
        lo = min(lo, floor) if lo < floor else floor
    if ceiling is not None:
        hi = max(hi, ceiling)
    return lo, hi


def _plotted_y(ax) -> list[np.ndarray]:
    """The y of everything plotted in data coordinates on ``ax``: lines (reference lines too)
    and filled bands; not the phase shading."""
    out = [np.asarray(line.get_ydata(), dtype=float) for line in ax.lines]
    for c in ax.collections:
        for p in c.get_paths():
            out.append(p.vertices[:, 1])
    return out


def _fit_y(ax, floor: float | None = None, ceiling: float | None = None) -> None:
    ax.set_ylim(*fit_limits(_plotted_y(ax), floor, ceiling))


def _shade_phases(ax, spans: list[tuple[str, float, float]]) -> None:
    seen = set()
    for phase, a, b in spans:
        if phase in PHASE_SHADES:
            colour, label = PHASE_SHADES[phase]
            ax.axvspan(a, b, color=colour, alpha=0.7, lw=0, zorder=0, label=None if phase in seen else label)
            seen.add(phase)


def _start_end_handles():
    from matplotlib.lines import Line2D

    return [Line2D([], [], color="k", label="start", **START), Line2D([], [], color="k", label="end", **END)]


def _figure(plt, size, projection: str | None = None):
    fig = plt.figure(figsize=size, dpi=DPI, layout="constrained")
    ax = fig.add_subplot(projection=projection) if projection else fig.add_subplot()
    return fig, ax


def _title(fig, what: str, run: Run) -> None:
    """The figure's title: what it shows, then which run."""
    fig.suptitle(f"{what}\n{run_label(run.sc, run.summary)}", fontsize=10)


def _time_axes(plt, spans, ylabel: str):
    fig, ax = _figure(plt, SIZE_TIME)
    _shade_phases(ax, spans)
    ax.set_xlabel("sim time [s] (shaded: take-off, hover; white: flocking)")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    return fig, ax


def _series_legend(fig, ax, extra=(), ncol: int = 3) -> None:
    """The series' legend below the axes, outside them."""
    handles, _ = ax.get_legend_handles_labels()
    fig.legend(handles=[*handles, *extra], loc="outside lower center", ncol=ncol, fontsize=8, frameon=False)


def uav_key_handles(n: int, colours) -> list:
    """The UAV colour key (:func:`zswarm.palette.uav_key`) as legend handles."""
    from matplotlib.lines import Line2D

    from zswarm.palette import uav_key

    return [Line2D([], [], color=colours[k], lw=2.5, label=label) for label, k in uav_key(n)]


def _uav_legend(fig, n: int, colours, extra=()) -> None:
    """The UAV colour key right of the axes, outside them (a note when colours repeat)."""
    from zswarm.palette import REPEAT_NOTE, TAB10

    title = "UAV colours" + (f"\n({REPEAT_NOTE})" if n > len(TAB10) else "")
    fig.legend(
        handles=[*uav_key_handles(n, colours), *extra], loc="outside right upper", fontsize=8, title=title, title_fontsize=8
    )


def _per_uav(tr: dict[str, np.ndarray], n: int):
    """(i, rows of UAV i) over the whole flight."""
    ids = tr["id"].astype(int)
    for i in range(n):
        yield i, ids == i


def _flying(tr: dict[str, np.ndarray]) -> np.ndarray:
    control = tr.get("control")
    if control is None or control.dtype.kind not in "US":
        return np.ones(tr["t"].size, dtype=bool)
    return ~np.isin(control, ("crashed", "landed"))


def _fig_xy(plt, run: Run, tr, colours, t0: float):
    sc = run.sc
    fig, ax = _figure(plt, SIZE_PLAN)
    for i, sel in _per_uav(tr, sc.agents):
        x, y, h, t = tr["x"][sel], tr["y"][sel], tr["heading"][sel], tr["t"][sel]
        if not len(x):
            continue
        ax.plot(x, y, color=colours[i], lw=1.2)
        marks = np.nonzero((t >= t0 - 1e-9) & np.isclose(np.mod(t - t0, 10.0), 0.0, atol=0.09))[0]
        ax.quiver(x[marks], y[marks], np.cos(h[marks]), np.sin(h[marks]), color=colours[i], scale=25, width=0.004)
        ax.plot(x[0], y[0], color=colours[i], **START)
        ax.plot(x[-1], y[-1], color=colours[i], **END)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    _title(fig, "UAV trajectories in plan (arrows: heading every 10 s of flocking)", run)
    _uav_legend(fig, sc.agents, colours, _start_end_handles())
    ax.grid(alpha=0.3)
    return fig


def _fig_3d(plt, run: Run, tr, colours):
    from zswarm.world.terrain import generate_dunes

    sc = run.sc
    ter = sc.terrain
    terrain = generate_dunes(ter.seed if ter.seed is not None else sc.seed, ter.extent_m, ter.resolution_m, ter.dune_height_m)
    lo = np.array([tr["x"].min(), tr["y"].min()]) - 10
    hi = np.array([tr["x"].max(), tr["y"].max()]) + 10
    coords = (np.arange(terrain.size) - (terrain.size - 1) / 2) * terrain.resolution
    cx = (coords >= lo[0]) & (coords <= hi[0])
    cy = (coords >= lo[1]) & (coords <= hi[1])
    X, Y = np.meshgrid(coords[cx], coords[cy])
    Z = terrain.heights[np.ix_(cy, cx)]
    fig, ax = _figure(plt, SIZE_3D, projection="3d")
    ax.plot_surface(X, Y, Z, cmap="copper", alpha=0.6, linewidth=0, rstride=2, cstride=2)
    zs = [Z]
    for i, sel in _per_uav(tr, sc.agents):
        x, y, z = tr["x"][sel], tr["y"][sel], tr["z"][sel]
        if not len(x):
            continue
        zs.append(z)
        ax.plot(x, y, z, color=colours[i], lw=1.0)
        ax.plot([x[0]], [y[0]], [z[0]], color=colours[i], **START)
        ax.plot([x[-1]], [y[-1]], [z[-1]], color=colours[i], **END)
    ax.set_zlim(*fit_limits(zs, floor=0.0))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    _title(fig, "The flock over the dunes (terrain: the run's heightfield)", run)
    _uav_legend(fig, sc.agents, colours, _start_end_handles())
    return fig


def _fig_order(plt, run: Run, m, spans, mu: float | None, window: float):
    """ψ against time: the headline (ψ of the velocities) first, its μ̄ dashed, the other readings thinner."""
    fig, ax = _time_axes(plt, spans, "order ψ [dimensionless, 0 to 1]")
    held = bool((run.summary or {}).get("heading_held"))
    if "order_moving" in m:
        ax.plot(m["t"], m["order_moving"], lw=1.4, color="C0", label="ψ(t) of the velocities (the headline)")
    ax.plot(
        m["t"], m["order"], lw=0.9, color="0.45", alpha=0.8,
        label="ψ(t), physical headings" + (" (held: the start alignment)" if held else ""),
    )  # fmt: skip
    if "order_motion" in m:
        ax.plot(m["t"], m["order_motion"], lw=0.8, color="C2", alpha=0.7, label="ψ(t), headings of motion")
    flock = m["phase"] == "flock"
    if mu is not None and np.isfinite(mu) and np.any(flock):
        t_end = float(m["t"][flock][-1])
        ax.hlines(mu, t_end - window, t_end, colors="C3", linestyles="--", lw=2, label=f"μ̄ = {mu:.4f} ({_window_label(window)})")
    _fit_y(ax, floor=0.0, ceiling=1.02)
    _title(fig, "Order ψ(t): alignment of the flock", run)
    _series_legend(fig, ax, ncol=2)
    return fig


def _fig_centre(plt, run: Run, m):
    """The flock centre's track over the arena (like the paper's XY plots of the flights)."""
    s = run.summary or {}
    poly = np.asarray(run.sc.arena.polygon_m, dtype=float).reshape(-1, 2)
    fig, ax = _figure(plt, SIZE_PLAN)
    if len(poly) >= 3:
        ring = np.vstack([poly, poly[:1]])
        ax.plot(ring[:, 0], ring[:, 1], color="0.3", lw=1.5, label="arena border")
    flock = m["phase"] == "flock"
    x, y = m["centre_x"], m["centre_y"]
    ax.plot(x, y, color="0.7", lw=1.0, label="centre before flocking")
    if np.any(flock):
        ax.plot(x[flock], y[flock], color="C0", lw=2.0, label="centre while flocking")
        ax.plot(x[flock][0], y[flock][0], color="C0", **START)
        ax.plot(x[flock][-1], y[flock][-1], color="C0", **END)
    ended = s.get("ended_by")
    what = f"border reached at t = {s.get('arena_exit_t_s')} s" if ended == "arena" else f"ended by {ended or 'n/a'}"
    moved = s.get("centre_displacement_m")
    _title(fig, f"Flock centre over the arena: moved {'n/a' if moved is None else f'{moved:.1f}'} m; {what}", run)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    _series_legend(fig, ax, _start_end_handles(), ncol=5)
    ax.grid(alpha=0.3)
    return fig


def _fig_distances(plt, run: Run, m, tr, spans):
    fl = run.sc.flocking
    fig, ax = _time_axes(plt, spans, "nearest-neighbour distance [m]")
    if tr is not None:
        xyz = np.stack([tr["x"], tr["y"], tr["z"]], axis=1)
        t, lo, mean, hi = nn_distance_stats(tr["t"], tr["id"], xyz, _flying(tr))
        ax.fill_between(t, lo, hi, color="C0", alpha=0.2, lw=0, label="min to max")
        ax.plot(t, hi, lw=1.0, color="C0", ls="--", label="max (the most isolated UAV)")
    else:  # no trajectory: what metrics.csv holds (no max)
        t, lo, mean = m["t"], m["min_pair_distance"], m["mean_nn_distance"]
    ax.plot(t, mean, lw=1.4, color="C0", label="mean")
    ax.plot(t, lo, lw=1.2, color="C1", label="min (the closest pair)")
    ax.axhline(fl.d_des, color="k", ls=":", lw=1.2, label=f"d_des = {fl.d_des:g} m")
    if fl.d_lim is not None:
        ax.axhline(fl.d_lim, color="C3", ls="-.", lw=1.2, label=f"d_lim = {fl.d_lim:g} m (perception limit)")
    _fit_y(ax, floor=0.0)
    _title(fig, "Nearest-neighbour distances of the flying UAVs", run)
    _series_legend(fig, ax)
    return fig


def _fig_altitude(plt, run: Run, m, tr, colours, spans):
    sc = run.sc
    fig, ax = _time_axes(plt, spans, "altitude z [m]")
    for i, sel in _per_uav(tr, sc.agents):
        t, z = tr["t"][sel], tr["z"][sel]
        if not len(t):
            continue
        ax.plot(t, z, color=colours[i], lw=1.0)
        ax.plot(t[0], z[0], color=colours[i], **START)
        ax.plot(t[-1], z[-1], color=colours[i], **END)
    ax.axhline(sc.takeoff_altitude_m, color="k", ls=":", lw=1, label=f"take-off altitude {sc.takeoff_altitude_m:g} m")
    if m is not None and "min_clearance" in m:
        ax.plot(m["t"], m["min_clearance"], color="k", lw=1.2, ls="--", label="lowest height above terrain")
        ax.axhline(sc.flocking.h_limit, color="C3", ls="-.", lw=1, label=f"h_limit = {sc.flocking.h_limit:g} m")
    _fit_y(ax, floor=0.0)
    _title(fig, "Altitude of each UAV", run)
    _series_legend(fig, ax, _start_end_handles())
    _uav_legend(fig, sc.agents, colours)
    return fig


def _fig_speed(plt, run: Run, m, tr, colours, spans):
    sc = run.sc
    fig, ax = _time_axes(plt, spans, "horizontal speed [m/s]")
    if tr is not None:
        for i, sel in _per_uav(tr, sc.agents):
            t, v = horizontal_speed(tr["t"][sel], tr["x"][sel], tr["y"][sel])
            ax.plot(t, v, color=colours[i], lw=0.7, alpha=0.6)
    if m is not None:
        ax.plot(m["t"], m["speed"], color="k", lw=1.6, label="flock (mean over the flying UAVs)")
    ax.axhline(sc.tracker.speed_mps, color="C3", ls="-.", lw=1, label=f"tracker limit {sc.tracker.speed_mps:g} m/s")
    _fit_y(ax, floor=0.0)
    _title(fig, "Horizontal speed" + (" (thin: each UAV)" if tr is not None else ""), run)
    _series_legend(fig, ax)
    if tr is not None:
        _uav_legend(fig, sc.agents, colours)
    return fig


def build_figures(run: Run) -> dict[str, tuple[Any, str]]:
    """The report's figures of ``run``, unsaved: {PNG name (:data:`FIGURES`): (matplotlib
    Figure, section title)}, those its files allow (no trajectory: no per-UAV figure).
    The caller saves and closes them (:func:`write_report` does)."""
    m, tr, sc = run.metrics, run.traj, run.sc
    plt = _plt()
    colours = uav_colours_float(sc.agents)
    spans = phase_spans(m["t"], m["phase"]) if m is not None else []
    mu, window = _headline(run)
    flock = [a for p, a, _ in spans if p == "flock"]
    t0 = flock[0] if flock else 0.0
    names = FIGURES
    made: dict[str, tuple[Any, str]] = {}
    if tr is not None:
        made[names[0]] = (_fig_xy(plt, run, tr, colours, t0), "Trajectories")
        made[names[1]] = (_fig_3d(plt, run, tr, colours), "The flock over the terrain")
    if m is not None:
        made[names[2]] = (_fig_order(plt, run, m, spans, mu, window), "Order")
        made[names[3]] = (_fig_distances(plt, run, m, tr, spans), "Distances")
    if tr is not None:
        made[names[4]] = (_fig_altitude(plt, run, m, tr, colours, spans), "Altitude")
    if m is not None:
        made[names[5]] = (_fig_speed(plt, run, m, tr, colours, spans), "Speed")
    if m is not None and "centre_x" in m:
        made[names[6]] = (_fig_centre(plt, run, m), "The flock centre over the arena")
    return made


def _headline(run: Run) -> tuple[float | None, float]:
    """(μ̄ of the headline ψ, the window it was taken on [s]): the summary's, else from metrics.csv."""
    m = run.metrics
    if run.summary is not None and "order_window_s" in run.summary:
        headline = "order_steady_state_moving" if "order_steady_state_moving" in run.summary else "order_steady_state"
        return run.summary.get(headline), float(run.summary["order_window_s"])
    if m is not None:
        return steady_state(m["t"], m["order_moving"] if "order_moving" in m else m["order"], m["phase"])
    return None, 0.0


def _window_label(window: float) -> str:
    """What μ̄ was averaged over, for labels: the last 100 s, or all of a shorter flocking."""
    if window <= 0:
        return "no flocking (none flown)"
    if window >= STEADY_WINDOW_S - 1e-6:
        return f"the last {window:g} s of flocking"
    return f"all {window:g} s of flocking (shorter than {STEADY_WINDOW_S:g} s)"


# -- report.md -----------------------------------------------------------------------------


def _cut_short(summary: dict | None) -> bool:
    """Did the run end other than by its flight's own end (a signal, a process that died, a
    full disk: zswarm.records.ENDINGS)? Its report then quotes the logs too."""
    return summary is not None and summary.get("ended_by") not in ("duration", "arena")


def _log_excerpt(run_dir: Path) -> list[str]:
    """What the logs say about a run that did not finish: the tail of world.log and the
    error lines of every log."""
    logs = run_dir / "logs"
    lines = []
    world = logs / "world.log"
    if world.exists():
        tail = world.read_text(errors="replace").splitlines()[-LOG_TAIL_LINES:]
        lines += ["Last lines of logs/world.log:", "", "```", *tail, "```", ""]
    else:
        lines += ["There is no logs/world.log.", ""]
    errors = []
    for log in sorted(logs.glob("*.log")) if logs.is_dir() else ():
        hits = [ln for ln in log.read_text(errors="replace").splitlines() if _ERROR.search(ln)]
        errors += [f"logs/{log.name}: {ln}" for ln in hits[:LOG_ERRORS_PER_FILE]]
        if len(hits) > LOG_ERRORS_PER_FILE:
            errors.append(f"logs/{log.name}: … {len(hits) - LOG_ERRORS_PER_FILE} more")
    if errors:
        lines += ["Errors in the logs:", "", "```", *errors, "```", ""]
    else:
        lines += ["No errors in the logs (a process killed outright, by SIGKILL or the OOM killer, leaves none).", ""]
    return lines


def _metrics_summary(run: Run, m: dict[str, np.ndarray] | None, mu: float, window: float) -> dict:
    """The headline metrics of a run with no summary, from metrics.csv."""
    sc = run.sc
    out: dict = {"agents": sc.agents, "sensing": sc.sensing, "mode": sc.resolved_mode, "pace": sc.pace}
    out |= {"duration_s": sc.duration_s, "seed": sc.seed}
    if m is None:
        return out
    last = {k: v[-1] for k, v in m.items()}
    airborne = np.isin(m["phase"], ("hover", "flock"))

    def low(col):
        v = m[col][airborne]
        v = v[np.isfinite(v)]
        return round(float(v.min()), 6) if v.size else None

    out |= {
        "sim_time_s": float(last["t"]),
        "phase_reached": str(last["phase"]),
        "order_steady_state_moving": None if not np.isfinite(mu) or "order_moving" not in m else round(mu, 6),
        "order_steady_state": rounded(steady_state(m["t"], m["order"], m["phase"])[0]),
        "order_window_s": window,
        "order_final": round(float(last["order"]), 6),
        "groups_final": int(last["groups"]),
        "min_pair_distance_m": low("min_pair_distance"),
        "min_terrain_clearance_m": low("min_clearance"),
        "alive_final": int(last["alive"]),
    }
    return out


def _events_from_metrics(m: dict[str, np.ndarray] | None) -> list[dict]:
    if m is None or "events" not in m or m["events"].dtype.kind not in "US":
        return []
    out = []
    for t, cell in zip(m["t"], m["events"]):
        for item in filter(None, str(cell).split(";")):
            kind, _, detail = item.partition(":")
            out.append({"t": round(float(t), 3), "kind": kind, "detail": detail})
    return out


def _provenance_lines(p: dict | None) -> list[str]:
    if not p:
        return ["The run recorded no provenance (made by a zswarm older than provenance records).", ""]
    commit = p.get("git_commit")
    if commit and p.get("git_dirty"):
        commit += " (with uncommitted changes)"
    m = p.get("machine") or {}
    rows = [
        ("zswarm", p.get("zswarm")),
        ("git commit", commit or "not run from a git checkout"),
        ("python", p.get("python")),
        *[(k, p.get(k) or "not installed") for k in ("zenoh", "pybullet", "numpy", "rerun", "msgspec")],
        ("machine", f"{m.get('hostname')}: {m.get('platform')}, {m.get('cpu_count')} CPUs, {m.get('memory_mb')} MB"),
    ]
    return ["| | |", "|---|---|", *[f"| {k} | {v} |" for k, v in rows], ""]


SUMMARY_KEYS = records.HEADLINE_KEYS
#: the flight's own length, shown right after duration_s (the longest it could be)
FLIGHT_KEYS = ("flight_time_s", "sim_time_s")


def _refusal_lines(run_dir: Path) -> list[str]:
    """What a world that refused to fly the run again (records.WORLD_REFUSED) says, for report.md."""
    r = records.read_refusal(run_dir / records.WORLD_REFUSED)
    if r is None:
        return []
    e = r.earlier_start or {}
    who = f"pid {e.get('pid')} on {e.get('host')}"
    if r.crashed:
        until = "before its first metrics row" if r.flown_until_s is None else f"at t = {r.flown_until_s:g} s of sim time"
        head = f"**The world crashed** {until} (its process, {who}, ended without a summary: killed, or the OOM killer)"
    else:
        head = f"**A world was started again** after this run's flight (flown by the world, {who})"
    tail = f"the new world refused to fly the run a second time into this folder (exit {r.exit_code}, {records.WORLD_REFUSED})"
    return [f"> {head} and was started again; {tail}." if r.crashed else f"> {head}; {tail}.", ""]


def _state_lines(run: Run) -> list[str]:
    """report.md's opening block quote when the run did not finish (no summary.json) or did
    not complete; none when it did."""
    m, sc = run.metrics, run.sc
    if not run.finished:
        reached = f"t = {m['t'][-1]:g} s of sim time, phase {m['phase'][-1]}" if m is not None else "no tick at all"
        sources = [run.summary_source or "", "metrics.csv", "trajectory.csv" if run.traj is not None else "", "the logs"]
        return [
            f"> **This run did not finish**: there is no summary.json. This report comes from {', '.join(filter(None, sources))}."
            f" The metrics end at {reached}; the run was to fly {sc.hover_s:g} s of hover and {sc.duration_s:g} s of"
            " flocking. What the logs say is at the end.",
            "",
        ]
    if run.summary is not None and run.summary.get("complete") is False:
        detail = run.summary.get("ended_detail")
        return [
            f"> **This run did not complete**: it ended by `{run.summary.get('ended_by')}`"
            + (f" ({detail})." if detail else "."),
            "",
        ]
    return []


def write_report(run_dir: Path, fmt: str = "png", notes: list[str] | tuple[str, ...] = ()) -> Path:
    """Write the figures (``fmt``: png, svg or pdf) and report.md into ``run_dir``; return report.md.
    ``notes``: lines (markdown) said at the top, under the run's state (``zswarm report --wait``: the world was lost)."""
    run_dir = Path(run_dir)
    names = figure_names(fmt)
    if (run_dir / "seeds.csv").exists() and not (run_dir / "summary.json").exists():
        return _seeds_report(run_dir, fmt)
    run = read_run(run_dir)
    m, sc = run.metrics, run.sc
    mu, window = _headline(run)
    plt = _plt()
    made: dict[str, str] = {}  # figure → its section title
    for png, (fig, title) in build_figures(run).items():
        name = names[FIGURES.index(png)]
        _save(plt, fig, run_dir / name)
        made[name] = title
    for name in names:  # a figure left from an earlier report would show data this one has not
        if name not in made and (run_dir / name).exists():
            (run_dir / name).unlink()

    lines = [f"# zswarm run {run_dir.name}", "", *_state_lines(run), *[line for note in notes for line in (f"> {note}", "")]]
    if run.summary is not None:  # what the terminal's summary warns of, said here too (one renderer)
        lines += summary_text.warning_lines(run.summary, "markdown")
    lines += _refusal_lines(run_dir)
    if sc.description.strip():
        lines += [sc.description.strip(), ""]
    values = run.summary if run.summary is not None else _metrics_summary(run, m, mu if mu is not None else float("nan"), window)
    keys = list(SUMMARY_KEYS)
    # the flight's own length beside the longest it was allowed (a border ends a run sooner)
    keys[keys.index("duration_s") + 1 : keys.index("duration_s") + 1] = [k for k in FLIGHT_KEYS if k not in SUMMARY_KEYS]
    keys += [k for k in ("phase_reached", "alive_final") if k in values and k not in keys]
    held = bool(values.get("heading_held"))
    labels = {
        "duration_s": "duration_s (the longest flocking time allowed [s]; a UAV at the border ends the run sooner)",
        "flight_time_s": "flight_time_s (how long this flight flocked [s])",
        "sim_time_s": "sim_time_s (simulated time, take-off and hover included [s])",
        "order_steady_state_moving": f"order_steady_state_moving (the headline: μ̄ of ψ over the velocities, {_window_label(window)})",
        "order_steady_state": f"order_steady_state (μ̄ over the physical headings{': the start alignment, no heading turned' if held else ''})",
    }
    lines += ["| metric | value |", "|---|---|", *[f"| {labels.get(k, k)} | {values.get(k)} |" for k in keys if k in values], ""]
    if run.summary is not None:  # the terminal's summary, the same facts from the same renderer
        lines += ["## Summary", "", *summary_text.summary_lines(run.summary, "markdown"), ""]
    link = "[{title}]({name})" if fmt == "pdf" else "![{title}]({name})"
    has_mu = mu is not None and np.isfinite(mu)
    captions = {
        names[2]: f"μ̄ (dashed) is the mean of the headline ψ (of the velocities) over {_window_label(window)}.",
        names[3]: "Nearest-neighbour distances of the flying UAVs.",
    }
    if not has_mu:
        why = (run.summary or {}).get("order_invalid_reason")
        captions[names[2]] = f"No μ̄: {why}." if why else "No μ̄: the run did not reach flocking."
    for name, title in made.items():
        lines += [f"## {title}", "", link.format(title=title, name=name), ""]
        if name in captions:
            lines += [captions[name], ""]
    events = run.summary.get("events", []) if run.summary is not None else _events_from_metrics(m)
    events = [e for e in events if e["kind"] not in ("takeoff_complete", "flocking_started")]
    if events:
        lines += ["## Events", "", "| t [s] | event | detail |", "|---:|---|---|"]
        lines += [f"| {e['t']} | {e['kind']} | {e['detail']} |" for e in events]
        lines += [""]
    if not run.finished or _cut_short(run.summary):
        lines += ["## What the logs say", "", *_log_excerpt(run_dir)]
    lines += ["## Provenance", "", *_provenance_lines(run.provenance)]
    out = run_dir / "report.md"
    out.write_text("\n".join(lines).rstrip("\n") + "\n")
    return out


def _seeds_label(run_dir: Path, seeds: np.ndarray) -> str:
    """Which runs a multi-seed figure shows: the first seed's scenario, the seeds, the folder."""
    what = f"seeds {seeds.min()}–{seeds.max()}" if seeds.size > 1 else f"seed {seeds.min()}" if seeds.size else "no seed"
    for p in sorted(run_dir.glob("seed-*/scenario.json")):
        try:
            sc = read_scenario(p)
        except (OSError, ScenarioError):
            continue
        return f"{sc.name or 'defaults'}: {sc.agents} UAVs, {sc.sensing} {sc.resolved_mode}, {what} ({run_dir.name})"
    return f"{what} ({run_dir.name})"


def _seeds_report(run_dir: Path, fmt: str = "png") -> Path:
    rows = _read_csv(run_dir / "seeds.csv")
    if rows is None:
        raise ReportError(f"{run_dir}/seeds.csv: no data rows")
    windows = set()
    for p in run_dir.glob("seed-*/summary.json"):
        try:
            windows.add(float(read_summary(p).order_window_s))
        except (OSError, ValueError, KeyError):
            pass
    window = f"mean ψ over {_window_label(windows.pop())}" if len(windows) == 1 else "mean ψ, last ≤ 100 s of flocking"
    plt = _plt()
    fig, ax = _figure(plt, (8.0, 4.5))
    seeds = rows["seed"].astype(int)
    mu = rows["order_steady_state_moving"] if "order_steady_state_moving" in rows else rows["order_steady_state"]
    ax.bar([str(x) for x in seeds], mu, color="C0", label="μ̄ of one seed")
    ax.axhline(float(np.nanmean(mu)), color="C3", ls="--", label=f"mean μ̄ = {np.nanmean(mu):.4f}")
    ax.set_ylim(*fit_limits([mu], floor=0.0, ceiling=1.02))
    ax.set_xlabel("seed")
    ax.set_ylabel("μ̄ of ψ over the velocities [0 to 1]")
    fig.suptitle(f"μ̄ per seed, the headline ({window})\n{_seeds_label(run_dir, seeds)}", fontsize=10)
    _series_legend(fig, ax, ncol=2)
    ax.grid(alpha=0.3, axis="y")
    name = f"order_per_seed.{fmt}"
    _save(plt, fig, run_dir / name)
    table = (run_dir / "seeds.md").read_text() if (run_dir / "seeds.md").exists() else ""
    out = run_dir / "report.md"
    img = f"[μ̄ per seed]({name})" if fmt == "pdf" else f"![μ̄ per seed]({name})"
    out.write_text(table + f"\n{img}\n")
    return out
