"""``zswarm report RUN_DIR --wait S``: wait for a run to end, and say how it ended.

A report job starts beside the world (compose, Kubernetes) and waits for its summary. The
run can also end without one, and the wait must see that within seconds, not at ``S``:

- the world refused to fly (``logs/world.refused.json``): a world restarted after a crash
  into the folder where its run already flew does not fly it again (``zswarm.world.node``);
- the world was lost: its liveliness token (``keys.alive(run, "world", 0)``), seen once,
  has been gone for :data:`WORLD_LOST_S` while this process's session reaches a router
  and the world has ticked (metrics.csv has a row); :data:`WORLD_LOST_NO_ROUTER_S` while
  no router is reached (nothing can be told apart then) or before the first tick (a world
  restarted before it flew flies: its start may be slow).

Which summary is this run's: one written after the wait began (the world writes it while
we wait), or a complete one not older than the folder's ``scenario.json``, whenever it was
written (the report started after the run ended; every flight writes scenario.json when
it starts, so a summary older than it is a previous flight's).
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import msgspec

from zswarm import records
from zswarm.results.reader import read_scenario

log = logging.getLogger("zswarm.report")

#: How long the world's token may be gone, while the router is reached, before the world is lost [s]
#: (as an agent's WORLD_GRACE_S: a world restarted after a crash is back, or has refused, well within it).
WORLD_LOST_S = 10.0
#: The same while no router is reached (its restart, restart: on-failure, is seconds), or before the world's first tick [s].
WORLD_LOST_NO_ROUTER_S = 60.0
#: How long one session waits to reach a router before a new one tries [ms] (agent/node.py FETCH_CONNECT_MS).
CONNECT_MS = 10000
#: How often the run folder is looked at [s].
POLL_S = 0.5


@dataclass(frozen=True)
class Ended:
    """How the wait ended: ``summary`` (there is a summary to report), ``refused`` (the
    world refused to fly again; ``refusal`` says why), ``lost`` (the world's token gone),
    or ``timeout``. ``detail``: one line, in words."""

    how: str
    detail: str
    refusal: records.WorldRefusal | None = None
    note: str | None = None  # for report.md (markdown), when it has more to say than the summary or the refusal record


def _mtime(path: Path) -> float | None:
    try:
        return path.stat().st_mtime
    except OSError:
        return None


def _run_id(run_dir: Path) -> str | None:
    try:
        run = read_scenario(run_dir).run_id
    except (OSError, ValueError):  # ScenarioError too: not (yet) a scenario zswarm wrote
        return None
    return run if isinstance(run, str) and run else None


def _has_rows(csv: Path) -> bool:
    """Has this CSV file a line after its header (the world's first tick)?"""
    try:
        with open(csv, "rb") as f:
            return f.read(65536).count(b"\n") >= 2
    except OSError:
        return False


def summary_of_this_run(run_dir: Path, since: float) -> bool:
    """Is ``run_dir/summary.json`` the summary of the flight the folder holds: written at or
    after ``since`` [s since the epoch], or complete and not older than its scenario.json?"""
    t = _mtime(run_dir / "summary.json")
    if t is None:
        return False
    if t >= since:
        return True
    started = _mtime(run_dir / "scenario.json")
    if started is None or t < started:
        return False  # a previous flight's: this one rewrote scenario.json when it began
    try:
        return bool(records.read_summary(run_dir / "summary.json").complete)
    except (OSError, msgspec.DecodeError):  # a summary this version cannot read is reported (and refused) by the report itself
        return True


class WorldWatch:
    """The world's liveliness token, watched from a Zenoh client session opened in a thread
    of its own (opening waits for a router; the folder is looked at meanwhile)."""

    def __init__(self, connect: list[str], run: str):
        self.run = run
        self._connect = connect
        self._lock = threading.Lock()
        self._session = None
        self._closed = threading.Event()
        self.seen = False
        self.gone_at: float | None = None  # monotonic time the token went (None: there, or never seen)
        threading.Thread(target=self._open, name="world-watch", daemon=True).start()

    def _open(self) -> None:
        from zswarm.wire import keys
        from zswarm.wire.session import open_client

        while not self._closed.is_set():
            try:
                session = open_client(self._connect, connect_timeout_ms=CONNECT_MS)
            except Exception as e:  # zenoh.ZError: no router within CONNECT_MS; a new session tries
                log.debug("no router at %s: %s", self._connect, e)
                continue
            with self._lock:
                if self._closed.is_set():
                    session.close()
                    return
                self._session = session
            session.liveliness().declare_subscriber(keys.alive(self.run, "world", 0), self._on_sample, history=True)
            return

    def _on_sample(self, sample) -> None:
        import zenoh

        with self._lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self.seen, self.gone_at = True, None
            elif self.seen:
                self.gone_at = time.monotonic()

    def linked(self) -> bool:
        with self._lock:
            s = self._session
        try:
            return s is not None and bool(s.info.routers_zid())
        except Exception as e:  # broad: zenoh.ZError or whatever a session closing under us raises; not linked
            log.debug("router link unknown (the session is closing): %r", e)
            return False

    def lost_for(self) -> float | None:
        """How long the world's token, once seen, has been gone [s]; None if it is there or never was."""
        with self._lock:
            gone = self.gone_at
        return None if gone is None else time.monotonic() - gone

    def close(self) -> None:
        self._closed.set()
        with self._lock:
            s, self._session = self._session, None
        if s is not None:
            try:
                s.close()
            except Exception as e:  # broad: already closed by zenoh at exit; there is nothing left to close
                log.debug("the world watch's session was already closed: %r", e)


def wait_for_end(run_dir: Path, wait_s: float, connect: list[str], run: str | None, since: float | None = None) -> Ended:
    """Wait up to ``wait_s`` [s] for the run in ``run_dir`` to end (see the module's text).
    ``connect``: router endpoints for the watch of the world's token (none: no watch);
    ``run``: the run id (default: the folder's scenario.json's, once it is there)."""
    since = time.time() if since is None else since
    deadline = time.monotonic() + wait_s
    watch: WorldWatch | None = None
    try:
        while True:
            if summary_of_this_run(run_dir, since):
                return Ended("summary", f"{run_dir}/summary.json")
            refusal = records.read_refusal(run_dir / records.WORLD_REFUSED)
            started = _mtime(run_dir / "scenario.json")
            if refusal is not None and (started is None or refusal.refused_at >= started):
                return Ended("refused", refusal.detail, refusal)
            if watch is None and connect:
                run = run or _run_id(run_dir)
                if run:
                    watch = WorldWatch(connect, run)
            if watch is not None:
                gone = watch.lost_for()
                grace = WORLD_LOST_S if watch.linked() and _has_rows(run_dir / "metrics.csv") else WORLD_LOST_NO_ROUTER_S
                if gone is not None and gone > grace:
                    why = (
                        f"its liveliness token has been gone for {gone:.0f} s"
                        f" ({'the router still there' if watch.linked() else 'no router reached'}), and there is no summary.json"
                    )
                    return Ended(
                        "lost",
                        f"the world of run {watch.run} was lost: {why}",
                        note=f"**The world was lost**: {why} (seen by `zswarm report --wait`).",
                    )
            if time.monotonic() > deadline:
                return Ended("timeout", f"the run did not finish within {wait_s:g} s (no summary.json of this run)")
            time.sleep(POLL_S)
    finally:
        if watch is not None:
            watch.close()
