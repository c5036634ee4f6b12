"""Benchmarks: physics cost per UAV (in-process) and end-to-end runs (real processes).

    python bench/bench_swarm.py physics        # µs per physics step vs N, no networking
    python bench/bench_swarm.py run [N ...]    # zswarm run -n N --seed 1 (lockstep, 160 s)
    python bench/bench_swarm.py kernels [N ...]  # µs per step, NumPy against the compiled path (needs Numba)
    python bench/bench_swarm.py flights [N ...]  # whole in-process flights (seed 6, 20 s), both paths alternating

Prints a markdown table; copy it into bench/RESULTS.md with the machine it ran on.
"""

from __future__ import annotations

import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from zswarm.results.reader import read_summary_dict


def _swarm(ter, n: int, path: str | None = None):
    """A swarm of ``n`` UAVs hovering on a 6 m grid 5 m above the dunes ``ter``, each with a
    goal 5 m ahead; ``path``: the per-step path (ZSWARM_WORLD_KERNELS), None: as set."""
    import os

    from zswarm.world.kernels import ENV
    from zswarm.world.swarm import Swarm
    from zswarm.world.terrain import height_at

    side = int(np.ceil(np.sqrt(n)))
    xy = np.stack(np.meshgrid(np.arange(side), np.arange(side)), -1).reshape(-1, 2)[:n] * 6.0
    starts = np.column_stack([xy, height_at(ter, xy) + 5.0])
    if path is not None:
        os.environ[ENV] = path
    sw = Swarm(ter, starts, np.zeros(n))
    sw.rpm[:] = np.sqrt(sw.af.mass * 9.81 / 4 / sw.af.kf)
    sw.set_goals(slice(None), starts + [5.0, 0.0, 0.0], np.zeros(n))
    return sw


def physics(ns=(9, 50, 100, 300), seconds=5.0) -> None:
    from zswarm.world.terrain import generate_dunes, height_at

    ter = generate_dunes(1)
    print("| UAVs | µs per physics step | µs per UAV-step | × real time at 100 Hz |")
    print("|---:|---:|---:|---:|")
    for n in ns:
        sw = _swarm(ter, n)
        steps = int(seconds / sw.dt)
        t0 = time.perf_counter()
        for _ in range(steps):
            sw.step(height_at(ter, sw.state.position[:, :2]))
        dt = (time.perf_counter() - t0) / steps
        sw.close()
        print(f"| {n} | {dt * 1e6:.0f} | {dt * 1e6 / n:.1f} | {0.01 / dt:.1f} |")


def kernels(ns=(9, 100), seconds=3.0, rounds=5) -> None:
    """The two per-step paths (ZSWARM_WORLD_KERNELS) side by side in this process: a swarm
    each, stepped in alternating blocks of ``seconds`` simulated, ``rounds`` times; the
    world's own work is the step minus Bullet's ``stepSimulation``, in wall time and in this
    thread's CPU time (which a loaded machine disturbs less). Medians of the rounds."""
    import os
    import statistics

    from zswarm.world.kernels import ENV
    from zswarm.world.terrain import generate_dunes, height_at

    ter = generate_dunes(1)
    print(
        "| UAVs | path | µs per physics step | of it stepSimulation | world's own work µs | own work vs numpy "
        "| own work, thread CPU µs |"
    )
    print("|---:|---|---:|---:|---:|---:|---:|")
    for n in ns:
        swarms, spent = {}, {}
        for path in ("numpy", "numba"):
            sw = _swarm(ter, n, path)
            t0 = time.perf_counter()
            sw.step(height_at(ter, sw.state.position[:, :2]))  # the first call compiles or loads the cache
            print(f"<!-- N = {n}, {path}: first step {time.perf_counter() - t0:.3f} s -->")
            swarms[path], spent[path] = sw, {"step": [], "bullet": [], "cpu": []}
        steps = int(seconds / 0.01)
        for _ in range(rounds):
            for path, sw in swarms.items():
                os.environ[ENV] = path  # the height look-up follows the variable
                bullet = [0.0, 0.0]
                inner = sw.scene.step

                def timed(inner=inner, bullet=bullet):
                    t, c = time.perf_counter(), time.thread_time()
                    inner()
                    bullet[0] += time.perf_counter() - t
                    bullet[1] += time.thread_time() - c

                sw.scene.step = timed
                t0, c0 = time.perf_counter(), time.thread_time()
                for _ in range(steps):
                    sw.step(height_at(ter, sw.state.position[:, :2]))
                spent[path]["step"].append((time.perf_counter() - t0) / steps)
                spent[path]["bullet"].append(bullet[0] / steps)
                spent[path]["cpu"].append((time.thread_time() - c0 - bullet[1]) / steps)
                sw.scene.step = inner
        os.environ.pop(ENV, None)
        own_ref = None
        for path, sw in swarms.items():
            step, bullet = statistics.median(spent[path]["step"]), statistics.median(spent[path]["bullet"])
            own = step - bullet
            own_ref = own_ref or own
            cpu = statistics.median(spent[path]["cpu"])
            print(
                f"| {n} | {path} | {step * 1e6:.0f} | {bullet * 1e6:.0f} | {own * 1e6:.0f} | {own / own_ref:.2f} | {cpu * 1e6:.0f} |"
            )
            sw.close()


def flights(ns=(9,), rounds=3) -> None:
    """The default scenario (seed 6, 20 s of flocking, no record) flown with every brain in
    process (``launch/inprocess.py``) on both paths, alternating, ``rounds`` times: the
    flight loop's wall time and ``Swarm.step``'s share of it. Medians of the rounds; the
    order μ̄ must be the same on both (the same bits)."""
    import os
    import statistics

    from zswarm.config import Scenario
    from zswarm.launch.inprocess import run_inprocess
    from zswarm.world.kernels import ENV
    from zswarm.world.swarm import Swarm

    spent = {"step": 0.0, "n": 0}
    inner = Swarm.step

    def timed(self, *a, **k):
        t = time.perf_counter()
        out = inner(self, *a, **k)
        spent["step"] += time.perf_counter() - t
        spent["n"] += 1
        return out

    Swarm.step = timed  # type: ignore[method-assign]
    print("| UAVs | path | flight loop s (median) | Swarm.step µs per step | loop vs numpy | Swarm.step vs numpy | order μ̄ |")
    print("|---:|---|---:|---:|---:|---:|---:|")
    for n in ns:
        sc = Scenario.load(None, agents=n, seed=6, duration_s=20.0, record=False)
        rows: dict[str, list] = {"numpy": [], "numba": []}
        for _ in range(rounds):
            for path in rows:
                os.environ[ENV] = path
                spent.update(step=0.0, n=0)
                _, s = run_inprocess(sc)
                rows[path].append((s.wall_time_s, spent["step"] / spent["n"], s.order_steady_state))
        os.environ.pop(ENV, None)
        ref = None
        for path, r in rows.items():
            loop, step = statistics.median(x[0] for x in r), statistics.median(x[1] for x in r)
            ref = ref or (loop, step)
            print(f"| {n} | {path} | {loop:.2f} | {step * 1e6:.0f} | {loop / ref[0]:.2f} | {step / ref[1]:.2f} | {r[0][2]:.6f} |")
    Swarm.step = inner  # type: ignore[method-assign]


def runs(ns=(9,)) -> None:
    print(
        "| UAVs | sim s | wall s (world loop) | launcher wall s | real-time factor | order μ̄ | world max RSS MB | agent max RSS MB |"
    )
    print("|---:|---:|---:|---:|---:|---:|---:|---:|")
    for n in ns:
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "run"
            t0 = time.monotonic()
            res = subprocess.run(
                [sys.executable, "-m", "zswarm.cli.main", "run", "-n", str(n), "--seed", "1", "--out", str(out), "-q"],
                capture_output=True,
                text=True,
            )
            wall = time.monotonic() - t0
            if res.returncode != 0:
                print(f"| {n} | run failed: {res.stderr.strip()[-200:]} |")
                continue
            s = read_summary_dict(out / "summary.json")
            rss = list((s.get("agent_max_rss_mb") or {}).values())  # from each agent's exit record
            print(
                f"| {n} | {s['sim_time_s']:.0f} | {s['wall_time_s']:.1f} | {wall:.1f} | {s['real_time_factor']:.1f} | "
                f"{s['order_steady_state']:.4f} | {s['world_max_rss_mb']:.0f} | {max(rss) if rss else float('nan'):.0f} |"
            )


if __name__ == "__main__":
    print(f"<!-- {platform.node()} {platform.processor() or platform.machine()}, python {platform.python_version()} -->")
    what = sys.argv[1] if len(sys.argv) > 1 else "physics"
    if what == "physics":
        physics()
    elif what == "kernels":
        kernels(tuple(int(a) for a in sys.argv[2:]) or (9, 100))
    elif what == "flights":
        flights(tuple(int(a) for a in sys.argv[2:]) or (9,))
    else:
        runs(tuple(int(a) for a in sys.argv[2:]) or (9,))
