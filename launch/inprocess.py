"""The world core and every agent's brain in one process: no Zenoh, no OS processes.

The agents are the same :class:`~zswarm.agent.brain.Brain` objects the agent processes
run, answering exactly as an agent process does in lockstep (what the radio received,
then the frame; in its radio slot its state on air, then its reference), so a lockstep
run in process gives the same metrics as the process graph. It is the reference for what process isolation
costs, and the fast seam for tests: agents can be silenced or declared dead.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path

import msgspec
import numpy as np

from zswarm.agent.brain import Brain
from zswarm.config import Scenario
from zswarm.launch.options import RunOptions
from zswarm.records import Summary
from zswarm.wire.messages import Detections, RadioDelivery, RadioPacket, Reference, SensorFrame
from zswarm.world.core import WorldCore
from zswarm.world.verdict import controller_health


class InProcessLink:
    """An :class:`~zswarm.world.core.AgentLink` to brains in this process (lockstep only)."""

    lockstep = True

    def __init__(self, sc: Scenario):
        self.n = sc.agents
        self.radio = sc.sensing == "gnss"
        self.brains = [Brain.for_scenario(i, sc) for i in range(self.n)]
        self.dead: set[int] = set()  # no liveliness token
        self.mute: set[int] = set()  # alive, but sends nothing
        self._frames: dict[int, SensorFrame] = {}

    def alive(self) -> np.ndarray:
        return np.array([i not in self.dead for i in range(self.n)], dtype=bool)

    def send(self, frames: Sequence[SensorFrame], radio: list[RadioDelivery] | None, detections: list[Detections] | None) -> None:
        for rx in radio or ():
            if rx.agent not in self.dead and rx.agent not in self.mute:
                self.brains[rx.agent].hear(rx.packets)
        for det in detections or ():
            if det.agent not in self.dead and det.agent not in self.mute:
                self.brains[det.agent].see(det.tracks)
        for f in frames:
            self._frames[f.agent] = f

    def replies(self, tick: int, agents: list[int], radio_from: set[int]) -> tuple[list[Reference], list[RadioPacket], set[int]]:
        answering = [i for i in agents if i not in self.dead and i not in self.mute]
        pkts = [self.brains[i].transmit(self._frames[i]) for i in answering if i in radio_from]
        refs = [self.brains[i].decide(self._frames[i]) for i in answering]
        return refs, pkts, {i for i in agents if i in self.mute and i not in self.dead}

    def arrivals(self) -> tuple[list[Reference], list[RadioPacket]]:
        return [], []

    def pace(self, sim_t: float) -> None:
        pass


#: the RunOptions fields the in-process runner carries out: the scenario, the folder, and
#: printing nothing (it prints nothing); the others (seeds, processes, viewer, bridge, report) are refused
INPROCESS_OPTIONS = ("out", "quiet", "show_summary", "announce")


def run_inprocess(
    sc: Scenario | RunOptions, out_dir: Path | None = None, until_s: float | None = None, on_tick=None
) -> tuple[WorldCore, Summary]:
    """Fly ``sc`` (resolved, lockstep) in this process until done or sim time ``until_s``.

    ``sc`` may be a :class:`~zswarm.launch.options.RunOptions`: its scenario flies, into its
    ``out`` unless ``out_dir`` is given; a field this runner cannot carry out (seeds,
    ``--auth``, ``--ros2``, …: :data:`INPROCESS_OPTIONS`) is a ScenarioError naming its flag.
    ``on_tick(core, link, row)`` runs after every tick (tests use it to silence agents).
    Returns the core (closed) and its summary."""
    if isinstance(sc, RunOptions):
        sc.refuse(*INPROCESS_OPTIONS, runner="the in-process runner")
        out_dir = out_dir if out_dir is not None else sc.out
        sc = sc.scenario
    core = WorldCore(sc, out_dir)
    link = InProcessLink(sc)
    t0 = time.monotonic()
    try:
        while not core.done and (until_s is None or core.t < until_s - 1e-9):
            row = core.tick(link)
            if on_tick is not None:
                on_tick(core, link, row)
        summary = core.summary(time.monotonic() - t0)
        errors = {str(b.id): b.controller_errors for b in link.brains if b.controller_errors}
        return core, msgspec.structs.replace(
            summary,
            controller_errors=sum(errors.values()),
            agent_controller_errors=errors or None,
            **controller_health(summary, {b.id: b.controller_errors for b in link.brains}),
        )
    finally:
        core.close()
