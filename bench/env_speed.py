"""The learning env's speed: agent-steps per second in process and over the process graph,
beside the flight's own cost, measured in one run (the machine is shared: compare ratios).

    python bench/env_speed.py                        # 9 UAVs, 200 steps, 2 rounds
    python bench/env_speed.py --against 39a21d0      # and the env of that commit, in process
    python bench/env_speed.py --agents 3 --steps 50 --rounds 1 --variants flight,in-process

Each round, alternating:

* ``flight``: the env's scenario (lockstep, aligned instants, no recording) flown in this
  process by the world core with the built-in law (``zswarm.launch.inprocess``), the same
  number of flocking ticks: what the flight itself costs, with no env;
* ``in process``: ``SwarmParallelEnv(in_process=True)``, random actions, the same ticks
  (``reset`` excluded: take-off and hover are not steps);
* ``process graph``: ``SwarmParallelEnv()`` (one agent process per UAV), the same;
* with ``--against REV``: ``... at REV``, the env/ package of git revision REV (exported
  beside this run as a package of its own, on today's world, brain and launcher; its agents
  load their RemotePolicy from it), in process and over the process graph, the same.

Wall time and CPU time (this process's; none for the process graph, whose processes' CPU
includes their start-up); agent-steps/s = UAVs x steps / wall time; ``vs flight``: the wall
time per tick of the flight over that of the variant (1.0: the env costs nothing beyond the
flight). The machine, Python and library versions go on the first line.
"""

from __future__ import annotations

import argparse
import atexit
import importlib
import os
import platform
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from zswarm import Scenario
from zswarm.env import SwarmParallelEnv
from zswarm.launch.inprocess import run_inprocess


def _cpu() -> float:
    """CPU seconds of this process and of its children that have exited."""
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def flight(sc: Scenario, steps: int) -> tuple[float, float]:
    """Wall and CPU seconds of ``steps`` flocking ticks of the flight alone."""
    marks: dict[str, float] = {}

    def on_tick(core, link, row):
        if "wall" not in marks and core.phase.name == "FLOCK":
            marks.update(wall=time.perf_counter(), cpu=_cpu(), t=core.t)

    probe = SwarmParallelEnv(sc, in_process=True)  # the env's own version of the scenario
    env_sc = probe.scenario
    core, _ = run_inprocess(env_sc, until_s=_first_instant(env_sc) + steps / env_sc.control_hz, on_tick=on_tick)
    return time.perf_counter() - marks["wall"], _cpu() - marks["cpu"]


def _first_instant(sc: Scenario) -> float:
    env = SwarmParallelEnv(sc, in_process=True)
    _, infos = env.reset(seed=sc.seed)
    env.close()
    return float(next(iter(infos.values()))["t"])


def env_at(rev: str):
    """``SwarmParallelEnv`` as git revision ``rev`` wrote it: its env/ exported as a package
    of its own (``zswarm.env.`` imports pointed at it)."""
    root = Path(__file__).resolve().parent.parent
    where = Path(tempfile.mkdtemp(prefix="zswarm-env-at-"))
    atexit.register(shutil.rmtree, where, True)
    name = f"env_at_{rev}"
    (where / name).mkdir()
    files = subprocess.run(
        ["git", "-C", str(root), "ls-tree", "--name-only", rev, "env/"], capture_output=True, text=True, check=True
    )
    for path in files.stdout.split():
        if path.endswith(".py"):
            text = subprocess.run(
                ["git", "-C", str(root), "show", f"{rev}:{path}"], capture_output=True, text=True, check=True
            ).stdout
            (where / name / Path(path).name).write_text(
                text.replace("zswarm.env.", f"{name}.").replace("from zswarm.env import", f"from {name} import")
            )
    sys.path.insert(0, str(where))
    os.environ["PYTHONPATH"] = os.pathsep.join([str(where), *filter(None, [os.environ.get("PYTHONPATH")])])  # its agents
    return importlib.import_module(f"{name}.parallel").SwarmParallelEnv


def episode(sc: Scenario, in_process: bool, steps: int, env_class=SwarmParallelEnv) -> tuple[float, float | None, int]:
    """Wall and CPU seconds of ``steps`` random steps, and the agent-steps taken."""
    env = env_class(sc, in_process=in_process, max_steps=steps)
    env.reset(seed=sc.seed)
    rng = np.random.default_rng(sc.seed)
    space = env.action_space(env.possible_agents[0])
    actions = [rng.uniform(space.low, space.high, size=(sc.agents, 4)).astype(np.float32) for _ in range(steps)]
    agent_steps = 0
    c0, t0 = _cpu(), time.perf_counter()
    for a in actions:
        agent_steps += len(env.agents)
        env.step({u: a[i] for i, u in enumerate(env.possible_agents) if u in env.agents})
        if not env.agents:
            break
    wall, cpu = time.perf_counter() - t0, _cpu() - c0
    env.close()
    return wall, cpu if in_process else None, agent_steps


def machine() -> str:
    cpu = "unknown CPU"
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    from importlib.metadata import version

    libs = ", ".join(f"{name} {version(name)}" for name in ("numpy", "pybullet", "eclipse-zenoh", "pettingzoo"))
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, {libs}; load average {os.getloadavg()[0]:.2f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agents", type=int, default=9)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--variants", default="flight,in-process,graph", help="which of flight, in-process, graph (comma-separated)")
    ap.add_argument("--against", metavar="REV", help="also the env of this git revision")
    a = ap.parse_args()
    old = env_at(a.against) if a.against else None
    sc = Scenario.load(None, agents=a.agents, hover_s=1.0, seed=a.seed, duration_s=60.0 + a.steps / 5.0)
    print(machine())
    want = set(a.variants.split(","))
    rows = []
    for r in range(a.rounds):
        fw = None
        if "flight" in want:
            fw, fc = flight(sc, a.steps)
            rows.append((r + 1, "flight", a.agents * a.steps, fw, fc, fw))
        for env_class, at in ((SwarmParallelEnv, ""), (old, f" at {a.against}")):
            for label, key, in_process in (("in process", "in-process", True), ("process graph", "graph", False)):
                if env_class is None or key not in want:
                    continue
                w, c, n = episode(sc, in_process, a.steps, env_class)
                rows.append((r + 1, label + at, n, w, c, fw))
    print(f"\n{a.agents} UAVs, {a.steps} steps per variant, load average {os.getloadavg()[0]:.2f} at the end\n")
    print("| round | variant | agent-steps | wall s | CPU s | steps/s | agent-steps/s | vs flight |")
    print("|---:|---|---:|---:|---:|---:|---:|---:|")
    for r, label, n, w, c, fw in rows:
        steps = n / a.agents
        cpu = "–" if c is None else f"{c:.2f}"
        versus = "–" if fw is None else f"{fw / w * steps / a.steps:.2f}"
        print(f"| {r} | {label} | {n} | {w:.2f} | {cpu} | {steps / w:.1f} | {n / w:.0f} | {versus} |")


if __name__ == "__main__":
    main()
