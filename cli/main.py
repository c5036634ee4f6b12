"""The zswarm command line: ``run``, and the three process roles ``router``, ``world``, ``agent``."""

from __future__ import annotations

import dataclasses
import secrets
import signal
import sys
import time
from pathlib import Path

import click

from zswarm.agent.flocking import MODES, FlockingParams
from zswarm.cli.scenario import PACES, SENSING, ScenarioError, resolve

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


def _csv_floats(text: str, name: str, count: tuple[int, int]) -> list[float]:
    try:
        vals = [float(x) for x in text.split(",")]
    except ValueError:
        raise click.BadParameter(f"expected comma-separated numbers, got {text!r}", param_hint=name) from None
    if not count[0] <= len(vals) <= count[1]:
        raise click.BadParameter(f"expected {count[0]} to {count[1]} numbers, got {len(vals)}", param_hint=name)
    return vals


def _partition(text: str) -> list[list[int]]:
    try:
        return [[int(i) for i in g.split(",") if i.strip()] for g in text.split("|")]
    except ValueError:
        raise click.BadParameter(f"expected groups like 0,1,2|3,4, got {text!r}", param_hint="--wifi-partition") from None


@cli.command()
@click.argument("scenario_file", required=False, type=click.Path(dir_okay=False, path_type=Path))
@click.option("-n", "--agents", type=click.IntRange(1, 1000), default=None, help="number of UAVs, one agent process each  [default: 9]")
@click.option("--duration", type=click.FloatRange(0, min_open=True), default=None, help="flocking time after the hover [s]  [default: 160]")
@click.option("--seed", type=click.IntRange(0), default=None, help="seed of every random source  [default: 1]")
@click.option("--seeds", type=click.IntRange(1, 1000), default=None, help="run K seeds (--seed, --seed+1, ...) and tabulate them")
@click.option("--mode", type=click.Choice(MODES), default=None, help="3d, or 2d (θ = π/2, hold altitude)  [default: 3d; 2d with uvdar]")
@click.option("--pace", type=click.Choice(PACES), default=None, help="lockstep: deterministic, as fast as possible; realtime: wall-clock  [default: lockstep]")
@click.option("--sensing", type=click.Choice(SENSING), default=None, help="gnss: GNSS + Wi-Fi; uvdar: UVDAR only, no radio  [default: gnss]")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None, help="run folder  [default: a new folder under runs/]")
@click.option("--hover", type=click.FloatRange(0), default=None, help="hover after take-off, before flocking [s]  [default: 10]")
@click.option("--dune-height", type=click.FloatRange(0, 50), default=None, help="highest dune [m]  [default: 2.5]")
@click.option("--gnss-sigma", type=click.FloatRange(0), default=None, help="independent per-receiver GNSS error σ per axis [m]; 0: relative positions exact  [default: 0.3]")
@click.option("--gnss-common-sigma", type=click.FloatRange(0), default=None, help="common-mode GNSS error σ per axis [m]  [default: 1.5]")
@click.option("--wind", type=click.FloatRange(0, 30), default=None, help="mean wind [m/s], gusts scale with it; 0: no wind  [default: 2.5]")
@click.option("--wifi-delay", type=click.FloatRange(0), default=None, metavar="MS", help="fixed radio delay [ms]  [default: 0]")
@click.option("--wifi-jitter", type=click.FloatRange(0), default=None, metavar="MS", help="σ of the normal delay jitter [ms]  [default: 0]")
@click.option("--wifi-loss", type=click.FloatRange(0, 1), default=None, metavar="P", help="Bernoulli loss probability  [default: 0]")
@click.option("--wifi-range", type=click.FloatRange(0, min_open=True), default=None, metavar="M", help="hard range cut-off [m]  [default: 100]")
@click.option("--wifi-distance-loss", type=click.FloatRange(0), default=None, metavar="M", help="loss (d / M)²; 0: off  [default: 80]")
@click.option("--wifi-burst", default=None, metavar="PE,PX[,LB[,LG]]", help="Gilbert–Elliott: P(good→bad), P(bad→good), loss when bad (1), when good (0)")
@click.option("--wifi-partition", default=None, metavar="0,1|2,3", help="radio groups that cannot hear each other")
@click.option("--uvdar-range", type=click.FloatRange(0, min_open=True), default=None, metavar="M", help="UVDAR maximum range [m]  [default: 15]")
@click.option("--uvdar-range-noise", type=click.FloatRange(0), default=None, metavar="X", help="scale on UVDAR's geometric range noise  [default: 1]")
@click.option("--uvdar-cameras", type=click.IntRange(1, 6), default=None, help="cameras evenly spaced in yaw  [default: 2]")
@click.option("--tick-timeout", type=click.FloatRange(0.05), default=None, help="lockstep: how long the world waits for an agent each tick [s]  [default: 2]")
@click.option("--report", "make_report", is_flag=True, help="write report.md and PNG figures at the end")
@click.option("--view", is_flag=True, help="stream live to the rerun viewer (the web viewer on 127.0.0.1 without a display)")
@click.option("--no-record", is_flag=True, help="do not write recording.rrd")
@click.option("--fault", "faults", multiple=True, metavar='"t=30 kill agent=3"', help="a scripted fault (repeatable; added to the file's [[faults]]); see the README")
@click.option("-q", "--quiet", is_flag=True, help="no progress output")
@_flocking_options
def run(scenario_file, agents, duration, seed, seeds, mode, pace, sensing, out, hover, dune_height, gnss_sigma,
        gnss_common_sigma, wind, wifi_delay, wifi_jitter, wifi_loss, wifi_range, wifi_distance_loss, wifi_burst,
        wifi_partition, uvdar_range, uvdar_range_noise, uvdar_cameras, tick_timeout, make_report, view, no_record,
        faults, quiet, **flocking):
    """Fly a swarm: router + world + N agent processes, then print the summary.

    SCENARIO_FILE (optional, TOML, see scenarios/) sets everything a run takes; flags
    override it. Writes scenario.json, metrics.csv (as it goes), summary.json and logs/
    (one file per process) in the run folder; with --seeds K, one folder per seed and a
    table (seeds.md, seeds.csv). Exit code 0 when every run completed, 1 when a process
    failed, 2 for bad input, 130 when interrupted.
    """
    from zswarm.cli.scenario import deep_update, load_file

    flags = {
        "agents": agents, "seed": seed, "mode": mode, "pace": pace, "sensing": sensing, "duration_s": duration,
        "hover_s": hover, "terrain": {"dune_height_m": dune_height},
        "gnss": {"sigma": gnss_sigma, "common_sigma": gnss_common_sigma},
        "wind": {"speed": wind},
        "wifi": {"delay_ms": wifi_delay, "jitter_ms": wifi_jitter, "loss": wifi_loss, "range_m": wifi_range,
                 "distance_loss_ref_m": wifi_distance_loss},
        "uvdar": {"max_range": uvdar_range, "range_noise_scale": uvdar_range_noise},
        "lockstep": {"tick_timeout_s": tick_timeout},
        "flocking": dict(flocking),
    }
    if wifi_burst is not None:
        b = _csv_floats(wifi_burst, "--wifi-burst", (2, 4))
        flags["wifi"]["burst"] = dict(zip(("p_enter", "p_exit", "loss_bad", "loss_good"), b))
    if wifi_partition is not None:
        flags["wifi"]["partitions"] = _partition(wifi_partition)
    if no_record:
        flags["record"] = False
    if uvdar_cameras is not None:
        flags["uvdar"]["cameras_deg"] = [90.0 + 360.0 * k / uvdar_cameras for k in range(uvdar_cameras)]
    flags = _drop_none(flags)
    try:
        base = load_file(scenario_file) if scenario_file is not None else {}
        if faults:
            from zswarm.world.faults import FaultError, parse

            try:
                base = {**base, "faults": list(base.get("faults", [])) + [parse(f) for f in faults]}
            except FaultError as e:
                raise ScenarioError(f"--fault: {e}") from None
        sc = resolve(deep_update(base, flags))
    except ScenarioError as e:
        where = f"{scenario_file}: " if scenario_file is not None and not str(e).startswith(str(scenario_file)) else ""
        raise click.UsageError(f"{where}{e}") from None
    out_dir = out or _new_run_dir(sc["agents"], sc["seed"], sc.get("name") or None)
    if out_dir.exists() and any(out_dir.iterdir()):
        raise click.UsageError(f"run folder {out_dir} exists and is not empty")
    out_dir.mkdir(parents=True, exist_ok=True)

    from zswarm.cli.launcher import Launcher  # import late: --help stays fast
    from zswarm.cli.seeds import write_table

    viewer = _start_live_viewer() if view else None
    runs = [sc] if seeds is None else [resolve(deep_update(deep_update(base, flags), {"seed": sc["seed"] + k})) for k in range(seeds)]
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    rc, done = 0, []
    try:
        for k, one in enumerate(runs):
            one["run_id"] = f"r{secrets.token_hex(4)}"
            if viewer is not None:
                one["view_url"] = viewer[1]
            folder = out_dir if seeds is None else out_dir / f"seed-{one['seed']}"
            if seeds is not None:
                click.echo(f"== seed {one['seed']} ({k + 1} of {seeds}) -> {folder}")
            launcher = Launcher(one, folder, quiet=quiet)
            try:
                rc_one = launcher.run()
            finally:
                launcher.stop_all()
            rc = rc or rc_one
            if (folder / "summary.json").exists():
                done.append(folder)
                if make_report:
                    from zswarm.cli.report import write_report

                    click.echo(f"report: {write_report(folder)}")
    except KeyboardInterrupt:
        click.echo("\ninterrupted: stopping every process", err=True)
        rc = 130
    finally:
        signal.signal(signal.SIGTERM, previous)
    if seeds is not None and done:
        click.echo(write_table(done, out_dir))
        if make_report:
            from zswarm.cli.report import write_report

            click.echo(f"report: {write_report(out_dir)}")
    if viewer is not None:
        click.echo("the viewer keeps running; stop it with Ctrl-C" if viewer[0].poll() is None else "")
        try:
            viewer[0].wait()
        except KeyboardInterrupt:
            viewer[0].terminate()
    sys.exit(rc)


def _start_live_viewer():
    """Start a viewer waiting for the live stream: (process, gRPC url for the world)."""
    import subprocess

    from zswarm.cli import viewer as v

    try:
        v.disable_analytics()
        web = not v.has_display()
        web_port, grpc_port = v.free_port(), v.free_port()
        from zswarm.cli.launcher import _die_with_parent

        proc = subprocess.Popen(v.viewer_command(None, web, web_port, grpc_port), stdin=subprocess.DEVNULL,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
                                preexec_fn=_die_with_parent)
    except v.ViewerError as e:
        raise click.UsageError(str(e)) from None
    if web:
        click.echo(f"live view: {v.web_url(web_port, grpc_port)}")
    time.sleep(1.0)  # let it bind before the world connects
    return proc, v.grpc_sink_url(grpc_port)


def _drop_none(d: dict) -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            v = _drop_none(v)
            if v:
                out[k] = v
        elif v is not None:
            out[k] = v
    return out


def _raise_interrupt(*_):
    raise KeyboardInterrupt


def _new_run_dir(agents: int, seed: int, name: str | None = None) -> Path:
    tag = f"{name}-" if name else ""
    base = Path("runs") / f"{time.strftime('%Y%m%d-%H%M%S')}-{tag}n{agents}-s{seed}"
    path, k = base, 1
    while path.exists():
        k += 1
        path = base.with_name(f"{base.name}-{k}")
    return path


@cli.command()
@click.argument("run_dir", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option("--web", is_flag=True, help="serve the web viewer on 127.0.0.1 and print its URL")
@click.option("--port", type=click.IntRange(0, 65535), default=0, help="web viewer port (0: a free one)")
def view(run_dir, web, port):
    """Open RUN_DIR/recording.rrd in the rerun viewer (analytics off)."""
    import subprocess

    from zswarm.cli import viewer as v

    rrd = run_dir / "recording.rrd"
    if not rrd.exists():
        raise click.UsageError(f"{run_dir}: no recording.rrd")
    try:
        v.disable_analytics()
        web_port, grpc_port = port or v.free_port(), v.free_port()
        cmd = v.viewer_command(rrd, web, web_port, grpc_port)
    except v.ViewerError as e:
        raise click.UsageError(str(e)) from None
    if web:
        click.echo(f"web viewer: {v.web_url(web_port, grpc_port)}  (Ctrl-C to stop)", )
    from zswarm.cli.launcher import _die_with_parent

    # the viewer dies with us, however we die (SIGTERM, SIGKILL, Ctrl-C)
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            preexec_fn=_die_with_parent)
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        sys.exit(proc.wait())
    except KeyboardInterrupt:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
        sys.exit(130)
    finally:
        signal.signal(signal.SIGTERM, previous)


@cli.command()
@click.argument("run_dir", type=click.Path(exists=True, file_okay=False, path_type=Path))
def report(run_dir):
    """Write PNG figures like the paper's and report.md into RUN_DIR (a run, or a --seeds folder)."""
    from zswarm.cli.report import ReportError, write_report

    try:
        click.echo(write_report(run_dir))
    except ReportError as e:
        raise click.UsageError(str(e)) from None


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
