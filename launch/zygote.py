"""A fork server for agent processes: import once, fork N times.

An agent process spends most of its start-up importing (numpy, msgspec, zenoh's module,
the agent code: ≈ 0.25 s of CPU each, 64 s for 300 agents on two cores). The zygote
(``python -m zswarm.launch.zygote``, started by the launcher) imports all of it once,
then forks one child per agent on request; each child opens its own Zenoh session after
the fork, as an exec'd agent does. The zygote is single-threaded and opens no Zenoh
session, so nothing of Zenoh's runtime exists when it forks (:func:`runtime_threads`
checks before every fork and the zygote refuses to fork otherwise).

Its one optional argument, a label (the launcher gives the run folder), is not read: it is
on the command line, which every forked agent keeps, so ``ps`` shows whose agents they are.

Protocol, one JSON object per line. In (stdin): ``{"name": "agent-3", "argv": [...],
"log": "/path/agent-3.log", "env": {...}}``. Out (stdout): ``{"name": ..., "pid": P}``
once forked (or ``{"name": ..., "error": "..."}``), and ``{"exit": P, "rc": R}`` when a
child ends (R negative: killed by signal −R), as :class:`subprocess.Popen` reports it.
The children are in process groups of their own and get SIGTERM when the zygote dies;
the zygote gets SIGTERM when the launcher dies. EOF on stdin: the zygote waits for its
children, then exits.
"""

from __future__ import annotations

import ctypes
import json
import os
import select
import signal
import sys
import time
from pathlib import Path

# what every agent needs, imported once here (the fork shares these pages)
import msgspec  # noqa: F401
import numpy  # noqa: F401
import zenoh  # noqa: F401

import zswarm.agent.flocking  # noqa: F401  (the default law)
import zswarm.agent.node  # noqa: F401
from zswarm.agent.__main__ import main as agent_main
from zswarm.launch.processes import die_with_parent

PR_SET_NAME = 15


def warm() -> float:
    """Decode a default scenario once, as each agent decodes its own: msgspec's type
    information and the sections' bounds (``config.section``) are built on the first decode
    (≈ 45-60 ms of CPU, every agent's largest start-up cost after its imports) and kept in
    module caches, which the forked children share. Starts no thread. Its CPU time [s]."""
    from zswarm.config import from_json, resolve, to_json
    from zswarm.sensors import registry

    c0 = time.process_time()
    from_json(to_json(resolve({})))
    registry.layout()
    return time.process_time() - c0


def runtime_threads() -> int:
    """Threads of this process now (the OS's count, not Python's): 1 before a safe fork."""
    try:
        return len(os.listdir("/proc/self/task"))
    except OSError:
        return 1


def _set_name(name: str) -> None:
    """The process's name (``comm``: what top and ``ps -o comm`` show), at most 15 bytes;
    its command line stays the server's."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_NAME, name.encode()[:15], 0, 0, 0)
    except OSError:
        pass


def _child(req: dict) -> int:
    """In the forked child: become agent ``req`` and run it; never returns to the loop."""
    os.setsid()  # a process group of its own, as an exec'd agent has
    die_with_parent()
    _set_name(req["name"])
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGCHLD, signal.SIGPIPE):
        signal.signal(sig, signal.SIG_DFL)
    devnull = os.open(os.devnull, os.O_RDONLY)
    log = os.open(req["log"], os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    os.dup2(devnull, 0)
    os.dup2(log, 1)
    os.dup2(log, 2)
    os.close(devnull)
    os.close(log)
    os.environ.update(req.get("env") or {})
    sys.argv = ["zswarm agent", *req["argv"]]
    try:
        rc = agent_main(req["argv"])
    except SystemExit as e:
        rc = e.code if isinstance(e.code, int) else 1
    except BaseException:
        import traceback

        traceback.print_exc()
        rc = 1
    sys.stdout.flush()
    sys.stderr.flush()
    return int(rc or 0)


def _say(obj: dict) -> None:
    sys.stdout.write(json.dumps(obj) + "\n")
    sys.stdout.flush()


def _reap(children: set[int]) -> None:
    while children:
        try:
            pid, status = os.waitpid(-1, os.WNOHANG)
        except ChildProcessError:
            return
        if pid == 0:
            return
        children.discard(pid)
        _say({"exit": pid, "rc": os.waitstatus_to_exitcode(status)})


def _log(text: str) -> None:
    sys.stderr.write(f"zswarm fork server (pid {os.getpid()}): {text}\n")
    sys.stderr.flush()


def main() -> int:
    die_with_parent()
    warm_s = warm()
    _log(
        f"ready, the agent's code imported in {time.process_time() - warm_s:.2f} s of CPU, a scenario decoded in {warm_s * 1e3:.0f} ms"
    )
    forked = 0
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    children: set[int] = set()
    stdin = sys.stdin.buffer
    buf = b""
    eof = False
    while not eof or children:
        _reap(children)
        if eof:
            select.select([], [], [], 0.05)
            continue
        ready, _, _ = select.select([stdin], [], [], 0.05)
        if not ready:
            continue
        chunk = os.read(stdin.fileno(), 65536)
        if not chunk:
            eof = True
            continue
        buf += chunk
        while b"\n" in buf:
            line, buf = buf.split(b"\n", 1)
            if not line.strip():
                continue
            req = json.loads(line)
            threads = runtime_threads()
            if threads != 1:  # a thread (zenoh's runtime, say) would be half-copied into the child
                _say({"name": req["name"], "error": f"the zygote has {threads} threads: not forking"})
                continue
            Path(req["log"]).parent.mkdir(parents=True, exist_ok=True)
            sys.stdout.flush()
            pid = os.fork()
            if pid == 0:
                os._exit(_child(req))
            children.add(pid)
            forked += 1
            _say({"name": req["name"], "pid": pid})
    _log(f"done: {forked} agents forked, every one has exited")
    return 0


if __name__ == "__main__":
    sys.exit(main())
