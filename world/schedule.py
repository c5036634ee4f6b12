"""When each agent acts: its control instants and its radio slots, seeded per agent.

Real UAVs do not run in phase. Each agent gets a seeded control phase: an offset of whole
physics steps inside the control period, so agent i decides once per control tick, at
step ``control_step[i]``. It shares its state on the radio once every ``radio_every``
control instants (5 at 5 Hz control and the authors' 1 Hz sharing), at a seeded offset.
Both paces use the same schedule: lockstep waits for the agent at its instant, realtime
does not.
"""

from __future__ import annotations

import numpy as np

from zswarm import seeds


class ControlSchedule:
    def __init__(self, n: int, substeps: int, radio_every: int, seed: int, aligned: bool = False):
        rng = np.random.default_rng([seed, seeds.SCHEDULE])
        self.substeps = substeps
        self.radio_every = max(1, radio_every)
        self.control_step = np.zeros(n, dtype=int) if aligned else rng.integers(0, substeps, size=n)
        self.radio_offset = np.zeros(n, dtype=int) if aligned else rng.integers(0, self.radio_every, size=n)
        self._by_step = [np.nonzero(self.control_step == s)[0].tolist() for s in range(substeps)]

    def due(self, step: int) -> list[int]:
        """The agents whose control instant is just before physics step ``step`` of a tick."""
        return self._by_step[step]

    def radio_slot(self, i: int, tick: int) -> bool:
        """Does agent ``i`` transmit at its control instant of tick ``tick``?"""
        return (tick + int(self.radio_offset[i])) % self.radio_every == 0
