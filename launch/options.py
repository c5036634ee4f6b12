"""How to run a scenario: one frozen :class:`RunOptions`, from the command line (or the
Python API) to every runner.

The scenario says *what* flies (every scenario flag, ``--set``, ``--fault`` and the file are
resolved into it: agents, duration [s], pace, recording, …); the options say *how* it is run
(where to, how many seeds, what is shown, which processes start beside the world). ``zswarm
run`` builds one from its flags (cli/main.py), :func:`zswarm.run` and the other functions of
launch/api.py from their keyword arguments, and it is handed whole to the launcher (one per
seed: :meth:`RunOptions.for_seed`), the seeds runner, the in-process runner and the env.

A runner carries out every field it can and refuses, before anything flies, a field set to
what it cannot carry out (:meth:`RunOptions.refuse`, naming the flag): nothing is dropped on
the way (issue 32: ``--seeds`` once lost ``--ros2``).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from zswarm.config import Scenario, ScenarioError

#: how agents are started: forked from a fork server (launch/zygote.py) or each exec'd
AGENTS_START = ("fork", "exec")


def _flag(name: str) -> dict[str, str]:
    return {"flag": name}


@dataclass(frozen=True)
class Ros2Options:
    """The ROS 2 bridge (``zswarm ros2``) beside the world: ``zswarm run --ros2``'s flags."""

    domain: int = field(default=0, metadata=_flag("--ros2-domain"))  # ROS_DOMAIN_ID, 0..232
    control: tuple[int, ...] = field(default=(), metadata=_flag("--ros2-control"))  # UAV ids ROS 2 flies
    belief: bool = field(default=False, metadata=_flag("--ros2-belief"))  # odom is the GNSS fix, not the truth
    connect: tuple[str, ...] = field(default=(), metadata=_flag("--ros2-connect"))  # the ROS side's routers
    strict_publishers: bool = field(default=False, metadata=_flag("--ros2-strict-publishers"))

    def __post_init__(self) -> None:
        if not 0 <= self.domain <= 232:
            raise ScenarioError(f"--ros2-domain: expected 0..232, got {self.domain}")
        if any(i < 0 for i in self.control):
            raise ScenarioError(f"--ros2-control: expected agent ids like 0,2,5, got {list(self.control)}")

    def argv(self) -> list[str]:
        """The bridge's command-line options (``zswarm ros2 …``)."""
        args = ["--domain", str(self.domain)]
        if self.control:
            args += ["--control", ",".join(str(i) for i in self.control)]
        if self.belief:
            args.append("--belief")
        if self.strict_publishers:
            args.append("--strict-publishers")
        for e in self.connect:
            args += ["--ros2-connect", e]
        return args

    @classmethod
    def from_argv(cls, argv: Iterable[str]) -> Ros2Options:
        """The options :meth:`argv` writes, read back (the API's ``ros2=[...]`` lists)."""
        args, kw, connect = list(argv), {}, []
        while args:
            a = args.pop(0)
            if a in ("--belief", "--strict-publishers"):
                kw[a[2:].replace("-", "_")] = True
            elif a in ("--domain", "--control", "--ros2-connect") and args:
                v = args.pop(0)
                if a == "--domain":
                    kw["domain"] = int(v)
                elif a == "--control":
                    kw["control"] = tuple(int(x) for x in v.split(",") if x.strip())
                else:
                    connect.append(v)
            else:
                raise ScenarioError(f"ros2: unknown bridge option {a!r} (expected --domain, --control, --belief, ...)")
        return cls(**kw, connect=tuple(connect))


@dataclass(frozen=True)
class RunOptions:
    """Everything ``zswarm run`` takes besides the scenario, and the scenario.

    ``scenario``: what flies (resolved; prepared by :func:`zswarm.launch.api.prepare`);
    ``seeds``: one run per seed, each ``scenario`` with that seed (None: one run, the
    scenario's own seed); ``out``: the run folder (None: a new one under ``runs/``);
    ``overwrite``: replace the run ``out`` holds; ``quiet``: no progress;
    ``show_summary``: print the summary at the end; ``announce``: say which seed starts;
    ``report``: report.md and figures; ``view``: start the live viewer (the CLI does, and
    sets ``view_url``, its gRPC url, which the world streams to); ``auth``/``tls``: per-process
    credentials, TLS links; ``agents_start``: "fork" or "exec"; ``ros2``: the ROS 2 bridge
    beside each world (None: none). No field here carries a unit: every quantity (duration [s],
    tick timeout [s], wifi delay [ms], …) is the scenario's, with its unit in config/."""

    scenario: Scenario
    seeds: tuple[int, ...] | None = field(default=None, metadata=_flag("--seeds"))
    out: Path | None = field(default=None, metadata=_flag("--out"))
    overwrite: bool = field(default=False, metadata=_flag("--overwrite"))
    quiet: bool = field(default=False, metadata=_flag("--quiet"))
    show_summary: bool = True
    announce: bool = True
    report: bool = field(default=False, metadata=_flag("--report"))
    view: bool = field(default=False, metadata=_flag("--view"))
    view_url: str | None = None
    auth: bool = field(default=False, metadata=_flag("--auth"))
    tls: bool = field(default=False, metadata=_flag("--tls"))
    agents_start: str = field(default="fork", metadata=_flag("--agents-start"))
    ros2: Ros2Options | None = field(default=None, metadata=_flag("--ros2"))

    def __post_init__(self) -> None:
        if self.agents_start not in AGENTS_START:
            raise ScenarioError(f"agents_start must be one of {AGENTS_START}, got {self.agents_start!r}")
        if self.seeds is not None:
            seeds = tuple(int(s) for s in self.seeds)
            object.__setattr__(self, "seeds", seeds)
            if not seeds:
                raise ScenarioError("seeds: no seeds given")
            if len(set(seeds)) != len(seeds):
                raise ScenarioError(f"seeds: a seed is given twice ({list(seeds)})")
        if self.out is not None and not isinstance(self.out, Path):
            object.__setattr__(self, "out", Path(self.out))
        if self.ros2 is not None and (self.auth or self.tls):
            raise ScenarioError("--ros2 does not work with --auth or --tls yet (the bridge has no credentials)")

    def replace(self, **changes: Any) -> RunOptions:
        """A copy with ``changes`` (fields) applied, checked again."""
        return dataclasses.replace(self, **changes)

    @property
    def folder(self) -> Path:
        """``out``, which must be set (as :func:`zswarm.launch.api.ready` sets it: the folder it made)."""
        if self.out is None:
            raise ScenarioError("no run folder: the options' out is not set (launch.api.ready makes one)")
        return self.out

    def runs(self) -> list[Scenario]:
        """The scenario of each run, in order: one per seed, or the scenario alone."""
        if self.seeds is None:
            return [self.scenario]
        return [self.scenario.replace(seed=s) for s in self.seeds]

    def for_seed(self, sc: Scenario) -> RunOptions:
        """These options for the one run of ``sc`` (a seed's scenario): no ``seeds``."""
        return self.replace(scenario=sc, seeds=None)

    def extras(self) -> list[str]:
        """The optional parts these options need (keys of ``launch.api.EXTRAS``)."""
        return [part for part, on in (("report", self.report), ("view", self.view), ("ros2", self.ros2 is not None)) if on]

    def changed(self) -> dict[str, Any]:
        """The fields (all but the scenario) set to other than their defaults."""
        return {
            f.name: getattr(self, f.name)
            for f in dataclasses.fields(self)
            if f.name != "scenario" and getattr(self, f.name) != f.default
        }

    def refuse(self, *allowed: str, runner: str) -> None:
        """ScenarioError, naming each flag, when a field other than ``allowed`` is set (not
        its default): what ``runner`` cannot carry out is refused, never dropped."""
        other = [name for name in self.changed() if name not in allowed]
        if other:
            flags = ", ".join(FIELD_FLAGS.get(name, name) for name in other)
            raise ScenarioError(f"{runner} cannot carry out {flags} ({', '.join(other)}): run it with zswarm run")

    # -- to and from a file (the env's episode process reads them) --------------------

    def to_json(self) -> bytes:
        """Every field but the scenario, as JSON (the scenario travels as its own scenario.json)."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "scenario"}
        d["out"] = None if self.out is None else str(self.out)
        d["ros2"] = None if self.ros2 is None else dataclasses.asdict(self.ros2)
        return json.dumps(d).encode()

    @classmethod
    def from_json(cls, data: bytes | str, scenario: Scenario) -> RunOptions:
        """Options that :meth:`to_json` wrote, with ``scenario``."""
        d = json.loads(data)
        if d.get("ros2") is not None:
            r = d["ros2"]
            d["ros2"] = Ros2Options(**{**r, "control": tuple(r["control"]), "connect": tuple(r["connect"])})
        if d.get("seeds") is not None:
            d["seeds"] = tuple(d["seeds"])
        return cls(scenario=scenario, **d)


#: each field of RunOptions (and of its Ros2Options) -> the ``zswarm run`` flag that sets it
FIELD_FLAGS: dict[str, str] = {
    f.name: f.metadata["flag"] for cls in (RunOptions, Ros2Options) for f in dataclasses.fields(cls) if "flag" in f.metadata
}
