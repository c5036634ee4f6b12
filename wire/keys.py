"""Key expressions, all scoped by a run id so that two runs on one machine never mix.

``zswarm/<run>/agent/<i>/sensors``    world -> agent i: its own sensor data
``zswarm/<run>/agent/<i>/radio/rx``   medium (in the world) -> agent i: what its radio received
``zswarm/<run>/agent/<i>/uvdar``      world -> agent i: UVDAR detections (uvdar sensing)
``zswarm/<run>/agent/<i>/reference``  agent i -> world: position + heading reference
``zswarm/<run>/radio/tx/<i>``         agent i -> medium (in the world): its GNSS state
``zswarm/<run>/radio/direct/<i>``     agent i -> every other agent (direct radio): its GNSS state
``zswarm/<run>/alive/<role>/<i>``     liveliness tokens: ``world/0``, ``agent/<i>``, ``bridge/0`` (the ROS 2 bridge),
                                      ``env/0`` (the learning env, zswarm.env: its agents wait for actions while it is there)
``zswarm/<run>/scenario``             queryable (world): the resolved scenario, for agents started without it
``zswarm/<run>/truth``                world -> observers (the ROS 2 bridge): every UAV's true state, each tick
``zswarm/<run>/command/<i>``          outside (the ROS 2 bridge) -> world: a reference for UAV i (``external_control``)
``zswarm/<run>/env/obs/<i>``          agent i's policy controller -> the learning env: its observation
``zswarm/<run>/env/action/<i>``       the learning env -> agent i's policy controller: the action for it

Every key is built here and every key that arrives is read here (:func:`agent_id_of`,
:func:`alive_of`): no other module spells a piece of the layout or splits a key on ``/``
(tests/test_architecture.py checks that).
"""

from __future__ import annotations

import re

_RUN_ID = re.compile(r"^[A-Za-z0-9_-]{1,64}$")


def check_run_id(run: str) -> str:
    """Return ``run`` if it is a valid run id (1-64 of ``[A-Za-z0-9_-]``), else raise ValueError."""
    if not _RUN_ID.match(run):
        raise ValueError(f"run id must be 1-64 characters of [A-Za-z0-9_-], got {run!r}")
    return run


def sensors(run: str, i: int | str) -> str:
    return f"zswarm/{run}/agent/{i}/sensors"


def radio_rx(run: str, i: int | str) -> str:
    return f"zswarm/{run}/agent/{i}/radio/rx"


def uvdar(run: str, i: int | str) -> str:
    return f"zswarm/{run}/agent/{i}/uvdar"


def agent_inputs(run: str, i: int | str) -> str:
    """Every key the world publishes to agent i (and agent i's own reference key)."""
    return f"zswarm/{run}/agent/{i}/**"


def reference(run: str, i: int | str) -> str:
    return f"zswarm/{run}/agent/{i}/reference"


def radio_tx(run: str, i: int | str) -> str:
    return f"zswarm/{run}/radio/tx/{i}"


def scenario(run: str) -> str:
    """The world's queryable: the resolved scenario of the run (``scenario.json``)."""
    return f"zswarm/{run}/scenario"


def truth(run: str) -> str:
    """The world's ground truth of every UAV, each control tick (published while someone listens)."""
    return f"zswarm/{run}/truth"


def command(run: str, i: int | str) -> str:
    """A reference for UAV i from outside the swarm (the ROS 2 bridge), instead of its agent's."""
    return f"zswarm/{run}/command/{i}"


def env_observation(run: str, i: int | str) -> str:
    """Agent i's observation at a control instant, for the learning env (zswarm.env)."""
    return f"zswarm/{run}/env/obs/{i}"


def env_action(run: str, i: int | str) -> str:
    """The learning env's action for agent i's control instant."""
    return f"zswarm/{run}/env/action/{i}"


def radio_direct(run: str, i: int | str) -> str:
    """Direct radio (``comms = "direct"``): agent i's packets, to every other agent."""
    return f"zswarm/{run}/radio/direct/{i}"


def alive(run: str, role: str, i: int | str) -> str:
    return f"zswarm/{run}/alive/{role}/{i}"


def alive_any(run: str) -> str:
    """Every liveliness token of the run (the launcher's ``watch`` counts them)."""
    return f"zswarm/{run}/alive/**"


def agent_id_of(key) -> int | None:
    """The agent id a key is about: ``.../agent/<i>/...``, ``.../tx/<i>``, ``.../command/<i>``, ``.../alive/<role>/<i>``.

    Returns None when the key carries no such id: the caller counts it as rejected.
    """
    parts = str(key).split("/")
    if "agent" in parts[2:-1] and parts.index("agent", 2) + 1 < len(parts) - 1:
        chunk = parts[parts.index("agent", 2) + 1]
    else:
        chunk = parts[-1]
    return int(chunk) if chunk.isdigit() and len(chunk) < 7 else None


def alive_of(key) -> tuple[str, str] | None:
    """The (role, id) of a liveliness token ``zswarm/<run>/alive/<role>/<i>`` (``("world", "0")``);
    None for any other key."""
    parts = str(key).split("/")
    if len(parts) != 5 or parts[0] != "zswarm" or parts[2] != "alive":
        return None
    return parts[3], parts[4]
