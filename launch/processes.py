"""Child processes and local ports: what the launcher and the viewer commands share."""

from __future__ import annotations

import ctypes
import json
import os
import select
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

PR_SET_PDEATHSIG = 1


@dataclass
class Child:
    name: str
    proc: subprocess.Popen
    log_path: Path
    exit_reported: bool = field(default=False)

    @property
    def pid(self) -> int:
        return self.proc.pid


def free_port() -> int:
    """A TCP port on 127.0.0.1 that is free now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def die_with_parent() -> None:
    """``preexec_fn``: the child gets SIGTERM when its parent dies, however it dies; and
    SIGINT/SIGTERM are not blocked in it (the launcher holds them while it forks, and a
    child inherits the mask)."""
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    except OSError:
        pass


def signal_group(proc: subprocess.Popen, sig: int) -> None:
    """Send ``sig`` to the child's whole process group (it is gone already: nothing)."""
    try:
        os.killpg(proc.pid, sig)
    except (ProcessLookupError, PermissionError):
        pass


def _exists(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class ForkedProcess:
    """A child of the fork server, with the part of :class:`subprocess.Popen` the launcher
    uses (``pid``, ``returncode``, ``poll``, ``wait``); its exit comes from the server."""

    def __init__(self, pid: int, server: ForkServer):
        self.pid = pid
        self.returncode: int | None = None
        self._server = server

    def poll(self) -> int | None:
        self._server.pump(0.0)
        return self.returncode

    def wait(self, timeout: float | None = None) -> int | None:
        """Its exit code once the server reports it; None if the server is gone and so is
        the process (its code is then unknown)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while self.returncode is None:
            if self._server.proc.poll() is not None and not _exists(self.pid):
                return None
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0:
                raise subprocess.TimeoutExpired(f"agent pid {self.pid}", timeout or 0.0)
            self._server.pump(0.05 if left is None else min(0.05, left))
        return self.returncode


class ForkServer:
    """The launcher's end of :mod:`zswarm.launch.zygote`: one server process, and
    :meth:`fork` for each agent (its output to ``log``)."""

    def __init__(self, popen: Callable[[list[str]], subprocess.Popen], label: str = ""):
        """``popen(cmd)``: how the launcher starts a child (its environment, process group);
        ``label`` (the run folder) goes on the server's command line, which every forked
        agent keeps: ``ps`` shows which run an agent flies for."""
        self.proc = popen([sys.executable, "-m", "zswarm.launch.zygote", *([label] if label else [])])
        self._buf = b""
        self._children: dict[int, ForkedProcess] = {}
        self._exited: dict[int, int] = {}  # exits read before the fork's reply was

    def fork(self, name: str, argv: list[str], log: Path, env: dict[str, str], timeout: float = 60.0) -> ForkedProcess:
        assert self.proc.stdin is not None
        self.proc.stdin.write((json.dumps({"name": name, "argv": argv, "log": str(log), "env": env}) + "\n").encode())
        self.proc.stdin.flush()
        deadline = time.monotonic() + timeout
        while True:
            for msg in self._read(max(0.0, deadline - time.monotonic())):
                if msg.get("name") == name:
                    if "error" in msg:
                        raise OSError(f"fork server: {msg['error']}")
                    child = ForkedProcess(msg["pid"], self)
                    child.returncode = self._exited.pop(child.pid, None)
                    self._children[child.pid] = child
                    return child
            if time.monotonic() > deadline or self.proc.poll() is not None:
                raise OSError(f"fork server: no answer for {name} (exit code {self.proc.poll()})")

    def pump(self, timeout: float) -> None:
        """Take the exits the server reported (waiting up to ``timeout`` for one)."""
        self._read(timeout)

    def _read(self, timeout: float) -> list[dict]:
        assert self.proc.stdout is not None
        fd = self.proc.stdout.fileno()
        ready, _, _ = select.select([fd], [], [], timeout)
        msgs = []
        if ready:
            chunk = os.read(fd, 65536)
            self._buf += chunk
            while b"\n" in self._buf:
                line, self._buf = self._buf.split(b"\n", 1)
                try:
                    msg = json.loads(line)
                except ValueError:
                    continue
                if "exit" in msg:
                    child = self._children.get(msg["exit"])
                    if child is not None:
                        child.returncode = msg["rc"]
                    else:
                        self._exited[msg["exit"]] = msg["rc"]
                else:
                    msgs.append(msg)
        return msgs

    def close(self) -> None:
        """No more forks: the server exits once its children have."""
        if self.proc.stdin is not None and not self.proc.stdin.closed:
            try:
                self.proc.stdin.close()
            except OSError:
                pass
