"""The controller every agent process runs under ``SwarmParallelEnv(in_process=False)``.

``zswarm.env.remote:RemotePolicy`` is an ordinary :class:`~zswarm.agent.controller.Controller`
(the agent builds it from the scenario, as any law): at each control instant it publishes its
flattened observation to the learning env (``keys.env_observation``) and waits for the env's
action (``keys.env_action``), which becomes its command as in process
(:func:`zswarm.env.spaces.command`). So the radio, the sensing and the timing a policy sees are
the agent process's own. Imports no pettingzoo: agent processes stay small.
"""

from __future__ import annotations

import queue
from typing import Any

import numpy as np

from zswarm.agent.controller import Command, Controller, Observation
from zswarm.config import Scenario
from zswarm.env import spaces
from zswarm.wire import keys
from zswarm.wire.messages import PolicyObservation, decode_policy_action

#: how long an agent waits for the env's action [s]; then it raises (the UAV is held, counted)
ACTION_TIMEOUT_S = 600.0


class RemotePolicy(Controller):
    """Ask the learning env for the command at every instant. Params: ``neighbours`` (K)."""

    def __init__(self, agent_id: int, params: dict[str, Any] | None = None, sc: Scenario | None = None):
        super().__init__(agent_id, params)
        self.k = int(self.params.get("neighbours", 8))
        self.sc = sc
        self.limits = spaces.action_limits(sc) if sc is not None else np.full(4, np.inf)
        self._session: Any = None
        self._pub: Any = None
        self._actions: queue.Queue = queue.Queue()

    @classmethod
    def from_scenario(cls, agent_id: int, sc: Scenario) -> RemotePolicy:
        return cls(agent_id, sc.controller.params, sc)

    def _open(self) -> None:
        """The link to the env, on the first instant (the launcher builds one controller to
        check it, with no router yet: nothing is opened then)."""
        from zswarm.wire.session import open_client

        assert self.sc is not None and self.sc.endpoint, "RemotePolicy needs the run's scenario (endpoint, run id)"
        run = keys.check_run_id(self.sc.run_id)
        self._session = open_client([self.sc.endpoint])
        self._pub = self._session.declare_publisher(keys.env_observation(run, self.id))
        self._sub = self._session.declare_subscriber(
            keys.env_action(run, self.id), lambda s: self._actions.put(s.payload.to_bytes())
        )

    def decide(self, obs: Observation) -> Command:
        if self._session is None:
            self._open()
        tick = int(round(obs.t / obs.dt))
        self._pub.put(PolicyObservation(self.id, tick, obs.t, spaces.flatten(obs, self.k)).encode())
        while True:
            try:
                act = decode_policy_action(self._actions.get(timeout=ACTION_TIMEOUT_S))
            except queue.Empty:
                raise TimeoutError(f"no action from the env for t={obs.t:.2f} s within {ACTION_TIMEOUT_S:.0f} s") from None
            if act.agent == self.id and act.tick == tick:
                return spaces.command(obs, np.array(act.action), self.limits)
            # an action for an earlier instant (answered late): not this one's
