"""``zswarm run``: start a router, the world and N agents as separate OS processes,
show progress, wait, and print the summary.

Every child gets its own process group and log file, and a parent-death signal, so no
child outlives the launcher: Ctrl-C, SIGTERM, a crash of the world or of the launcher
itself all end every child, and each of them leaves a ``summary.json`` whose ``ended_by``
says how the run ended (docs/usage.md, *How a run ends*; a killed launcher's is rebuilt
by ``zswarm report``: :func:`rebuild_summary`). The launcher opens no Zenoh session of its own (it never
forks with one open): a small ``zswarm watch`` child reports the liveliness tokens it
sees (:mod:`zswarm.launch.readiness`), and the launcher follows the flight through the
world's ``metrics.csv``.

Start-up is measured, not waited for blindly: the world first (it declares its token
once its terrain and bodies are built), then the agents, at most a few per core starting
at any moment, each counted up when its token is seen; ``startup_s`` in the summary is
launch → every agent up.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import signal
import socket
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import msgspec

from zswarm import records
from zswarm.config import Scenario, ScenarioError, to_json
from zswarm.launch.console import echo
from zswarm.launch.options import AGENTS_START as AGENTS_START  # (a public name of this module)
from zswarm.launch.options import Ros2Options, RunOptions
from zswarm.launch.process_faults import Processes, ProcessFaults
from zswarm.launch.processes import Child, ForkServer, die_with_parent, free_port, signal_group
from zswarm.launch.readiness import STARTING_PER_CORE, Readiness
from zswarm.provenance import provenance
from zswarm.results import summary_text
from zswarm.results.reader import read_new_rows, read_scenario
from zswarm.results.summary_text import climbs_text as climbs_text  # re-exported: the terminal's words
from zswarm.results.summary_text import ended_line as ended_line
from zswarm.results.summary_text import heading_law_text as heading_law_text
from zswarm.results.summary_text import heading_order_line as heading_order_line
from zswarm.results.summary_text import order_line as order_line
from zswarm.results.summary_text import split_text as split_text
from zswarm.results.summary_text import terminal_text
from zswarm.world.metrics import METRIC_COLUMNS
from zswarm.world.summary import build_summary
from zswarm.world.verdict import (
    controller_health,
)

STOP_GRACE_S = 5.0
#: ``zswarm run``'s exit codes beyond 0 (complete) and 2 (bad input): the run did not complete
#: (a process died, records missing); it completed but its controller failed at more than
#: CONTROLLER_FAILED_MAX_SHARE of the flocking instants (world/verdict.py)
EXIT_INCOMPLETE, EXIT_CONTROLLER_FAILED = 1, 4
#: How long the agents get to leave on their own once the world has exited [s]: a base, and
#: more per agent (300 agents exiting at once on two cores took ≈ 6 s to write their records)
#: a real-time world whose record has not changed for this long is noted as maybe stuck [s]
STALL_NOTE_S = 10.0
AGENT_EXIT_BASE_S = 5.0
AGENT_EXIT_PER_AGENT_S = 0.1
#: How long the world may take to build its terrain and bodies before the run fails [s].
WORLD_BUILD_TIMEOUT_S = 600.0
#: How long the ROS 2 bridge may take to come up (imports rosbags, declares its topics) [s].
BRIDGE_UP_TIMEOUT_S = 60.0


#: OSError numbers that mean the run folder's disk is full
DISK_FULL = (errno.ENOSPC, errno.EDQUOT)
#: Below this much free space [bytes], a world that died is taken to have died of a full disk
DISK_FULL_BELOW_BYTES = 64 * 1024


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM stopped ``zswarm run`` (``signum``); raised once every process is
    stopped and the summary written (``reported``: the launcher already said so)."""

    reported = True

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


class _Stop(Exception):
    """A signal came: the launcher stops the run at this safe point."""


def _disk_full(path: Path) -> bool:
    """Is the disk that holds ``path`` (all but) full?"""
    try:
        st = os.statvfs(path)
    except OSError:
        return False
    return st.f_bavail * st.f_frsize < DISK_FULL_BELOW_BYTES


def _child_env() -> dict:
    env = dict(os.environ)
    env["PYTHONUNBUFFERED"] = "1"
    # ten numpy processes on two cores: one BLAS thread each
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        env.setdefault(var, "1")
    return env


class Launcher:
    def __init__(
        self,
        scenario: Scenario | RunOptions,
        out_dir: Path | None = None,
        quiet: bool = False,
        auth: bool = False,
        tls: bool = False,
        show_summary: bool = True,
        agents_start: str = "fork",
        ros2: list[str] | None = None,
    ):
        """One run: ``scenario`` a :class:`~zswarm.launch.options.RunOptions` (no seeds; its
        ``out`` the run folder, unless ``out_dir`` is given), which the launcher holds whole
        (``options``), or a Scenario with the other arguments, which it builds them from.
        ``ros2``: start the ROS 2 bridge (``zswarm ros2``) beside the world with these
        extra options (``--domain 3 --ros2-connect tcp/…``); the run's own router is its ROS
        side unless they name another."""
        if isinstance(scenario, RunOptions):
            options = scenario
        else:
            bridge = None if ros2 is None else Ros2Options.from_argv(ros2)
            options = RunOptions(
                scenario, out=out_dir, quiet=quiet, auth=auth, tls=tls, show_summary=show_summary,
                agents_start=agents_start, ros2=bridge,
            )  # fmt: skip
        if out_dir is not None and options.out != Path(out_dir):
            options = options.replace(out=Path(out_dir))
        if options.out is None or options.seeds is not None:
            raise ValueError("a Launcher flies one run into a folder: RunOptions with out and no seeds")
        self.options = options
        self.sc = options.scenario
        self.agents_start = options.agents_start
        self.forks: ForkServer | None = None  # the fork server, once the first agent is forked
        self.show_summary = options.show_summary
        self.auth = options.auth
        self.tls = options.tls
        self.tls_env: dict[str, str] = {}  # with --tls: the CA for every child, the certificate for the router
        self.credentials: dict[str, dict[str, str]] = {}  # with --auth: each child's user and password
        self.out = out_dir = options.out
        self.quiet = options.quiet
        self.children: list[Child] = []
        self.logs = out_dir / "logs"
        self.logs.mkdir(parents=True, exist_ok=True)
        self.scenario_path = out_dir / "scenario.json"
        self._stopping = False
        self.ros2 = options.ros2
        self.bridge: Child | None = None

    # -- processes ------------------------------------------------------------------

    def spawn(self, name: str, *args: str, pipe: bool = False, module: str = "zswarm.cli.main") -> Child:
        """Start ``python -m MODULE ARGS`` (default: ``zswarm ARGS``) as child ``name``,
        output to ``logs/NAME.log`` (``pipe``: stdout and stdin are pipes to us, stderr
        goes to the log)."""
        log_path = self.logs / f"{name}.log"
        fh = open(log_path, "ab", buffering=0)
        cmd = [sys.executable, "-m", module, *args]
        # an interrupt between the fork and our bookkeeping would leave a child nobody
        # stops: hold SIGINT/SIGTERM until the child is on the list
        held = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
        try:
            proc = self._popen(cmd, fh, pipe, {**self.tls_env, **self.credentials.get(name, {})})
            fh.close()
            child = Child(name, proc, log_path)
            self.children.append(child)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, held)
        return child

    @staticmethod
    def _popen(cmd: list[str], fh, pipe: bool, extra_env: dict[str, str]) -> subprocess.Popen:
        return subprocess.Popen(
            cmd,
            stdin=subprocess.PIPE if pipe else subprocess.DEVNULL,
            stdout=subprocess.PIPE if pipe else fh,
            stderr=fh if pipe else subprocess.STDOUT,
            text=pipe,
            start_new_session=True,  # own process group: a terminal's Ctrl-C reaches only us
            preexec_fn=die_with_parent,
            env={**_child_env(), **extra_env},
        )

    def _wait_port(self, port: int, timeout: float, router: Child) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self._check()
            if router.proc.poll() is not None:
                return False
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", port)) == 0:
                    return True
            time.sleep(0.05)
        return False

    def stop_all(self) -> None:
        """SIGTERM every live child's process group, then SIGKILL what is left after a grace.
        The fork server goes last: it reports its children's exits until they are gone."""
        self._stopping = True
        server = self.forks.proc if self.forks is not None else None
        children = [c for c in self.children if c.proc is not server]
        for c in children:
            if c.proc.poll() is None:
                signal_group(c.proc, signal.SIGTERM)
        deadline = time.monotonic() + STOP_GRACE_S
        for c in children:
            try:
                c.proc.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
        for c in children:
            if c.proc.poll() is None:
                signal_group(c.proc, signal.SIGKILL)
                try:
                    c.proc.wait(timeout=STOP_GRACE_S)
                except subprocess.TimeoutExpired:
                    pass
            else:
                signal_group(c.proc, signal.SIGKILL)  # strays left in a dead child's group
        if self.forks is not None:
            self.forks.close()  # no more forks: it exits once its children have
            try:
                self.forks.proc.wait(timeout=STOP_GRACE_S)
            except subprocess.TimeoutExpired:
                signal_group(self.forks.proc, signal.SIGKILL)
                self.forks.proc.wait()

    # -- the run --------------------------------------------------------------------

    def run(self) -> int:
        """Fly the run and write ``summary.json``; the exit code (0: complete, 1: not).

        Every ending leaves a summary that says how it ended (``ended_by``; docs/usage.md,
        *How a run ends*). SIGINT or SIGTERM stops the run: the world and the agents are
        stopped so that each writes its record, the summary is written and shown, then
        :class:`Interrupted` (a KeyboardInterrupt) is raised."""
        held = self._take_signals()
        try:
            rc = self._run()
        finally:
            self._give_back_signals(held)
        if self.signal_received is not None:
            raise Interrupted(self.signal_received)
        return rc

    # -- signals: noted by the handler, acted on at the launcher's next safe point -------

    def _take_signals(self) -> dict[int, Any]:
        """Install the launcher's SIGINT/SIGTERM handler (main thread only; a SIGINT that is
        ignored, as in a background job, stays ignored); the handlers it replaced."""
        self.signal_received: int | None = None
        if threading.current_thread() is not threading.main_thread():
            return {}
        held = {}
        for sig in (signal.SIGINT, signal.SIGTERM):
            if signal.getsignal(sig) is not signal.SIG_IGN:
                held[sig] = signal.signal(sig, self._on_signal)
        return held

    @staticmethod
    def _give_back_signals(held: dict[int, Any]) -> None:
        for sig, handler in held.items():
            signal.signal(sig, handler)

    def _on_signal(self, signum: int, _frame) -> None:
        # only note it: the loops below stop at their next safe point, and a second signal
        # while the run winds down (at most a few seconds) is not let cut the summary short
        if self.signal_received is None:
            self.signal_received = signum

    def _check(self) -> None:
        """Raise _Stop if a signal came (called between the launcher's steps)."""
        if self.signal_received is not None and self.ended is None:
            raise _Stop

    # -- the run --------------------------------------------------------------------

    def _run(self) -> int:
        self.t0 = time.monotonic()
        self.ended: str | None = None  # how the launcher ended the run early (records.ENDINGS), None: the world ended it
        self.ended_detail: str | None = None
        self.agents: dict[int, Child] = {}
        self.startup_s: float | None = None
        port = free_port()
        endpoint = f"tls/localhost:{port}" if self.tls else f"tcp/127.0.0.1:{port}"
        if not self._write_run_folder(endpoint):
            return 1
        world: Child | None = None
        progress: _Progress | None = None
        self.faults = ProcessFaults(
            self.sc.launcher_faults(),
            Processes(
                agent=lambda i: self.agents[i],
                respawn_agent=self._respawn_agent,
                router=lambda: self.router,
                restart_router=lambda: self._restart_router(endpoint),
            ),
            quiet=self.quiet,
        )
        try:
            self._check()
            if not self._start_router(endpoint, port):
                return self._finish(None, None)
            world = self._start_world_and_agents(endpoint)
            progress = _Progress(self.out / "metrics.csv", self.sc, self.quiet, record=self.logs / "world.record.json")
            self._follow(world, progress)
        except _Stop:
            name = "SIGINT" if self.signal_received == signal.SIGINT else "SIGTERM"
            if progress is not None:
                progress.clear()
            echo(f"\n{'interrupted' if name == 'SIGINT' else 'terminated'} ({name}): stopping every process", err=True)
            self._end("interrupted" if name == "SIGINT" else "terminated", f"{name} to zswarm run (pid {os.getpid()})")
        return self._finish(world, progress)

    def _write_run_folder(self, endpoint: str) -> bool:
        """What the run's processes read from its folder: launcher.pid, the TLS files
        (``--tls``), scenario.json (with ``endpoint``), the credentials (``--auth``). False
        (said in one line) when the folder cannot be written: nothing can be flown."""
        try:
            (self.logs / "launcher.pid").write_text(f"{os.getpid()}\n")  # zswarm report: is this run's launcher alive?
            if self.tls:
                from zswarm.launch import auth as _auth

                self.tls_env = _auth.make_tls(self.out / "auth" / "tls")
                if not self.auth:
                    echo(
                        "warning: --tls without --auth encrypts the traffic but authenticates no client: "
                        "any process that reaches the router's port gets a session (docs/usage.md)",
                        err=True,
                    )
            self.sc = sc = msgspec.structs.replace(self.sc, endpoint=endpoint)
            self.scenario_path.write_bytes(to_json(sc, provenance()))
            if self.auth:
                from zswarm.launch import auth

                self.credentials = auth.make(self.out / "auth", sc.run_id, sc.agents)
        except OSError as e:  # a full disk, a folder taken away: nothing can be flown, nothing written
            echo(f"error: cannot write the run folder {self.out}: {e.strerror or e}", err=True)
            return False
        return True

    def _start_router(self, endpoint: str, port: int) -> bool:
        """The Zenoh router, listening; False (the run ended, said why) if it did not start."""
        self.router = self.spawn("router", *self._router_argv(endpoint))
        if self._wait_port(port, 15.0, self.router):
            return True
        self._check()
        echo(f"error: the Zenoh router did not start; see {self.router.log_path}", err=True)
        self._end("router_died", f"the Zenoh router did not start (exit code {self.router.proc.poll()})")
        return False

    def _start_world_and_agents(self, endpoint: str) -> Child:
        """The token watcher, the world, once it is up the ROS 2 bridge (``--ros2``) and the
        agents; the world's process."""
        sc = self.sc
        self.ready = Readiness(self.spawn("watch", "watch", "--connect", endpoint, "--run", sc.run_id, pipe=True).proc)
        world = self.spawn(
            "world",
            "world",
            "--scenario",
            str(self.scenario_path),
            "--connect",
            endpoint,
            "--out",
            str(self.out),
            "--record",
            str(self.logs / "world.record.json"),
        )
        if self._await_world(world):
            if self.ros2 is not None:
                self._start_bridge(endpoint)
            self._start_agents(world, self.t0)
        agents = list(self.agents.values())
        if agents:
            self._say(
                f"run {sc.run_id}: router + world + {len(agents)} agents started "
                f"(pids {world.pid}, {agents[0].pid}..{agents[-1].pid}); logs in {self.logs}"
            )
        return world

    def _follow(self, world: Child, progress: _Progress) -> None:
        """Until the world exits: progress, start-up time, the router's and agents' exits, the
        scripted process faults at their sim times."""
        while world.proc.poll() is None:
            self._check()
            if self.startup_s is None and len(self.ready.up("agent")) >= self.sc.agents:
                self.startup_s = time.monotonic() - self.t0
            if self.router.proc.poll() is not None and not self.router.exit_reported and not self.faults.router_down:
                self.router.exit_reported = True
                progress.clear()
                echo(
                    f"\nerror: the router died (exit code {self.router.proc.returncode}); see {self.router.log_path}",
                    err=True,
                )
                self._end("router_died", f"the Zenoh router died (exit code {self.router.proc.returncode})")
                return
            for a in self.agents.values():
                if a.proc.poll() not in (None, 0) and not a.exit_reported:
                    a.exit_reported = True
                    if a.pid not in self.faults.killed:
                        progress.note(f"{a.name} exited with code {a.proc.returncode}; see {a.log_path}")
            t_sim = progress.update()
            if t_sim is not None:
                self.faults.step(t_sim)
            time.sleep(0.05 if self.faults.pending else 0.25)

    def _end(self, ended_by: str, detail: str) -> None:
        """The launcher ends the run: ``ended_by`` one of records.ENDINGS, ``detail`` in words."""
        self.ended, self.ended_detail = ended_by, detail

    def _finish(self, world: Child | None, progress: _Progress | None) -> int:
        """However the run ended: stop what still runs (each process writes its record),
        build the summary from the records, write it, show it; the exit code."""
        try:
            if world is not None and self.ended is not None and world.proc.poll() is None:
                self._stop_world(world)
            world_summary = self._world_record()
            if world is not None and self.ended is None and world.proc.returncode != 0:
                rc = world.proc.returncode
                what = f"killed by signal {-rc}" if rc < 0 else f"exit code {rc}"
                if progress is not None:
                    progress.clear()
                since = "" if world_summary is None else f"; its last record is from sim t={world_summary.sim_time_s:g} s"
                if (world_summary is not None and world_summary.ended_by == "disk_full") or _disk_full(self.out):
                    echo(f"error: the disk of {self.out} is full: the world stopped ({what}); see {world.log_path}", err=True)
                    self._end("disk_full", f"the disk of {self.out} is full: the world stopped ({what}){since}")
                else:
                    echo(f"error: the world process died ({what}); see {world.log_path}", err=True)
                    self._end("world_died", f"the world process died ({what}){since}")
            if progress is not None:
                ended = self.ended or (world_summary.ended_by if world_summary is not None else None)
                progress.update(final=True, rtf=world_summary and world_summary.real_time_factor, ended=ended)
        finally:
            if progress is not None:
                progress.close()
            self.faults.release()
            ready: Readiness | None = getattr(self, "ready", None)  # (none when the router did not start)
            if ready is not None:
                ready.close()
        if self.ended is None:
            stopped: list[int] | None = self._await_agents()
        else:
            self._stop_agents()
            stopped = []  # stopped with the run: not "had to be stopped after it"
        base = world_summary if world_summary is not None else self._no_world_record()
        summary = self._summary(base, self.t0, stopped)
        if self.ended is not None:
            summary = msgspec.structs.replace(summary, ended_by=self.ended, complete=False, ended_detail=self.ended_detail)
        elif summary.faults_not_done:
            echo(
                f"warning: the run ended at t={summary.sim_time_s:.1f} s, before {len(summary.faults_not_done)} scripted fault(s): "
                + "; ".join(summary.faults_not_done),
                err=True,
            )
        return self._write_summary(summary)

    def _write_summary(self, summary: records.Summary) -> int:
        """summary.json, shown unless quiet; when it cannot be written (a full disk), one line
        says so and the summary is printed instead (JSON on stdout: the only copy)."""
        path = self.out / "summary.json"
        try:
            records.write(path, summary)
            written = True
        except OSError as e:
            written = False
            if e.errno in DISK_FULL:
                summary = msgspec.structs.replace(
                    summary,
                    ended_by="disk_full" if self.ended is None else summary.ended_by,
                    ended_detail=summary.ended_detail or f"the disk of {self.out} is full: summary.json could not be written",
                    complete=False,
                )
            echo(f"error: could not write {path}: {e.strerror or e}; the summary follows on stdout", err=True)
        if self.show_summary:
            echo(format_summary(summary, self.out))
        if not written:
            echo(records.encode(summary).decode(), nl=False)
        if not (summary.complete and written):
            return EXIT_INCOMPLETE
        return EXIT_CONTROLLER_FAILED if summary.controller_failed else 0

    def _world_record(self) -> records.Summary | None:
        """The world's record: its last (final once it has exited, else its latest periodic
        one); None if it wrote none."""
        try:
            return records.read_summary(self.logs / "world.record.json")
        except (OSError, msgspec.DecodeError):  # (ValidationError is a DecodeError)
            return None

    def _stop_world(self, world: Child) -> None:
        """SIGTERM the world: it ends its flight, sends the end-of-run frame and writes its
        record; SIGKILL after STOP_GRACE_S (its last periodic record is then what it flew)."""
        signal_group(world.proc, signal.SIGTERM)
        try:
            world.proc.wait(timeout=STOP_GRACE_S)
        except subprocess.TimeoutExpired:
            signal_group(world.proc, signal.SIGKILL)
            world.proc.wait()

    def _stop_agents(self) -> None:
        """The run was stopped: SIGTERM every agent still running (each writes its record as
        it leaves), SIGKILL after STOP_GRACE_S."""
        _term_then_kill([a for a in self.agents.values() if a.proc.poll() is None])

    def _no_world_record(self) -> records.Summary:
        """The summary of a run whose world left no record (it never got to fly: the router
        did not start, an interrupt during start-up, a world killed while it built)."""
        return empty_summary(self.sc)

    def _await_agents(self) -> list[int]:
        """Let the agents see the end-of-run frame and leave on their own, within a grace that
        grows with their number (a signal cuts it short); then stop (SIGTERM, SIGKILL after
        STOP_GRACE_S) those still running. Returns the ids of the stopped ones."""
        grace = AGENT_EXIT_BASE_S + AGENT_EXIT_PER_AGENT_S * len(self.agents)
        deadline = time.monotonic() + grace
        for a in self.agents.values():
            while self.signal_received is None and time.monotonic() < deadline:
                try:
                    a.proc.wait(timeout=min(0.1, max(0.0, deadline - time.monotonic())))
                    break
                except subprocess.TimeoutExpired:
                    pass
        stopped = sorted(i for i, a in self.agents.items() if a.proc.poll() is None)
        if stopped:
            echo(
                f"warning: agents {stopped} had not exited {grace:.0f} s after the world; stopping them",
                err=True,
            )
            _term_then_kill([self.agents[i] for i in stopped])
        return stopped

    def _summary(self, world: records.Summary, t0: float, stopped: list[int] | None = None) -> records.Summary:
        """The world's record with what only the launcher knows: processes, agents' records, its
        faults. It is complete only if every agent left its record, or was killed on purpose
        by a scripted fault (which leaves none), and every agent's exit code is known."""
        pids: dict[str, list[int]] = {}
        for c in self.children:
            pids.setdefault(c.name, []).append(c.pid)
        agent_records = {a.name: records.read_agent(self._record_path(i)) for i, a in self.agents.items()}
        events = sorted([*world.events, *(records.EventRecord(**e) for e in self.faults.events)], key=lambda e: e.t)
        missing = sorted(i for i, a in self.agents.items() if agent_records[a.name] is None and a.pid not in self.faults.killed)
        unknown = sorted(i for i, a in self.agents.items() if a.proc.poll() is None)
        if (missing or unknown) and stopped is not None:  # (a world that died says so itself)
            echo(
                f"error: the summary lacks agents' records: {missing or 'none'} left no record, "
                f"{unknown or 'none'} no exit code; the run is not complete",
                err=True,
            )
        return msgspec.structs.replace(
            world,
            complete=world.complete and not missing and not unknown,
            agents_stopped=stopped or None,
            agent_records_missing=missing or None,
            events=events,
            processes={k: v[0] if len(v) == 1 else v for k, v in pids.items()},
            agent_exit_codes={a.name: a.proc.returncode for a in self.agents.values()},
            **_agents_part(world, agent_records),
            faults_not_done=[f"t={f.t:g} {f.describe()}" for f in self.sc.faults if f.t > (world.sim_time_s or 0.0)] or None,
            launcher_wall_time_s=round(time.monotonic() - t0, 3),
            startup_s=None if self.startup_s is None else round(self.startup_s, 3),
            ros2_bridge=self._bridge_record(),
        )

    def _await_world(self, world: Child) -> bool:
        """Wait until the world's token is up (its terrain and bodies are built); False if it died."""
        deadline = time.monotonic() + WORLD_BUILD_TIMEOUT_S
        while not self.ready.is_up("world", 0):
            self._check()
            if world.proc.poll() is not None:
                return False
            if time.monotonic() > deadline:
                echo(f"error: the world was not up after {WORLD_BUILD_TIMEOUT_S:.0f} s; see {world.log_path}", err=True)
                signal_group(world.proc, signal.SIGTERM)
                return False
            time.sleep(0.02)
        return True

    def _start_bridge(self, endpoint: str) -> None:
        """The ROS 2 bridge, up (its token seen) before the agents so that it sees the whole
        flight; a bridge that fails is reported and the run goes on without it."""
        extra = self.ros2.argv() if self.ros2 is not None else []
        if "--ros2-connect" not in extra:
            extra += ["--ros2-connect", endpoint]
        self.bridge = self.spawn(
            "ros2",
            "ros2",
            "--scenario",
            str(self.scenario_path),
            "--connect",
            endpoint,
            "--record",
            str(self.logs / "ros2.record.json"),
            *extra,
        )
        deadline = time.monotonic() + BRIDGE_UP_TIMEOUT_S
        while not self.ready.is_up("bridge", 0):
            if self.bridge.proc.poll() is not None or time.monotonic() > deadline:
                echo(f"warning: the ROS 2 bridge is not up; the run goes on without it; see {self.bridge.log_path}", err=True)
                return
            time.sleep(0.02)
        self._say(f"ROS 2 bridge up (pid {self.bridge.pid}); logs in {self.bridge.log_path}")

    def _bridge_record(self) -> dict | None:
        """The bridge's exit record, once it has left (it leaves when the world does)."""
        if self.bridge is None:
            return None
        try:
            self.bridge.proc.wait(timeout=STOP_GRACE_S)
        except subprocess.TimeoutExpired:
            signal_group(self.bridge.proc, signal.SIGTERM)
            try:
                self.bridge.proc.wait(timeout=STOP_GRACE_S)
            except subprocess.TimeoutExpired:
                signal_group(self.bridge.proc, signal.SIGKILL)
        path = self.logs / "ros2.record.json"
        try:
            rec = json.loads(path.read_text())
        except (OSError, ValueError):
            return {"exit_code": self.bridge.proc.returncode, "record": None}
        return {"exit_code": self.bridge.proc.returncode, **rec}

    def _start_agents(self, world: Child, t0: float) -> None:
        """Launch every agent, keeping at most a few per core starting (launched, token not
        yet seen) at any moment, so that hundreds of processes on a few cores all get up."""
        window = STARTING_PER_CORE * (os.cpu_count() or 1)
        todo = list(range(self.sc.agents))
        shown = time.monotonic()
        while todo and world.proc.poll() is None:
            self._check()
            up = self.ready.up("agent")
            starting = [i for i, a in self.agents.items() if i not in up and a.proc.poll() is None]
            while todo and len(starting) < window:
                i = todo.pop(0)
                self.agents[i] = self._spawn_agent(i)
                starting.append(i)
            if time.monotonic() - shown > 2.0:
                shown = time.monotonic()
                self._say(f"  starting agents: {len(up)} of {self.sc.agents} up after {shown - t0:.0f} s")
            time.sleep(0.02)

    def _record_path(self, i: int) -> Path:
        return self.logs / f"agent-{i}.record.json"

    def _spawn_agent(self, i: int) -> Child:
        self._record_path(i).unlink(missing_ok=True)  # a respawned agent writes its own
        argv = ["--id", str(i), "--scenario", str(self.scenario_path), "--connect", self.sc.endpoint]
        argv += ["--record", str(self._record_path(i))]
        name = f"agent-{i}"
        if self.agents_start == "fork":
            return self._fork_agent(name, argv)
        return self.spawn(name, *argv, module="zswarm.agent")  # the light entry point: no click, no scenario-tree CLI

    def _fork_agent(self, name: str, argv: list[str]) -> Child:
        """Agent ``name`` forked from the fork server (started with the first agent)."""
        if self.forks is None:
            fh = open(self.logs / "zygote.log", "ab", buffering=0)
            self.forks = ForkServer(lambda cmd: self._popen_pipes(cmd, fh), label=str(self.out))
            fh.close()
            self.children.append(Child("zygote", self.forks.proc, self.logs / "zygote.log"))
        held = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
        try:
            env = {**self.tls_env, **self.credentials.get(name, {})}
            proc = self.forks.fork(name, argv, self.logs / f"{name}.log", env)
            child = Child(name, proc, self.logs / f"{name}.log")  # type: ignore[arg-type]  (Popen's part of it)
            self.children.append(child)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, held)
        return child

    @staticmethod
    def _popen_pipes(cmd: list[str], fh) -> subprocess.Popen:
        return subprocess.Popen(
            cmd,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=fh,
            start_new_session=True,
            preexec_fn=die_with_parent,
            env=_child_env(),
        )

    def _respawn_agent(self, i: int) -> Child:
        self.agents[i] = self._spawn_agent(i)
        return self.agents[i]

    def _router_argv(self, endpoint: str) -> list[str]:
        """The router's command, the same for every start of it: with ``--auth`` its users
        and access rules (``auth/router.json``); TLS reaches it through :meth:`spawn`'s
        environment (``tls_env``: its certificate and key)."""
        auth_args = ["--auth-config", str(self.out / "auth" / "router.json")] if self.auth else []
        return ["router", "--listen", endpoint, *auth_args]

    def _restart_router(self, endpoint: str) -> Child:
        # the first start's command: a router restarted without --auth-config would admit any
        # client and refuse every process that presents credentials (issue 29)
        self.router = self.spawn("router", *self._router_argv(endpoint))
        return self.router

    def _say(self, msg: str) -> None:
        if not self.quiet:
            echo(msg)


#: The endings that are the flight's own: the progress then ends on its 100 % line.
FLIGHT_ENDS = ("duration", "arena")


class _Progress:
    """Progress from the tail of metrics.csv: a tqdm bar on a terminal (stderr, at most 80
    columns), one log line every 10 % of the longest sim time otherwise (CI, files).

    A run with a border ends when a UAV reaches it or at its longest time, whichever comes
    first: its progress shows the sim time and that rule (``until the border or 1216 s``),
    never a share or a time left that the border would make wrong. A run without one shows
    its share and the time left at the world's real-time factor.

    The real-time factor and the lag behind the wall clock are the world's own (its periodic
    record, ``record``: sim time over wall time since its first tick, the most its sim time
    fell behind), the very numbers its summary ends with, so that the warnings and the summary agree."""

    def __init__(self, metrics: Path, sc: Scenario, quiet: bool, record: Path | None = None):
        self.path = metrics
        self.record = record
        # the run's sim time: estimated at the start, known once the hover starts (take-off
        # takes what it takes), exact once flocking starts
        self.total = sc.takeoff_altitude_m / sc.tracker.vertical_speed_mps + 3.0 + sc.hover_s + sc.duration_s
        self.hover_s, self.duration_s = sc.hover_s, sc.duration_s
        self.border = bool(sc.arena.polygon_m)  # a UAV at the border ends the run (before self.total)
        self.phases_seen: set[str] = set()
        self.tty = sys.stderr.isatty()
        self.quiet = quiet
        self.next_decile = 1
        self.realtime = sc.pace == "realtime"
        self._warn_behind_s = 1.0  # the next lag behind the wall clock that is noted (doubling)
        self.world_rtf: float | None = None  # the world's real-time factor, from its latest record
        self._record_mtime = 0.0
        self._record_seen = time.monotonic()  # when the record last changed (monotonic clock [s])
        self._stall_noted = False
        self.bar = None
        self._offset = 0  # how far metrics.csv has been read [bytes]
        self.row: dict | None = None  # the last row read

    def _new_rows(self) -> list[dict]:
        """The complete rows appended to metrics.csv since the last call (each a dict by column)."""
        new, self._offset = read_new_rows(self.path, self._offset, METRIC_COLUMNS)  # a row being written waits
        rows = []
        for text in new:
            row: dict[str, Any] = dict(text)
            try:
                row["t"], row["order"] = float(row["t"]), float(row["order"])
                row["order_moving"] = float(row.get("order_moving") or "nan")
            except ValueError:
                continue
            rows.append(row)
        return rows

    def note(self, msg: str) -> None:
        if self.bar is not None:
            self.bar.clear()
        echo(f"warning: {msg}", err=True)
        if self.bar is not None:
            self.bar.refresh()

    def clear(self) -> None:
        """Clear the bar (on a terminal) before a line of our own."""
        if self.bar is not None:
            self.bar.clear()

    def update(self, final: bool = False, rtf: float | None = None, ended: str | None = None) -> float | None:
        """Show progress; return the sim time of the last metrics row (None before the first).
        ``rtf``: the real-time factor to show (at the end, the world's own); ``ended``: at the
        end, how the run ended (records.ENDINGS): a flight that did not end by itself
        (duration, arena) ends on a line that says so, at the sim time it got to."""
        self._read_record()
        if rtf is not None:
            self.world_rtf = rtf
        rows = self._new_rows()
        for row in rows:
            self._follow_phase(row)
            if not self.quiet and not self.tty:
                self._lines(row)
        if rows:
            self.row = rows[-1]
        row = self.row
        cut = final and ended is not None and ended not in FLIGHT_ENDS
        if row is None:
            if cut and not self.quiet:
                echo(f"progress ended before the first tick: ended by {ended}")
            return None
        t = row["t"]
        if self.quiet:
            return t
        if cut:
            self._cut(row, ended or "")
        elif self.tty:
            self._bar(row, final)
        elif final:
            self.next_decile = 10  # the run's end is the last line, whatever the estimate said
            self._lines(row, final=True, ended=ended)
        return t

    def _read_record(self) -> None:
        """The world's real-time factor and lag from its periodic record, when it changed;
        in real time, a note at each doubling of the lag, and one when the record stops coming."""
        if self.record is None:
            return
        try:
            mtime = self.record.stat().st_mtime
        except OSError:
            return
        now = time.monotonic()
        if mtime == self._record_mtime:
            stale = now - self._record_seen
            if self.realtime and self.row is not None and stale > STALL_NOTE_S and not self._stall_noted:
                self._stall_noted = True
                self.note(f"the world has written no record for {stale:.0f} s (sim t={self.row['t']:.0f} s): it may be stuck")
            return
        try:
            rec = records.read_summary(self.record)
        except (OSError, ValueError, msgspec.MsgspecError):
            return  # being rewritten: the next call reads it
        self._record_mtime, self._record_seen, self._stall_noted = mtime, now, False
        self.world_rtf = rec.real_time_factor
        behind = rec.realtime_behind_s
        if self.realtime and behind is not None and behind >= self._warn_behind_s:
            self.note(
                f"the world is {behind:.1f} s behind real time at sim t={rec.sim_time_s:.0f} s"
                + ("" if rec.real_time_factor is None else f" (real-time factor {rec.real_time_factor:.2f} so far)")
                + ": this run is not keeping real time"
            )
            while self._warn_behind_s <= behind:
                self._warn_behind_s *= 2.0

    def _follow_phase(self, row: dict) -> None:
        phase, t = row["phase"], row["t"]
        if phase not in self.phases_seen:
            self.phases_seen.add(phase)
            if phase == "hover" and "flock" not in self.phases_seen:
                self.total = t + self.hover_s + self.duration_s
            elif phase == "flock":
                self.total = t + self.duration_s

    def _speed(self) -> str:
        return "x? real time" if self.world_rtf is None else f"x{self.world_rtf:.1f} real time"

    def _state(self, row: dict) -> str:
        return (
            f"{row['phase']}, {self._speed()}, flock psi {row['order_moving']:.3f}, groups {row['groups']}, "
            f"alive {row['alive']}, flying {row.get('flying', row['alive'])}"
        )

    def _until(self) -> str:
        """What ends the run: the border or the longest sim time (or that time alone)."""
        return f"until the border or {self.total:.0f} s" if self.border else f"of {self.total:.0f} s"

    def _cut(self, row: dict, ended: str) -> None:
        """The last line of a flight that was cut short: where it got to, and why it ended."""
        t = row["t"]
        if self.tty:
            if self.bar is None:
                self._bar(row, False)
            assert self.bar is not None
            self.bar.n = round(min(t, self.bar.total or t), 1)
            self.bar.set_postfix_str(f"{row['phase']}, ended: {ended}", refresh=False)
            self.bar.refresh()
            return
        echo(f"progress ended: sim {t:.1f} s {self._until()}, {self._state(row)}; ended by {ended}")

    def _lines(self, row: dict, final: bool = False, ended: str | None = None) -> None:
        """Off a terminal: a line for each 10 % of the longest sim time this row reaches (the
        time left only where no border can end the run sooner), and the end's line."""
        t = row["t"]
        if final:
            how = "the border reached" if ended == "arena" else "the longest time flown" if ended == "duration" else "done"
            echo(f"progress done: sim {t:.1f} s {self._until()}: {how}; {self._state(row)}")
            return
        frac = t / self.total
        while self.next_decile <= 9 and frac >= self.next_decile / 10 - 1e-9:
            if self.border:
                echo(f"progress: sim {t:.1f} s {self._until()}, {self._state(row)}")
            else:
                r = self.world_rtf
                eta = "" if r is None or r <= 0 else f", about {max(0.0, self.total - t) / r:.0f} s left"
                echo(f"progress {self.next_decile * 10:3d} %: sim {t:.1f} {self._until()}, {self._state(row)}{eta}")
            self.next_decile += 1

    def _bar(self, row: dict, final: bool) -> None:
        """On a terminal: a tqdm bar, at most 80 columns; the share and time left only for a
        run no border can end sooner, else the sim time and what ends the run."""
        t = row["t"]
        if self.bar is None:
            from tqdm import tqdm

            size = shutil.get_terminal_size((80, 24))  # (0, 0) on a fresh pty: the fallback
            fmt = (
                "sim {n:.0f} s {desc}, {elapsed}{postfix}"
                if self.border
                else "{percentage:3.0f}%|{bar}| sim {n:.0f}/{total:.0f} s, {remaining} left{postfix}"
            )
            self.bar = tqdm(
                total=round(self.total, 1),
                initial=round(t, 1),
                unit="s",
                ncols=min(80, size.columns),
                nrows=max(size.lines, 2),  # tqdm hides a bar beyond the screen's height
                bar_format=fmt,
                desc=self._until(),
                dynamic_ncols=False,
                leave=True,
            )
        self.bar.total = max(round(self.total, 1), round(t, 1))
        self.bar.set_description_str(self._until(), refresh=False)
        self.bar.n = round(t if self.border or not final else self.bar.total, 1)
        x = "" if self.world_rtf is None else f"x{self.world_rtf:.1f} "
        self.bar.set_postfix_str(
            f"{x}{row['phase']} ψv{row['order_moving']:.2f} g{row['groups']} f{row.get('flying', '?')}", refresh=False
        )
        self.bar.refresh()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def format_summary(summary: records.Summary, out: Path) -> str:
    """The summary ``zswarm run`` prints (results/summary_text.py renders it, as report.md's)."""
    return terminal_text(msgspec.to_builtins(summary), out)


def warning_lines(s: dict) -> list[str]:
    """Lines that say what makes this run's numbers suspect (world/verdict.py's summary_warnings)."""
    return summary_text.warning_lines(s, controller=False)


def controller_lines(s: dict) -> list[str]:
    """The summary's first line when the controller failed at any flocking instant
    (world/verdict.py's controller_warnings)."""
    return summary_text.warning_lines(s, run=False)


def _term_then_kill(children: list[Child]) -> None:
    """SIGTERM each child's process group (each writes its record as it leaves), SIGKILL
    those still running STOP_GRACE_S later."""
    for c in children:
        signal_group(c.proc, signal.SIGTERM)
    until = time.monotonic() + STOP_GRACE_S
    for c in children:
        try:
            c.proc.wait(timeout=max(0.0, until - time.monotonic()))
        except subprocess.TimeoutExpired:
            signal_group(c.proc, signal.SIGKILL)
            c.proc.wait(timeout=STOP_GRACE_S)


def _kinds(world: dict[str, int], agents: list[records.AgentRecord]) -> dict[str, int]:
    """The world's refusals by kind, then the agents', summed over agents as ``agent:<kind>``."""
    out = dict(world)
    for r in agents:
        for kind, count in (r.rejected_by_kind or {}).items():
            out[f"agent:{kind}"] = out.get(f"agent:{kind}", 0) + count
    return out


def _median_parts(per_agent: list[dict[str, float] | None]) -> dict[str, float] | None:
    """Each part's median over the agents that reported it (``AgentRecord.instant_cpu_us``)."""
    known = [d for d in per_agent if d]
    if not known:
        return None
    return {k: round(float(statistics.median(d[k] for d in known if k in d)), 1) for k in known[0]}


def _agents_part(world: records.Summary, agent_records: dict[str, records.AgentRecord | None]) -> dict[str, Any]:
    """The summary's fields that come from the agents' exit records (by process name)."""
    by_process = {
        "world": world.rejected_messages,
        **{name: r.rejected if r is not None else 0 for name, r in agent_records.items()},
    }
    known = {name: r for name, r in agent_records.items() if r is not None}
    return dict(
        rejected_messages=sum(by_process.values()),
        rejected_by_process=by_process,
        agent_max_rss_mb={name: r.max_rss_mb for name, r in known.items()},
        agent_cpu_s={name: r.cpu_s for name, r in known.items() if r.cpu_s is not None},
        agent_pss_mb={name: r.pss_mb for name, r in known.items() if r.pss_mb is not None},
        agent_uss_mb={name: r.uss_mb for name, r in known.items() if r.uss_mb is not None},
        agent_instant_cpu_us=_median_parts([r.instant_cpu_us for r in known.values()]),
        agent_radio_sent={name: r.radio_sent for name, r in known.items() if r.radio_sent is not None},
        agent_radio_heard={name: r.radio_heard for name, r in known.items() if r.radio_heard is not None} or None,
        rejected_by_kind=_kinds(world.rejected_by_kind, list(known.values())),
        controller_errors=sum(r.controller_errors or 0 for r in known.values()),
        **controller_health(world, {r.agent: r.controller_errors or 0 for r in known.values()}),
        agent_controller_errors={name: r.controller_errors for name, r in known.items() if r.controller_errors} or None,
    )


def empty_summary(sc: Scenario) -> records.Summary:
    """The summary of a run that flew nothing (no world record): the scenario's settings, zero
    ticks, nothing measured; not complete, ended_by ``stopped`` until the caller says how
    (the world's own builder, :func:`zswarm.world.summary.build_summary`, with no flight)."""
    return build_summary(sc, None)


def summary_if_none(out: Path, sc: Scenario, signal_name: str) -> None:
    """A run stopped by ``signal_name`` (SIGINT or SIGTERM) before its launcher flew anything:
    a summary.json that says so, unless there is one (a failure to write it is let go: the
    run folder may be what failed)."""
    path = Path(out) / "summary.json"
    if path.exists():
        return
    how = "interrupted" if signal_name == "SIGINT" else "terminated"
    summary = msgspec.structs.replace(
        empty_summary(sc), ended_by=how, ended_detail=f"{signal_name} to zswarm run before its processes started"
    )
    try:
        records.write(path, summary)
    except OSError:
        pass


class RebuildError(ValueError):
    """``zswarm report`` cannot (or must not) rebuild this folder's summary.json."""


def launcher_alive(run_dir: Path) -> int | None:
    """The pid of the ``zswarm run`` that flies ``run_dir``, if it is still running."""
    try:
        pid = int((Path(run_dir) / "logs" / "launcher.pid").read_text().split()[0])
        cmd = Path(f"/proc/{pid}/cmdline").read_bytes()
    except (OSError, ValueError, IndexError):
        return None
    return pid if b"zswarm" in cmd else None


#: A world's periodic record younger than this [s] may be from a world still flying (its
#: records come every 2 s, spaced out to tens of seconds for a long, large flight).
REBUILD_RECORD_AGE_S = 60.0


def rebuild_summary(run_dir: Path, world_gone: bool = False) -> records.Summary:
    """summary.json for a run folder that has none (``zswarm run`` was killed, or the world
    flew without a launcher and died): the world's last record (``logs/world.record.json``,
    its final or its latest periodic one) with the agents' exit records, as the launcher
    would have built it; ``complete: false`` and ``ended_by`` saying how it ended. Writes
    it and returns it; RebuildError when there is nothing to build it from or the run is
    still going. ``world_gone``: the caller saw the world's end (``report --wait``: its token
    gone, or a restarted world refusing), so a fresh record of one in flight is its last."""
    run_dir = Path(run_dir)
    pid = launcher_alive(run_dir)
    if pid is not None:
        raise RebuildError(f"{run_dir}: the run is still going (zswarm run, pid {pid}): no summary yet")
    try:
        world = records.read_summary(run_dir / "logs" / "world.record.json")
        sc = read_scenario(run_dir)
    except OSError as e:
        raise RebuildError(f"{run_dir}: nothing to rebuild summary.json from ({e.strerror}: {e.filename})") from None
    except (msgspec.DecodeError, ScenarioError) as e:
        raise RebuildError(f"{run_dir}: cannot rebuild summary.json: {e}") from None
    launched = (run_dir / "logs" / "launcher.pid").exists() or (run_dir / "logs" / "router.log").exists()
    if world.ended_by == "in_flight" and not world_gone:
        # a world on its own (a container) writes no launcher.pid: a fresh record may be a live flight's
        age = time.time() - (run_dir / "logs" / "world.record.json").stat().st_mtime
        if age < REBUILD_RECORD_AGE_S:
            raise RebuildError(f"{run_dir}: the world's record is {age:.0f} s old: its world may still be flying")
    if world.ended_by == "in_flight":
        ended_by, detail = "world_died", f"the world process died; its last periodic record is from sim t={world.sim_time_s:g} s"
        if launched:
            detail += "; zswarm run left no summary either"
    elif world.ended_by == "stopped" and launched:
        ended_by, detail = "launcher_died", f"zswarm run died (the world was stopped at sim t={world.sim_time_s:g} s)"
    else:
        ended_by, detail = world.ended_by, f"ended by {world.ended_by} at sim t={world.sim_time_s:g} s"
        if launched:
            detail += ", but zswarm run died before it wrote summary.json"
    agent_records = {f"agent-{i}": records.read_agent(run_dir / "logs" / f"agent-{i}.record.json") for i in range(sc.agents)}
    missing = sorted(i for i in range(sc.agents) if agent_records[f"agent-{i}"] is None)
    summary = msgspec.structs.replace(
        world,
        complete=False,
        ended_by=ended_by,
        ended_detail=detail + "; rebuilt by zswarm report",
        agent_records_missing=missing or None,
        agent_exit_codes={name: (r.exit_code if r is not None else None) for name, r in agent_records.items()},
        **_agents_part(world, agent_records),
        faults_not_done=[f"t={f.t:g} {f.describe()}" for f in sc.faults if f.t > (world.sim_time_s or 0.0)] or None,
    )
    records.write(run_dir / "summary.json", summary)
    return summary
