"""Scripted faults: one tagged struct per kind, each carried out by exactly one side.

``by`` says who: the world (sensing, links, wind) or the launcher (it owns the processes).
"""

from __future__ import annotations

from typing import Annotated, ClassVar, get_args

from msgspec import Meta

from zswarm.config.section import ScenarioError, _Section
from zswarm.config.sections import _check_groups

# --- faults ---------------------------------------------------------------------------------


class _FaultBase(_Section, frozen=True, kw_only=True, tag_field="action"):
    """A scripted fault at sim time ``t`` [s]. Field order is the order of its description."""

    by: ClassVar[str] = "world"  # who carries it out: the world, or the launcher (it owns the processes)
    t: Annotated[float, Meta(ge=0, description="sim time [s]")]

    @property
    def action(self) -> str:
        return type(self).__struct_config__.tag  # type: ignore[return-value]

    def describe(self) -> str:
        """One line for logs and events: ``kill agent=3``."""
        params = " ".join(f"{k}={_plain(getattr(self, k))}" for k in self.__struct_fields__ if k != "t")
        return f"{self.action} {params}".strip()


def _plain(v):
    return [list(g) for g in v] if isinstance(v, tuple) else v


_AGENT = Annotated[int, Meta(ge=0, description="agent id")]
_AGENT_OR_ALL = Annotated[int, Meta(ge=-1, description="agent id; -1: every one")]
_DUR = Annotated[float, Meta(ge=0, description="how long [s]")]


class Kill(_FaultBase, frozen=True, kw_only=True, tag="kill"):
    """SIGKILL the agent process."""

    by: ClassVar[str] = "launcher"
    agent: _AGENT


class Freeze(_FaultBase, frozen=True, kw_only=True, tag="freeze"):
    """SIGSTOP the agent process; SIGCONT after ``duration``."""

    by: ClassVar[str] = "launcher"
    duration: _DUR = 5.0
    agent: _AGENT


class Respawn(_FaultBase, frozen=True, kw_only=True, tag="respawn"):
    """Start a new agent process for that id (killing the old one if alive)."""

    by: ClassVar[str] = "launcher"
    agent: _AGENT


class RouterKill(_FaultBase, frozen=True, kw_only=True, tag="router-kill"):
    """SIGKILL the router for good."""

    by: ClassVar[str] = "launcher"


class RouterRestart(_FaultBase, frozen=True, kw_only=True, tag="router-restart"):
    """SIGKILL the router, start it again after ``down`` seconds of sim time."""

    by: ClassVar[str] = "launcher"
    down: Annotated[float, Meta(ge=0, description="router down time [s of sim time]")] = 3.0


class Partition(_FaultBase, frozen=True, kw_only=True, tag="partition"):
    """Radio groups that cannot hear each other."""

    groups: tuple[tuple[int, ...], ...]

    def check(self) -> None:
        try:
            _check_groups(self.groups, None)
        except ValueError as e:
            raise ValueError(f"groups: {e}") from None


class Heal(_FaultBase, frozen=True, kw_only=True, tag="heal"):
    """End a partition."""


class Degrade(_FaultBase, frozen=True, kw_only=True, tag="degrade"):
    """Extra loss and delay on one agent's links (or every link) for ``duration``."""

    loss: Annotated[float, Meta(ge=0, le=1, description="extra loss probability")] = 0.0
    delay_ms: Annotated[float, Meta(ge=0, description="extra delay [ms]")] = 0.0
    duration: _DUR = 10.0
    agent: _AGENT_OR_ALL = -1


class GnssOutage(_FaultBase, frozen=True, kw_only=True, tag="gnss-outage"):
    """The agent's GNSS fix is invalid for ``duration``."""

    duration: _DUR = 10.0
    agent: _AGENT


class GnssJump(_FaultBase, frozen=True, kw_only=True, tag="gnss-jump"):
    """The agent's fix jumps by (dx, dy, dz) [m] for ``duration``."""

    dx: Annotated[float, Meta(description="[m]")] = 0.0
    dy: Annotated[float, Meta(description="[m]")] = 0.0
    dz: Annotated[float, Meta(description="[m]")] = 0.0
    duration: _DUR = 10.0
    agent: _AGENT


class CameraFail(_FaultBase, frozen=True, kw_only=True, tag="camera-fail"):
    """One UVDAR camera (or all, -1) of the agent fails for ``duration``."""

    camera: Annotated[int, Meta(ge=-1, description="camera index; -1: every camera")] = -1
    duration: _DUR = 10.0
    agent: _AGENT


class Gust(_FaultBase, frozen=True, kw_only=True, tag="gust"):
    """A uniform gust of ``speed`` towards ``direction_deg`` for ``duration``."""

    speed: Annotated[float, Meta(ge=0, description="[m/s]")] = 5.0
    direction_deg: Annotated[float, Meta(description="where it blows to [deg]")] = 0.0
    duration: _DUR = 5.0


#: every fault kind, listed here once: the tagged union a scenario's [[faults]] decode into
Fault = (
    Kill | Freeze | Respawn | RouterKill | RouterRestart | Partition | Heal | Degrade | GnssOutage | GnssJump | CameraFail | Gust
)
FAULT_TYPES: tuple[type[_FaultBase], ...] = get_args(Fault)  # the same kinds as a tuple, in the union's order
FAULTS_BY_ACTION: dict[str, type] = {c.__struct_config__.tag: c for c in FAULT_TYPES}  # type: ignore[misc]
LAUNCHER_ACTIONS = tuple(a for a, c in FAULTS_BY_ACTION.items() if c.by == "launcher")
WORLD_ACTIONS = tuple(a for a, c in FAULTS_BY_ACTION.items() if c.by == "world")


def tags(kinds) -> frozenset[str]:
    """The ``action`` tags of fault classes ``kinds``."""
    return frozenset(c.__struct_config__.tag for c in kinds)  # type: ignore[attr-defined]


def check_carried_out(faults, kinds, side: str) -> None:
    """ScenarioError naming the first of ``faults`` whose class is not among ``kinds``, the
    kinds ``side`` (the world, the launcher) carries out: never a silent no-op."""
    for f in faults:
        if type(f) not in kinds:
            raise ScenarioError(
                f"faults: {side} does not carry out {f.describe()!r} (it does: {', '.join(sorted(tags(kinds)))})", "faults"
            )
