"""The zswarm command line: ``run``, and the three process roles ``router``, ``world``, ``agent``."""

from __future__ import annotations

import json
import secrets
import signal
import subprocess
import sys
import time
from pathlib import Path

import click
import msgspec

from zswarm.cli.flags import Sources, _csv_floats, _groups, tree_options
from zswarm.cli.processes import die_with_parent, free_port, signal_group
from zswarm.scenario import ScenarioError


@click.group(context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100})
@click.version_option(package_name="zswarm")
def cli():
    """zswarm: a multi-process UAV swarm emulator over Eclipse Zenoh.

    A PyBullet world process flies N quadrotors over a desert; each UAV's flocking
    controller (Amorim et al., JINT 2024) is its own OS process; they talk only over
    Zenoh. Start with:  zswarm run -n 9 --seed 1
    """


@cli.command()
@click.argument("scenario_file", required=False, type=click.Path(dir_okay=False, path_type=Path))
@click.option("--seeds", type=click.IntRange(1, 1000), default=None, help="run K seeds (--seed, --seed+1, ...) and tabulate them")
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="run folder  [default: a new folder under runs/]",
)
@click.option(
    "--wifi-burst",
    default=None,
    metavar="PE,PX[,LB[,LG]]",
    help="Gilbert–Elliott: P(good→bad), P(bad→good), loss when bad (1), when good (0)",
)
@click.option("--wifi-partition", default=None, metavar="0,1|2,3", help="radio groups that cannot hear each other")
@click.option("--uvdar-cameras", type=click.IntRange(1, 16), default=None, help="cameras evenly spaced in yaw  [default: 2]")
@click.option(
    "--set",
    "sets",
    multiple=True,
    metavar="SECTION.KEY=VALUE",
    help="any scenario setting, e.g. --set wifi.loss=0.2 (repeatable; applied after the other flags; see zswarm schema)",
)
@click.option("--report", "make_report", is_flag=True, help="write report.md and PNG figures at the end")
@click.option("--view", is_flag=True, help="stream live to the rerun viewer (the web viewer on 127.0.0.1 without a display)")
@click.option("--no-record", is_flag=True, help="do not write recording.rrd")
@click.option(
    "--fault",
    "faults",
    multiple=True,
    metavar='"t=30 kill agent=3"',
    help="a scripted fault (repeatable; added to the file's [[faults]]); see the README",
)
@click.option("-q", "--quiet", is_flag=True, help="no progress output")
@tree_options
def run(
    scenario_file,
    seeds,
    out,
    wifi_burst,
    wifi_partition,
    uvdar_cameras,
    sets,
    make_report,
    view,
    no_record,
    faults,
    quiet,
    **tree,
):
    """Fly a swarm: router + world + N agent processes, then print the summary.

    SCENARIO_FILE (optional, TOML, see scenarios/) sets everything a run takes; flags
    override it, and --set overrides both. Writes scenario.json, metrics.csv (as it goes),
    summary.json and logs/ (one file per process) in the run folder; with --seeds K, one
    folder per seed and a table (seeds.md, seeds.csv). Exit code 0 when every run
    completed, 1 when a process failed, 2 for bad input, 130 when interrupted.
    """
    try:
        src = Sources(scenario_file)
        src.tree_flags(tree)
        if wifi_burst is not None:
            b = _csv_floats(wifi_burst, "--wifi-burst", (2, 4))
            src.flag("--wifi-burst", "wifi.burst", dict(zip(("p_enter", "p_exit", "loss_bad", "loss_good"), b)))
        if wifi_partition is not None:
            src.flag("--wifi-partition", "wifi.partitions", _groups(wifi_partition, "--wifi-partition"))
        if uvdar_cameras is not None:
            src.flag("--uvdar-cameras", "uvdar.cameras_deg", [90.0 + 360.0 * k / uvdar_cameras for k in range(uvdar_cameras)])
        if no_record:
            src.flag("--no-record", "record", False)
        src.sets(sets)
        src.faults(faults)
        sc = src.resolve()
        runs = [sc] if seeds is None else [src.resolve(seed=sc.seed + k) for k in range(seeds)]
    except ScenarioError as e:
        raise click.UsageError(str(e)) from None
    out_dir = out or _new_run_dir(sc.agents, sc.seed, sc.name or None)
    if out_dir.exists() and any(out_dir.iterdir()):
        raise click.UsageError(f"run folder {out_dir} exists and is not empty")
    out_dir.mkdir(parents=True, exist_ok=True)

    from zswarm.cli.launcher import Launcher  # import late: --help stays fast
    from zswarm.cli.seeds import write_table

    viewer = _start_live_viewer() if view else None
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    rc, done = 0, []
    try:
        for k, one in enumerate(runs):
            one = msgspec.structs.replace(
                one, run_id=f"r{secrets.token_hex(4)}", view_url=viewer[1] if viewer is not None else None
            )
            folder = out_dir if seeds is None else out_dir / f"seed-{one.seed}"
            if seeds is not None:
                click.echo(f"== seed {one.seed} ({k + 1} of {seeds}) -> {folder}")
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
            pass
        finally:
            _stop_group(viewer[0])
    sys.exit(rc)


@cli.command()
@click.option(
    "-o", "--output", type=click.Path(dir_okay=False, path_type=Path), default=None, help="write it to a file instead of stdout"
)
def schema(output):
    """Print the JSON Schema of a scenario file (every setting, its default, unit and range)."""
    from zswarm.scenario import schema as scenario_schema

    text = json.dumps(scenario_schema(), indent=2, ensure_ascii=False) + "\n"
    if output is None:
        click.echo(text, nl=False)
    else:
        output.write_text(text)


def _start_live_viewer():
    """Start a viewer waiting for the live stream: (process, gRPC url for the world)."""
    import subprocess

    from zswarm.cli import viewer as v

    try:
        v.disable_analytics()
        web = not v.has_display()
        web_port, grpc_port = free_port(), free_port()

        proc = subprocess.Popen(
            v.viewer_command(None, web, web_port, grpc_port),
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
            preexec_fn=die_with_parent,
        )
    except v.ViewerError as e:
        raise click.UsageError(str(e)) from None
    if web:
        click.echo(f"live view: {v.web_url(web_port, grpc_port)}")
    time.sleep(1.0)  # let it bind before the world connects
    return proc, v.grpc_sink_url(grpc_port)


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
        web_port, grpc_port = port or free_port(), free_port()
        cmd = v.viewer_command(rrd, web, web_port, grpc_port)
    except v.ViewerError as e:
        raise click.UsageError(str(e)) from None
    if web:
        click.echo(
            f"web viewer: {v.web_url(web_port, grpc_port)}  (Ctrl-C to stop)",
        )
    # the viewer dies with us (SIGTERM, Ctrl-C; SIGKILL through the parent-death signal).
    # `python -m rerun` starts the viewer binary as its own child: it runs in a process
    # group of its own, and the whole group goes, or the binary outlives us
    proc = subprocess.Popen(
        cmd,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
        preexec_fn=die_with_parent,
    )
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        sys.exit(proc.wait())
    except KeyboardInterrupt:
        _stop_group(proc)
        sys.exit(130)
    finally:
        _stop_group(proc)
        signal.signal(signal.SIGTERM, previous)


def _stop_group(proc: subprocess.Popen) -> None:
    """SIGTERM the child's process group, SIGKILL what is left after 10 s."""
    signal_group(proc, signal.SIGTERM)
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        pass
    signal_group(proc, signal.SIGKILL)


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


@cli.command(hidden=True)
@click.option("--connect", required=True, help="router endpoint, e.g. tcp/127.0.0.1:7447")
@click.option("--run", "run_id", required=True, help="run id")
def watch(connect, run_id):
    """Print a run's liveliness changes, one line each (+ agent 3, - world 0); the launcher reads them."""
    from zswarm.cli.readiness import watch as watch_main

    sys.exit(watch_main(connect, run_id))


@cli.command()
@click.option(
    "--scenario",
    "scenario_path",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    required=True,
    help="resolved scenario.json",
)
@click.option("--connect", required=True, help="router endpoint, e.g. tcp/127.0.0.1:7447")
@click.option(
    "--out", type=click.Path(file_okay=False, path_type=Path), required=True, help="run folder for metrics.csv and summary.json"
)
@click.option(
    "--record",
    "record_path",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="where to write the world's record  [default: OUT/summary.json]",
)
def world(scenario_path, connect, out, record_path):
    """Run the world process: terrain, quadrotors, flight stack, radio medium, metrics."""
    from zswarm.world.node import main as world_main

    sys.exit(world_main(scenario_path, connect, out, record_path))


@cli.command()
@click.option("--id", "agent_id", type=click.IntRange(0), required=True, help="this UAV's id, 0..N-1")
@click.option(
    "--scenario",
    "scenario_path",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    required=True,
    help="resolved scenario.json",
)
@click.option("--connect", required=True, help="router endpoint, e.g. tcp/127.0.0.1:7447")
@click.option(
    "--record",
    "record_path",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="write an exit record (JSON: reject counts, max RSS) here",
)
def agent(agent_id, scenario_path, connect, record_path):
    """Run one UAV's agent process: sensors in, flocking reference out."""
    from zswarm.agent.node import main as agent_main

    sys.exit(agent_main(agent_id, scenario_path, connect, record_path))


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
