"""What the MPC tracker's collision avoidance (world/avoidance.py) costs the world per
simulated second, alone, at N = 9, 100 and 300 UAVs on a 6 m lattice-like spread with
goals 0.3 m ahead (as the flocking law sends them), 100 physics steps per second.

    python bench/avoidance.py
"""

from __future__ import annotations

import time

import numpy as np

from zswarm.config import TrackerParams
from zswarm.world.avoidance import Avoidance
from zswarm.world.flightstack import ConstrainedTracker


def cost_ms_per_sim_s(n: int, seconds: float = 3.0) -> tuple[float, int]:
    rng = np.random.default_rng(1)
    p = np.column_stack([rng.uniform(0, 6 * np.sqrt(n), (n, 2)), np.full(n, 5.0)])
    lim = TrackerParams()
    tr = ConstrainedTracker(p, np.zeros(n), lim)
    tr.set_goal(slice(None), p + [0.3, 0.0, 0.0], np.zeros(n))
    a = Avoidance(n, lim, range_m=100.0, loss=0.0, seed=1)
    flying = np.ones(n, dtype=bool)
    steps = int(seconds * 100)
    t0 = time.perf_counter()
    for k in range(steps):
        a.update(k * 0.01, 0.01, tr, flying)
    return (time.perf_counter() - t0) / seconds * 1e3, int(a._near_i.size)


def main() -> None:
    print("| N | avoidance [ms per simulated s] | pairs kept between publications |")
    print("|---:|---:|---:|")
    for n in (9, 100, 300):
        ms, pairs = cost_ms_per_sim_s(n)
        print(f"| {n} | {ms:.1f} | {pairs} |")


if __name__ == "__main__":
    main()
