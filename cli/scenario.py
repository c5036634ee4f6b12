"""The resolved scenario: every setting of a run, with defaults, checked in one place.

A scenario file (TOML, see ``scenarios/``) and CLI flags override :data:`DEFAULTS`; the
launcher writes the result to ``scenario.json`` in the run folder, and the world and
every agent read their parts from that file, so all processes agree on one
configuration. Unknown keys and bad values raise :class:`ScenarioError` with a one-line
message naming the key and what is allowed.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import tomllib
from pathlib import Path

from zswarm.agent.flocking import MODES, FlockingParams
from zswarm.world.faults import FaultError
from zswarm.world.faults import check as check_fault
from zswarm.sensors.gnss import GnssParams
from zswarm.sensors.medium import wifi_params
from zswarm.sensors.rangefinder import RangefinderParams
from zswarm.sensors.uvdar import UvdarParams
from zswarm.world.wind import WindParams

PACES = ("lockstep", "realtime")
SENSING = ("gnss", "uvdar")


def _fields(cls) -> dict:
    out = {}
    for f in dataclasses.fields(cls):
        v = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        out[f.name] = list(v) if isinstance(v, tuple) else v
    return out


DEFAULTS: dict = {
    "name": "",
    "description": "",
    "agents": 9,
    "seed": 1,
    "mode": None,  # 3d, or 2d with UVDAR (as in the authors' code)
    "pace": "lockstep",
    "sensing": "gnss",
    "duration_s": 160.0,  # flocking time after the hover [s] (paper: T = 160 s)
    "hover_s": 10.0,  # hover before flocking starts [s] (paper)
    "takeoff_altitude_m": 5.0,  # above the highest take-off point [m]
    "takeoff_timeout_s": 30.0,
    "control_hz": 5.0,  # the authors' control rate
    "physics_hz": 100.0,  # the flight stack's rate
    "terrain": {"extent_m": 400.0, "resolution_m": 1.0, "dune_height_m": 2.5, "seed": None},
    "start": {"spacing_m": None, "jitter_m": 0.5, "heading_rad": None, "heading_spread_deg": 15.0},
    "tracker": {"speed_mps": 1.0, "accel_mps2": 1.0, "heading_rate_radps": 1.0},
    "gnss": _fields(GnssParams),
    "rangefinder": _fields(RangefinderParams),
    "wind": _fields(WindParams),
    "wifi": {
        "delay_ms": 0.0,
        "jitter_ms": 0.0,
        "loss": 0.0,
        "range_m": 100.0,  # robotsim
        "distance_loss_ref_m": 80.0,  # robotsim: loss (d / 80 m)²
        "burst": {"p_enter": 0.0, "p_exit": 1.0, "loss_bad": 1.0, "loss_good": 0.0},
        "partitions": [],
    },
    "uvdar": _fields(UvdarParams),
    "lockstep": {"tick_timeout_s": 2.0, "startup_timeout_s": 90.0},
    # a UAV whose agent is silent this long hovers, and lands after land_after_s more
    "failsafe": {"reference_timeout_s": 1.0, "land_after_s": 5.0, "ceiling_above_takeoff_m": 25.0},
    "faults": [],
    "record": True,  # write recording.rrd (rerun)
    "flocking": {},
}

#: Tables whose keys are free-form at the top (validated by the dataclass that takes them).
_FREE_TABLES = ("flocking",)


class ScenarioError(ValueError):
    """A setting that is unknown, of the wrong type or out of range (message names it)."""


def _number(name: str, value, *, minimum=None, open_min=False, maximum=None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ScenarioError(f"{name}: expected a finite number, got {value!r}")
    if minimum is not None and (value < minimum or (open_min and value == minimum)):
        raise ScenarioError(f"{name}: must be {'>' if open_min else '>='} {minimum}, got {value}")
    if maximum is not None and value > maximum:
        raise ScenarioError(f"{name}: must be <= {maximum}, got {value}")
    return float(value)


def _merge(base: dict, over: dict, path: str) -> None:
    for key, value in over.items():
        name = f"{path}{key}"
        if key not in base and path.rstrip(".") not in _FREE_TABLES and key not in ("run_id", "endpoint", "view_url"):
            allowed = ", ".join(k for k in base if k not in ("run_id", "endpoint"))
            raise ScenarioError(f"unknown setting '{name}' (allowed: {allowed})")
        if isinstance(base.get(key), dict):
            if not isinstance(value, dict):
                raise ScenarioError(f"{name}: expected a table")
            _merge(base[key], value, f"{name}.")
        else:
            base[key] = value


def _check_dataclass(section: str, cls, values: dict) -> None:
    for f in dataclasses.fields(cls):
        v = values.get(f.name)
        if isinstance(v, list):
            for x in v:
                _number(f"{section}.{f.name}", x)
        elif v is not None:
            _number(f"{section}.{f.name}", v)
    try:
        cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in values.items()})
    except (TypeError, ValueError) as e:
        msg = str(e)
        raise ScenarioError(msg if msg.startswith(f"{section}.") else f"{section}: {msg}") from None


def resolve(overrides: dict) -> dict:
    """Merge ``overrides`` (same nesting as :data:`DEFAULTS`) into the defaults and check it."""
    sc = copy.deepcopy(DEFAULTS)
    _merge(sc, overrides, "")
    n = sc["agents"]
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= 1000:
        raise ScenarioError(f"agents: expected an integer in 1..1000, got {n!r}")
    if isinstance(sc["seed"], bool) or not isinstance(sc["seed"], int) or sc["seed"] < 0:
        raise ScenarioError(f"seed: expected a non-negative integer, got {sc['seed']!r}")
    if sc["sensing"] not in SENSING:
        raise ScenarioError(f"sensing: expected one of {', '.join(SENSING)}, got {sc['sensing']!r}")
    if sc["mode"] is None:
        sc["mode"] = "2d" if sc["sensing"] == "uvdar" else "3d"
    for key, allowed in (("mode", MODES), ("pace", PACES)):
        if sc[key] not in allowed:
            raise ScenarioError(f"{key}: expected one of {', '.join(allowed)}, got {sc[key]!r}")
    for key in ("name", "description"):
        if not isinstance(sc[key], str):
            raise ScenarioError(f"{key}: expected a string")
    _number("duration_s", sc["duration_s"], minimum=0, open_min=True)
    _number("hover_s", sc["hover_s"], minimum=0)
    _number("takeoff_altitude_m", sc["takeoff_altitude_m"], minimum=0.5, maximum=100)
    _number("takeoff_timeout_s", sc["takeoff_timeout_s"], minimum=1)
    _number("control_hz", sc["control_hz"], minimum=0.1, maximum=100)
    _number("physics_hz", sc["physics_hz"], minimum=sc["control_hz"], maximum=2000)
    t = sc["terrain"]
    _number("terrain.extent_m", t["extent_m"], minimum=20, maximum=2000)
    _number("terrain.resolution_m", t["resolution_m"], minimum=0.1, maximum=t["extent_m"] / 10)
    _number("terrain.dune_height_m", t["dune_height_m"], minimum=0, maximum=50)
    if (t["extent_m"] / t["resolution_m"]) > 2048:
        raise ScenarioError("terrain: more than 2048 samples a side (raise resolution_m)")
    if t["seed"] is None:
        t["seed"] = sc["seed"]
    try:
        fp = FlockingParams(**sc["flocking"])
    except TypeError as e:
        raise ScenarioError(f"flocking: {e}") from None
    except ValueError as e:
        raise ScenarioError(f"flocking.{e}") from None
    sc["flocking"] = dataclasses.asdict(fp)
    s = sc["start"]
    if s["spacing_m"] is None:
        s["spacing_m"] = fp.d_des
    _number("start.spacing_m", s["spacing_m"], minimum=0.8)
    _number("start.jitter_m", s["jitter_m"], minimum=0, maximum=s["spacing_m"] / 2 - 0.35)
    _number("start.heading_spread_deg", s["heading_spread_deg"], minimum=0, maximum=180)
    if s["heading_rad"] is not None:
        _number("start.heading_rad", s["heading_rad"])
    for k, v in sc["tracker"].items():
        _number(f"tracker.{k}", v, minimum=0, open_min=True)
    _check_dataclass("gnss", GnssParams, sc["gnss"])
    _check_dataclass("rangefinder", RangefinderParams, sc["rangefinder"])
    _check_dataclass("wind", WindParams, sc["wind"])
    _number("wind.speed", sc["wind"]["speed"], minimum=0, maximum=30)
    _check_dataclass("uvdar", UvdarParams, sc["uvdar"])
    if not sc["uvdar"]["cameras_deg"]:
        raise ScenarioError("uvdar.cameras_deg: at least one camera")
    w = sc["wifi"]
    for k in ("delay_ms", "jitter_ms", "loss", "range_m", "distance_loss_ref_m"):
        _number(f"wifi.{k}", w[k], minimum=0)
    for k, v in w["burst"].items():
        _number(f"wifi.burst.{k}", v, minimum=0, maximum=1)
    parts = w["partitions"]
    if not isinstance(parts, list) or not all(isinstance(g, list) and all(isinstance(i, int) and 0 <= i < n for i in g) for g in parts):
        raise ScenarioError(f"wifi.partitions: expected lists of agent ids in 0..{n - 1}, got {parts!r}")
    try:
        wifi_params(w)
    except (TypeError, ValueError) as e:
        raise ScenarioError(f"wifi: {e}") from None
    _number("failsafe.reference_timeout_s", sc["failsafe"]["reference_timeout_s"], minimum=0.2)
    _number("failsafe.land_after_s", sc["failsafe"]["land_after_s"], minimum=0)
    _number("failsafe.ceiling_above_takeoff_m", sc["failsafe"]["ceiling_above_takeoff_m"], minimum=1)
    if not isinstance(sc["faults"], list):
        raise ScenarioError("faults: expected a list of [[faults]] tables")
    try:
        sc["faults"] = sorted((check_fault(f, n, f"faults[{k}]") for k, f in enumerate(sc["faults"])), key=lambda f: f["t"])
    except FaultError as e:
        raise ScenarioError(str(e)) from None
    _number("lockstep.tick_timeout_s", sc["lockstep"]["tick_timeout_s"], minimum=0.05)
    _number("lockstep.startup_timeout_s", sc["lockstep"]["startup_timeout_s"], minimum=1)
    return sc


def load_file(path: Path) -> dict:
    """Read a TOML scenario file; a syntax error becomes a one-line ScenarioError naming the file."""
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except OSError as e:
        raise ScenarioError(f"{path}: {e.strerror}") from None
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{path}: {e}") from None


def deep_update(base: dict, over: dict) -> dict:
    """``base`` with ``over`` merged in, tables recursively (CLI flags over a file)."""
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = deep_update(out[k], v)
        else:
            out[k] = v
    return out
