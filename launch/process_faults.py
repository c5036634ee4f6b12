"""Process faults: what only the owner of the processes can do (kill, freeze, respawn an
agent; kill or restart the router), timed by the run's sim time.

The launcher hands :class:`ProcessFaults` callbacks to its processes (:class:`Processes`)
rather than its own state, so this module knows how to carry out each fault and nothing
about how processes are started. Every kind here is in :data:`HANDLED`; a kind it is given
but does not carry out is a ScenarioError when the schedule is built, never a router kill.
"""

from __future__ import annotations

import signal
from collections.abc import Callable
from dataclasses import dataclass

from zswarm.config import Freeze, Kill, Respawn, RouterKill, RouterRestart
from zswarm.config.faults import check_carried_out, tags
from zswarm.launch.console import echo
from zswarm.launch.processes import Child, signal_group

__all__ = ["HANDLED", "ProcessFaults", "Processes", "check_handled"]


@dataclass
class Processes:
    """The processes a fault acts on, as callbacks into whoever owns them."""

    agent: Callable[[int], Child]  # agent i's process now
    respawn_agent: Callable[[int], Child]  # start agent i again; its new process
    router: Callable[[], Child]  # the router's process now
    restart_router: Callable[[], Child]  # start the router again; its new process


class ProcessFaults:
    """The launcher's scripted faults in time order; :meth:`step` carries out what is due."""

    def __init__(self, faults: list, procs: Processes, quiet: bool = False):
        check_handled(faults)
        self.pending = sorted(faults, key=lambda f: f.t)
        self.procs = procs
        self.quiet = quiet
        self.events: list[dict] = []
        self.killed: set[int] = set()  # pids killed on purpose: their exit is not an error
        self.frozen: list[tuple[float, Child]] = []  # (thaw at sim time [s], child)
        self.router_down = False
        self._router_back_at: float | None = None  # sim time [s]

    def _event(self, t: float, text: str) -> None:
        self.events.append({"t": round(t, 3), "kind": "fault", "detail": text})
        if not self.quiet:
            echo(f"\nfault at t={t:.1f} s: {text}", err=True)

    def step(self, t: float) -> None:
        """Thaw, bring back and start whatever is due at sim time ``t`` [s]."""
        for thaw_t, child in list(self.frozen):
            if t >= thaw_t:
                signal_group(child.proc, signal.SIGCONT)
                self.frozen.remove((thaw_t, child))
                self._event(t, f"thaw {child.name} (pid {child.pid})")
        if self._router_back_at is not None and t >= self._router_back_at:
            self._router_back_at = None
            router = self.procs.restart_router()
            self.router_down = False
            self._event(t, f"router restarted (pid {router.pid})")
        while self.pending and self.pending[0].t <= t:
            f = self.pending.pop(0)
            _DO[type(f)](self, f, t)

    def _kill(self, f: Kill, t: float) -> None:
        child = self.procs.agent(f.agent)
        self.killed.add(child.pid)
        signal_group(child.proc, signal.SIGKILL)
        self._event(t, f"kill agent={f.agent} (pid {child.pid}, SIGKILL)")

    def _freeze(self, f: Freeze, t: float) -> None:
        child = self.procs.agent(f.agent)
        signal_group(child.proc, signal.SIGSTOP)
        self.frozen.append((t + f.duration, child))
        self._event(t, f"freeze agent={f.agent} (pid {child.pid}, SIGSTOP for {f.duration} s)")

    def _respawn(self, f: Respawn, t: float) -> None:
        child = self.procs.agent(f.agent)
        if child.proc.poll() is None:
            self.killed.add(child.pid)
            signal_group(child.proc, signal.SIGKILL)
            child.proc.wait()
        new = self.procs.respawn_agent(f.agent)
        self._event(t, f"respawn agent={f.agent} (pid {new.pid})")

    def _kill_router(self) -> None:
        router = self.procs.router()
        self.router_down = True
        signal_group(router.proc, signal.SIGKILL)
        router.proc.wait()
        router.exit_reported = True

    def _router_kill(self, f: RouterKill, t: float) -> None:
        self._kill_router()
        self._event(t, "kill router for good (SIGKILL)")

    def _router_restart(self, f: RouterRestart, t: float) -> None:
        self._kill_router()
        self._router_back_at = t + f.down
        self._event(t, f"kill router (SIGKILL), back in {f.down} s")

    def release(self) -> None:
        """Never leave a child stopped: stop_all's SIGTERM must reach it."""
        for _, child in self.frozen:
            signal_group(child.proc, signal.SIGCONT)
        self.frozen.clear()


_DO: dict[type, Callable] = {
    Kill: ProcessFaults._kill,
    Freeze: ProcessFaults._freeze,
    Respawn: ProcessFaults._respawn,
    RouterKill: ProcessFaults._router_kill,
    RouterRestart: ProcessFaults._router_restart,
}

#: the fault kinds (``action`` tags) the launcher carries out
HANDLED: frozenset[str] = tags(_DO)


def check_handled(faults) -> None:
    """ScenarioError naming the first fault the launcher was given but does not carry out."""
    check_carried_out(faults, _DO, "the launcher")
