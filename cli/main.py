"""The zswarm command line: ``run``, and the three process roles ``router``, ``world``, ``agent``."""

from __future__ import annotations

import dataclasses
import json
import os
import secrets
import signal
import sys
import time
from pathlib import Path

import click

from zswarm.agent.flocking import MODES, FlockingParams
from zswarm.cli.scenario import PACES, ScenarioError, resolve

#: CLI spelling of each FlockingParams field (λ is ``lam`` in Python, ``--lambda`` here).
FLOCKING_OPTIONS = {
    "b_s": ("--b-s", "forward bias B_s [m per tick]"),
    "kappa1": ("--kappa1", "gain κ1 on p_x"),
    "kappa2": ("--kappa2", "gain κ2 on p_y (heading)"),
    "kappa3": ("--kappa3", "gain κ3 on p_z (altitude)"),
    "alpha": ("--alpha", "Lennard-Jones exponent α"),
    "epsilon": ("--epsilon", "Lennard-Jones well depth ε"),
    "d_des": ("--d-des", "desired inter-UAV distance d_des [m]"),
    "lam": ("--lambda", "perception limit λ (d_lim = λ·d_des)"),
    "gamma": ("--gamma", "heading smoothing γ in [0, 1)"),
    "h_limit": ("--h-limit", "minimum height above ground [m]"),
    "d_lim": ("--d-lim", "perception limit [m]"),
}


def _flocking_options(f):
    defaults = FlockingParams()
    for name in reversed([fl.name for fl in dataclasses.fields(FlockingParams)]):
        flag, text = FLOCKING_OPTIONS[name]
        default = getattr(defaults, name) if name != "d_lim" else None
        extra = ["--lam"] if name == "lam" else []
        f = click.option(flag, *extra, name, type=float, default=None,
                         help=f"{text} (default {default if default is not None else 'λ·d_des'})")(f)
    return f


@click.group(context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100})
@click.version_option(package_name="zswarm")
def cli():
    """zswarm: a multi-process UAV swarm emulator over Eclipse Zenoh.

    A PyBullet world process flies N quadrotors over a desert; each UAV's flocking
    controller (Amorim et al., JINT 2024) is its own OS process; they talk only over
    Zenoh. Start with:  zswarm run -n 9 --seed 1
    """


@cli.command()
@click.option("-n", "--agents", type=click.IntRange(1, 1000), default=9, show_default=True, help="number of UAVs (one agent process each)")
@click.option("--duration", type=click.FloatRange(0, min_open=True), default=160.0, show_default=True, help="flocking time after the hover [s]")
@click.option("--seed", type=click.IntRange(0), default=1, show_default=True, help="seed for terrain and start layout")
@click.option("--mode", type=click.Choice(MODES), default="3d", show_default=True, help="3d flocking, or 2d (θ = π/2, hold altitude)")
@click.option("--pace", type=click.Choice(PACES), default="lockstep", show_default=True, help="lockstep: deterministic, as fast as possible; realtime: wall-clock physics")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None, help="run folder (default: a new folder under runs/)")
@click.option("--hover", type=click.FloatRange(0), default=10.0, show_default=True, help="hover after take-off, before flocking [s]")
@click.option("--dune-height", type=click.FloatRange(0, 50), default=2.5, show_default=True, help="highest dune [m]")
@click.option("--tick-timeout", type=click.FloatRange(0.05), default=2.0, show_default=True, help="lockstep: how long the world waits for an agent each tick [s]")
@click.option("-q", "--quiet", is_flag=True, help="no progress output")
@_flocking_options
def run(agents, duration, seed, mode, pace, out, hover, dune_height, tick_timeout, quiet, **flocking):
    """Fly a swarm: router + world + N agent processes, then print the summary.

    Writes scenario.json, metrics.csv (as it goes), summary.json and logs/ (one file per
    process) in the run folder. Exit code 0 when the run completed, 1 when a process
    failed, 2 for bad input, 130 when interrupted.
    """
    overrides = {
        "agents": agents, "seed": seed, "mode": mode, "pace": pace, "duration_s": duration,
        "hover_s": hover, "terrain": {"dune_height_m": dune_height},
        "lockstep": {"tick_timeout_s": tick_timeout},
        "flocking": {k: v for k, v in flocking.items() if v is not None},
    }
    try:
        sc = resolve(overrides)
    except ScenarioError as e:
        raise click.UsageError(str(e)) from None
    sc["run_id"] = f"r{secrets.token_hex(4)}"
    out_dir = out or _new_run_dir(agents, seed)
    if out_dir.exists() and any(out_dir.iterdir()):
        raise click.UsageError(f"run folder {out_dir} exists and is not empty")
    out_dir.mkdir(parents=True, exist_ok=True)

    from zswarm.cli.launcher import Launcher  # import late: --help stays fast

    launcher = Launcher(sc, out_dir, quiet=quiet)
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        rc = launcher.run()
    except KeyboardInterrupt:
        click.echo("\ninterrupted: stopping every process", err=True)
        rc = 130
    finally:
        launcher.stop_all()
        signal.signal(signal.SIGTERM, previous)
    sys.exit(rc)


def _raise_interrupt(*_):
    raise KeyboardInterrupt


def _new_run_dir(agents: int, seed: int) -> Path:
    base = Path("runs") / f"{time.strftime('%Y%m%d-%H%M%S')}-n{agents}-s{seed}"
    path, k = base, 1
    while path.exists():
        k += 1
        path = base.with_name(f"{base.name}-{k}")
    return path


@cli.command()
@click.option("--listen", default="tcp/127.0.0.1:7447", show_default=True, help="endpoint to listen on")
def router(listen):
    """Run a Zenoh router (multicast scouting off) on one explicit endpoint."""
    from zswarm.cli.router import main as router_main

    sys.exit(router_main(listen))


@cli.command()
@click.option("--scenario", "scenario_path", type=click.Path(exists=True, dir_okay=False, path_type=Path), required=True, help="resolved scenario.json")
@click.option("--connect", required=True, help="router endpoint, e.g. tcp/127.0.0.1:7447")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True, help="run folder for metrics.csv and summary.json")
def world(scenario_path, connect, out):
    """Run the world process: terrain, quadrotors, flight stack, radio medium, metrics."""
    from zswarm.world.node import main as world_main

    sys.exit(world_main(scenario_path, connect, out))


@cli.command()
@click.option("--id", "agent_id", type=click.IntRange(0), required=True, help="this UAV's id, 0..N-1")
@click.option("--scenario", "scenario_path", type=click.Path(exists=True, dir_okay=False, path_type=Path), required=True, help="resolved scenario.json")
@click.option("--connect", required=True, help="router endpoint, e.g. tcp/127.0.0.1:7447")
def agent(agent_id, scenario_path, connect):
    """Run one UAV's agent process: sensors in, flocking reference out."""
    from zswarm.agent.node import main as agent_main

    sys.exit(agent_main(agent_id, scenario_path, connect))


def main(argv=None) -> None:
    """Entry point: click errors become one line on stderr and exit code 2."""
    try:
        rc = cli.main(args=argv, prog_name="zswarm", standalone_mode=False)
    except click.exceptions.Abort:
        click.echo("zswarm: aborted", err=True)
        sys.exit(130)
    except click.ClickException as e:
        click.echo(f"zswarm: error: {e.format_message()}", err=True)
        sys.exit(2)
    sys.exit(rc or 0)


if __name__ == "__main__":
    main()
