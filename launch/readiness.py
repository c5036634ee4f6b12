"""Who is up: liveliness tokens, measured — not waited for blindly.

:func:`watch` runs in its own small process (``zswarm watch``), so that the launcher
never holds a Zenoh session while it forks children. It prints one line per change of
a run's liveliness tokens, ``+ agent 3`` or ``- world 0``, and exits when its stdin
closes (the launcher went away) or on SIGTERM. :class:`Readiness` is the launcher's
side: it reads those lines in a thread and answers "who is up now?".
"""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time

#: Launch at most this many agents that are not yet up, per core: enough to keep the
#: cores busy with imports and handshakes, few enough that none starves for minutes.
STARTING_PER_CORE = 4


def watch(connect: list[str], run: str) -> int:
    """Print ``+ role i`` / ``- role i`` for every liveliness change of run ``run``."""
    import zenoh

    from zswarm.wire import keys
    from zswarm.wire.session import open_client

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    out_lock = threading.Lock()

    def on_sample(sample: zenoh.Sample) -> None:
        token = keys.alive_of(sample.key_expr)
        if token is None:
            return
        sign = "+" if sample.kind == zenoh.SampleKind.PUT else "-"
        with out_lock:
            try:
                print(f"{sign} {token[0]} {token[1]}", flush=True)
            except (BrokenPipeError, ValueError):
                stop.set()

    def stdin_closed() -> None:
        sys.stdin.read()  # returns at EOF
        stop.set()

    threading.Thread(target=stdin_closed, daemon=True).start()
    with open_client(connect) as session:
        sub = session.liveliness().declare_subscriber(keys.alive(run, "*", "*"), on_sample, history=True)
        print(f"zswarm watch: following the liveliness tokens of run {run} at {connect}", file=sys.stderr, flush=True)
        while not stop.wait(0.2):
            pass
        sub.undeclare()
    return 0


def health(connect: list[str], run: str, role: str, i: int, timeout_s: float) -> int:
    """Exit code 0 when the liveliness token of ``role`` ``i`` of run ``run`` is visible
    at ``connect`` within ``timeout_s`` [s], else 1: a container health check."""
    from zswarm.wire import keys
    from zswarm.wire.session import open_client

    deadline = time.monotonic() + timeout_s
    with open_client(connect) as session:
        while time.monotonic() < deadline:
            wait = max(0.1, min(1.0, deadline - time.monotonic()))
            for reply in session.liveliness().get(keys.alive(run, role, i), timeout=wait):
                if reply.ok is not None:
                    return 0
            time.sleep(0.1)
    return 1


class Readiness:
    """The launcher's view of a ``zswarm watch`` child: who is up, and since when."""

    def __init__(self, proc: subprocess.Popen):
        self.proc = proc
        self._lock = threading.Lock()
        self._up: dict[tuple[str, int], float] = {}  # (role, id) -> monotonic time it came up
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        # signals are for the main thread: it holds SIGINT/SIGTERM while it forks, and a
        # process-directed signal must then wait for it, not land here
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            parts = line.split()
            if len(parts) != 3 or not parts[2].isdigit():
                continue
            key = (parts[1], int(parts[2]))
            with self._lock:
                if parts[0] == "+":
                    self._up.setdefault(key, time.monotonic())
                else:
                    self._up.pop(key, None)

    def up(self, role: str) -> set[int]:
        with self._lock:
            return {i for r, i in self._up if r == role}

    def is_up(self, role: str, i: int) -> bool:
        with self._lock:
            return (role, i) in self._up

    def close(self) -> None:
        if self.proc.stdin is not None:
            try:
                self.proc.stdin.close()
            except OSError:
                pass
        try:
            self.proc.wait(timeout=3)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
