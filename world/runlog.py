"""The run's log: per-tick metrics (metrics.csv), ground truth (trajectory.csv), and the
running aggregates the summary needs. Rows are written as they happen (metrics.csv
line-buffered, trajectory.csv flushed once per tick), so a crash loses at most the last
tick and ``zswarm report`` can still show a killed run.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from zswarm.geometry import wrap_angle
from zswarm.wire.messages import Phase
from zswarm.world.events import Event
from zswarm.world.metrics import METRIC_COLUMNS, MIN_FLYING_FOR_ORDER, steady_state_order, tick_metrics

#: μ̄ is the mean order over this last stretch of flocking [s] (the paper's 100 s).
STEADY_WINDOW_S = 100.0

#: A split counts (``first_split_t_s``) once the flock stays in more than one group this
#: long [s]: a pair brushing the cut-off for a tick or two is not a split flock.
SPLIT_PERSIST_S = 10.0


@dataclass
class Aggregates:
    """Running aggregates for the summary."""

    t: list = field(default_factory=list)  # sim times of flocking ticks [s]
    order: list = field(default_factory=list)
    order_motion: list = field(default_factory=list)
    order_velocity: list = field(default_factory=list)
    order_moving: list = field(default_factory=list)  # the headline ψ (metrics.moving_order)
    flying: list = field(default_factory=list)  # UAVs in the air at each flocking tick
    nn: list = field(default_factory=list)  # mean nearest-neighbour distance at each flocking tick [m]
    centre_speed: list = field(default_factory=list)  # [m/s] at each flocking tick
    centre_start: tuple[float, float] | None = None  # the flying UAVs' centre when flocking began [m]
    centre_last: tuple[float, float] | None = None  # ... at the last flocking tick [m]
    min_pair: float = math.inf  # [m], over hover and flocking
    min_clearance: float = math.inf  # [m]
    last: dict = field(default_factory=dict)  # the last tick's metrics
    heading_start: np.ndarray | None = None  # each UAV's physical heading when flocking began [rad]
    heading_change_max: float = 0.0  # the largest |heading − its start value| of a flying UAV so far [rad]
    heading_turn_rms: float = 0.0  # RMS over the flying UAVs of heading − its start value, at the last tick [rad]
    order_start: float = math.nan  # ψ over the physical headings when flocking began
    split_since: float | None = None  # sim time the flock last split into > 1 group [s]
    first_split_t: float | None = None  # the first split that lasted SPLIT_PERSIST_S [s sim time]
    last_positions: np.ndarray | None = None  # the flying UAVs' positions at the last flocking tick [m]

    def add_flocking(
        self, t: float, m: dict, position: np.ndarray, heading: np.ndarray, flying: np.ndarray, centre: tuple[float, float] | None
    ) -> None:
        """Take a flocking tick at ``t`` [s]: its metrics row ``m``, true positions (n, 3) [m]
        and headings (n,) [rad], ``flying`` (n,) bool, the flock centre (x, y) [m] (None: none flying)."""
        self.t.append(t)
        self.order.append(m["order"])
        self.order_motion.append(m["order_motion"])
        self.order_velocity.append(m["order_velocity"])
        self.order_moving.append(m["order_moving"])
        if self.heading_start is None:
            self.heading_start = np.array(heading, dtype=float)
            self.order_start = m["order"]
        turned = np.abs(wrap_angle(np.asarray(heading, dtype=float)[flying] - self.heading_start[flying]))
        if turned.size:
            self.heading_change_max = max(self.heading_change_max, float(turned.max()))
            self.heading_turn_rms = math.sqrt(float(np.mean(turned * turned)))
        if m["groups"] > 1:
            if self.split_since is None:
                self.split_since = t
            if self.first_split_t is None and t - self.split_since >= SPLIT_PERSIST_S - 1e-9:
                self.first_split_t = self.split_since
        else:
            self.split_since = None
        self.last_positions = np.array(position[flying], dtype=float)
        self.flying.append(m["flying"])
        self.nn.append(m["mean_nn_distance"])
        self.centre_speed.append(m["centre_speed"])
        if centre is not None:
            if self.centre_start is None:
                self.centre_start = centre
            self.centre_last = centre

    def window(self, t_end: float) -> np.ndarray:
        """Which flocking ticks μ̄'s window (the last 100 s) covers."""
        return np.asarray(self.t, dtype=float) >= t_end - STEADY_WINDOW_S - 1e-9

    def steady_state_order(self, t_end: float, series: list | None = None) -> float:
        """μ̄ of ``series`` (default: ψ over the physical headings) over the window."""
        return steady_state_order(self.t, self.order if series is None else series, t_end, STEADY_WINDOW_S)

    def order_validity(self, t_end: float) -> tuple[bool, str | None]:
        """(valid, why not): ψ needs two UAVs in the air at every tick of μ̄'s window."""
        flying = np.asarray(self.flying, dtype=int)[self.window(t_end)]
        if flying.size == 0:
            return False, "the swarm never flocked"
        low = int(flying.min())
        if low < MIN_FLYING_FOR_ORDER:
            return (
                False,
                f"only {low} UAV{'s' if low != 1 else ''} flying in the order's window (psi needs {MIN_FLYING_FOR_ORDER})",
            )
        return True, None

    def window_mean(self, values: list, t_end: float) -> float:
        a = np.asarray(values, dtype=float)[self.window(t_end)]
        a = a[np.isfinite(a)]
        return float(a.mean()) if a.size else math.nan


class RunLog:
    def __init__(self, out_dir: Path | None):
        self.acc = Aggregates()
        self._prev: tuple[tuple, tuple[float, float]] | None = None  # (who flew, their centre) at the last tick
        self._files = []
        self._csv = self._traj = None
        if out_dir is not None:
            m = open(Path(out_dir) / "metrics.csv", "w", newline="", buffering=1)
            self._csv = csv.writer(m)
            self._csv.writerow(METRIC_COLUMNS)
            # ground truth per UAV and tick, for reports (t [s], x y z [m], heading [rad])
            tr = open(Path(out_dir) / "trajectory.csv", "w", newline="", buffering=1 << 16)
            self._traj = csv.writer(tr)
            self._traj.writerow(("t", "id", "x", "y", "z", "heading", "control"))
            self._files = [m, tr]

    def record(
        self,
        t: float,
        phase: Phase,
        position: np.ndarray,
        velocity: np.ndarray,
        heading: np.ndarray,
        clearance: np.ndarray,
        flying: np.ndarray,
        agent_flown: np.ndarray,
        alive: int,
        d_lim: float,
        events: list[Event],
        control: list[str],
        virtual: np.ndarray | None = None,
        dt: float = 0.2,
    ) -> dict:
        """Log one tick of the true state [m, m/s, rad]; returns the tick's metrics row.

        flying: (n,) not crashed nor landed; agent_flown: flying under agent or hover control
        (clearance is a margin of flight: a landing approaches the terrain on purpose);
        virtual: (n,) the virtual heading each UAV moves along [rad], NaN where none; dt: since the last tick [s]."""
        m = tick_metrics(
            position[flying], velocity[flying], heading[flying], clearance[flying], d_lim,
            None if virtual is None else virtual[flying],
        )  # fmt: skip
        m["alive"] = alive
        who = tuple(np.nonzero(flying)[0])
        centre = (m["centre_x"], m["centre_y"])
        prev = self._prev
        m["centre_speed"] = (
            math.hypot(centre[0] - prev[1][0], centre[1] - prev[1][1]) / dt
            if prev is not None and prev[0] == who and dt > 0
            else math.nan
        )
        self._prev = (who, centre) if who else None
        if np.any(agent_flown):
            m["min_clearance"] = float(np.min(clearance[agent_flown]))
        m = {
            "t": round(t, 6),
            **m,
            "phase": phase.name.lower(),
            "events": ";".join(f"{e.kind}:{e.detail}".replace(",", " ") for e in events),
        }
        acc = self.acc
        if phase in (Phase.HOVER, Phase.FLOCK):
            if m["alive"] > 1:
                acc.min_pair = min(acc.min_pair, m["min_pair_distance"])
            if m["alive"] > 0:
                acc.min_clearance = min(acc.min_clearance, m["min_clearance"])
        if phase == Phase.FLOCK:
            acc.add_flocking(t, m, position, heading, flying, centre if who else None)
        acc.last = m
        self._write(t, m, position, heading, control)
        return m

    def _write(self, t: float, m: dict, position: np.ndarray, heading: np.ndarray, control: list[str]) -> None:
        """The tick's metrics.csv row and its trajectory.csv rows (one per UAV) [s, m, rad]."""
        if self._csv is not None and self._traj is not None:
            self._csv.writerow(_fmt(m[c]) for c in METRIC_COLUMNS)
            for i in range(len(heading)):
                p = position[i]
                self._traj.writerow((f"{t:.3f}", i, f"{p[0]:.3f}", f"{p[1]:.3f}", f"{p[2]:.3f}", f"{heading[i]:.4f}", control[i]))
            self._files[1].flush()  # one write per tick, not a 64 kB block a SIGKILL would lose

    def close(self) -> None:
        for f in self._files:
            f.close()
        self._files = []
        self._csv = self._traj = None


class AgeHistogram:
    """Ages [s] of the neighbour data agents hold, binned at 10 ms up to the 2 s they keep it."""

    BIN_S, MAX_S = 0.01, 2.0

    def __init__(self):
        self.counts = np.zeros(int(round(self.MAX_S / self.BIN_S)) + 1, dtype=np.int64)
        self.total = 0.0
        self.n = 0

    def add(self, ages: np.ndarray) -> None:
        a = ages[(ages >= -1e-9) & (ages <= self.MAX_S + 1e-9)]
        if a.size:
            np.add.at(self.counts, np.minimum((np.maximum(a, 0.0) / self.BIN_S + 1e-6).astype(int), len(self.counts) - 1), 1)
            self.total += float(a.sum())
            self.n += a.size

    def mean(self) -> float | None:
        return round(self.total / self.n, 4) if self.n else None

    def percentile(self, q: float) -> float | None:
        if not self.n:
            return None
        k = int(np.searchsorted(np.cumsum(self.counts), q / 100.0 * self.n))
        return round(k * self.BIN_S, 4)


def _fmt(v):
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.6g}"
    return v


def rounded(v: float | None, nd: int = 6) -> float | None:
    """``v`` rounded for the summary; None for a missing or non-finite value."""
    if v is None or not math.isfinite(v):
        return None
    return round(float(v), nd)
