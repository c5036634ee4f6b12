"""The world core and every agent's brain in one process: no Zenoh, no OS processes.

The agents are the same :class:`~zswarm.agent.node.Brain` objects the agent processes
run, answering exactly as an agent process does in lockstep (fix on air at once, then a
reference once its tick's radio or UVDAR is in), so a lockstep run in process gives the
same metrics as the process graph. It is the reference for what process isolation
costs, and the fast seam for tests: agents can be silenced or declared dead.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from zswarm.agent.node import Brain
from zswarm.records import Summary
from zswarm.scenario import Scenario
from zswarm.wire.messages import Detections, Phase, RadioDelivery, RadioPacket, Reference, SensorFrame
from zswarm.world.core import WorldCore


class InProcessLink:
    """An :class:`~zswarm.world.core.AgentLink` to brains in this process (lockstep only)."""

    lockstep = True

    def __init__(self, sc: Scenario):
        self.n = sc.agents
        self.radio = sc.sensing == "gnss"
        self.brains = [Brain(i, sc.flocking, sc.resolved_mode) for i in range(self.n)]
        self.dead: set[int] = set()  # no liveliness token
        self.mute: set[int] = set()  # alive, but sends nothing
        self._frames: list[SensorFrame] = []
        self._tx: list[RadioPacket] = []

    def alive(self) -> np.ndarray:
        return np.array([i not in self.dead for i in range(self.n)], dtype=bool)

    def _answering(self):
        return (i for i in range(self.n) if i not in self.dead and i not in self.mute)

    def send_sensors(self, frames: list[SensorFrame], detections: list[Detections] | None) -> None:
        self._frames = frames
        self._tx = [
            self.brains[i].transmit(frames[i])
            for i in self._answering()
            if self.radio and frames[i].fix_valid and frames[i].phase != Phase.DONE
        ]
        if detections is not None:
            for i in self._answering():
                self.brains[i].see(detections[i].tracks)

    def radio_packets(self, tick: int) -> list[RadioPacket]:
        return self._tx

    def send_radio(self, deliveries: list[RadioDelivery]) -> None:
        for rx in deliveries:
            if rx.agent not in self.dead and rx.agent not in self.mute:
                self.brains[rx.agent].hear(rx.packets)

    def references(self, tick: int) -> tuple[list[Reference], set[int]]:
        refs = [self.brains[i].decide(self._frames[i]) for i in self._answering()]
        return refs, set(self.mute) - self.dead

    def arrivals(self) -> tuple[list[Reference], list[RadioPacket]]:
        return [], []

    def pace(self, sim_t: float) -> None:
        pass


def run_inprocess(
    sc: Scenario, out_dir: Path | None = None, until_s: float | None = None, on_tick=None
) -> tuple[WorldCore, Summary]:
    """Fly ``sc`` (resolved, lockstep) in this process until done or sim time ``until_s``.

    ``on_tick(core, link, row)`` runs after every tick (tests use it to silence agents).
    Returns the core (closed) and its summary."""
    core = WorldCore(sc, out_dir)
    link = InProcessLink(sc)
    t0 = time.monotonic()
    try:
        while not core.done and (until_s is None or core.t < until_s - 1e-9):
            row = core.tick(link)
            if on_tick is not None:
                on_tick(core, link, row)
        return core, core.summary(time.monotonic() - t0)
    finally:
        core.close()
