"""What happens during a run, as events with their sim time: take-off, failsafes, faults, crashes.

Events go to the summary (``events``), to metrics.csv (the ``events`` column of the tick)
and to the recording. Their kinds are an enum; their text in files is the enum's value.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass


class EventKind(enum.StrEnum):
    TAKEOFF_COMPLETE = "takeoff_complete"
    FLOCKING_STARTED = "flocking_started"
    AGENT_ALIVE = "agent_alive"  # an agent's liveliness token appeared
    AGENT_LOST = "agent_lost"  # ... and vanished
    FAILSAFE_HOVER = "failsafe_hover"
    FAILSAFE_LAND = "failsafe_land"
    LANDED = "landed"
    RECOVERING = "recovering"
    AGENT_RESUMED = "agent_resumed"
    FAULT = "fault"
    FAULT_END = "fault_end"
    CRASH = "crash"
    ARENA_BORDER = "arena_border"  # a UAV reached the flight area's border: the run ends


@dataclass(frozen=True)
class Event:
    t: float  # sim time [s]
    kind: EventKind
    detail: str

    def as_dict(self) -> dict:
        return {"t": round(self.t, 3), "kind": str(self.kind), "detail": self.detail}
