"""The tick's admission stage: what the agents and the outside ask of the flight stack.

:class:`Intake` takes an agent's reference (:meth:`~Intake.apply_reference`: only while it
flocks and flies its UAV with a GNSS fix, through the :class:`~zswarm.world.references.ReferenceGate`),
a command from outside the swarm (:meth:`~Intake.apply_command`: the ROS 2 bridge, for the
``external_control`` UAVs, at most once per control period) and an agent's radio packet
(:meth:`~Intake.transmit`, onto the medium). Positions [m] world frame, headings [rad],
times [s] sim time.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable, Iterable

import numpy as np

from zswarm.sensors.medium import Medium
from zswarm.wire.messages import Phase, RadioPacket, Reference, rx_row
from zswarm.world.failsafe import Supervisor
from zswarm.world.references import ReferenceGate
from zswarm.world.sensing import OwnSensors
from zswarm.world.swarm import Swarm


class Intake:
    """References and commands into the flight stack, radio packets onto the medium, with
    what was taken, refused and why (per UAV and by reason)."""

    def __init__(
        self,
        n: int,
        control_dt: float,
        external: Iterable[int],
        swarm: Swarm,
        gate: ReferenceGate,
        failsafe: Supervisor,
        sensors: OwnSensors,
        medium: Medium,
        phase: Callable[[], Phase],
    ):
        self.n, self.control_dt = n, control_dt
        self.swarm, self.gate, self.failsafe, self.sensors, self.medium, self.phase = (
            swarm, gate, failsafe, sensors, medium, phase,
        )  # fmt: skip
        self.virtual = np.full(n, np.nan)  # the virtual heading each agent last moved along [rad]; NaN: none
        self.reference = np.full((n, 3), np.nan)  # the last reference each agent sent (for the recorder); NaN: none yet
        # UAVs flown from outside (the ROS 2 bridge): their agents still run and answer, but
        # the flight stack takes its reference from apply_command, at most once per control period
        self.external = np.zeros(n, dtype=bool)
        self.external[list(external)] = True
        self._commanded_t = np.full(n, -np.inf)  # sim time of each UAV's last command taken [s]
        self.commands_applied = 0
        self.commands_rejected: dict[str, int] = defaultdict(int)
        self.refused_references = np.zeros(n, dtype=np.int64)  # references the gate refused, per agent
        self.heard_tick = np.full(n, -1, dtype=np.int64)  # the newest tick each agent's reference answered

    def apply_reference(self, ref: Reference) -> bool:
        """Take a flight-stack reference; True if the flight stack now flies to it."""
        i = ref.sender
        self.failsafe.heard_from(i, self.swarm.t)  # the agent is there, whatever it asks
        self.heard_tick[i] = max(self.heard_tick[i], ref.tick)
        if self.external[i]:  # flown from outside: the agent is heard, its reference neither taken nor shown
            return False
        self.reference[i] = ref.position  # what it asked for, taken or not (for the recorder)
        self.virtual[i] = np.nan
        if self.phase() != Phase.FLOCK or self.swarm.crashed[i] or not self.failsafe.flown_by_agent(i) or self.sensors.outage[i]:
            return False
        target = self.gate.target(ref, self.sensors.error[i])
        if target is None:
            self.refused_references[i] += 1
            return False
        self.swarm.set_goals(i, target, ref.heading)
        self.virtual[i] = ref.motion_heading
        return True

    def apply_commands(self, refs: Iterable[Reference]) -> int:
        """Take the commands from outside that arrived during one control period, in their
        order of arrival: for each UAV the latest wins; each earlier one is dropped and counted
        as ``superseded``. Returns how many were applied (:meth:`apply_command`)."""
        latest: dict[int, Reference] = {}
        for ref in refs:
            if ref.sender in latest:
                self.commands_rejected["superseded"] += 1
            latest[ref.sender] = ref
        return sum(self.apply_command(ref) for ref in latest.values())

    def apply_command(self, ref: Reference) -> bool:
        """Take a reference from outside the swarm (the ROS 2 bridge) for UAV ``ref.sender``,
        world frame [m, rad]: only for ``external_control`` UAVs while they fly and flock,
        at most one per control period, over the terrain; else dropped and counted by reason."""
        i, sw = ref.sender, self.swarm
        why = None
        if not 0 <= i < self.n or not self.external[i]:
            why = "not_external"
        elif self.phase() != Phase.FLOCK or sw.crashed[i] or sw.landed[i] or not self.failsafe.flown_by_agent(i):
            why = "not_flown"
        elif sw.t - self._commanded_t[i] < self.control_dt - 1e-9:
            why = "rate"
        else:
            target = self.gate.target(ref, np.zeros(3))  # the truth's frame: no GNSS error to undo
            if target is None:
                why = "out_of_bounds"
        if why is not None:
            self.commands_rejected[why] += 1
            return False
        self._commanded_t[i] = sw.t
        sw.set_goals(i, target, ref.heading)
        self.reference[i] = ref.position
        self.commands_applied += 1
        return True

    def transmit(self, pkt: RadioPacket) -> None:
        """Put an agent's radio packet on the medium at the current sim time."""
        self.medium.transmit(pkt.sender, rx_row(pkt), self.swarm.t, self.swarm.state.position)
