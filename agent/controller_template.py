"""A flocking law of your own: copy this file, rename the class, fill in :meth:`decide`.

Fly it with ``zswarm run --controller path/to/your_file.py:MyLaw`` (or ``module:MyLaw`` if
it is importable), its parameters with ``--set controller.params.NAME=VALUE`` or a
``[controller.params]`` table. Every agent process imports the file by itself: keep
anything that should not run on import under ``if __name__ == "__main__"``.

What the law may know is :class:`~zswarm.agent.controller.Observation` (own GNSS fix,
heading, rangefinder height; neighbours in the heading frame, as the radio or UVDAR gave
them); what it returns is a :class:`~zswarm.agent.controller.Command`: a position [m] and a
heading [rad] reference for the flight stack, in the world frame (x east, y north, z up).
This template holds the UAV where it is; ``tests/test_controller.py`` flies it beside the
built-ins (``controller.BUILT_INS``).
"""

from __future__ import annotations

from zswarm.agent.controller import Command, Controller, Observation


class MyLaw(Controller):
    """Hold position: the smallest law that flies (replace with yours).

    Parameters (``self.params``): none yet. Read yours with defaults, e.g.
    ``self.params.get("gain", 0.2)``.
    """

    def reset(self) -> None:
        """Flocking (re)starts: forget whatever the law remembers (optional)."""

    def decide(self, obs: Observation) -> Command:
        """The reference for this control instant (every ``obs.dt`` seconds)."""
        return Command.hold(obs)
