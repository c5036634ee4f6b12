"""The tick's exchange with the agents: control instants out, answers in after their latency.

At an agent's control instant (:meth:`Exchange.instant`) it is sent its sensor frame with
what its radio received since its last instant, or its UVDAR tracks. Its answer — a
reference, and a radio packet in its radio slot — takes effect ``latency_steps`` physics
steps (``control_latency_s``) later: lockstep waits for it then (:meth:`Exchange.collect`),
realtime takes whatever arrived and holds it until its latency has passed
(:meth:`Exchange.take_arrivals`). Times [s] sim time unless named wall; steps are physics
steps counted from t = 0.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from zswarm.sensors.medium import Medium
from zswarm.wire.messages import (
    FIX_VALID,
    RX_DTYPE,
    Phase,
    RadioDeliveries,
    RadioDelivery,
    RadioPacket,
    Reference,
)
from zswarm.world.failsafe import Supervisor
from zswarm.world.intake import Intake
from zswarm.world.runlog import AgeHistogram
from zswarm.world.schedule import ControlSchedule
from zswarm.world.sensing import OwnSensors, UvdarSensing
from zswarm.world.swarm import Swarm

if TYPE_CHECKING:
    from zswarm.world.core import AgentLink


class Exchange:
    """Frames out and answers in, with the counts the summary reports (instants flown and
    missed, silent agent-ticks, the age of neighbours' data) and what the recorder shows
    (each agent's believed position, who heard whom this tick)."""

    def __init__(
        self,
        n: int,
        substeps: int,
        latency_steps: int,
        schedule: ControlSchedule,
        radio: tuple[bool, bool, bool],
        parts: tuple[Swarm, OwnSensors, UvdarSensing, Medium, Supervisor, Intake],
        phase: Callable[[], Phase],
        answers: tuple[Callable[[Reference], object], Callable[[RadioPacket], None]],
    ):
        self.n, self.substeps, self.latency_steps, self.schedule = n, substeps, latency_steps, schedule
        # agents put their state on the radio in their slots; through the world's medium; UVDAR
        self.radio_slots, self.radio_on, self.uvdar_on = radio
        self.swarm, self.sensors, self.uvdar, self.medium, self.failsafe, self.intake = parts
        self.phase = phase
        # where an answer goes when it takes effect: the core's apply_reference and transmit (world/intake.py)
        self._apply, self._transmit = answers
        self.silent_ticks = 0  # agent-ticks without a reference (lockstep)
        self.waited = 0.0  # wall time waiting for agents since the last take [s]
        # lockstep: instants sent, not yet answered: (physics step their answers apply at, tick, agents, radio from)
        self._pending: deque[tuple[int, int, list[int], set[int]]] = deque()
        self._held: list[tuple[int, Reference | RadioPacket]] = []  # realtime: arrived, latency not yet passed
        self._rx: list[list[bytes]] = [[] for _ in range(n)]  # delivered records (rx_row), not yet handed to the agent
        self._heard = np.full((n, n), -np.inf)  # fix time of the newest packet i holds from j [s]
        self._others = ~np.eye(n, dtype=bool)  # row i: every agent but i
        self.ages = AgeHistogram()  # the age of every neighbour's data at every control instant
        # for the recorder: what the agents were told, and who heard whom this tick
        self.believed = np.full((n, 3), np.nan)
        self.links: list[tuple[int, int]] = []
        # each agent's flocking instants, and those that failed: no reference taken by its next
        # instant (silent, late), or the one taken refused by the gate (controller health)
        self.flock_instants = np.zeros(n, dtype=np.int64)
        self.missed_instants = np.zeros(n, dtype=np.int64)
        self._flock_tick = np.full(n, -1, dtype=np.int64)  # the tick of each agent's last flocking instant (-1: none)

    def instant(self, due: list[int], link: AgentLink, k: int, g: int) -> None:
        """The control instant of agents ``due`` in tick ``k``, before physics step ``g``: frames
        out; lockstep collects their answers ``latency_steps`` later."""
        sw = self.swarm
        t_now = sw.t
        phase = self.phase()
        slots = [self.radio_slots and self.schedule.radio_slot(i, k) for i in due]
        phases = [self.failsafe.phase_of(i, phase, bool(sw.crashed[i])) for i in due]
        frames = self.sensors.read(due, k, t_now, sw, phases, slots)
        # the fix each agent is told, and its instant counted: per agent, in plain Python (an
        # instant has a few agents: a NumPy call per agent-field costs more than the loop)
        fixes = frames.records["position"].tolist()
        valid = [bool(fl & FIX_VALID) for fl in frames.flags.tolist()]
        for i, p, fix, ok in zip(due, phases, fixes, valid):
            self.believed[i] = fix if ok else np.nan
            self._count_instant(i, p, k)
        radio = self._radio_for(due, k, t_now) if self.radio_on else None
        link.send(frames, radio, self.uvdar.detections(due, k, t_now, sw) if self.uvdar_on else None)
        if link.lockstep:
            on_air = {i for i, ok, slot in zip(due, valid, slots) if ok and slot}
            self._pending.append((g + self.latency_steps, k, due, on_air))

    def _count_instant(self, i: int, phase: Phase, k: int) -> None:
        """Count agent ``i``'s flocking instant (told ``phase`` in tick ``k``), and whether its
        last one went without a reference."""
        if self._flock_tick[i] >= 0 and self.intake.heard_tick[i] < self._flock_tick[i]:
            self.missed_instants[i] += 1
        if phase == Phase.FLOCK and not self.intake.external[i]:
            self._flock_tick[i] = k
            self.flock_instants[i] += 1
        else:
            self._flock_tick[i] = -1

    def collect(self, link: AgentLink, g: int | None) -> None:
        """lockstep: wait for the answers due before physics step ``g`` (``None``: all) and apply them."""
        while self._pending and (g is None or self._pending[0][0] <= g):
            _, k, due, radio_from = self._pending.popleft()
            t0 = time.perf_counter()
            refs, pkts, silent = link.replies(k, due, radio_from)
            self.waited += time.perf_counter() - t0
            self.silent_ticks += len(silent)
            for pkt in sorted(pkts, key=lambda p: p.sender):
                self._transmit(pkt)
            for ref in sorted(refs, key=lambda r: r.sender):
                self._apply(ref)

    def _radio_for(self, due: list[int], k: int, t_now: float) -> RadioDeliveries:
        """What the radios of ``due`` received since their last instant (the medium delivers in
        sim time); each delivery's received records kept as one buffer, encoded as they are."""
        for receiver, recs in self.medium.deliver(t_now).items():
            self._rx[receiver].extend(recs)
        out, rows = [], []
        for i in due:
            row = b"".join(self._rx[i])
            self._rx[i] = []
            rx = np.frombuffer(row, dtype=RX_DTYPE)
            if len(rx):
                np.maximum.at(self._heard[i], rx["sender"], rx["t"])
                self.links += [(i, j) for j in np.unique(rx["sender"]).tolist()]
            self.ages.add(t_now - self._heard[i][self._others[i]])
            out.append(RadioDelivery(i, k, t_now, rx))
            rows.append(row)
        return RadioDeliveries(out, rows)

    def take_arrivals(self, link: AgentLink, g: int) -> None:
        """realtime, after a physics step, before step ``g``: take what arrived whose latency has
        passed (hold the rest), keep pace with the wall clock."""
        refs, pkts = link.arrivals()
        ready = [m for at, m in self._held if at <= g]
        self._held = [(at, m) for at, m in self._held if at > g]
        for msg in [*pkts, *refs]:
            at = self.effect_step(msg)
            if at <= g:
                ready.append(msg)
            else:
                self._held.append((at, msg))
        for msg in ready:
            if isinstance(msg, Reference):
                self._apply(msg)
            else:
                self._transmit(msg)
        link.pace(self.swarm.t)

    def effect_step(self, msg: Reference | RadioPacket) -> int:
        """The physics step before which an agent's answer takes effect (its instant's step + the latency)."""
        if not self.latency_steps or not 0 <= msg.sender < self.n:
            return 0
        return msg.tick * self.substeps + int(self.schedule.control_step[msg.sender]) + self.latency_steps
