"""The whole scenario, and reading, merging, resolving and writing it.

A scenario file (TOML) and CLI flags are merged as plain tables, then decoded strictly by
:func:`resolve`: unknown keys, wrong types, NaN/inf and out-of-range values raise
:class:`ScenarioError` with a one-line message naming the key, the bad value and what is
allowed (with a did-you-mean for unknown keys). ``scenario.json`` in the run folder is
:func:`to_json` of the resolved tree; :func:`from_json` reads it back exactly.
"""

from __future__ import annotations

import difflib
import functools
import math
import re
import tomllib
from pathlib import Path
from typing import Annotated, Any, Literal, get_args, get_type_hints

import msgspec
import numpy as np
from msgspec import Meta, field

from zswarm.config.faults import FAULTS_BY_ACTION, Degrade, Fault, Partition
from zswarm.config.section import ScenarioError, _Section
from zswarm.config.sections import (
    ALIASES,
    ArenaParams,
    FailsafeParams,
    FlockingParams,
    GnssParams,
    LockstepParams,
    RangefinderParams,
    StartParams,
    TerrainParams,
    TrackerParams,
    UvdarParams,
    WifiParams,
    WindParams,
    _check_groups,
    derive_d_lim,
)
from zswarm.geometry import inside_polygon, start_grid

# --- the whole scenario -----------------------------------------------------------------------

Mode = Literal["2d", "3d"]
Pace = Literal["lockstep", "realtime"]
Sensing = Literal["gnss", "uvdar"]
MODES: tuple[str, ...] = get_args(Mode)
PACES: tuple[str, ...] = get_args(Pace)
SENSING: tuple[str, ...] = get_args(Sensing)


class ControllerParams(_Section, frozen=True, kw_only=True):
    """Each agent's flocking law: any importable :class:`zswarm.agent.controller.Controller`.

    In a file, ``controller = "MODULE:CLASS"`` is short for ``[controller] name = "MODULE:CLASS"``;
    the law's parameters go in ``[controller.params]`` (TOML cannot have both a
    ``controller = "…"`` string and a ``[controller.params]`` table, so with parameters
    use the table form).
    """

    name: Annotated[
        str,
        Meta(
            min_length=3,
            max_length=1000,
            pattern=r"^.+:[A-Za-z_][A-Za-z0-9_]*$",
            description="MODULE:CLASS (importable) or path/to/file.py:CLASS; the built-ins: zswarm.agent.flocking:ProximalFlocking (the paper's law), zswarm.agent.vasarhelyi:Vasarhelyi",
        ),
    ] = "zswarm.agent.flocking:ProximalFlocking"
    params: Annotated[
        dict[str, Any],
        Meta(description="keyword parameters of the controller (its own names); ProximalFlocking: any [flocking] key"),
    ] = field(default_factory=dict)


class Scenario(_Section, frozen=True, kw_only=True):
    """One run: the swarm, the world, the sensors, the law, the faults.

    After :func:`resolve` no field is None except ``wind.direction_deg``,
    ``start.heading_rad`` (seeded) and ``view_url``.
    """

    name: Annotated[str, Meta(max_length=200, description="scenario name")] = ""
    description: Annotated[str, Meta(max_length=2000, description="one line about it")] = ""
    agents: Annotated[int, Meta(ge=1, le=1000, description="number of UAVs, one agent process each")] = 9
    seed: Annotated[int, Meta(ge=0, description="seed of every random source")] = 1
    mode: Annotated[Mode, Meta(description="3d, or 2d (θ = π/2, hold altitude)")] | None = None
    pace: Annotated[Pace, Meta(description="lockstep: deterministic, as fast as possible; realtime: wall-clock")] = "lockstep"
    sensing: Annotated[Sensing, Meta(description="gnss: GNSS + Wi-Fi; uvdar: UVDAR only, no radio")] = "gnss"
    duration_s: Annotated[
        float,
        Meta(
            gt=0,
            description="longest flocking time after the hover [s]: a run ends earlier when a UAV reaches the arena border, as the paper's flights did (Sec. 6); default the authors' code's 1200 s (flocking/duration); Table 2's T = 160 s is how long the shown flight lasted",
        ),
    ] = 1200.0
    hover_s: Annotated[float, Meta(ge=0, description="hover after take-off, before flocking [s]")] = 10.0
    takeoff_altitude_m: Annotated[
        float,
        Meta(
            ge=0.5,
            le=100,
            description="take-off altitude above the highest start point [m] (the authors' uav_manager.yaml on the flight days: 3.0 m GNSS, 4.0 m UVDAR)",
        ),
    ] = 3.0
    takeoff_timeout_s: Annotated[float, Meta(ge=1, description="hover starts after this even if not all UAVs settled [s]")] = 30.0
    control_hz: Annotated[float, Meta(ge=0.1, le=100, description="control rate of the agents [Hz] (the authors': 5 Hz)")] = 5.0
    physics_hz: Annotated[float, Meta(le=2000, description="physics and flight-stack rate [Hz], at least control_hz")] = 100.0
    radio_hz: Annotated[
        float,
        Meta(
            gt=0,
            le=100,
            description="how often each UAV shares its state on the radio [Hz] (the authors' nimbro.yaml: 1 Hz); control_hz / radio_hz whole",
        ),
    ] = 1.0
    control_phases: Annotated[
        Literal["seeded", "aligned"],
        Meta(
            description="seeded: each agent's control and radio instants at its own seeded phase, as on real UAVs; aligned: all at once"
        ),
    ] = "seeded"
    control_latency_s: Annotated[
        float,
        Meta(
            ge=0,
            le=1,
            description="from an agent's control instant (its sensor sample) to its reference taking effect in the flight stack, and its radio packet going on air [s], in whole physics steps (default: one 100 Hz tracker update, the MRS control manager's; 0: at the instant itself); lockstep: the agents think while physics steps; below one control period",
        ),
    ] = 0.01
    reference_deadline_s: Annotated[
        float,
        Meta(
            gt=0,
            le=10,
            description="a control instant whose reference reaches the world later than this after its sensor frame, or never, is a late tick [s] (default: one 5 Hz control period)",
        ),
    ] = 0.2
    comms: Annotated[
        Literal["medium", "direct"],
        Meta(
            description="medium: radio packets go through the world's emulated Wi-Fi; direct: agents publish them straight to each other over Zenoh and the real network is the medium (real time only)"
        ),
    ] = "medium"
    external_control: Annotated[
        tuple[int, ...],
        Meta(
            description="UAVs flown from outside the swarm (the ROS 2 bridge's /uav<i>/cmd_reference): their agents still run, the flight stack takes its reference from outside instead"
        ),
    ] = ()
    terrain: TerrainParams = field(default_factory=TerrainParams)
    arena: ArenaParams = field(default_factory=ArenaParams)
    start: StartParams = field(default_factory=StartParams)
    tracker: TrackerParams = field(default_factory=TrackerParams)
    gnss: GnssParams = field(default_factory=GnssParams)
    rangefinder: RangefinderParams = field(default_factory=RangefinderParams)
    wind: WindParams = field(default_factory=WindParams)
    wifi: WifiParams = field(default_factory=WifiParams)
    uvdar: UvdarParams = field(default_factory=UvdarParams)
    sensors: Annotated[
        dict[str, dict[str, Any]],
        Meta(
            description="settings of the sensors in zswarm.sensors.registry that have no section above: one [sensors.NAME] table each, checked by the sensor's own settings (e.g. [sensors.barometer])"
        ),
    ] = field(default_factory=dict)
    lockstep: LockstepParams = field(default_factory=LockstepParams)
    failsafe: FailsafeParams = field(default_factory=FailsafeParams)
    faults: Annotated[tuple[Fault, ...], Meta(description="scripted faults ([[faults]] tables)")] = ()
    record: Annotated[bool, Meta(description="write recording.rrd (rerun)")] = True
    flocking: FlockingParams = field(default_factory=FlockingParams)
    controller: ControllerParams = field(default_factory=ControllerParams)
    # set by the launcher for one run, not by scenario files
    run_id: Annotated[str, Meta(pattern=r"^[A-Za-z0-9_-]{0,64}$", description="run id (set by the launcher)")] = ""
    endpoint: Annotated[str, Meta(description="router endpoint (set by the launcher)")] = ""
    view_url: Annotated[str, Meta(description="live viewer gRPC url (set by the launcher)")] | None = None

    def check(self) -> None:
        if self.physics_hz < self.control_hz:
            raise ValueError(f"physics_hz: {self.physics_hz} is out of range (must be >= control_hz = {self.control_hz})")
        if self.control_latency_s >= 1.0 / self.control_hz:
            raise ValueError(
                f"control_latency_s: {self.control_latency_s:g} must be below one control period ({1.0 / self.control_hz:g} s at control_hz = {self.control_hz:g})"
            )
        ratio = self.control_hz / self.radio_hz
        if self.radio_hz > self.control_hz or abs(ratio - round(ratio)) > 1e-6:
            raise ValueError(
                f"radio_hz: {self.radio_hz} must divide control_hz = {self.control_hz} (the radio goes out at control instants)"
            )
        if self.comms == "direct" and self.pace != "realtime":
            raise ValueError("comms: 'direct' needs pace = 'realtime' (the network is the medium: lockstep could not replay it)")
        if self.comms == "direct" and self.sensing != "gnss":
            raise ValueError("comms: 'direct' is for GNSS sensing (UVDAR uses no radio)")
        n = self.agents
        outside = _start_outside_arena(n, self.start.spacing_m, self.start.jitter_m, self.arena.polygon_m)
        if outside is not None:
            raise ValueError(
                f"start: {n} UAVs at start.spacing_m = {self.start.spacing_m:g} m start up to {outside:.0f} m from the centre, "
                "at or beyond the arena's border (arena.polygon_m), which would end the run at once: fewer agents, "
                "a smaller start.spacing_m, or no border (--set 'arena.polygon_m=[]')"
            )
        for i in self.external_control:
            if not 0 <= i < n:
                raise ValueError(f"external_control: expected agent ids in 0..{n - 1}, got {i}")
        if len(set(self.external_control)) != len(self.external_control):
            raise ValueError(f"external_control: an id is given twice: {list(self.external_control)}")
        try:
            _check_groups(self.wifi.partitions, n)
        except ValueError as e:
            raise ValueError(f"wifi.partitions: {e}") from None
        last_t = self.takeoff_timeout_s + self.hover_s + self.duration_s  # the latest a run can still be flying
        for k, f in enumerate(self.faults):
            where = f"faults[{k}]"
            if f.t >= last_t:
                raise ValueError(
                    f"{where}.t: {f.describe()} at t={f.t:g} s would never happen: the run ends by t={last_t:g} s "
                    f"(take-off at most takeoff_timeout_s={self.takeoff_timeout_s:g} + hover_s={self.hover_s:g} + duration_s={self.duration_s:g})"
                )
            agent = getattr(f, "agent", None)
            if agent is not None and not (-1 if isinstance(f, Degrade) else 0) <= agent < n:
                raise ValueError(f"{where}.agent: expected an agent id in 0..{n - 1}, got {agent}")
            if isinstance(f, Partition):
                try:
                    _check_groups(f.groups, n)
                except ValueError as e:
                    raise ValueError(f"{where}.groups: {e}") from None

    @classmethod
    def load(cls, path: Path | str | None = None, **changes: Any) -> Scenario:
        """A resolved scenario from a TOML file (``None``: the defaults), with ``changes``
        applied as :meth:`replace` does. ScenarioError (one line) on bad input."""
        return resolve(load_file(path) if path is not None else {}).replace(**changes)

    def replace(self, **changes: Any) -> Scenario:
        """A copy with ``changes`` applied and every default derived again, checked.

        Keys are settings: top level (``agents=4``, ``duration_s=20``), a table as a dict
        merged into it (``wifi={"loss": 0.2}``), or a dotted path through a dict
        (``**{"flocking.d_des": 8.0}``). A derived default that was never set by hand
        follows its source (``terrain.seed`` the seed, ``start.spacing_m`` and
        ``flocking.d_lim`` ``d_des``, ``mode`` the sensing)."""
        if not changes:
            return self
        tables = release_derived(msgspec.to_builtins(self))
        for key, value in changes.items():
            key = canonical_key(key)  # flocking.lambda -> flocking.lam
            if isinstance(value, dict) and key in ALIASES:
                value = {ALIASES[key].get(k, k): v for k, v in value.items()}
            if "." in key:
                tables = set_path(tables, key, value)
            elif isinstance(value, dict) and isinstance(tables.get(key), dict):
                tables = merge(tables, {key: value})
            else:
                tables[key] = value
        return resolve(tables)

    @property
    def resolved_mode(self) -> str:
        return self.mode or ("2d" if self.sensing == "uvdar" else "3d")

    def world_faults(self) -> list:
        """The faults the world carries out, in time order."""
        return [f for f in self.faults if f.by == "world"]

    def launcher_faults(self) -> list:
        """The faults the launcher carries out (it owns the processes), in time order."""
        return [f for f in self.faults if f.by == "launcher"]


def _start_outside_arena(n: int, spacing: float | None, jitter: float, poly) -> float | None:
    """None if every UAV of the start grid (world/core.py's ``start_layout``: the grid, ±jitter)
    is inside the arena; else how far from the centre the grid reaches [m]."""
    if spacing is None or len(poly) < 3:
        return None
    grid = start_grid(n, spacing)
    corners = np.array([(dx, dy) for dx in (-jitter, jitter) for dy in (-jitter, jitter)])
    if inside_polygon((grid[:, None, :] + corners[None, :, :]).reshape(-1, 2), poly).all():
        return None
    return float(np.hypot(*(np.abs(grid).max(axis=0) + jitter)))


# --- reading, merging, resolving ---------------------------------------------------------------


def release_derived(tables: dict) -> dict:
    """Resolved tables (``scenario.json``'s) with each derived value that equals what its
    source gives set back to None, to be derived again: ``terrain.seed`` (the seed),
    ``start.spacing_m`` (``flocking.d_des``), ``flocking.d_lim`` (λ·d_des), ``mode`` (the
    sensing's). A changed seed or d_des then moves them too, as if never written. Anything
    not of the expected type is left for :func:`decode` to name."""

    def num(v) -> bool:
        return isinstance(v, (int, float)) and not isinstance(v, bool)

    out = dict(tables)
    terrain, start, fl = (out.get(k) if isinstance(out.get(k), dict) else None for k in ("terrain", "start", "flocking"))
    if terrain is not None and num(terrain.get("seed")) and terrain.get("seed") == out.get("seed"):
        out["terrain"] = {**terrain, "seed": None}
    if start is not None and fl is not None and num(start.get("spacing_m")) and start.get("spacing_m") == fl.get("d_des"):
        out["start"] = {**start, "spacing_m": None}
    if fl is not None and all(num(fl.get(k)) for k in ("d_lim", "lam", "d_des")):
        if math.isclose(fl["d_lim"], fl["lam"] * fl["d_des"]):
            out["flocking"] = {**fl, "d_lim": None}
    if out.get("mode") is not None and out.get("mode") == ("2d" if out.get("sensing") == "uvdar" else "3d"):
        out["mode"] = None
    return out


#: what the launcher sets for one run: not read from a scenario file (scenario.json carries them)
RUN_KEYS = ("run_id", "endpoint", "view_url")


def _load_json(path: Path | str) -> dict:
    """A scenario.json that zswarm wrote (``zswarm scenario -o``, ``zswarm compose``, a run
    folder's) as plain tables, as a TOML file gives them: its ``provenance`` and the run's own
    keys (:data:`RUN_KEYS`) left out, its derived values released (:func:`release_derived`)."""
    with open(path, "rb") as f:
        data = f.read()
    try:
        tree = msgspec.json.decode(data)
    except msgspec.DecodeError as e:
        raise ScenarioError(f"{path}: not valid JSON ({e})") from None
    if not isinstance(tree, dict):
        raise ScenarioError(f"{path}: a scenario is a JSON object of settings, got {type(tree).__name__}")
    for key in (PROVENANCE_KEY, *RUN_KEYS):
        tree.pop(key, None)
    return release_derived(tree)


def extends_path(path: Path | str, base: str) -> Path:
    """The file that ``extends = base`` in the scenario file ``path`` names: a bare name
    (``desert-gnss``, no folder, no suffix) is ``desert-gnss.toml`` beside ``path``; anything
    else a path relative to ``path``'s folder."""
    folder = Path(path).parent
    if "/" not in base and "\\" not in base and not Path(base).suffix:
        return folder / f"{base}.toml"
    return folder / base


def load_file(path: Path | str, _seen: tuple[str, ...] = ()) -> dict:
    """Read a scenario file as plain tables: TOML, or (``.json``) a scenario.json that zswarm
    wrote (:func:`_load_json`); any failure is a one-line ScenarioError naming the file.

    ``extends = "desert-gnss"`` (a scenario of this file's folder, by name) or ``extends =
    "path/other.toml"`` (relative to this file) starts from that file's tables, loaded the
    same way, and merges this file's over them: a preset states only what it changes. A base
    that is missing, or that extends the file back, is a one-line ScenarioError."""
    try:
        if str(path).lower().endswith(".json"):
            return _load_json(path)
        with open(path, "rb") as f:
            tables = tomllib.load(f)
        if isinstance(tables.get("controller"), str):  # controller = "MODULE:CLASS", so that flags merge into it
            tables["controller"] = {"name": tables["controller"]}
        base = tables.pop("extends", None)
        if base is not None:
            if not isinstance(base, str):
                raise ScenarioError(f"{path}: extends: a file name, got {base!r}")
            base_path = extends_path(path, base)
            if not base_path.is_file():
                raise ScenarioError(f"{path}: extends {base!r}: there is no scenario file {base_path}")
            if str(base_path.resolve()) in _seen + (str(Path(path).resolve()),):
                raise ScenarioError(f"{path}: extends {base}, which extends it back")
            tables = merge(load_file(base_path, _seen + (str(Path(path).resolve()),)), tables)
        return tables
    except OSError as e:
        raise ScenarioError(f"{path}: {e.strerror}") from None
    except UnicodeDecodeError as e:
        raise ScenarioError(f"{path}: not UTF-8 text (byte {e.object[e.start]:#04x} at offset {e.start})") from None
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{path}: {e}") from None


def merge(base: dict, over: dict) -> dict:
    """``base`` with ``over`` merged in, tables recursively (flags over a file). Neither is changed."""
    out = dict(base)
    for k, v in over.items():
        out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def parse_value(text: str):
    """A ``--set`` value: a TOML value (``0.2``, ``true``, ``[1, 2]``, ``"x"``), else the bare string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def set_path(tables: dict, dotted: str, value) -> dict:
    """``tables`` with ``section.key`` set to ``value`` (a new dict; sections created as needed)."""
    keys = dotted.split(".")
    if not all(keys):
        raise ScenarioError(f"--set {dotted}: expected section.key=VALUE")
    over: dict = {keys[-1]: value}
    for k in reversed(keys[:-1]):
        over = {k: over}
    return merge(tables, over)


def canonical_key(dotted: str) -> str:
    """``flocking.lambda`` -> ``flocking.lam``: a dotted setting in the spelling the tree uses."""
    section, _, leaf = dotted.rpartition(".")
    return f"{section}.{ALIASES[section][leaf]}" if leaf in ALIASES.get(section, {}) else dotted


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return get_type_hints(cls, include_extras=True)


def check_replaced(base: dict, over: dict, _path: tuple[str, ...] = ()) -> None:
    """Check each value of ``base`` (a scenario file's tables, aliases applied) that ``over``
    (flags, ``--set``) replaces, as :func:`decode` checks it when nothing replaces it: a value
    the file gives is the file's to get right even when a flag wins. Only its own type and
    range (cross-field checks are the merged scenario's, which the flag may put right);
    ScenarioError with decode's one-line message and ``key`` the setting."""
    if not isinstance(base, dict):
        return
    for key, value in over.items():
        if key not in base:
            continue
        path, mine = (*_path, key), base[key]
        if isinstance(value, dict) and isinstance(mine, dict):
            check_replaced(mine, value, path)
        elif not _valid_alone(path, mine):
            dotted = ".".join(path)
            try:  # the message decode gives: the value alone, every other setting its default
                decode(set_path({}, dotted, mine))
            except ScenarioError as e:
                raise ScenarioError(str(e), e.key or dotted) from None
            raise ScenarioError(f"{dotted}: not an allowed value, got {mine!r}", dotted)


def _valid_alone(path: tuple[str, ...], value: Any) -> bool:
    """Whether ``value`` is of the type and in the range of the setting at ``path`` (True
    for a path the tree does not type: the merged scenario names an unknown one)."""
    cls = _struct_at(list(path[:-1]))
    if cls is None or path[-1] not in getattr(cls, "__struct_fields__", ()):
        return True
    try:
        v = msgspec.convert(value, _hints(cls)[path[-1]], strict=True)
    except msgspec.ValidationError:
        return False
    return not (isinstance(v, float) and not math.isfinite(v))


def apply_aliases(tables: dict) -> dict:
    """``tables`` with each alias spelled as the tree does (``flocking.lambda`` -> ``lam``); both: ScenarioError."""
    out = dict(tables)
    for section, aliases in ALIASES.items():
        sec = out.get(section)
        if not isinstance(sec, dict):
            continue
        sec = dict(sec)
        for alias, name in aliases.items():
            if alias in sec:
                if name in sec:
                    raise ScenarioError(
                        f"{section}: both '{alias}' and '{name}' given (they are one setting)", f"{section}.{name}"
                    )
                sec[name] = sec.pop(alias)
        out[section] = sec
    return out


@functools.cache
def _fields(cls: type) -> dict[str, Any]:
    """msgspec's field info of a struct by name (inspecting a struct walks its whole
    tree: done once per class, not once per question — it was 0.3 s of every start-up)."""
    return {f.name: f for f in msgspec.inspect.type_info(cls).fields}  # type: ignore[attr-defined]


def _struct_at(path: list) -> Any:
    """The struct type at a path of keys (indices skipped), or None."""
    cls: Any = Scenario
    for k in path:
        if isinstance(k, int):
            continue
        if cls is None or not hasattr(cls, "__struct_fields__"):
            return None
        f = _fields(cls).get(k)
        t = None if f is None else f.type
        while isinstance(t, msgspec.inspect.Metadata):
            t = t.type
        cls = t.cls if isinstance(t, msgspec.inspect.StructType) else None
    return cls


def _check_unknown(tables: dict, cls: type = Scenario, path: str = "") -> None:
    """Unknown keys, with a did-you-mean, before msgspec sees them."""
    if not isinstance(tables, dict):
        return
    names = list(cls.__struct_fields__)
    aliases = ALIASES.get(path.rstrip("."), {})
    info = {name: f.type for name, f in _fields(cls).items()}
    for key, value in tables.items():
        if key not in names:
            close = difflib.get_close_matches(str(key), names + list(aliases), n=1)
            hint = f"did you mean '{close[0]}'? " if close else ""
            raise ScenarioError(f"unknown setting '{path}{key}' ({hint}allowed: {', '.join(names)})", f"{path}{key}")
        t = info[key]
        while isinstance(t, msgspec.inspect.Metadata):
            t = t.type
        if isinstance(t, msgspec.inspect.StructType) and isinstance(value, dict):
            _check_unknown(value, t.cls, f"{path}{key}.")


_AT = re.compile(r"^(.*?)(?: - at `\$(.*)`)?$", re.S)


def _path_parts(p: str) -> list:
    return [int(x[1:-1]) if x.startswith("[") else x for x in re.findall(r"\[\d+\]|[^.\[\]]+", p)]


def _value_at(tables, parts: list):
    v = tables
    for k in parts:
        try:
            v = v[k]
        except (KeyError, IndexError, TypeError):
            return None
    return v


def _explain(err: msgspec.ValidationError, tables: dict) -> ScenarioError:
    """msgspec's message, rewritten to name the key, the bad value and what is allowed."""
    m = _AT.match(str(err))
    assert m is not None
    what, at = m.group(1), (m.group(2) or "")
    parts = _path_parts(at)
    key = at.lstrip(".") or "scenario"
    value = _value_at(tables, parts)

    def error(k: str, text: str) -> ScenarioError:
        return ScenarioError(f"{k}: {text}", k)

    missing = re.match(r"Object missing required field `(\w+)`", what)
    if missing:
        action = value.get("action") if isinstance(value, dict) else None
        return error(key, f"{action or 'it'} needs {missing.group(1)}=")
    unknown = re.match(r"Object contains unknown field `(.+)`", what)
    if unknown:  # tables are caught earlier; fault tables end here
        action = value.get("action") if isinstance(value, dict) else None
        cls = FAULTS_BY_ACTION.get(action) if parts and parts[0] == "faults" else _struct_at(parts)  # type: ignore[arg-type]
        allowed = ", ".join(sorted(cls.__struct_fields__)) if cls is not None else "?"
        what_of = f"a parameter of {action}" if action else "a setting here"
        return error(f"{key}.{unknown.group(1)}", f"not {what_of} (allowed: {allowed})")
    own = re.match(r"^([A-Za-z_][\w.\[\]]*): (.*)$", what, re.S)
    if own and not what.startswith("Expected"):  # raised by a section's own check
        return error(own.group(1) if key == "scenario" else f"{key}.{own.group(1)}", own.group(2))
    if what.startswith("Invalid value") and parts and parts[-1] == "action":
        return error(key, f"expected one of {', '.join(FAULTS_BY_ACTION)}, got {value!r}")
    if what.startswith("Invalid enum value"):
        cls = _struct_at(parts[:-1])
        choices = _choices(cls, parts[-1]) if cls is not None else None
        return error(key, f"{'expected one of ' + ', '.join(choices) if choices else 'not an allowed value'}, got {value!r}")
    if isinstance(value, float) and not math.isfinite(value):
        return error(key, f"expected a finite number, got {value!r}")
    expected = what.replace("Expected ", "expected ").replace("`", "")
    if ", got " in expected:  # a type error: msgspec names the type it got
        expected = expected.split(", got ")[0]
    return error(key, f"{expected}, got {value!r}")


def _choices(cls, name: str):
    for f in _fields(cls).values():
        if f.name == name:
            t = f.type
            ts = t.types if isinstance(t, msgspec.inspect.UnionType) else (t,)
            for u in ts:
                while isinstance(u, msgspec.inspect.Metadata):
                    u = u.type
                if isinstance(u, msgspec.inspect.LiteralType):
                    return [str(v) for v in u.values]
    return None


def decode(tables: dict) -> Scenario:
    """Plain tables -> a checked :class:`Scenario` (no defaults resolved yet)."""
    if not isinstance(tables, dict):
        raise ScenarioError("a scenario is a table of settings")
    tables = apply_aliases(tables)
    fl = tables.get("flocking")
    if isinstance(fl, dict):
        tables = {**tables, "flocking": derive_d_lim(fl)}
    if isinstance(tables.get("controller"), str):  # controller = "MODULE:CLASS"
        tables = {**tables, "controller": {"name": tables["controller"]}}
    _check_unknown(tables)
    try:
        return msgspec.convert(tables, Scenario, strict=True)
    except msgspec.ValidationError as e:
        raise _explain(e, tables) from None


def resolve(tables: dict | Scenario) -> Scenario:
    """Decode and check ``tables`` (same nesting as the TOML file), then fill in every
    derived default: mode from sensing, terrain seed from the run's, start spacing from
    d_des, d_lim from λ·d_des. Faults are sorted by time. Idempotent."""
    sc = tables if isinstance(tables, Scenario) else decode(tables)
    out = msgspec.to_builtins(sc)
    out["mode"] = sc.resolved_mode
    if sc.terrain.seed is None:
        out["terrain"]["seed"] = sc.seed
    if sc.start.spacing_m is None:
        out["start"]["spacing_m"] = sc.flocking.d_des
    out["faults"] = sorted(out["faults"], key=lambda f: f["t"])  # stable: same-time faults keep their order
    return decode(out)  # every check again, cross-field ones included, on the resolved values


#: The top-level key of the run folder's scenario.json that records who wrote it (not a setting).
PROVENANCE_KEY = "provenance"


def to_json(sc: Scenario, provenance: dict | None = None) -> bytes:
    """The resolved tree as indented JSON (``scenario.json``).

    ``provenance`` (:func:`zswarm.provenance.provenance`), if given, is added as a last
    top-level key ``provenance``: a record of who wrote the file, not a setting;
    :func:`from_json` skips it. Only the run folder's copy carries it (the compose and
    kube files stay the same from commit to commit)."""
    if provenance is None:
        return msgspec.json.format(msgspec.json.encode(sc), indent=2) + b"\n"
    tree = msgspec.to_builtins(sc)
    tree[PROVENANCE_KEY] = provenance
    return msgspec.json.format(msgspec.json.encode(tree), indent=2) + b"\n"


def for_run(sc: Scenario, run_id: str | None) -> Scenario:
    """``sc`` for run ``run_id`` (a process started with ``--run``/``ZSWARM_RUN``): the
    scenario's own run id when none is given; ScenarioError when there is none at all,
    when ``run_id`` is not a valid id, or when the scenario belongs to another run."""
    from zswarm.wire.keys import check_run_id

    if run_id:
        try:
            check_run_id(run_id)
        except ValueError as e:
            raise ScenarioError(str(e), "run_id") from None
        if sc.run_id and sc.run_id != run_id:
            raise ScenarioError(f"the scenario is for run {sc.run_id}, not {run_id}", "run_id")
        sc = msgspec.structs.replace(sc, run_id=run_id)
    if not sc.run_id:
        raise ScenarioError("no run id: the scenario has none; give --run or set ZSWARM_RUN", "run_id")
    return sc


def from_json(data: bytes | str) -> Scenario:
    """Read ``scenario.json`` back (exactly what :func:`to_json` wrote; its
    ``provenance`` key, if any, is skipped)."""
    try:
        return msgspec.json.decode(data, type=Scenario, strict=True)
    except msgspec.ValidationError as e:
        tree = msgspec.json.decode(data)
        if isinstance(tree, dict) and PROVENANCE_KEY in tree:  # the run folder's copy: the tree without its record
            tree.pop(PROVENANCE_KEY)
            try:
                return msgspec.convert(tree, Scenario, strict=True)
            except msgspec.ValidationError as e2:
                raise ScenarioError(f"scenario.json: {e2}") from None
        raise ScenarioError(f"scenario.json: {e}") from None
    except msgspec.DecodeError as e:
        raise ScenarioError(f"scenario.json: not valid JSON ({e})") from None


def schema() -> dict:
    """The JSON Schema of a scenario file (aliases such as ``flocking.lambda`` included)."""
    s = msgspec.json.schema(Scenario)
    defs = s.get("$defs", {})
    for section, aliases in ALIASES.items():
        cls = _struct_at([section])
        props = defs.get(cls.__name__, {}).get("properties", {}) if cls is not None else {}
        for alias, name in aliases.items():
            if name in props:
                props[alias] = dict(props[name])
    s["title"] = "zswarm scenario"
    return s


def field_info(dotted: str) -> tuple[Any, str, Any]:
    """(default, description, msgspec type) of a leaf setting such as ``wifi.loss``."""
    *sections, name = dotted.split(".")
    cls = _struct_at(sections) if sections else Scenario
    if cls is None:
        raise KeyError(dotted)
    for f in _fields(cls).values():
        if f.name == name:
            t = f.type
            desc = ""
            ts = t.types if isinstance(t, msgspec.inspect.UnionType) else (t,)
            for u in ts:
                if isinstance(u, msgspec.inspect.Metadata):
                    desc = (u.extra_json_schema or {}).get("description", desc)
            default = f.default if f.default is not msgspec.NODEFAULT else None
            return default, desc, t
    raise KeyError(dotted)
