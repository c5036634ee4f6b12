"""One UAV's brain, pure: what it hears in, a radio packet and a reference out.

No Zenoh and no clock here: the agent process (:mod:`zswarm.agent.node`) feeds it what
arrives on its keys, and the in-process runner (:mod:`zswarm.launch.inprocess`) feeds it
the same messages directly, so both fly the same law on the same inputs.
"""

from __future__ import annotations

import dataclasses
import logging
import math

import numpy as np

from zswarm.agent.controller import Controller, Observation
from zswarm.agent.controller import build as build_controller
from zswarm.agent.perception import NeighbourTable, to_body_frame
from zswarm.agent.uvdar_filter import UvdarFilter
from zswarm.config import Scenario
from zswarm.wire.messages import Phase, RadioPacket, Reference, SensorFrame

log = logging.getLogger("zswarm.agent")


class Brain:
    """The agent's pure core: what it hears in, radio packet and reference out.

    It keeps what the UAV knows (the neighbour table, the UVDAR filter) and asks its
    :class:`~zswarm.agent.controller.Controller` for a reference at each flocking instant.
    A controller that raises or answers with a non-finite command gets the UAV held where
    it is; the error is logged once (with its traceback) and counted in ``controller_errors``.

    Without a GNSS fix the controller is not asked (there is nothing to fly by), unless it
    has a ``no_fix(obs, fix_age_s)`` method: then, at each flocking instant of the outage,
    it is shown what the UAV knows (:meth:`observe_without_fix`); its answer is not flown.
    The learning env's controllers have it, so that a UAV in an outage still has an
    observation at every step; the built-in laws do not."""

    def __init__(
        self,
        agent_id: int,
        controller: Controller,
        mode: str,
        uvdar_filter: str = "kalman",
        control_hz: float = 5.0,
        n: int | None = None,
    ):
        self.id = agent_id
        self.controller = controller
        self.mode = mode
        self.dt = 1.0 / control_hz
        self.table = NeighbourTable(agent_id, n)  # n: the run's agents (None: any id)
        self.flocking = False  # whether the controller flew the last instant (else reset it at the next)
        self.uvdar: UvdarFilter | None = None  # UVDAR sensing: the onboard filter; None with GNSS + radio
        self._uvdar_kalman = uvdar_filter == "kalman"
        self.last_target: tuple[tuple[float, float, float], float] | None = None  # (position [m], heading [rad])
        self.last_fix: SensorFrame | None = None  # the newest frame with a valid GNSS fix
        self.controller_errors = 0

    @classmethod
    def for_scenario(cls, agent_id: int, sc: Scenario) -> Brain:
        """UAV ``agent_id``'s brain with the scenario's controller (:func:`zswarm.agent.controller.build`)."""
        return cls(agent_id, build_controller(agent_id, sc), sc.resolved_mode, sc.uvdar.filter, sc.control_hz, sc.agents)

    def transmit(self, f: SensorFrame) -> RadioPacket:
        """The packet that broadcasts our own GNSS fix and rangefinder height."""
        return RadioPacket(self.id, f.tick, f.t, f.position, f.velocity, f.heading, f.height_above_ground)

    def hear(self, packets) -> None:
        self.table.update(packets)

    def see(self, dets) -> None:
        """UVDAR measurements (``DET_DTYPE``) into the onboard filter."""
        if self.uvdar is None:
            self.uvdar = UvdarFilter(self._uvdar_kalman)
        self.uvdar.update(dets)

    def observe(self, f: SensorFrame) -> Observation:
        """What the controller may know at the frame's instant."""
        pos = np.asarray(f.position, dtype=float)
        if self.uvdar is not None:
            ids, positions = self.uvdar.positions(f.t)
            m = len(ids)
            nan = np.full(m, np.nan)
            vel, heights, ages = np.full((m, 3), np.nan), nan, self.uvdar.ages(ids, f.t)
            sensing = "uvdar"
        else:
            ids, positions, vel, heights, ages = self.table.fresh(f.t)
            sensing = "gnss"
        return Observation(
            agent=self.id,
            t=f.t,
            position=pos,
            velocity=np.asarray(f.velocity, dtype=float),
            heading=f.heading,
            height_above_ground=f.height_above_ground,
            neighbour_ids=ids,
            neighbours=to_body_frame(pos, f.heading, positions),
            neighbour_velocities=vel,
            neighbour_heights=heights,
            neighbour_ages=ages,
            sensing=sensing,
            mode=self.mode,
            dt=self.dt,
            readings=f.readings,
        )

    def observe_without_fix(self, f: SensorFrame) -> tuple[Observation, float]:
        """What the UAV knows at frame ``f``'s instant without a GNSS fix: the observation
        built on its last fix (position and velocity then; none yet: the origin, at rest,
        and no neighbours), with the current heading, height and neighbours; and the age of
        that fix [s]."""
        last = self.last_fix
        if last is None:
            obs = self.observe(f)
            none = np.zeros((0, 3))
            obs = dataclasses.replace(
                obs,
                neighbour_ids=obs.neighbour_ids[:0],
                neighbours=none,
                neighbour_velocities=none,
                neighbour_heights=np.zeros(0),
                neighbour_ages=np.zeros(0),
            )
            return obs, f.t
        then = f.readings.replace(position=last.position, velocity=last.velocity)
        return self.observe(dataclasses.replace(f, readings=then)), f.t - last.t

    def decide(self, f: SensorFrame) -> Reference:
        """The flight-stack reference for the frame's tick."""
        if f.fix_valid:
            self.last_fix = f
        else:
            no_fix = getattr(self.controller, "no_fix", None)
            if no_fix is not None and f.phase == Phase.FLOCK:
                try:
                    no_fix(*self.observe_without_fix(f))
                except Exception:  # broad: a user's law may raise anything; _failed counts and logs it
                    self._failed(f)
            # no GNSS fix: keep asking for the last reference (the world ignores it anyway)
            pos, heading = self.last_target or ((0.0, 0.0, 0.0), f.heading)
            return Reference(self.id, f.tick, f.t, pos, heading)
        if f.phase != Phase.FLOCK:
            # the world (take-off, hover, a failsafe) flies the UAV: hold where we are, and
            # start the law afresh from wherever the UAV is when flocking resumes
            self.flocking = False
            self.last_target = (f.position, f.heading)
            return Reference(self.id, f.tick, f.t, f.position, f.heading)
        try:
            if not self.flocking:
                reset = getattr(self.controller, "reset", None)  # optional for a class not derived from Controller
                if reset is not None:
                    reset()
                self.flocking = True
            cmd = self.controller.decide(self.observe(f))
            target = cmd.finite()
            motion = getattr(cmd, "motion_heading", None)
            motion = float(motion) if motion is not None and math.isfinite(motion) else math.nan
        except Exception:  # broad: a user's law may raise anything; _failed counts and logs it, the UAV holds
            self._failed(f)
            target, motion = (f.position, f.heading), math.nan
        self.last_target = target
        return Reference(self.id, f.tick, f.t, target[0], target[1], motion)

    def _failed(self, f: SensorFrame) -> None:
        """The controller raised at frame ``f``'s instant (inside ``except``): count it, log the first."""
        self.controller_errors += 1
        if self.controller_errors == 1:
            log.exception(
                "agent %d: controller %s failed at t=%.2f s; holding the UAV (logged once, counted in controller_errors)",
                self.id,
                type(self.controller).__name__,
                f.t,
            )
