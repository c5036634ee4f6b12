"""The Python API: run a swarm from a script, as ``zswarm run`` does (it is what the CLI calls).

::

    import zswarm
    sc = zswarm.Scenario.load("scenarios/desert-gnss.toml").replace(agents=4, duration_s=20)
    res = zswarm.run(sc, out="runs/try1", overwrite=True, quiet=True)   # router, world, 4 agents; reruns replace it
    res.summary["order_steady_state"]; res.metrics["order"]   # summary.json; metrics.csv as arrays
    table = zswarm.run_seeds(sc, seeds=range(1, 11))           # as --seeds: one folder per seed

Bad input raises :class:`~zswarm.config.ScenarioError` (a ``ValueError``) with the
one-line message ``zswarm run`` prints (where it exits 2); a run that fails (a process
died, the run did not complete: exit 1 on the command line; its controller failed at more
than 10 % of the flocking instants: exit 4) raises :class:`RunError`,
which carries the exit code and the :class:`Result` when there is one (``check=False``
returns it instead). Ctrl-C raises ``KeyboardInterrupt`` after every process is stopped.

Run folders: one rule for :func:`run`, :func:`run_seeds` and ``zswarm run --out``. ``out``
must be new or empty (default: a new folder under ``runs/``); ``overwrite=True``
(``--overwrite``) replaces the run a folder holds, and still refuses a folder that is not
a run's (:func:`is_run_folder`). :func:`run_in` and :func:`fly_seeds` take a folder that
:func:`run_folder` made and refuse one that is not empty.
"""

from __future__ import annotations

import importlib
import importlib.util
import secrets
import shutil
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import msgspec
import numpy as np

from zswarm.config import Scenario, ScenarioError
from zswarm.launch.console import echo
from zswarm.launch.options import Ros2Options, RunOptions
from zswarm.results.reader import read_metrics, read_summary, summary_dict

__all__ = [
    "Result",
    "RunError",
    "RunOptions",
    "SeedsResult",
    "fly_each",
    "fly_one",
    "is_run_folder",
    "new_run_dir",
    "prepare",
    "ready",
    "read_metrics",
    "require_extras",
    "run",
    "run_folder",
    "run_seeds",
]


class RunError(RuntimeError):
    """A run that did not complete. ``exit_code`` as ``zswarm run`` would exit (1, or
    130 when interrupted); ``result``: what the run left, when it wrote a summary."""

    def __init__(self, message: str, exit_code: int = 1, result: Result | None = None):
        super().__init__(message)
        self.exit_code = exit_code
        self.result = result


@dataclass
class Result:
    """One run's folder and what it left: ``summary`` (summary.json as a dict), ``metrics``
    (metrics.csv, :func:`read_metrics`), ``exit_code`` (as ``zswarm run``: 0 complete)."""

    out: Path
    exit_code: int
    summary: dict[str, Any] = field(repr=False)
    metrics: np.ndarray = field(repr=False)

    @property
    def complete(self) -> bool:
        return bool(self.summary.get("complete"))

    @classmethod
    def read(cls, out: Path | str, exit_code: int | None = None) -> Result:
        """A finished run folder, read back."""
        out = Path(out)
        summary = summary_dict(read_summary(out / "summary.json"))
        metrics_path = out / "metrics.csv"
        metrics = read_metrics(metrics_path) if metrics_path.exists() else np.zeros(0, dtype=[("t", float)])
        rc = exit_code if exit_code is not None else (0 if summary.get("complete") else 1)
        return cls(out, rc, summary, metrics)


@dataclass
class SeedsResult:
    """A multi-seed run: the folder (``seeds.csv``, ``seeds.md``, one ``seed-N/`` each),
    the runs that wrote a summary, and the markdown table."""

    out: Path
    runs: list[Result]
    table: str
    exit_codes: dict[int, int] = field(default_factory=dict)  # seed -> exit code, every seed flown

    @property
    def exit_code(self) -> int:
        """0 when every seed completed, else the first failure's code (as ``zswarm run --seeds``)."""
        return next((rc for rc in self.exit_codes.values() if rc != 0), 0) if self.exit_codes else 1


def new_run_dir(agents: int, seed: int, name: str | None = None, root: Path | str = "runs") -> Path:
    """A new folder name under ``root``: ``YYYYmmdd-HHMMSS-[name-]nN-sS`` (suffixed -2, -3 … if taken)."""
    tag = f"{name}-" if name else ""
    base = Path(root) / f"{time.strftime('%Y%m%d-%H%M%S')}-{tag}n{agents}-s{seed}"
    path, k = base, 1
    while path.exists():
        k += 1
        path = base.with_name(f"{base.name}-{k}")
    return path


#: what an optional part of a run needs: the modules it imports, the extra that installs them, the flag
EXTRAS: dict[str, tuple[tuple[str, ...], str, str]] = {
    "report": (("matplotlib",), "report", "the report (--report, zswarm report: report.md and its figures)"),
    "view": (("rerun",), "viz", "--view (the live viewer)"),
    "ros2": (("rosbags.typesys", "xxhash"), "ros2", "the ROS 2 bridge (--ros2, zswarm ros2)"),
}


def require_extras(*parts: str) -> None:
    """ScenarioError (one line, naming the extra to install) when a module that one of
    ``parts`` (keys of :data:`EXTRAS`) needs does not import: checked before a run starts,
    not after it flew."""
    for part in parts:
        modules, extra, what = EXTRAS[part]
        for name in modules:
            try:
                importlib.import_module(name)
            except ImportError as e:
                raise ScenarioError(
                    f"{what} needs {name.split('.')[0]}, which does not import ({e}): pip install 'zswarm[{extra}]'", "extras"
                ) from None


def recording_warning(sc: Scenario) -> str | None:
    """A run that records (``record``, the default) with no rerun-sdk installed flies on
    without recording.rrd (the world says so in its log): the line to say it up front, or None."""
    if not sc.record:
        return None
    try:  # found, not imported: the world imports it (0.7 s), the launcher need not
        found = importlib.util.find_spec("rerun") is not None
    except (ImportError, ValueError):
        found = False
    if not found:
        return "warning: rerun-sdk is not installed: no recording.rrd (pip install 'zswarm[record]'; --no-record to say so)"
    return None


def prepare(sc: Scenario) -> Scenario:
    """``sc`` ready to launch: its controller imported and built once here (a bad one, or
    bad parameters, is a ScenarioError now, not N agent failures later) and a controller file given by a
    relative path made absolute (the agents may run elsewhere)."""
    from zswarm.agent import controller
    from zswarm.launch import process_faults
    from zswarm.world import faults as world_faults

    # every fault goes to the side that carries it out: one it does not know is bad input now
    world_faults.check_handled(sc.world_faults())
    process_faults.check_handled(sc.launcher_faults())
    spec = sc.controller.name
    try:
        controller.build(0, sc)  # imports the class and checks its parameters, as each agent will
    except controller.ControllerError as e:
        raise ScenarioError(str(e), "controller") from None
    if controller.is_file_spec(spec):
        where, _, name = spec.rpartition(":")
        absolute = f"{Path(where).resolve()}:{name}"
        if absolute != spec:
            sc = msgspec.structs.replace(sc, controller=msgspec.structs.replace(sc.controller, name=absolute))
    return sc


def is_run_folder(folder: Path) -> bool:
    """Whether ``folder`` holds what ``zswarm run`` leaves: a run (``summary.json``, or
    ``scenario.json`` beside ``logs/``) or a ``--seeds`` folder (``seeds.csv``, or a
    ``seed-N/`` run folder). ``--overwrite`` replaces only such a folder."""
    if (folder / "summary.json").is_file() or (folder / "seeds.csv").is_file():
        return True
    if (folder / "scenario.json").is_file() and (folder / "logs").is_dir():
        return True
    return any(sub.is_dir() and sub.name[5:].isdigit() and is_run_folder(sub) for sub in folder.glob("seed-*"))


def _clear(folder: Path) -> None:
    """Remove everything in ``folder`` (a link is removed, never followed)."""
    for entry in folder.iterdir():
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry)
        else:
            entry.unlink()


def run_folder(out: Path | str | None, sc: Scenario, overwrite: bool = False) -> Path:
    """The run folder ``out`` made, or a new one under ``runs/``: ``out`` must be new or
    empty; with ``overwrite``, a folder that a run left (:func:`is_run_folder`) is emptied
    first, and any other folder that is not empty is still refused (ScenarioError: a typo
    cannot empty a home directory)."""
    folder = Path(out) if out is not None else new_run_dir(sc.agents, sc.seed, sc.name or None)
    if folder.exists() and any(folder.iterdir()):
        if not overwrite:
            raise ScenarioError(
                f"run folder {folder} exists and is not empty (replace the run in it with --overwrite, or overwrite=True from Python)"
            )
        if not is_run_folder(folder):
            raise ScenarioError(
                f"run folder {folder} is not empty and not a zswarm run folder (no summary.json, scenario.json with logs/, "
                "seeds.csv or seed-N/ in it): not overwriting it"
            )
        _clear(folder)
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def _must_be_empty(folder: Path) -> None:
    if folder.exists() and any(folder.iterdir()):
        raise ScenarioError(f"run folder {folder} exists and is not empty (run_folder(out, sc, overwrite=True) empties a run's)")


def ready(options: RunOptions) -> RunOptions:
    """``options`` ready to fly, before anything starts: the scenario prepared (:func:`prepare`),
    the extras they need checked (:func:`require_extras`), the run folder made (:func:`run_folder`:
    ``out``, new or empty, or emptied with ``overwrite``) and in ``out``. ScenarioError on bad
    input; OSError when the folder cannot be made."""
    from zswarm.world.kernels import check as check_kernels

    sc = prepare(options.scenario)
    require_extras(*options.extras())
    check_kernels()  # ZSWARM_WORLD_KERNELS, which the world reads from the environment it inherits
    return options.replace(scenario=sc, out=run_folder(options.out, sc, options.overwrite))


def fly_one(options: RunOptions, folder: Path | None = None) -> int:
    """Fly the one run of ``options`` (its scenario prepared; no ``seeds``) into ``folder``
    (default ``options.out``), new or empty; the exit code, as ``zswarm run``. The launcher gets
    the options whole, with a run id, the viewer's url and the folder."""
    from zswarm.launch.launcher import Launcher

    if options.seeds is not None:
        raise ScenarioError("fly_one flies one run: fly_each flies one per seed")
    folder = Path(folder) if folder is not None else options.folder
    _must_be_empty(folder)
    sc = msgspec.structs.replace(options.scenario, run_id=f"r{secrets.token_hex(4)}", view_url=options.view_url)
    launcher = Launcher(options.replace(scenario=sc, out=folder))
    try:
        rc = launcher.run()
    finally:
        launcher.stop_all()
    if options.report and (folder / "metrics.csv").exists():  # a run that did not finish too: report.md says so
        from zswarm.results.report import write_report

        path = write_report(folder)
        if options.show_summary:
            echo(f"report: {path}")
    return rc


def fly_each(options: RunOptions, folder: Path | None = None) -> Iterator[tuple[int, int, Path]]:
    """Fly each run of ``options`` (:meth:`RunOptions.runs`: one per seed) into
    ``folder/seed-N`` (default ``options.out``), yielding (seed, exit code, its folder) after
    each, as :func:`fly_seeds`; each seed's launcher gets these options whole (:meth:`RunOptions.for_seed`)."""
    folder = Path(folder) if folder is not None else options.folder
    return _fly_runs(options, options.runs(), folder)


def _fly_runs(options: RunOptions, runs: list[Scenario], folder: Path) -> Iterator[tuple[int, int, Path]]:
    for one in runs:
        _must_be_empty(folder / f"seed-{one.seed}")
    for k, one in enumerate(runs):
        sub = folder / f"seed-{one.seed}"
        sub.mkdir(parents=True, exist_ok=True)
        if options.announce:
            echo(f"== seed {one.seed} ({k + 1} of {len(runs)}) -> {sub}")
        yield one.seed, fly_one(options.for_seed(one), sub), sub


def _bridge(ros2: list[str] | None) -> Ros2Options | None:
    return None if ros2 is None else Ros2Options.from_argv(ros2)


def run_in(
    sc: Scenario,
    folder: Path,
    quiet: bool = False,
    report: bool = False,
    view_url: str | None = None,
    auth: bool = False,
    tls: bool = False,
    show_summary: bool = True,
    agents_start: str = "fork",
    ros2: list[str] | None = None,
) -> int:
    """Fly ``sc`` (prepared) into ``folder``, new or empty (ScenarioError otherwise: :func:`run_folder`
    makes one, or empties one with ``overwrite``); the exit code, as ``zswarm run``.
    ``agents_start``: "fork" (from a fork server, seconds for hundreds) or "exec" (each its own interpreter).
    ``ros2``: start the ROS 2 bridge beside the world, with these ``zswarm ros2`` options.
    (:func:`fly_one` with these as :class:`RunOptions`.)"""
    options = RunOptions(
        sc, out=Path(folder), quiet=quiet, report=report, view_url=view_url, auth=auth, tls=tls,
        show_summary=show_summary, agents_start=agents_start, ros2=_bridge(ros2),
    )  # fmt: skip
    return fly_one(options, folder)


def run(
    sc: Scenario,
    out: Path | str | None = None,
    quiet: bool = False,
    report: bool = False,
    auth: bool = False,
    tls: bool = False,
    check: bool = True,
    agents_start: str = "fork",
    overwrite: bool = False,
) -> Result:
    """Fly ``sc`` with real processes (router, world, one per agent), as ``zswarm run``.

    ``out``: the run folder (new or empty; default a new one under ``runs/``);
    ``overwrite``: as ``--overwrite``, replace the run an ``out`` already holds (a folder
    that is not a run's is still refused); ``quiet``: print nothing; ``report``: write
    report.md and figures; ``auth``/``tls`` as the flags; ``agents_start`` "fork" or
    "exec" as ``--agents-start``. Returns the :class:`Result`; raises :class:`RunError` if
    the run did not complete (unless ``check=False``) and ScenarioError on bad input (a
    missing extra too: ``report`` needs matplotlib), before anything starts."""
    options = RunOptions(
        sc, out=None if out is None else Path(out), overwrite=overwrite, quiet=quiet, show_summary=not quiet,
        announce=not quiet, report=report, auth=auth, tls=tls, agents_start=agents_start,
    )  # fmt: skip
    return _run(options, check)


def _run(options: RunOptions, check: bool) -> Result:
    options = ready(options)
    folder = options.folder
    warning = recording_warning(options.scenario)
    if warning is not None and not options.quiet:
        echo(warning, err=True)
    rc = fly_one(options, folder)
    if not (folder / "summary.json").exists():
        raise RunError(f"the run in {folder} failed (exit code {rc}) and left no summary; see {folder / 'logs'}", rc)
    res = Result.read(folder, rc)
    if check and rc != 0:
        why = "its controller failed at too many instants" if rc == 4 else "it did not complete"
        raise RunError(f"the run in {folder} failed: {why} (exit code {rc}); see {folder / 'logs'}", rc, res)
    return res


def fly_seeds(
    runs: list[Scenario],
    folder: Path,
    quiet: bool = False,
    report: bool = False,
    view_url: str | None = None,
    auth: bool = False,
    tls: bool = False,
    show_summary: bool = True,
    announce: bool = True,
    agents_start: str = "fork",
    ros2: list[str] | None = None,
) -> Iterator[tuple[int, int, Path]]:
    """Fly each of ``runs`` (prepared, one seed each) into ``folder/seed-N``, yielding
    (seed, exit code, its folder) after each: the caller keeps what finished if it is
    interrupted. ``announce``: say which seed starts; ``ros2``: a ROS 2 bridge beside each
    seed's world, as in :func:`run_in`. Each ``seed-N`` must be new or empty (ScenarioError
    before the first flies). (:func:`fly_each` with these as :class:`RunOptions`.)"""
    if not runs:
        return iter(())
    options = RunOptions(
        runs[0], out=Path(folder), quiet=quiet, report=report, view_url=view_url, auth=auth, tls=tls,
        show_summary=show_summary, announce=announce, agents_start=agents_start, ros2=_bridge(ros2),
    )  # fmt: skip
    return _fly_runs(options, runs, Path(folder))


def tabulate_seeds(done: list[Path], folder: Path, report: bool = False) -> tuple[str, Path | None]:
    """``seeds.csv``/``seeds.md`` in ``folder`` from the seed folders ``done`` (and the
    seeds' report.md with ``report``): (the markdown table, the report's path or None)."""
    from zswarm.results.seeds import write_table

    table = write_table(done, folder)
    if not report:
        return table, None
    from zswarm.results.report import write_report

    return table, write_report(folder)


def run_seeds(
    sc: Scenario,
    seeds: Iterable[int],
    out: Path | str | None = None,
    quiet: bool = False,
    report: bool = False,
    auth: bool = False,
    tls: bool = False,
    agents_start: str = "fork",
    overwrite: bool = False,
) -> SeedsResult:
    """Fly ``sc`` once per seed (``seed-N/`` folders under ``out``) and tabulate them
    (``seeds.csv``, ``seeds.md``), as ``zswarm run --seeds``: every run that wrote a summary
    is in the table (an incomplete one too, as on the command line); a run that left none is
    not, and ``exit_codes``/``exit_code`` say so. RunError if no run left a summary.
    ``overwrite``: as in :func:`run` (the whole ``out`` folder is replaced)."""
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ScenarioError("run_seeds: no seeds given")
    if len(set(seeds)) != len(seeds):
        raise ScenarioError(f"run_seeds: a seed is given twice ({seeds})")
    options = RunOptions(
        sc, seeds=tuple(seeds), out=None if out is None else Path(out), overwrite=overwrite, quiet=quiet,
        show_summary=not quiet, announce=not quiet, report=report, auth=auth, tls=tls, agents_start=agents_start,
    )  # fmt: skip
    return _run_seeds(options)


def _run_seeds(options: RunOptions) -> SeedsResult:
    options = ready(options)
    folder = options.folder
    results = []
    codes: dict[int, int] = {}
    for seed, rc, sub in fly_each(options, folder):
        codes[seed] = rc
        if (sub / "summary.json").exists():
            results.append(Result.read(sub, rc))
    if not results:
        raise RunError(f"no run in {folder} left a summary; see the logs under it")
    table, _ = tabulate_seeds([r.out for r in results], folder, options.report)
    return SeedsResult(folder, results, table, codes)
