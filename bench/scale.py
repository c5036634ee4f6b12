"""Scale: hundreds of UAVs as hundreds of processes, side by side with PyFlyt, in one run.

    python bench/scale.py                       # N = 9, 100, 300, both paces, once each (about 15 min on 2 cores)
    python bench/scale.py --ns 9,25,50,100,200,300 --reps 3   # the full sweep (about an hour)
    python bench/scale.py --ns 9 --reps 1 --duration 2 --paces lockstep --no-pyflyt --no-write --no-extras   # CI smoke

For each pace (lockstep, realtime), N and repetition, ``zswarm run -n N`` on the default
scenario without its arena border (a grid of 300 UAVs at 6 m starts wider than the flown
safety area; ``--duration`` s of flocking after a 2 s hover, no recording) through the real
process graph; the medians over the repetitions go in the table. Beside them, in the same
invocation:

* **in process**: the same resolved scenario with the world core and every agent's
  brain in one process (``launch/inprocess.py``: the same world, flight stack and law, no
  agents, no Zenoh) — what process isolation is measured against;
* **PyFlyt** (jjshoots/PyFlyt 0.29, ``Aviary`` with N ``quadx`` drones, flight mode 7,
  position setpoints, no rendering) over the same simulated window. PyFlyt pins
  numpy < 2, so it runs in its own interpreter: ``--pyflyt-python`` (default
  ``bench/.pyflyt/bin/python``; create it with
  ``python -m venv bench/.pyflyt && bench/.pyflyt/bin/pip install PyFlyt==0.29.0``).
  Without it that column is skipped, and the output says so.

Also in the same invocation (unless ``--no-extras``): where each agent's CPU goes per
control instant (``agent_instant_cpu_us``: receive, decode, hear, law, encode, send, and
the whole process), lockstep again with ``control_latency_s = 0`` (the world waits at
each instant, as before the latency was modelled: what the overlap buys), and start-up
with ``--agents-start exec`` beside the default fork server, and lockstep at N = 9 and 100
on the other world path (``--kernels``: every run flies ``ZSWARM_WORLD_KERNELS=numba``, the
compiled per-step path, unless it says ``numpy``). Issue 30's targets are checked against
these numbers at the end.

Real-time factor = simulated seconds / wall seconds of the flight loop (the world loop;
PyFlyt's step loop); "whole run" adds start-up and shutdown (launch → exit). Writes
``bench/RESULTS.md`` between its ``scale`` markers and ``bench/scale.png``; every run's
summary is kept under ``--out``.
"""

from __future__ import annotations

import argparse
import datetime
import importlib.metadata as md
import importlib.util
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from zswarm.results.reader import read_scenario, read_summary_dict

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "bench"))

from fidelity import _replace_block  # noqa: E402  (the benches' one marker-block writer)

HOVER_S = 2.0

PYFLYT_SNIPPET = r"""
import json, sys, time
import numpy as np
from PyFlyt.core import Aviary
n, window = int(sys.argv[1]), float(sys.argv[2])
side = int(np.ceil(np.sqrt(n)))
xy = np.stack(np.meshgrid(np.arange(side), np.arange(side)), -1).reshape(-1, 2)[:n] * 4.0
start = np.column_stack([xy, np.full(n, 2.0)]).astype(float)
t0 = time.perf_counter()
env = Aviary(start_pos=start, start_orn=np.zeros((n, 3)), drone_type="quadx", render=False, seed=1)
env.set_mode(7)
env.set_all_setpoints(np.column_stack([xy + 5.0, np.zeros(n), np.full(n, 3.0)]))
built = time.perf_counter() - t0
steps = int(round(window / env.step_period))  # one step() is one control period (1/120 s for QuadX)
t1 = time.perf_counter()
for _ in range(steps):
    env.step()
loop = time.perf_counter() - t1
sim = float(env.elapsed_time)
env.disconnect()
print(json.dumps({"n": n, "sim_s": sim, "loop_s": loop, "build_s": built, "steps": steps}))
"""

INPROCESS_SNIPPET = r"""
import json, sys, time
from pathlib import Path
from zswarm.config import from_json
from zswarm.launch.inprocess import run_inprocess
import msgspec
sc = msgspec.structs.replace(from_json(Path(sys.argv[1]).read_bytes()), record=False)
t0 = time.perf_counter()
core, s = run_inprocess(sc)
print(json.dumps({"sim_s": s.sim_time_s, "loop_s": s.wall_time_s, "whole_s": time.perf_counter() - t0,
                  "order": s.order_steady_state, "wall": s.wall_breakdown_s, "physics_hz": sc.physics_hz}))
"""


def _median(xs):
    xs = [x for x in xs if x is not None]
    return statistics.median(xs) if xs else None


#: the world's per-step path every zswarm run of this invocation flies (--kernels)
KERNELS = {"path": "numba"}


def _env(kernels: str | None = None) -> dict:
    """The environment of a zswarm process: ZSWARM_WORLD_KERNELS set to this invocation's path."""
    return {**os.environ, "ZSWARM_WORLD_KERNELS": kernels or KERNELS["path"]}


def zswarm_run(
    n: int, pace: str, seed: int, duration: float, out: Path, extra: tuple[str, ...] = (), kernels: str | None = None
) -> dict:
    """One ``zswarm run``; returns its summary plus the bench's own wall clock."""
    args = [sys.executable, "-m", "zswarm.cli.main", "run", "-n", str(n), "--seed", str(seed), "--pace", pace]
    args += ["--duration", str(duration), "--hover", str(HOVER_S), "--no-record", "-q", "--out", str(out)]
    # no arena border: a start grid of 300 UAVs at 6 m (±51 m) is wider than the flown safety area
    args += ["--set", "lockstep.startup_timeout_s=900", "--set", "arena.polygon_m=[]", *extra]
    shutil.rmtree(out, ignore_errors=True)  # an earlier invocation's folder: never read its summary
    t0 = time.monotonic()
    res = subprocess.run(args, capture_output=True, text=True, env=_env(kernels))
    whole = time.monotonic() - t0
    if not (out / "summary.json").exists():
        return {"failed": (res.stderr or res.stdout).strip().splitlines()[-1:] or ["no summary"], "whole_s": whole}
    s = read_summary_dict(out / "summary.json")
    s["whole_s"] = whole
    s["physics_hz"] = read_scenario(out / "scenario.json").physics_hz
    s["rc"] = res.returncode
    return s


def inprocess(scenario_json: Path) -> dict:
    res = subprocess.run(
        [sys.executable, "-c", INPROCESS_SNIPPET, str(scenario_json)], capture_output=True, text=True, env=_env()
    )
    if res.returncode != 0:
        return {"failed": res.stderr.strip().splitlines()[-1:]}
    return json.loads(res.stdout.strip().splitlines()[-1])


def pyflyt(python: str, n: int, window: float, reps: int = 3) -> dict:
    """PyFlyt's Aviary over ``window`` s, ``reps`` times: the run of median step-loop time
    (its ``loops`` lists all of them)."""
    runs = []
    for _ in range(reps):
        res = subprocess.run([python, "-c", PYFLYT_SNIPPET, str(n), str(window)], capture_output=True, text=True)
        if res.returncode != 0:
            return {"failed": res.stderr.strip().splitlines()[-1:]}
        runs.append(json.loads(res.stdout.strip().splitlines()[-1]))
    runs.sort(key=lambda r: r["loop_s"])
    return {**runs[len(runs) // 2], "loops": [round(r["loop_s"], 2) for r in runs]}


def row_of(runs: list[dict]) -> dict:
    """Medians over repetitions of what the table shows."""
    ok = [r for r in runs if "failed" not in r]
    out: dict = {"runs": len(runs), "ok": len(ok), "failed": [r["failed"] for r in runs if "failed" in r]}
    if not ok:
        return out
    rss = [sorted((r.get("agent_max_rss_mb") or {}).values()) for r in ok]
    cpu = [sorted((r.get("agent_cpu_s") or {}).values()) for r in ok]
    pss = [sorted((r.get("agent_pss_mb") or {}).values()) for r in ok]
    uss = [sorted((r.get("agent_uss_mb") or {}).values()) for r in ok]
    out.update(
        sim_s=_median([r["sim_time_s"] for r in ok]),
        loop_s=_median([r["wall_time_s"] for r in ok]),
        whole_s=_median([r["whole_s"] for r in ok]),
        rtf=_median([r["sim_time_s"] / r["wall_time_s"] if r["wall_time_s"] else None for r in ok]),
        rtf_whole=_median([r["sim_time_s"] / r["whole_s"] for r in ok]),
        late=_median([r.get("late_ticks") for r in ok]),
        late_frac=_median([r["late_ticks"] / r["control_instants"] if r.get("control_instants") else None for r in ok]),
        startup_s=_median([r.get("startup_s") for r in ok]),
        rss_med=_median([statistics.median(x) for x in rss if x]),
        rss_max=max((x[-1] for x in rss if x), default=None),
        pss_med=_median([statistics.median(x) for x in pss if x]),
        uss_med=_median([statistics.median(x) for x in uss if x]),
        world_rss=_median([r.get("world_max_rss_mb") for r in ok]),
        world_cpu=_median([r.get("world_cpu_s") for r in ok]),
        agent_cpu=_median([statistics.median(x) for x in cpu if x]),
        p50=_median([r.get("reference_latency_p50_ms") for r in ok]),
        p99=_median([r.get("reference_latency_p99_ms") for r in ok]),
        waiting=_median([(r.get("wall_breakdown_s") or {}).get("waiting_for_agents_s") for r in ok]),
        physics=_median([(r.get("wall_breakdown_s") or {}).get("physics_s") for r in ok]),
        order=_median([r["order_steady_state"] for r in ok]),
        complete=sum(1 for r in ok if r.get("complete")),
        behind=_median([r.get("realtime_behind_s") for r in ok]),
        records=min(len(r.get("agent_cpu_s") or {}) for r in ok),
        kernels=sorted({str(r.get("world_kernels")) for r in ok}),
        step_us=_median([_step_us(r) for r in ok]),
        instant={k: _median([(r.get("agent_instant_cpu_us") or {}).get(k) for r in ok]) for k in INSTANT_PARTS},
    )
    return out


def _step_us(s: dict) -> float | None:
    """The world's own work per physics step [µs]: ``wall_breakdown_s.physics_s`` (its loop
    minus waiting for agents: physics, flight stack, sensing, radio, metrics) over the steps
    flown (sim time × physics_hz)."""
    own = (s.get("wall_breakdown_s") or s.get("wall") or {}).get("physics_s")
    sim, hz = s.get("sim_time_s") or s.get("sim_s"), s.get("physics_hz")
    return 1e6 * own / (sim * hz) if own and sim and hz else None


#: the parts of ``agent_instant_cpu_us`` (zswarm.agent.costs.PARTS, and the whole process)
INSTANT_PARTS = ("receive", "decode", "hear", "law", "encode", "send", "process")


def instant_table(results: dict) -> list[str]:
    """Where each agent's CPU goes per control instant (medians over agents, then runs)."""
    lines = [
        "| pace | N | " + " | ".join(INSTANT_PARTS) + " | process − parts |",
        "|---|---:|" + "---:|" * (len(INSTANT_PARTS) + 1),
    ]
    for key in sorted(results, key=lambda k: (k.split(":")[0], int(k.split(":")[1]))):
        pace, n = key.split(":")
        inst = results[key]["row"].get("instant") or {}
        if inst.get("process") is None:
            continue
        rest = inst["process"] - sum(inst[k] or 0 for k in INSTANT_PARTS[:-1])
        lines.append(f"| {pace} | {n} | " + " | ".join(fmt(inst[k], 0) for k in INSTANT_PARTS) + f" | {fmt(rest, 0)} |")
    return lines


def fmt(v, nd=1, pct=False):
    if v is None:
        return ""
    if pct:
        return f"{100 * v:.2f} %"
    return f"{v:.{nd}f}"


def table(results: dict, pyflyt_rows: dict, pyflyt_note: str) -> list[str]:
    lines = [
        "| pace | N | runs ok | flight wall s | real-time factor (flight) | whole run s (RTF) | late ticks | start-up s |"
        " agent RSS MB median / max | agent PSS / USS MB | world RSS MB | CPU s world / agent median | latency p50 / p99 ms |"
        " in process: RTF | isolation cost |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for key in sorted(results, key=lambda k: (k.split(":")[0], int(k.split(":")[1]))):
        pace, n = key.split(":")
        r = results[key]
        row, ip = r["row"], r.get("inprocess") or {}
        if not row.get("ok"):
            lines.append(f"| {pace} | {n} | 0 of {row['runs']} | failed: {row['failed'][0]} |" + " |" * 11)
            continue
        ip_rtf = ip["sim_s"] / ip["loop_s"] if ip.get("loop_s") else None
        cost = row["loop_s"] / ip["loop_s"] - 1 if ip.get("loop_s") and pace == "lockstep" else None
        lines.append(
            f"| {pace} | {n} | {row['ok']} of {row['runs']} | {fmt(row['loop_s'])} | {fmt(row['rtf'], 2)} | "
            f"{fmt(row['whole_s'])} ({fmt(row['rtf_whole'], 2)}) | {fmt(row['late'], 0)} ({fmt(row['late_frac'], pct=True)}) | "
            f"{fmt(row['startup_s'])} | {fmt(row['rss_med'])} / {fmt(row['rss_max'])} | {fmt(row['pss_med'])} / {fmt(row['uss_med'])} | "
            f"{fmt(row['world_rss'], 0)} | "
            f"{fmt(row['world_cpu'])} / {fmt(row['agent_cpu'], 2)} | {fmt(row['p50'], 2)} / {fmt(row['p99'], 2)} | "
            f"{fmt(ip_rtf, 2) if pace == 'lockstep' else ''} | {fmt(cost, pct=True) if cost is not None else ''} |"
        )
    lines += ["", "PyFlyt (same window, same invocation): " + pyflyt_note, ""]
    if pyflyt_rows:
        lines += ["| PyFlyt drones | sim s | step-loop wall s | real-time factor | build s |", "|---:|---:|---:|---:|---:|"]
        for n, p in sorted(pyflyt_rows.items(), key=lambda kv: int(kv[0])):
            if "failed" in p:
                lines.append(f"| {n} | failed: {p['failed']} | | | |")
            else:
                lines.append(
                    f"| {n} | {p['sim_s']:.1f} | {p['loop_s']:.1f} | {p['sim_s'] / p['loop_s']:.3f} | {p['build_s']:.1f} |"
                )
        lines.append("")
        lockstep = {int(k.split(":")[1]): v["row"] for k, v in results.items() if k.startswith("lockstep:")}
        for n_z, n_p in ((9, 10), (100, 100)):
            p = pyflyt_rows.get(str(n_p))
            z = lockstep.get(n_z)
            if p and "failed" not in p and z and z.get("rtf"):
                ratio = z["rtf"] / (p["sim_s"] / p["loop_s"])
                lines.append(f"- zswarm N = {n_z} lockstep vs PyFlyt N = {n_p}: **{ratio:.1f}×** PyFlyt's real-time factor.")
    return lines


def limits_table(results: dict) -> list[str]:
    """Where the world's flight loop goes (its own clock, ``wall_breakdown_s``): stepping the
    world (physics, flight stack, sensors, radio, metrics) against waiting for the agents'
    answers; beside it the same flight in process, where "waiting" is the brains' own work."""
    lines = [
        "| pace | N | world loop s | world's own work s (share) | own work per physics step µs |"
        " waiting for agents s (share) | in process: world s / brains s (µs per step) |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for key in sorted(results, key=lambda k: (k.split(":")[0], int(k.split(":")[1]))):
        pace, n = key.split(":")
        row, ip = results[key]["row"], results[key].get("inprocess") or {}
        if not row.get("ok") or row.get("physics") is None or row.get("waiting") is None:
            continue
        loop = row["physics"] + row["waiting"]
        w = ip.get("wall") or {}
        ip_step = fmt(_step_us(ip), 0)
        inproc = f"{fmt(w.get('physics_s'))} / {fmt(w.get('waiting_for_agents_s'))} ({ip_step})" if w else ""
        lines.append(
            f"| {pace} | {n} | {fmt(loop)} | {fmt(row['physics'])} ({fmt(row['physics'] / loop, pct=True)}) | "
            f"{fmt(row.get('step_us'), 0)} | "
            f"{fmt(row['waiting'])} ({fmt(row['waiting'] / loop, pct=True)}) | {inproc} |"
        )
    return lines if len(lines) > 2 else []


def extras_lines(results: dict, extras: dict) -> list[str]:
    out = []
    for key, row in sorted(extras.items()):
        kind, n = key.split(":")
        base = results.get(f"lockstep:{n}", {}).get("row", {})
        if kind == "latency0" and row.get("rtf") and base.get("rtf"):
            out.append(
                f"- N = {n} lockstep with `control_latency_s = 0` (the world waits at each instant): real-time factor "
                f"{row['rtf']:.2f} against {base['rtf']:.2f} with the default 0.01 s ({base['rtf'] / row['rtf']:.2f}×)."
            )
        if kind in ("numpy", "numba") and row.get("rtf") and base.get("rtf"):
            out.append(
                f"- N = {n} lockstep with `ZSWARM_WORLD_KERNELS={kind}`: real-time factor {row['rtf']:.2f} against "
                f"{base['rtf']:.2f} on this invocation's path; the world's own work {fmt(row.get('step_us'), 0)} µs per "
                f"physics step against {fmt(base.get('step_us'), 0)}."
            )
        if kind == "exec" and row.get("startup_s") is not None and base.get("startup_s") is not None:
            out.append(
                f"- N = {n} start-up with `--agents-start exec`: {row['startup_s']:.1f} s against {base['startup_s']:.1f} s "
                f"with the fork server; agent USS {fmt(row.get('uss_med'))} against {fmt(base.get('uss_med'))} MB."
            )
    return out


#: issue 30's targets (bench/RESULTS.md, *Scale*): what each row checks
AGENT_USS_MB = 20.0
STEP_US_N9 = 300.0


def targets(results: dict, extras: dict, pyflyt_rows: dict) -> list[str]:
    """Issue 30's targets against this invocation's numbers (a target this invocation did not
    measure says so)."""

    def pf(n):
        p = pyflyt_rows.get(str(n))
        return p["sim_s"] / p["loop_s"] if p and "failed" not in p else None

    def row(key):
        return results.get(key, {}).get("row", {})

    def line(what: str, value, ok, show) -> str:
        shown = show(value) if value is not None else "not measured"
        return f"| {what} | {shown} | {'yes' if value is not None and ok(value) else 'no'} |"

    lines = ["| target | measured | met? |", "|---|---|---|"]
    for n_z, n_p, goal in ((9, 10, 10.0), (100, 100, 12.0)):
        z, p = row(f"lockstep:{n_z}").get("rtf"), pf(n_p)
        ratio = z / p if z and p else None
        lines.append(
            line(f"N = {n_z} lockstep ≥ {goal:.0f}× PyFlyt N = {n_p}", ratio, lambda v, g=goal: v >= g,
                 lambda v, z=z, p=p: f"{z:.2f} / {p:.3f} = {v:.1f}×")
        )  # fmt: skip
    ip, z = results.get("lockstep:100", {}).get("inprocess") or {}, row("lockstep:100")
    cost = z["loop_s"] / ip["loop_s"] - 1 if ip.get("loop_s") and z.get("loop_s") else None
    lines.append(line("process isolation ≤ 60 % at N = 100", cost, lambda v: v <= 0.6, lambda v: f"{100 * v:.0f} %"))
    rt = row("realtime:300")
    lines += [
        line("N = 300 real time: RTF ≥ 0.98", rt.get("rtf"), lambda v: v >= 0.98, lambda v: f"{v:.2f}"),
        line("N = 300 real time: ≤ 1 % late instants", rt.get("late_frac"), lambda v: v <= 0.01, lambda v: fmt(v, pct=True)),
        line("N = 300 real time: reference latency p99 ≤ 20 ms", rt.get("p99"), lambda v: v <= 20, lambda v: f"{v:.1f} ms"),
        line("N = 300 real time: all 300 agents' records", rt.get("records"), lambda v: v >= 300, lambda v: f"{v} of 300"),
    ]
    for pace in ("realtime", "lockstep"):
        up = row(f"{pace}:300").get("startup_s")
        lines.append(line(f"300 agents up ≤ 15 s ({pace} run)", up, lambda v: v <= 15, lambda v: f"{v:.1f} s"))
    ip300 = results.get("lockstep:300", {}).get("inprocess") or {}
    rtf300 = ip300["sim_s"] / ip300["loop_s"] if ip300.get("loop_s") else None
    lines.append(line("the world alone (every brain in process) at N = 300 ≥ 3× real time", rtf300, lambda v: v >= 3,
                      lambda v: f"{v:.2f}×"))  # fmt: skip
    ip9 = results.get("lockstep:9", {}).get("inprocess") or {}
    for what, v in (("in process", _step_us(ip9)), ("world process, lockstep", row("lockstep:9").get("step_us"))):
        lines.append(line(f"world own work per physics step at N = 9 ≤ 0.3 ms ({what})", v, lambda x: x <= STEP_US_N9,
                          lambda x: f"{x / 1000:.3f} ms"))  # fmt: skip
    uss = [row(k).get("uss_med") for k in results if row(k).get("uss_med") is not None]
    lines.append(line("agent USS ≤ 20 MB (largest median over the rows)", max(uss) if uss else None,
                      lambda v: v <= AGENT_USS_MB, lambda v: f"{v:.1f} MB"))  # fmt: skip
    return lines


def plot(results: dict, pyflyt_rows: dict, path: Path) -> bool:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for pace, style in (("lockstep", "o-"), ("realtime", "s--")):
        pts = sorted(
            (int(k.split(":")[1]), v["row"]["rtf"]) for k, v in results.items() if k.startswith(pace) and v["row"].get("rtf")
        )
        if pts:
            ax.plot(*zip(*pts), style, label=f"zswarm, {pace} (processes)")
    ip = sorted(
        (int(k.split(":")[1]), v["inprocess"]["sim_s"] / v["inprocess"]["loop_s"])
        for k, v in results.items()
        if k.startswith("lockstep") and (v.get("inprocess") or {}).get("loop_s")
    )
    if ip:
        ax.plot(*zip(*ip), "^:", label="zswarm, law in process")
    pf = sorted((int(n), p["sim_s"] / p["loop_s"]) for n, p in pyflyt_rows.items() if "failed" not in p)
    if pf:
        ax.plot(*zip(*pf), "kx-", label="PyFlyt 0.29 Aviary")
    ax.axhline(1.0, color="grey", lw=0.8)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("UAVs")
    ax.set_ylabel("real-time factor (flight loop)")
    ax.legend(fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return True


def provenance() -> str:
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT, capture_output=True, text=True)
    if dirty.stdout.strip():
        commit += " (with uncommitted changes)"
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    vers = ", ".join(f"{p} {md.version(p)}" for p in ("eclipse-zenoh", "pybullet", "numpy"))
    return (
        f"commit `{commit}`, {datetime.date.today()}; {cpu}, {os.cpu_count()} cores, Python {platform.python_version()}; {vers}"
    )


def _relative(arg: str) -> str:
    """A command-line argument as a reader can type it: a path inside the repository relative
    to it, any other absolute path as a placeholder (a reader's machine has neither)."""
    p = Path(arg)
    if not p.is_absolute():
        return arg
    try:
        return str(p.resolve().relative_to(ROOT))
    except ValueError:
        return "OUT"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ns", default="9,100,300", help="swarm sizes (default 9,100,300)")
    ap.add_argument("--paces", default="lockstep,realtime", help="paces (default lockstep,realtime)")
    ap.add_argument("--reps", type=int, default=1, help="repetitions per size and pace (default 1; medians)")
    ap.add_argument("--no-extras", action="store_true", help="skip the latency-0 and exec start-up runs")
    ap.add_argument("--duration", type=float, default=20.0, help="flocking seconds after the 2 s hover (default 20)")
    ap.add_argument("--pyflyt-ns", default="10,100", help="PyFlyt sizes (default 10,100)")
    ap.add_argument("--pyflyt-python", default=str(ROOT / "bench" / ".pyflyt" / "bin" / "python"))
    ap.add_argument("--pyflyt-reps", type=int, default=3, help="PyFlyt runs per size (default 3; the median)")
    ap.add_argument("--no-pyflyt", action="store_true", help="skip PyFlyt")
    ap.add_argument(
        "--kernels", choices=("numpy", "numba"), default="numba" if importlib.util.find_spec("numba") else "numpy",
        help="the world's per-step path of every run (ZSWARM_WORLD_KERNELS; default numba, the compiled one, where installed)",
    )  # fmt: skip
    ap.add_argument("--no-inprocess", action="store_true", help="skip the in-process reference")
    ap.add_argument("--out", type=Path, default=Path(tempfile.gettempdir()) / "zswarm-scale", help="run folders and results")
    ap.add_argument("--no-write", action="store_true", help="print the table; do not touch bench/RESULTS.md")
    a = ap.parse_args()
    a.out.mkdir(parents=True, exist_ok=True)
    KERNELS["path"] = a.kernels
    t_start = time.monotonic()
    prov = provenance()  # the tree as it was measured, before this bench writes its own files
    results: dict = {}
    for pace in a.paces.split(","):
        for n in (int(x) for x in a.ns.split(",")):
            runs = []
            for rep in range(1, a.reps + 1):
                folder = a.out / f"{pace}-n{n}-rep{rep}"
                s = zswarm_run(n, pace, rep, a.duration, folder)
                runs.append(s)
                print(
                    f"{pace} N={n} rep {rep}: "
                    + (
                        f"failed ({s['failed']})"
                        if "failed" in s
                        else f"flight {s['wall_time_s']:.1f} s, whole {s['whole_s']:.1f} s, late {s.get('late_ticks')}, "
                        f"start-up {s.get('startup_s')} s"
                    ),
                    flush=True,
                )
            entry: dict = {"row": row_of(runs)}
            if pace == "lockstep" and not a.no_inprocess and (a.out / f"{pace}-n{n}-rep1" / "scenario.json").exists():
                entry["inprocess"] = inprocess(a.out / f"{pace}-n{n}-rep1" / "scenario.json")
                print(f"  in process N={n}: {entry['inprocess']}", flush=True)
            results[f"{pace}:{n}"] = entry
    extras: dict = {}
    ns = [int(x) for x in a.ns.split(",")]
    if not a.no_extras:
        # lockstep with no latency: the world waits at every instant (what overlapping buys)
        for n in [n for n in ns if n in (9, 100)]:
            s = zswarm_run(n, "lockstep", 1, a.duration, a.out / f"latency0-n{n}", ("--set", "control_latency_s=0"))
            extras[f"latency0:{n}"] = row_of([s])
            print(f"lockstep N={n} control_latency_s=0: {extras[f'latency0:{n}'].get('rtf')}", flush=True)
        # the other world path (the NumPy reference when this invocation flies Numba): what compiling bought
        other = "numpy" if KERNELS["path"] == "numba" else "numba"
        for n in [n for n in ns if n in (9, 100)]:
            s = zswarm_run(n, "lockstep", 1, a.duration, a.out / f"{other}-n{n}", kernels=other)
            extras[f"{other}:{n}"] = row_of([s])
            print(f"lockstep N={n} ZSWARM_WORLD_KERNELS={other}: {extras[f'{other}:{n}'].get('rtf')}", flush=True)
        # start-up by exec (a fresh interpreter per agent) against the fork server (N = 100: at
        # 300 it took 67 s in earlier invocations, a minute of bench for a known answer)
        for n in [n for n in ns if n == 100]:
            s = zswarm_run(n, "lockstep", 1, 1.0, a.out / f"exec-n{n}", ("--agents-start", "exec"))
            extras[f"exec:{n}"] = row_of([s])
            print(f"exec start-up N={n}: {extras[f'exec:{n}'].get('startup_s')} s", flush=True)
    pyflyt_rows: dict = {}
    window = a.duration + HOVER_S + 5.0  # about what a zswarm run simulates (take-off included)
    if a.no_pyflyt:
        note = "skipped (--no-pyflyt)."
    elif not Path(a.pyflyt_python).exists():
        note = f"skipped: no PyFlyt interpreter at {a.pyflyt_python} (see the docstring of bench/scale.py)."
    else:
        note = (
            f"{window:.0f} s simulated per size, `{Path(a.pyflyt_python).name} -c` with PyFlyt 0.29.0, "
            f"the median of {a.pyflyt_reps} runs (step-loop times of all: `loops` in results.json)."
        )
        for n in (int(x) for x in a.pyflyt_ns.split(",")):
            pyflyt_rows[str(n)] = pyflyt(a.pyflyt_python, n, window, a.pyflyt_reps)
            print(f"PyFlyt N={n}: {pyflyt_rows[str(n)]}", flush=True)
    (a.out / "results.json").write_text(json.dumps({"results": results, "extras": extras, "pyflyt": pyflyt_rows}, indent=1))
    cmd = "python bench/scale.py " + " ".join(_relative(a) for a in sys.argv[1:])
    lines = [
        f"Measured with `{cmd.strip()}`: {prov}. "
        f"The world's per-step path `ZSWARM_WORLD_KERNELS={a.kernels}`. "
        f"Default scenario (GNSS + Wi-Fi, 3D) without the arena border (300 UAVs start wider than it), "
        f"{a.duration:.0f} s of flocking after a {HOVER_S:.0f} s hover, no recording; "
        f"medians of {a.reps} repetitions (seeds 1–{a.reps}). This invocation took {(time.monotonic() - t_start) / 60:.0f} minutes.",
        "",
        *table(results, pyflyt_rows, note),
        "",
        "Where an agent's CPU goes per control instant [µs of CPU; `agent_instant_cpu_us`, median over agents]: "
        "the parts are the callback thread's, `process` is every thread of the process from its first instant to its exit.",
        "",
        *instant_table(results),
        "",
        *extras_lines(results, extras),
        "",
        *targets(results, extras, pyflyt_rows),
        "",
        "Where the world's flight loop goes [s of its wall clock; `wall_breakdown_s`] (realtime: waiting is pacing):",
        "",
        *limits_table(results),
    ]
    text = "\n".join(lines)
    print(text)
    if a.no_write:
        return 0 if all(v["row"].get("ok") for v in results.values()) else 1
    png = ROOT / "bench" / "scale.png"
    if plot(results, pyflyt_rows, png):
        text += "\n\n![real-time factor against N](scale.png)\n"
    res_md = ROOT / "bench" / "RESULTS.md"
    doc = res_md.read_text() if res_md.exists() else "# Benchmark results\n"
    begin, end = "<!-- scale:begin -->", "<!-- scale:end -->"
    if begin in doc and end in doc:
        _replace_block(res_md, "scale", text + "\n")
    else:
        res_md.write_text(doc.rstrip() + f"\n\n## Scale\n\n{begin}\n{text}\n{end}\n")
    # docs/results.md: the headline, the targets and where the rest is
    summary = "\n".join(
        [
            f"`{cmd.strip()}`: {prov}; {a.duration:.0f} s of flocking after a {HOVER_S:.0f} s hover, "
            f"N = {a.ns.replace(',', ', ')}, {a.reps} run(s) each. The whole table, the CPU split per instant "
            "and the plot are in `bench/RESULTS.md`.",
            "",
            *targets(results, extras, pyflyt_rows),
            "",
            *extras_lines(results, extras),
            "",
            "Where the world's flight loop goes [s of its wall clock; `wall_breakdown_s`] (realtime: waiting is pacing):",
            "",
            *limits_table(results),
        ]
    )
    # docs/results.md: the headline block; the README: the targets
    headline = f"`{cmd.strip()}`: {prov}."
    for md_path, text_md in (
        (ROOT / "docs" / "results.md", summary),
        (ROOT / "README.md", "\n".join([headline, "", *targets(results, extras, pyflyt_rows)])),
    ):
        if md_path.exists() and begin in (doc := md_path.read_text()) and end in doc:
            _replace_block(md_path, "scale", text_md + "\n")
    print(f"wrote {res_md}, {png} and the scale blocks of docs/results.md and README.md")
    return 0 if all(v["row"].get("ok") for v in results.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
