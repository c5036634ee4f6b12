"""What a tick leaves beside its metrics row: the recorder's :class:`TickView`, and the true
state (:func:`truth`) (the end-of-run frames are sensing's: ``OwnSensors.done_frames``). Positions [m] world
frame, velocities [m/s], headings [rad], times [s] sim time."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from zswarm.wire.messages import TRUTH_DTYPE, Truth
from zswarm.world.events import Event
from zswarm.world.failsafe import Supervisor
from zswarm.world.swarm import Swarm


@dataclass(frozen=True)
class TickView:
    """What one control tick looked like, for the recorder (arrays are the core's own: read
    them before the next tick). Positions [m] world frame, times [s] sim time."""

    t: float  # the end of the tick, when ``position`` holds
    position: np.ndarray  # (n, 3) true
    heading: np.ndarray  # (n,) true [rad]
    flying: np.ndarray  # (n,) bool: neither crashed nor landed
    control: list[str]  # (n,) who flies each UAV (Control values, or "crashed")
    believed: np.ndarray  # (n, 3) the GNSS fix each agent was sent this tick; NaN: none (outage)
    reference: np.ndarray  # (n, 3) the last reference each agent sent; NaN: none yet
    links: np.ndarray  # (m, 2) int (receiver, sender): whose packets each radio received this tick
    rays: np.ndarray | None  # UVDAR: (m, 2, 3) observer → where it believes the neighbour is
    ray_observers: np.ndarray | None  # (m,) int: the observer of each ray
    metrics: dict  # the tick's metrics row (zswarm.world.metrics.METRIC_COLUMNS)
    events: list[Event]  # what happened during the tick, each at its own sim time


def control_labels(swarm: Swarm, failsafe: Supervisor) -> list[str]:
    """(n,) who flies each UAV: a Control value, or "crashed"."""
    return ["crashed" if swarm.crashed[i] else str(c) for i, c in enumerate(failsafe.control)]


def truth(swarm: Swarm, tick: int, t: float, metrics: dict) -> Truth:
    """Every UAV's true state after tick ``tick`` at ``t`` (its metrics row ``metrics``)."""
    st = np.zeros(len(swarm.crashed), dtype=TRUTH_DTYPE)
    st["position"] = swarm.state.position
    st["quaternion"] = swarm.quaternion
    st["velocity"] = swarm.state.velocity
    st["angular_velocity"] = swarm.angular_velocity
    st["flying"] = ~swarm.crashed & ~swarm.landed
    order = float(metrics.get("order", math.nan))
    return Truth(tick, t, order if math.isfinite(order) else math.nan, st)
