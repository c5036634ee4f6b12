"""The controller every agent process runs under ``SwarmParallelEnv(in_process=False)``.

``zswarm.env.remote:RemotePolicy`` is an ordinary :class:`~zswarm.agent.controller.Controller`
(the agent builds it from the scenario, as any law): at each control instant it publishes its
flattened observation to the learning env (``keys.env_observation``) and waits for the env's
action (``keys.env_action``), which becomes its command as in process
(:func:`zswarm.env.spaces.command`). So the radio, the sensing and the timing a policy sees are
the agent process's own. During a GNSS outage it still sends its observation (the one built
on the last fix, flagged: :mod:`zswarm.env.spaces`) and waits for the action, which is not
flown: every UAV has an observation at every step.

It waits for as long as the env's liveliness token is there (the env's learner may think
between steps): once the env is gone (closed, or its process died), every wait ends at once
and the agent holds its UAV (a controller error, counted), so the world and the agents can
stop. Imports no pettingzoo: agent processes stay small.
"""

from __future__ import annotations

import queue
import threading
from typing import Any

import numpy as np

from zswarm.agent.controller import Command, Controller, Observation
from zswarm.config import Scenario
from zswarm.env import spaces
from zswarm.wire import keys
from zswarm.wire.messages import PolicyObservation, decode_policy_action

#: how long an agent waits for the env's action while the env is there [s]; then it raises (the UAV is held, counted)
ACTION_TIMEOUT_S = 600.0
#: the liveliness role and id of the learning env's token (``keys.alive(run, ENV_ROLE, 0)``)
ENV_ROLE = "env"


class EnvGone(RuntimeError):
    """The learning env's liveliness token went away: no action will come."""


class RemotePolicy(Controller):
    """Ask the learning env for the command at every instant. Params: ``neighbours`` (K)."""

    def __init__(self, agent_id: int, params: dict[str, Any] | None = None, sc: Scenario | None = None):
        super().__init__(agent_id, params)
        self.k = int(self.params.get("neighbours", 8))
        self.sc = sc
        self.limits = spaces.action_limits(sc) if sc is not None else np.full(4, np.inf)
        self.bounds = spaces.observation_bounds(sc) if sc is not None else spaces.ObservationBounds()
        self._session: Any = None
        self._pub: Any = None
        self._actions: queue.Queue = queue.Queue()
        self._env_seen = False
        self._env_gone = threading.Event()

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
        self._env = self._session.liveliness().declare_subscriber(keys.alive(run, ENV_ROLE, 0), self._on_env, history=True)

    def _on_env(self, sample) -> None:
        import zenoh

        if sample.kind == zenoh.SampleKind.PUT:
            self._env_seen = True
        elif self._env_seen:
            self._env_gone.set()
            self._actions.put(None)  # wake a wait

    def _ask(self, obs: Observation, vector: np.ndarray) -> np.ndarray:
        """Send ``vector`` (the flat observation at ``obs``'s instant), wait for its action."""
        if self._session is None:
            self._open()
        if self._env_gone.is_set():
            raise EnvGone("the learning env is gone")
        tick = int(round(obs.t / obs.dt))
        self._pub.put(PolicyObservation(self.id, tick, obs.t, vector).encode())
        while True:
            try:
                data = self._actions.get(timeout=ACTION_TIMEOUT_S)
            except queue.Empty:
                raise TimeoutError(f"no action from the env for t={obs.t:.2f} s within {ACTION_TIMEOUT_S:.0f} s") from None
            if data is None:
                raise EnvGone(f"the learning env went away while agent {self.id} waited for t={obs.t:.2f} s")
            act = decode_policy_action(data)
            if act.agent == self.id and act.tick == tick:
                return np.array(act.action)
            # an action for an earlier instant (answered late): not this one's

    def decide(self, obs: Observation) -> Command:
        action = self._ask(obs, spaces.flatten(obs, self.k, self.bounds))
        return spaces.command(obs, action, self.limits)

    def no_fix(self, obs: Observation, fix_age_s: float) -> None:
        """An instant without a GNSS fix (:meth:`zswarm.agent.brain.Brain.observe_without_fix`):
        the env gets the observation flagged, its action is not flown."""
        self._ask(obs, spaces.flatten(obs, self.k, self.bounds, fix_age_s))
