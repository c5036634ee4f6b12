"""The zswarm command line: ``run``, and the three process roles ``router``, ``world``, ``agent``."""

from __future__ import annotations

import functools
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
from zswarm.config import ScenarioError
from zswarm.launch.console import echo
from zswarm.launch.options import Ros2Options, RunOptions
from zswarm.launch.processes import free_port, signal_group


@click.group(context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100})
@click.option(
    "--version",
    is_flag=True,
    expose_value=False,
    is_eager=True,
    callback=lambda ctx, _param, value: _print_version(ctx) if value else None,
    help="print the zswarm version, git commit, library versions and the machine, and exit",
)
def cli():
    """zswarm: a multi-process UAV swarm emulator over Eclipse Zenoh.

    A PyBullet world process flies N quadrotors over a desert; each UAV's flocking
    controller (Amorim et al., JINT 2024) is its own OS process; they talk only over
    Zenoh. Start with:  zswarm run -n 9 --seed 1
    """


def _print_version(ctx: click.Context) -> None:
    from zswarm.provenance import format_provenance

    echo(format_provenance())
    ctx.exit()


def scenario_options(f):
    """What sets a scenario, shared by ``run`` and ``scenario``: the file, the flags of the
    tree, the few hand-made flags, --set and --fault."""
    f = tree_options(f)
    f = click.option(
        "--fault",
        "faults",
        multiple=True,
        metavar='"t=30 kill agent=3"',
        help="a scripted fault (repeatable; added to the file's [[faults]]); see docs/usage.md",
    )(f)
    f = click.option("--no-record", is_flag=True, help="do not write recording.rrd")(f)
    f = click.option(
        "--set",
        "sets",
        multiple=True,
        metavar="SECTION.KEY=VALUE",
        help="any scenario setting, e.g. --set wifi.loss=0.2 (repeatable; applied after the other flags; see zswarm schema)",
    )(f)
    f = click.option(
        "--uvdar-cameras",
        type=click.IntRange(1, 16),
        default=None,
        help="N cameras evenly spaced in yaw from +90° (2: ±90°)  [default: the scenario's; desert-uvdar: 2 at ±70°]",
    )(f)
    f = click.option("--wifi-partition", default=None, metavar="0,1|2,3", help="radio groups that cannot hear each other")(f)
    f = click.option(
        "--wifi-burst",
        default=None,
        metavar="PE,PX[,LB[,LG]]",
        help="Gilbert–Elliott: P(good→bad), P(bad→good), loss when bad (1), when good (0)",
    )(f)
    return click.argument("scenario_file", required=False, type=click.Path(dir_okay=False, path_type=Path))(f)


def _sources(scenario_file, wifi_burst, wifi_partition, uvdar_cameras, sets, no_record, faults, tree) -> Sources:
    """The scenario's sources in their order (file < flags < --set), checked; ScenarioError on bad input."""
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
    return src


@cli.command()
@click.option("--seeds", type=click.IntRange(1, 1000), default=None, help="run K seeds (--seed, --seed+1, ...) and tabulate them")
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="run folder, new or empty  [default: a new folder under runs/]",
)
@click.option(
    "--overwrite",
    is_flag=True,
    help="replace the run that --out holds (refused for a folder that is not a zswarm run's: no summary.json, scenario.json with logs/, seeds.csv or seed-N/)",
)
@click.option("--report", "make_report", is_flag=True, help="write report.md and PNG figures at the end")
@click.option("--view", is_flag=True, help="stream live to the rerun viewer (the web viewer on 127.0.0.1 without a display)")
@click.option("-q", "--quiet", is_flag=True, help="no progress output")
@click.option(
    "--auth",
    is_flag=True,
    help="per-process credentials; the router authenticates every session and lets each process use only its own keys (see docs/usage.md)",
)
@click.option("--tls", is_flag=True, help="tls/ endpoints: a throw-away CA and router certificate, every link encrypted")
@click.option(
    "--agents-start",
    type=click.Choice(["fork", "exec"]),
    default="fork",
    show_default=True,
    help="fork: agents forked from one process that imported their code once (seconds for hundreds); exec: each agent its own interpreter",
)
@click.option("--ros2", "ros2", is_flag=True, help="start the ROS 2 bridge beside the world (zswarm ros2; docs/ros2.md)")
@click.option("--ros2-domain", type=click.IntRange(0, 232), default=0, show_default=True, help="ROS_DOMAIN_ID of the bridge")
@click.option(
    "--ros2-control",
    default=None,
    metavar="I,J,...",
    help="these UAVs take their reference from ROS 2 (/uav<i>/cmd_reference) instead of their agent",
)
@click.option("--ros2-belief", is_flag=True, help="/uav<i>/odom is the agent's GNSS fix, not the truth")
@click.option(
    "--ros2-connect",
    multiple=True,
    help="the ROS side's router (rmw_zenohd), repeatable  [default: the run's own router]",
)
@click.option(
    "--ros2-strict-publishers",
    is_flag=True,
    help="relay only commands from publishers in the ROS graph with rmw_zenoh's GIDs and rising sequence numbers",
)
@scenario_options
def run(
    scenario_file,
    seeds,
    out,
    overwrite,
    auth,
    tls,
    agents_start,
    ros2,
    ros2_domain,
    ros2_control,
    ros2_belief,
    ros2_connect,
    ros2_strict_publishers,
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

    SCENARIO_FILE (optional: TOML, see scenarios/, or a scenario.json that zswarm wrote)
    sets everything a run takes; flags override it, and --set overrides both. Writes
    scenario.json, metrics.csv (as it goes), summary.json and logs/ (one file per process)
    in the run folder (new or empty; --overwrite replaces a run's); with --seeds K, one
    folder per seed and a table (seeds.md, seeds.csv). Exit code 0 when every run
    completed, 1 when a process failed, 2 for bad input (a missing extra too), 130 when
    interrupted.
    """
    from zswarm.launch import api  # import late: --help stays fast

    bridge = _ros2_options(ros2, ros2_domain, ros2_control, ros2_belief, ros2_connect, ros2_strict_publishers)
    try:
        sc = _sources(scenario_file, wifi_burst, wifi_partition, uvdar_cameras, sets, no_record, faults, tree).resolve()
        if bridge is not None and bridge.control:
            sc = sc.replace(external_control=bridge.control)
        options = RunOptions(
            sc, seeds=None if seeds is None else tuple(range(sc.seed, sc.seed + seeds)), out=out, overwrite=overwrite,
            quiet=quiet, report=make_report, view=view, auth=auth, tls=tls, agents_start=agents_start, ros2=bridge,
        )  # fmt: skip
        options = api.ready(options)  # what the flags need, before anything is made or flown
    except ScenarioError as e:
        raise click.UsageError(str(e)) from None
    except OSError as e:  # --out under /proc, on a read-only disk, in a folder of another user
        raise click.UsageError(f"--out {out}: cannot make the run folder: {e.strerror or e}") from None
    sys.exit(_fly(options))


def _fly(options: RunOptions) -> int:
    """Fly ``options`` (ready: :func:`zswarm.launch.api.ready`) as ``zswarm run`` does: the
    live viewer (``--view``), SIGTERM taken as an interrupt, one run or one per seed and their
    table; the exit code."""
    from zswarm.launch import api

    warning = api.recording_warning(options.scenario)
    if warning is not None:
        echo(warning, err=True)
    viewer = _start_live_viewer() if options.view else None
    if viewer is not None:
        options = options.replace(view_url=viewer[1])
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    rc, done = 0, []
    try:
        if options.seeds is None:
            rc = api.fly_one(options)
        else:
            for _, rc_one, folder in api.fly_each(options):
                rc = rc or rc_one
                if (folder / "summary.json").exists():
                    done.append(folder)
    except KeyboardInterrupt as e:
        rc = _interrupted(e, options)
    finally:
        if viewer is None or rc == 130:
            signal.signal(signal.SIGTERM, previous)
    _after_runs(options, done, viewer, rc, previous)
    return rc


def _interrupted(e: KeyboardInterrupt, options: RunOptions) -> int:
    """A Ctrl-C or SIGTERM stopped the runs: say so (unless the launcher did), leave a summary
    for a run stopped before its launcher took the signals; exit code 130."""
    if not getattr(e, "reported", False):  # (the launcher says it itself when it stops a run)
        echo("\ninterrupted: stopping every process", err=True)
        if options.seeds is None:  # before the launcher took the signals: the folder still says how the run ended
            from zswarm.launch.launcher import summary_if_none

            summary_if_none(options.folder, options.scenario, "SIGTERM" if e.args == ("SIGTERM",) else "SIGINT")
    return 130


def _after_runs(options: RunOptions, done: list[Path], viewer, rc: int, previous) -> None:
    """The seeds' table and report (``--seeds``), then, with ``--view``, the viewer until it is closed."""
    from zswarm.launch import api

    try:
        if options.seeds is not None and done:
            table, report_path = api.tabulate_seeds(done, options.folder, options.report)
            echo(table)
            if report_path is not None:
                echo(f"report: {report_path}")
        if viewer is not None and rc != 130:  # a stopped run takes its viewer with it
            echo("the viewer keeps running; stop it with Ctrl-C" if viewer[0].poll() is None else "")
            viewer[0].wait()
    except KeyboardInterrupt:  # Ctrl-C or SIGTERM (still ours while the viewer runs) closes it: the run's exit code stands
        pass
    finally:
        if viewer is not None:
            _stop_group(viewer[0])
            signal.signal(signal.SIGTERM, previous)


def _id_list(text: str, flag: str) -> tuple[int, ...]:
    try:
        ids = tuple(int(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise click.BadParameter(f"expected agent ids like 0,2,5, got {text!r}", param_hint=flag) from None
    if not ids or min(ids) < 0:
        raise click.BadParameter(f"expected agent ids like 0,2,5, got {text!r}", param_hint=flag)
    return ids


def _ros2_options(ros2, domain, control, belief, connect, strict_publishers=False) -> Ros2Options | None:
    """``zswarm run``'s --ros2* flags as the bridge's options; None without --ros2."""
    if not ros2:
        if control or belief or connect or domain or strict_publishers:
            raise click.UsageError(
                "--ros2-domain, --ros2-control, --ros2-belief, --ros2-connect and --ros2-strict-publishers need --ros2"
            )
        return None
    return Ros2Options(
        domain=domain,
        control=_id_list(control, "--ros2-control") if control else (),
        belief=belief,
        connect=tuple(connect),
        strict_publishers=strict_publishers,
    )


@cli.command()
@click.option(
    "-o", "--output", type=click.Path(dir_okay=False, path_type=Path), default=None, help="write it to a file instead of stdout"
)
def schema(output):
    """Print the JSON Schema of a scenario file (every setting, its default, unit and range)."""
    from zswarm.sensors.registry import scenario_schema  # the scenario's, with each [sensors.<name>] spelled out

    text = json.dumps(scenario_schema(), indent=2, ensure_ascii=False) + "\n"
    if output is None:
        echo(text, nl=False)
    else:
        output.write_text(text)


@cli.command("scenario")
@click.option(
    "-o", "--output", type=click.Path(dir_okay=False, path_type=Path), default=None, help="write it here  [default: stdout]"
)
@click.option("--run", "run_id", default=None, help="give it a run id (1-64 of A-Z a-z 0-9 _ -), as the launcher does")
@scenario_options
def scenario_cmd(scenario_file, output, run_id, wifi_burst, wifi_partition, uvdar_cameras, sets, no_record, faults, **tree):
    """Resolve a scenario without running it: the scenario.json a world (or an agent) takes.

    The same SCENARIO_FILE, flags, --set and --fault as zswarm run; every default filled
    in, every value checked."""
    from zswarm.config import to_json
    from zswarm.wire.keys import check_run_id

    try:
        sc = _sources(scenario_file, wifi_burst, wifi_partition, uvdar_cameras, sets, no_record, faults, tree).resolve()
        if run_id is not None:
            sc = msgspec.structs.replace(sc, run_id=check_run_id(run_id))
    except (ScenarioError, ValueError) as e:
        raise click.UsageError(str(e)) from None
    data = to_json(sc)
    if output is None:
        echo(data.decode())
    else:
        output.write_bytes(data)
        echo(f"wrote {output}", err=True)


def _image_options(f):
    """--image-prefix and --tag, shared by zswarm compose and zswarm kube."""
    f = click.option(
        "--tag",
        default="latest",
        show_default=True,
        help="the images' tag (a pinned tag: imagePullPolicy IfNotPresent; latest from a registry prefix: Always)",
    )(f)
    return click.option(
        "--image-prefix",
        default="zswarm",
        show_default=True,
        help="the images are PREFIX-agent, PREFIX-world, PREFIX-report (registry.example.org/lab/zswarm for a registry's)",
    )(f)


def deploy_options(lowercase_run: bool = False):
    """What ``zswarm compose`` and ``zswarm kube`` share, as one decorator: ``--run``,
    ``--image-prefix`` / ``--tag`` and the scenario (the same SCENARIO_FILE, flags, --set and
    --fault as zswarm run), handed to the command as one resolved ``sc`` with its run id (a
    new one by default; lowercased for Kubernetes names), ``image_prefix`` and ``tag``. Bad
    input, and faults only the launcher can carry out, are one-line usage errors."""

    def decorate(f):
        @functools.wraps(f)
        def command(
            run_id, image_prefix, tag, scenario_file, wifi_burst, wifi_partition, uvdar_cameras, sets, no_record, faults, **rest
        ):
            from zswarm.compose.deploy import check_image_names
            from zswarm.wire.keys import check_run_id

            tree = {k: rest.pop(k) for k in [k for k in rest if k.startswith("tree__")]}
            try:
                check_image_names(image_prefix, tag)
                sc = _sources(scenario_file, wifi_burst, wifi_partition, uvdar_cameras, sets, no_record, faults, tree).resolve()
                run = check_run_id(run_id or f"r{secrets.token_hex(4)}")
                sc = msgspec.structs.replace(sc, run_id=run.lower() if lowercase_run else run)
            except (ScenarioError, ValueError) as e:
                raise click.UsageError(str(e)) from None
            if sc.launcher_faults():
                raise click.UsageError(
                    "faults that the launcher carries out (kill, freeze, respawn, router ones) need zswarm run"
                )
            return f(sc=sc, image_prefix=image_prefix, tag=tag, **rest)

        decorated = _image_options(scenario_options(command))
        return click.option("--run", "run_id", default=None, help="the run id  [default: a new one]")(decorated)

    return decorate


@cli.command("compose")
@click.option(
    "-o",
    "--output",
    type=click.Path(dir_okay=False, path_type=Path),
    default=Path("compose.yaml"),
    show_default=True,
    help="the compose file; scenario.json is written beside it",
)
@click.option(
    "--context",
    default=None,
    help="the images' build context (a zswarm checkout) relative to the compose file  [default: the current directory if it is a checkout, else the checkout zswarm is installed from]",
)
@click.option(
    "--volume",
    default=None,
    metavar="NAME",
    help="put the run folder in this named volume  [default: ./runs/<run> beside the compose file]",
)
@deploy_options()
def compose_cmd(sc, image_prefix, tag, output, context, volume):
    """Write a docker compose file for a swarm: a router, the world, N agents, a report job.

    The same SCENARIO_FILE, flags, --set and --fault as zswarm run (-n sets the number of
    agent services). scenario.json goes beside the file (bind-mounted into the world), the
    run folder to ./runs/<run> beside it. `docker compose up` (or podman-compose) returns
    once the report is written: the router leaves when the run is over. Health checks read
    each process's heartbeat file; restart policies and deploy keys let the same file serve
    docker stack deploy. docs/deploy.md has the whole story."""
    from zswarm.compose.deploy import build_context, compose, context_warning, to_yaml
    from zswarm.config import to_json

    out = output.resolve()
    try:
        ctx = build_context(out.parent, context)
    except ScenarioError as e:
        raise click.UsageError(str(e)) from None
    warning = context_warning(out.parent, ctx)
    if warning is not None:
        echo(warning, err=True)
    out.parent.mkdir(parents=True, exist_ok=True)
    if volume is not None and not volume.replace("-", "").replace("_", "").isalnum():
        raise click.BadParameter(f"{volume!r} is not a volume name (letters, digits, - and _)", param_hint="--volume")
    doc = compose(sc, context=ctx, volume=volume, image_prefix=image_prefix, tag=tag)
    header = (
        f"# zswarm swarm of {sc.agents} UAVs, run {sc.run_id} ({sc.sensing}, {sc.resolved_mode}, {sc.pace}).\n"
        "# Written by zswarm compose, with scenario.json beside it (the world's config).\n"
        f"# podman-compose -f THIS up -d; podman wait {doc['name']}_report_1    (the report's exit code: 0 the run ended\n"
        "#   with its summary, 4 its world was lost; an agent container that dies does not stop the run; docs/deploy.md)\n"
        "# podman-compose -f THIS up --abort-on-container-failure    (the first container that fails stops the whole run)\n"
        "# docker compose -f THIS up -d    |    docker stack deploy -c THIS zswarm\n"
    )
    (out.parent / "scenario.json").write_bytes(to_json(sc))
    where = f"volume {volume}"
    if volume is None:
        runs = out.parent / "runs"
        runs.mkdir(exist_ok=True)
        runs.chmod(0o1777)  # the containers' user (uid 10001) writes there; sticky, as /tmp
        where = f"{runs}/{sc.run_id}"
    out.write_text(header + to_yaml(doc))
    echo(f"wrote {output} and {output.parent / 'scenario.json'} (run {sc.run_id}, {sc.agents} agents); the run folder: {where}")


@cli.command("kube")
@click.option("-o", "--output", type=click.Path(file_okay=False, path_type=Path), required=True, help="folder for the manifests")
@click.option(
    "--host-path",
    default=None,
    metavar="DIR",
    help="the run folder on this node's DIR (a single-node cluster; its pods then miss the restricted Pod Security profile: a hostPath volume, a root init container that chowns it)  [default: a ReadWriteMany PersistentVolumeClaim]",
)
@click.option(
    "--namespace",
    default="zswarm",
    show_default=True,
    help="the namespace kustomization.yaml puts everything in (kubectl apply -k DIR; the manifests name none)",
)
@click.option(
    "--storage-class",
    default=None,
    metavar="NAME",
    help="the run folder claim's storageClassName (one that serves ReadWriteMany)",
)
@deploy_options(lowercase_run=True)
def kube_cmd(sc, image_prefix, tag, output, host_path, namespace, storage_class):
    """Write Kubernetes manifests for a swarm that finishes: the scenario as a ConfigMap,
    the run folder's claim, the router (a Job + Service that leaves when the run is over),
    the world (a Job), the agents (one Indexed Job: the pod with completion index i is
    agent i) and a report Job, all named zswarm-<run>-…, under the restricted Pod Security
    profile, with a kustomization.yaml (images, namespace): kubectl apply -k DIR."""
    from zswarm.compose.deploy import kube, to_yaml

    output.mkdir(parents=True, exist_ok=True)
    if host_path is not None and not host_path.startswith("/"):
        raise click.BadParameter(f"{host_path!r} is not an absolute path", param_hint="--host-path")
    try:
        manifests = kube(
            sc, host_path=host_path, image_prefix=image_prefix, tag=tag, namespace=namespace, storage_class=storage_class
        )
    except ScenarioError as e:
        raise click.UsageError(str(e)) from None
    for name, docs in manifests.items():
        (output / name).write_text("".join("---\n" + to_yaml(d) for d in docs))
    echo(
        f"wrote {len(manifests)} files in {output} (run {sc.run_id}, {sc.agents} agents): kubectl apply -k {output}; "
        f"after the report, kubectl apply -f {output / 'results-pod.yaml'} and kubectl cp (docs/deploy.md)"
    )


def _start_live_viewer():
    """Start a viewer waiting for the live stream: (process, gRPC url for the world)."""
    from zswarm.cli import viewer as v

    try:
        web = not v.has_display()
        web_port, grpc_port = free_port(), free_port()
        proc = v.start(None, web, web_port, grpc_port)
    except v.ViewerError as e:
        raise click.UsageError(str(e)) from None
    if web:
        echo(f"live view: {v.web_url(web_port, grpc_port)}")
    time.sleep(1.0)  # let it bind before the world connects
    return proc, v.grpc_sink_url(grpc_port)


def _raise_interrupt(*_):
    raise KeyboardInterrupt("SIGTERM")


@cli.command()
@click.argument("run_dir", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option("--web", is_flag=True, help="serve the web viewer on 127.0.0.1 and print its URL")
@click.option("--port", type=click.IntRange(0, 65535), default=0, help="web viewer port (0: a free one)")
@click.option(
    "--screenshot",
    type=click.Path(dir_okay=False, path_type=Path),
    help="serve the web viewer, save a PNG of it from headless Chromium once drawn, and exit (run inside unshare -n: docs/usage.md)",
)
def view(run_dir, web, port, screenshot):
    """Open RUN_DIR/recording.rrd in the rerun viewer (analytics off)."""
    from zswarm.cli import viewer as v

    rrd = run_dir / "recording.rrd"
    if not rrd.exists():
        raise click.UsageError(f"{run_dir}: no recording.rrd")
    try:
        browser = v.chromium_path() if screenshot is not None else None
        web_port, grpc_port = port or free_port(), free_port()
        proc = v.start(rrd, web or screenshot is not None, web_port, grpc_port)
    except v.ViewerError as e:
        raise click.UsageError(str(e)) from None
    if screenshot is not None:
        try:
            v.wait_for_http(f"http://127.0.0.1:{web_port}/")
            settled = v.screenshot(v.web_url(web_port, grpc_port), screenshot, chromium=browser)
        except v.ViewerError as e:
            raise click.UsageError(str(e)) from None
        finally:
            _stop_group(proc)
        echo(f"screenshot: {screenshot}" + ("" if settled else " (the viewer was still drawing when the wait ran out)"))
        return
    if web:
        echo(f"web viewer: {v.web_url(web_port, grpc_port)}  (Ctrl-C to stop)")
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
@click.argument("run_dir", type=click.Path(file_okay=False, path_type=Path))
@click.option(
    "--format", "fmt", type=click.Choice(["png", "svg", "pdf"]), default="png", show_default=True, help="the figures' file format"
)
@click.option(
    "--wait",
    "wait_s",
    type=click.FloatRange(min=0),
    default=0.0,
    show_default=True,
    help="wait up to this long [s] for the run to end (its RUN_DIR/summary.json: one written while waiting, or a complete one of the run RUN_DIR holds): a report job started beside the world",
)
@click.option(
    "--connect",
    multiple=True,
    envvar="ZSWARM_CONNECT",
    help="with --wait: watch the world's liveliness token through this router (env ZSWARM_CONNECT): a lost world ends the wait within seconds, exit 4",
)
@click.option(
    "--run", "run_id", default=None, envvar="ZSWARM_RUN", help="with --connect: the run id  [default: RUN_DIR/scenario.json's]"
)
def report(run_dir, fmt, wait_s, connect, run_id):
    """Write figures like the paper's and report.md into RUN_DIR (a run, or a --seeds folder).

    A run that did not finish (no summary.json) is reported from metrics.csv,
    trajectory.csv and the logs, and report.md says so at the top. With --wait, a run that
    ended without a summary (its world lost, or refusing to fly the run again after a
    crash) is reported so too, and the exit code is 4."""
    from zswarm.launch.api import require_extras
    from zswarm.results.report import ReportError, write_report
    from zswarm.results.wait import wait_for_end

    try:  # matplotlib, before the wait (a report job that would fail after an hour says it now)
        require_extras("report")
    except ScenarioError as e:
        raise click.UsageError(str(e)) from None
    notes: list[str] = []
    ended = None
    if wait_s > 0:
        echo(f"waiting for {run_dir}/summary.json (up to {wait_s:g} s)")
        ended = wait_for_end(run_dir, wait_s, _endpoints(connect, "--connect", False), run_id)
        if ended.how == "timeout":
            echo(f"zswarm: error: {run_dir}: {ended.detail}", err=True)
            sys.exit(1)
        if ended.note:
            notes.append(ended.note)
    if not run_dir.is_dir():
        raise click.UsageError(f"{run_dir}: no such run folder")
    # the run ended without a summary of its own (a summary there is one zswarm report rebuilt)
    without_summary = ended is not None and ended.how in ("lost", "refused")
    if not (run_dir / "summary.json").exists() and (run_dir / "logs" / "world.record.json").exists():
        _rebuild_summary(run_dir, world_gone=without_summary)
    try:
        written = str(write_report(run_dir, fmt, notes=notes))
    except ReportError as e:
        if not without_summary:
            raise click.UsageError(str(e)) from None
        written = f"no report: {e}"
    if without_summary:
        # the run ended with no summary: a job or a script must not take it for a finished run
        assert ended is not None
        echo(f"zswarm: error: {run_dir}: {ended.detail}; {written}", err=True)
        sys.exit(EXIT_WORLD_LOST)
    echo(written)


#: ``zswarm report --wait``: the run ended without a summary (its world lost, or refusing to fly again)
EXIT_WORLD_LOST = 4


def _rebuild_summary(run_dir: Path, world_gone: bool = False) -> None:
    """A run whose launcher died left no summary.json: rebuild it from what was flown (the
    world's last record, the agents' records), or say in one line why not."""
    from zswarm.launch.launcher import RebuildError, rebuild_summary

    try:
        s = rebuild_summary(run_dir, world_gone)
    except RebuildError as e:
        echo(f"warning: {e}; reporting from what is there", err=True)
        return
    except OSError as e:
        echo(f"warning: could not write {run_dir / 'summary.json'}: {e.strerror or e}; reporting from what is there", err=True)
        return
    echo(f"rebuilt {run_dir / 'summary.json'} from what was flown: ended by {s.ended_by} at sim t={s.sim_time_s:g} s", err=True)


def _written_since(path: Path, t: float) -> bool:
    try:
        return path.stat().st_mtime >= t
    except OSError:
        return False


_CONNECT = click.option(
    "--connect",
    multiple=True,
    envvar="ZSWARM_CONNECT",
    help="router endpoint, e.g. tcp/127.0.0.1:7447; repeatable (env ZSWARM_CONNECT, several separated by spaces or commas)",
)
_LISTEN = click.option(
    "--listen",
    multiple=True,
    envvar="ZSWARM_LISTEN",
    help="also listen on this endpoint, as a peer others may connect to (env ZSWARM_LISTEN)",
)


def _endpoints(values, flag: str, required: bool = True) -> list[str]:
    from zswarm.wire.session import endpoint_list

    out = endpoint_list(list(values))
    if required and not out:
        raise click.UsageError(f"no {flag} endpoint: give {flag} or set ZSWARM_{flag.strip('-').upper()}")
    return out


@cli.command()
@click.option(
    "--listen",
    multiple=True,
    envvar="ZSWARM_LISTEN",
    help="endpoint to listen on, repeatable (env ZSWARM_LISTEN)  [default: tcp/127.0.0.1:7447]",
)
@click.option(
    "--connect",
    multiple=True,
    envvar="ZSWARM_CONNECT",
    help="another router to link to, repeatable: a mesh, one router per host (env ZSWARM_CONNECT)",
)
@click.option(
    "--auth-config",
    type=click.Path(exists=True, dir_okay=False),
    default=None,
    help="JSON with Zenoh's transport/auth and access_control sections (zswarm run --auth writes one)",
)
@click.option(
    "--exit-after-run",
    "exit_after_run",
    default=None,
    metavar="RUN",
    help="leave once run RUN is over (its world was seen, then no world and no agent token for 5 s): a compose swarm or a Job that finishes",
)
def router(listen, connect, auth_config, exit_after_run):
    """Run a Zenoh router (multicast scouting off) on explicit endpoints, optionally linked to other routers."""
    from zswarm.launch.router import main as router_main
    from zswarm.wire.keys import check_run_id

    if exit_after_run is not None:
        try:
            check_run_id(exit_after_run)
        except ValueError as e:
            raise click.BadParameter(str(e), param_hint="--exit-after-run") from None
    sys.exit(
        router_main(
            _endpoints(listen, "--listen", False) or ["tcp/127.0.0.1:7447"],
            _endpoints(connect, "--connect", False),
            auth_config,
            exit_after_run,
        )
    )


@cli.command()
@_CONNECT
@click.option("--run", "run_id", required=True, envvar="ZSWARM_RUN", help="run id (env ZSWARM_RUN)")
@click.option("--role", type=click.Choice(["agent", "world"]), default="agent", show_default=True)
@click.option(
    "--id", "agent_id", default=None, envvar="ZSWARM_AGENT_ID", help="agent id (env ZSWARM_AGENT_ID; host name ordinal)"
)
@click.option("--timeout", type=click.FloatRange(min=0.1), default=5.0, show_default=True, help="how long to look [s]")
def health(connect, run_id, role, agent_id, timeout):
    """Exit 0 when the process's liveliness token is visible (a container health check), else 1."""
    import socket

    from zswarm.launch.readiness import health as health_main
    from zswarm.wire.session import agent_id_from_hostname

    if role == "world":
        i = 0
    else:
        raw = agent_id if agent_id is not None else agent_id_from_hostname(socket.gethostname())
        if raw is None or not str(raw).isdigit():
            raise click.UsageError("no agent id: give --id, set ZSWARM_AGENT_ID, or run on a host named like agent-7")
        i = int(raw)
    sys.exit(health_main(_endpoints(connect, "--connect"), run_id, role, i, timeout))


@cli.command(hidden=True)
@_CONNECT
@click.option("--run", "run_id", required=True, envvar="ZSWARM_RUN", help="run id (env ZSWARM_RUN)")
def watch(connect, run_id):
    """Print a run's liveliness changes, one line each (+ agent 3, - world 0); the launcher reads them."""
    from zswarm.launch.readiness import watch as watch_main

    sys.exit(watch_main(_endpoints(connect, "--connect"), run_id))


@cli.command()
@click.option(
    "--scenario",
    "scenario_path",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    required=True,
    help="resolved scenario.json (zswarm scenario FILE -o scenario.json writes one)",
)
@_CONNECT
@_LISTEN
@click.option("--run", "run_id", default=None, envvar="ZSWARM_RUN", help="run id, when the scenario has none (env ZSWARM_RUN)")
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
def world(scenario_path, connect, listen, run_id, out, record_path):
    """Run the world process: terrain, quadrotors, flight stack, radio medium, metrics.

    It serves the resolved scenario to agents started without one (zswarm/<run>/scenario)."""
    from zswarm.world.node import main as world_main

    sys.exit(
        world_main(
            scenario_path,
            _endpoints(connect, "--connect"),
            out,
            record_path,
            run_id=run_id,
            listen=_endpoints(listen, "--listen", False),
        )
    )


@cli.command("ros2")
@_CONNECT
@click.option("--run", "run_id", default=None, envvar="ZSWARM_RUN", help="run id, without --scenario (env ZSWARM_RUN)")
@click.option(
    "--scenario",
    "scenario_path",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    default=None,
    help="the run's resolved scenario.json  [default: ask the run's world]",
)
@click.option(
    "--ros2-connect",
    "ros_connect",
    multiple=True,
    help="the ROS side's router (rmw_zenohd), repeatable; 'run': the run's own router  [default: tcp/localhost:7447]",
)
@click.option("--domain", type=click.IntRange(0, 232), default=0, show_default=True, help="ROS_DOMAIN_ID")
@click.option("--namespace", default="/", show_default=True, help="the bridge node's namespace (its topics' prefix)")
@click.option(
    "--reliability",
    type=click.Choice(["reliable", "best_effort"]),
    default="reliable",
    show_default=True,
    help="QoS of its topics",
)
@click.option("--depth", type=click.IntRange(1, 10000), default=10, show_default=True, help="QoS history depth (keep last)")
@click.option(
    "--control", default=None, metavar="I,J,...", help="relay /uav<i>/cmd_reference for these UAVs (the run's --ros2-control)"
)
@click.option("--belief", is_flag=True, help="/uav<i>/odom is the agent's GNSS fix, not the truth")
@click.option(
    "--strict-publishers",
    is_flag=True,
    help="relay only commands from publishers in the ROS graph with rmw_zenoh's GIDs (XXH3 of their token) and rising "
    "sequence numbers  [default: any sample with rmw_zenoh's attachment, as rmw_zenoh itself]",
)
@click.option(
    "--record", "record_path", type=click.Path(dir_okay=False, path_type=Path), default=None, help="write what it did here (JSON)"
)
def ros2_cmd(
    connect,
    run_id,
    scenario_path,
    ros_connect,
    domain,
    namespace,
    reliability,
    depth,
    control,
    belief,
    strict_publishers,
    record_path,
):
    """Show a run to ROS 2 over rmw_zenoh: odometry, references, /tf, the order and /clock, and
    let ROS 2 fly the UAVs the run gives it (docs/ros2.md). Ends when the run's world does."""
    import re
    import threading

    from zswarm.config import for_run, from_json

    if not re.fullmatch(r"/|(/[A-Za-z][A-Za-z0-9_]*)+", namespace):
        raise click.BadParameter(f"a ROS namespace like / or /swarm, got {namespace!r}", param_hint="--namespace")
    endpoints = _endpoints(connect, "--connect")
    ros = (
        endpoints if list(ros_connect) == ["run"] else _endpoints(ros_connect, "--ros2-connect", False) or ["tcp/localhost:7447"]
    )
    if scenario_path is None and not run_id:
        raise click.UsageError("give --scenario or --run (the bridge asks that run's world for its scenario)")
    try:
        from zswarm.launch.api import require_extras
        from zswarm.launch.ros2bridge import BridgeOptions
        from zswarm.launch.ros2bridge import main as bridge_main

        require_extras("ros2")  # rosbags and xxhash are imported late: name them before the bridge starts
    except ImportError as e:
        raise click.UsageError(f"the ROS 2 bridge needs the ros2 extra: pip install 'zswarm[ros2]' ({e})") from None
    except ScenarioError as e:
        raise click.UsageError(str(e)) from None
    if scenario_path is not None:
        data = scenario_path.read_bytes()
    else:
        from zswarm.agent.node import fetch_scenario

        data = fetch_scenario(endpoints, run_id, 120.0, threading.Event())
        if data is None:
            echo(f"error: no world of run {run_id} served its scenario at {', '.join(endpoints)} within 120 s", err=True)
            sys.exit(3)
    try:
        sc = for_run(from_json(data), run_id)
    except ScenarioError as e:
        raise click.UsageError(str(e)) from None
    opts = BridgeOptions(
        domain_id=domain,
        namespace=namespace,
        reliability=reliability,
        depth=depth,
        control=_id_list(control, "--control") if control else (),
        belief=belief,
        strict_publishers=strict_publishers,
    )
    try:
        sys.exit(bridge_main(sc, endpoints, opts, ros, record_path))
    except ValueError as e:
        raise click.UsageError(str(e)) from None


@cli.command(
    context_settings={"ignore_unknown_options": True, "allow_extra_args": True, "help_option_names": []},
    add_help_option=False,
)
@click.argument("args", nargs=-1, type=click.UNPROCESSED)
def agent(args):
    """Run one UAV's agent process: sensors in, flocking reference out (zswarm agent --help)."""
    from zswarm.agent.__main__ import main as agent_main  # one parser for both entry points

    sys.exit(agent_main(list(args)))


def main(argv=None) -> None:
    """Entry point: click errors become one line on stderr and exit code 2."""
    try:
        rc = cli.main(args=argv, prog_name="zswarm", standalone_mode=False)
    except click.exceptions.Abort:
        echo("zswarm: aborted", err=True)
        sys.exit(130)
    except click.ClickException as e:
        echo(f"zswarm: error: {e.format_message()}", err=True)
        sys.exit(2)
    except OSError as e:  # a full disk, a folder taken away: one line, never a traceback
        where = f" {e.filename}" if e.filename else ""
        echo(f"zswarm: error:{where} {e.strerror or e}", err=True)
        sys.exit(1)
    sys.exit(rc or 0)


if __name__ == "__main__":
    main()
