"""World-side scripted faults: the schedule, and what each fault does and undoes.

Faults are typed in the scenario (:mod:`zswarm.config`, ``[[faults]]`` and ``--fault``).
The launcher carries out the process faults (kill, freeze, respawn, router-*); the world
carries out the rest here, each at the first control tick at or after its time ``t``, and
undoes a timed one at the first tick at or after ``t + duration``:

* partition / heal: radio groups on the medium;
* degrade: extra loss and delay on the medium (the medium ends it itself);
* gnss-outage, gnss-jump: the agent's fix invalid, or shifted by (dx, dy, dz);
* camera-fail: UVDAR cameras of one agent blind;
* gust: a uniform extra wind.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from zswarm.config import CameraFail, Degrade, GnssJump, GnssOutage, Gust, Heal, Partition
from zswarm.config.faults import check_carried_out, tags
from zswarm.sensors.medium import Medium
from zswarm.world.events import Event, EventKind


@dataclass
class FaultTargets:
    """What world-side faults act on (owned by the world core's parts)."""

    medium: Medium
    outage: np.ndarray  # (n,) bool: GNSS fix invalid
    jump: np.ndarray  # (n, 3) [m]: GNSS fix offset
    camera_ok: np.ndarray  # (n, cameras) bool
    gust: np.ndarray  # (3,) [m/s]: extra wind, world frame


class FaultSchedule:
    """The world's faults in time order; :meth:`advance` starts and ends them."""

    def __init__(self, faults, targets: FaultTargets):
        """``faults``: the world's faults (``Scenario.world_faults()``); a kind this
        schedule does not carry out is a ScenarioError here, never a silent no-op."""
        check_handled(faults)
        self._pending = sorted(faults, key=lambda f: f.t)
        self._active: list[tuple[float, object]] = []  # (ends at [s], fault)
        self.on = targets

    def advance(self, t: float) -> list[Event]:
        """End what is due, then start what is due, at sim time ``t`` [s]."""
        events = []
        for until, f in [a for a in self._active if t >= a[0] - 1e-9]:
            _END[type(f)](self.on, f)
            self._active.remove((until, f))
            events.append(Event(t, EventKind.FAULT_END, f.describe()))  # type: ignore[attr-defined]
        while self._pending and self._pending[0].t <= t + 1e-9:
            f = self._pending.pop(0)
            events.append(Event(t, EventKind.FAULT, f.describe()))
            _BEGIN[type(f)](self.on, f, t)
            if type(f) in _END:
                self._active.append((t + f.duration, f))
        return events


def _cameras(f: CameraFail):
    return slice(None) if f.camera < 0 else f.camera


def _gust(on: FaultTargets, f: Gust, t: float) -> None:
    d = math.radians(f.direction_deg)  # math, not np.cos/np.sin: the same bits on any CPU
    on.gust[:] = f.speed * np.array([math.cos(d), math.sin(d), 0.0])


def _set(array: np.ndarray, index, value) -> None:
    array[index] = value


#: what each world fault does at its time ``t`` [s]
_BEGIN: dict[type, Callable[[FaultTargets, Any, float], None]] = {
    Partition: lambda on, f, t: on.medium.set_partitions(f.groups),
    Heal: lambda on, f, t: on.medium.set_partitions(()),
    Degrade: lambda on, f, t: on.medium.degrade(f.loss, f.delay_ms, f.agent, t + f.duration),  # the medium ends it
    GnssOutage: lambda on, f, t: _set(on.outage, f.agent, True),
    GnssJump: lambda on, f, t: _set(on.jump, f.agent, [f.dx, f.dy, f.dz]),
    CameraFail: lambda on, f, t: _set(on.camera_ok, (f.agent, _cameras(f)), False),
    Gust: _gust,
}
#: what the timed ones undo after ``duration``
_END: dict[type, Callable[[FaultTargets, Any], None]] = {
    GnssOutage: lambda on, f: _set(on.outage, f.agent, False),
    GnssJump: lambda on, f: _set(on.jump, f.agent, 0.0),
    CameraFail: lambda on, f: _set(on.camera_ok, (f.agent, _cameras(f)), True),
    Gust: lambda on, f: _set(on.gust, slice(None), 0.0),
}

#: the fault kinds (``action`` tags) the world carries out
HANDLED: frozenset[str] = tags(_BEGIN)


def check_handled(faults) -> None:
    """ScenarioError naming the first fault the world was given but does not carry out."""
    check_carried_out(faults, _BEGIN, "the world")
