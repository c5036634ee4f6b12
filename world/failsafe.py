"""The failsafe supervisor: who flies each UAV, as real flight stacks decide.

While flocking, each UAV is flown by its agent (its references) unless the agent falls
silent: no liveliness token, or no reference for ``reference_timeout_s``. Then the flight
stack hovers in place; after ``land_after_s`` more it lands (motors off on touch-down).
When the agent is heard again, a hovering UAV hands back at once; a landing or landed one
climbs back to the take-off altitude first (``RECOVER``), then hands back.
"""

from __future__ import annotations

import enum

import numpy as np

from zswarm.config import FailsafeParams
from zswarm.wire.messages import Phase
from zswarm.world.events import Event, EventKind
from zswarm.world.swarm import Swarm
from zswarm.world.terrain import Terrain, height_at


class Control(enum.StrEnum):
    """Who flies a UAV (the values are what trajectory.csv and the summary show)."""

    AGENT = "agent"  # the agent's references
    HOLD = "hold"  # failsafe: hover in place
    LAND = "land"  # failsafe: descending to land
    LANDED = "landed"  # motors off on the ground
    RECOVER = "recover"  # the agent is back: climbing to the take-off altitude first


class Supervisor:
    """Per-UAV control, fed by liveliness and the age of each agent's last reference."""

    def __init__(self, n: int, params: FailsafeParams, takeoff_z: float, terrain: Terrain):
        self.p = params
        self.takeoff_z = takeoff_z  # [m]
        self.terrain = terrain
        self.control = [Control.AGENT] * n
        self.alive = np.ones(n, dtype=bool)
        self.last_ref_t = np.zeros(n)  # sim time of each agent's last reference [s]
        self.hold_since = np.zeros(n)
        self._flocking = False

    def observe_liveliness(self, t: float, alive) -> list[Event]:
        """Liveliness of every agent now (the node's liveliness subscriber)."""
        alive = np.asarray(alive, dtype=bool)
        events = [
            Event(t, EventKind.AGENT_ALIVE if alive[i] else EventKind.AGENT_LOST, f"agent {i}")
            for i in np.nonzero(alive != self.alive)[0]
        ]
        self.alive = alive.copy()
        return events

    def heard_from(self, i: int, t: float) -> None:
        """Agent ``i`` sent a reference at sim time ``t`` (whatever it asked)."""
        self.last_ref_t[i] = t

    def flown_by_agent(self, i: int) -> bool:
        return self.control[i] == Control.AGENT

    def phase_of(self, i: int, phase: Phase, crashed: bool) -> Phase:
        """The phase agent ``i`` is told: a failsafe-flown UAV is hovering, as far as it knows."""
        if crashed:
            return Phase.CRASHED
        if phase == Phase.FLOCK and self.control[i] != Control.AGENT:
            return Phase.HOVER  # the failsafe flies it: the agent holds and re-inits later
        return phase

    def advance(self, t: float, phase: Phase, swarm: Swarm) -> list[Event]:
        """Step every UAV's control at sim time ``t`` [s]; only while flocking."""
        if phase != Phase.FLOCK:
            return []
        if not self._flocking:  # flocking starts: every agent's clock starts now
            self._flocking = True
            self.last_ref_t[:] = t
        events: list[Event] = []
        st = swarm.state
        for i in range(len(self.control)):
            if swarm.crashed[i]:
                continue
            silent = not self.alive[i] or t - self.last_ref_t[i] > self.p.reference_timeout_s
            c = self.control[i]
            here = st.position[i]
            if c == Control.AGENT and silent:
                events.append(self._set(i, t, Control.HOLD, EventKind.FAILSAFE_HOVER, "silent agent: hovering in place"))
                self.hold_since[i] = t
                swarm.set_goals(i, here.copy(), st.heading[i])
            elif c == Control.HOLD and not silent:
                events.append(self._set(i, t, Control.AGENT, EventKind.AGENT_RESUMED, "agent took over from where the UAV is"))
            elif c == Control.HOLD and t - self.hold_since[i] >= self.p.land_after_s:
                events.append(self._set(i, t, Control.LAND, EventKind.FAILSAFE_LAND, "agent silent too long: landing"))
                ground = float(height_at(self.terrain, st.position[i : i + 1, :2])[0])
                swarm.landing[i] = True
                swarm.set_goals(i, np.array([here[0], here[1], ground - 1.0]), st.heading[i])
            elif c == Control.LAND and swarm.landed[i]:
                events.append(self._set(i, t, Control.LANDED, EventKind.LANDED, "motors off"))
            elif c in (Control.LAND, Control.LANDED) and not silent:
                if swarm.landed[i]:
                    swarm.rearm(i)
                swarm.landing[i] = False
                events.append(
                    self._set(i, t, Control.RECOVER, EventKind.RECOVERING, f"agent back: climbing to {self.takeoff_z:.1f} m")
                )
                swarm.set_goals(i, np.array([here[0], here[1], self.takeoff_z]), st.heading[i])
            elif c == Control.RECOVER and abs(here[2] - self.takeoff_z) < 0.3:
                events.append(self._set(i, t, Control.AGENT, EventKind.AGENT_RESUMED, "agent took over from where the UAV is"))
        return events

    def _set(self, i: int, t: float, to: Control, kind: EventKind, detail: str) -> Event:
        self.control[i] = to
        return Event(t, kind, f"agent {i}: {detail}")
