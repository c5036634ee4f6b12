"""``python -m zswarm.env.fly SCENARIO.json RUN_DIR [PARENT_PID]``: the process graph of one env episode.

The learning env (``SwarmParallelEnv(in_process=False)``) starts this as a process of its
own: ``zswarm run``'s launcher (router, world, one agent process per UAV) on the env's
scenario, into the empty RUN_DIR, with the run options in ``options.json`` beside SCENARIO.json
(:class:`~zswarm.launch.options.RunOptions`; quiet without it). Its exit code is the launcher's.

It never outlives the env: it stops (SIGTERM to itself: the launcher stops the world and the
agents, each with a parent-death signal of its own) when its stdin reaches EOF (the env holds
the other end: it closed it, or died), and with PARENT_PID it gets SIGTERM when that parent
dies (set here, then checked against a parent that died first). It is the subreaper of what
it starts (an agent whose fork server died is re-parented here, not to init), and before it
exits it kills and reaps whatever of that is left, so once it has exited nothing it started
runs. An episode whose env died leaves no folder either: orphaned, it removes its own
(the env removes it otherwise, once this process is gone).
"""

from __future__ import annotations

import ctypes
import os
import shutil
import signal
import sys
import threading
import time
from pathlib import Path

PR_SET_PDEATHSIG = 1
PR_SET_CHILD_SUBREAPER = 36


def _prctl(option: int, value: int) -> None:
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(option, value, 0, 0, 0)
    except OSError:
        pass


def _watch_stdin() -> None:
    """SIGTERM to this process once stdin reaches EOF (or fails)."""

    def watch() -> None:
        try:
            while os.read(0, 4096):
                pass
        except OSError:
            pass
        os.kill(os.getpid(), signal.SIGTERM)

    threading.Thread(target=watch, name="zswarm-env-parent", daemon=True).start()


def _children() -> list[int]:
    """This process's children now (its own and the orphans re-parented to it)."""
    me = os.getpid()
    out = []
    for name in os.listdir("/proc"):
        if name.isdigit():
            try:
                with open(f"/proc/{name}/stat", "rb") as f:
                    stat = f.read()
            except OSError:
                continue
            if int(stat[stat.rfind(b")") + 2 :].split()[1]) == me:
                out.append(int(name))
    return out


def reap_all(grace_s: float = 5.0) -> None:
    """SIGTERM, then after ``grace_s`` SIGKILL, every child left, and reap each."""
    deadline = time.monotonic() + grace_s
    sig = signal.SIGTERM
    while True:
        left = _children()
        if not left:
            return
        if time.monotonic() > deadline:
            sig = signal.SIGKILL
        for pid in left:
            try:
                os.kill(pid, sig)
            except OSError:
                pass
        time.sleep(0.05)
        for pid in left:
            try:
                os.waitpid(pid, os.WNOHANG)
            except ChildProcessError:
                pass


def main(argv: list[str]) -> int:
    scenario, folder = Path(argv[0]), Path(argv[1])
    parent = int(argv[2]) if len(argv) > 2 else os.getppid()
    if len(argv) > 2:  # the env's pid: SIGTERM when it dies, and it may have died already
        _prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
        if os.getppid() != parent:
            return 1
    _prctl(PR_SET_CHILD_SUBREAPER, 1)
    _watch_stdin()
    from zswarm.config import from_json
    from zswarm.launch import api
    from zswarm.launch.options import RunOptions

    try:
        sc = api.prepare(from_json(scenario.read_bytes()))
        written = scenario.with_name("options.json")
        if written.exists():
            options = RunOptions.from_json(written.read_bytes(), sc)
        else:
            options = RunOptions(sc, quiet=True, show_summary=False)
        return api.fly_one(options, folder)
    except KeyboardInterrupt:  # the launcher's Interrupted: a SIGTERM stopped the run, every process stopped
        return 1
    finally:
        reap_all()
        if os.getppid() != parent:  # the env is gone: nobody else removes the episode's folder
            shutil.rmtree(scenario.parent, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
