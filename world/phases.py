"""The swarm's flight phases: take-off → hover → flocking (then the run is done).

The world flies take-off and hover itself; the agents' references count only while
flocking. A UAV under a failsafe is handled per UAV by :mod:`zswarm.world.failsafe`.
"""

from __future__ import annotations

import numpy as np

from zswarm.wire.messages import Phase
from zswarm.world.events import Event, EventKind

#: A UAV has taken off when it is this close to the take-off altitude [m] and this slow [m/s].
SETTLED_M, SETTLED_MPS = 0.15, 0.15


class FlightPhases:
    """Phase of the whole swarm, advanced once per control tick."""

    def __init__(self, takeoff_z: float, hover_s: float, takeoff_timeout_s: float, duration_s: float):
        self.takeoff_z = takeoff_z  # [m]
        self.hover_s = hover_s
        self.takeoff_timeout_s = takeoff_timeout_s
        self.duration_s = duration_s
        self.phase = Phase.TAKEOFF
        self.t_takeoff_end: float | None = None  # sim time [s]
        self.t_flock_start: float | None = None
        self.ended: tuple[str, float] | None = None  # (why, sim time [s]) when the run ended early

    def advance(self, t: float, position: np.ndarray, velocity: np.ndarray, live: np.ndarray) -> list[Event]:
        """Step the phase at sim time ``t`` [s] given the true state of the live UAVs."""
        events = []
        if self.phase == Phase.TAKEOFF:
            pos, vel = position[live], velocity[live]
            settled = np.all(np.abs(pos[:, 2] - self.takeoff_z) < SETTLED_M) and np.all(np.linalg.norm(vel, axis=1) < SETTLED_MPS)
            if settled or t >= self.takeoff_timeout_s or not np.any(live):
                self.phase = Phase.HOVER
                self.t_takeoff_end = t
                events.append(Event(t, EventKind.TAKEOFF_COMPLETE, f"{int(live.sum())} UAVs at {self.takeoff_z:.2f} m"))
        if self.phase == Phase.HOVER and self.t_takeoff_end is not None and t - self.t_takeoff_end >= self.hover_s - 1e-9:
            self.phase = Phase.FLOCK
            self.t_flock_start = t
            events.append(Event(t, EventKind.FLOCKING_STARTED, ""))
        return events

    def flight_time(self, t: float) -> float:
        """Seconds of flocking by sim time ``t`` [s]."""
        return 0.0 if self.t_flock_start is None else t - self.t_flock_start

    def end(self, why: str, t: float) -> None:
        """End the run early (a UAV reached the arena's border, say)."""
        if self.ended is None:
            self.ended = (why, t)

    def done(self, t: float) -> bool:
        return self.ended is not None or (self.phase == Phase.FLOCK and self.flight_time(t) >= self.duration_s - 1e-9)
