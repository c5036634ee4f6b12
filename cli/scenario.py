"""The resolved scenario: every setting of a run, with defaults, checked in one place.

The launcher writes it to ``scenario.json`` in the run folder; the world and every agent
read their parts from that file, so all processes agree on one configuration.
"""

from __future__ import annotations

import copy
import math
from dataclasses import asdict

from zswarm.agent.flocking import MODES, FlockingParams

PACES = ("lockstep", "realtime")
SENSING = ("gnss",)

DEFAULTS: dict = {
    "agents": 9,
    "seed": 1,
    "mode": "3d",
    "pace": "lockstep",
    "sensing": "gnss",
    "duration_s": 160.0,  # flocking time after the hover [s] (paper: T = 160 s)
    "hover_s": 10.0,  # hover before flocking starts [s] (paper)
    "takeoff_altitude_m": 5.0,  # above the highest take-off point [m]
    "takeoff_timeout_s": 30.0,
    "control_hz": 5.0,  # the authors' control rate
    "physics_hz": 100.0,  # the flight stack's rate
    "rangefinder_max_m": 40.0,  # Garmin Lidar-Lite v3 range
    "terrain": {"extent_m": 400.0, "resolution_m": 1.0, "dune_height_m": 2.5, "seed": None},
    "start": {"spacing_m": None, "jitter_m": 0.5, "heading_rad": None, "heading_spread_deg": 15.0},
    "tracker": {"speed_mps": 1.0, "accel_mps2": 1.0, "heading_rate_radps": 1.0},
    "radio": {"delay_ms": 0.0},
    "lockstep": {"tick_timeout_s": 2.0, "startup_timeout_s": 90.0},
    "flocking": {},
}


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


def resolve(overrides: dict) -> dict:
    """Merge ``overrides`` (same nesting as :data:`DEFAULTS`) into the defaults and check it."""
    sc = copy.deepcopy(DEFAULTS)
    for key, value in overrides.items():
        if key not in sc and key not in ("run_id", "endpoint"):
            raise ScenarioError(f"unknown setting {key!r}")
        if isinstance(sc.get(key), dict):
            if not isinstance(value, dict):
                raise ScenarioError(f"{key}: expected a table")
            for sub, v in value.items():
                if key != "flocking" and sub not in sc[key]:
                    raise ScenarioError(f"unknown setting '{key}.{sub}' (allowed: {', '.join(sc[key])})")
                sc[key][sub] = v
        else:
            sc[key] = value
    n = sc["agents"]
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= 1000:
        raise ScenarioError(f"agents: expected an integer in 1..1000, got {n!r}")
    if isinstance(sc["seed"], bool) or not isinstance(sc["seed"], int) or sc["seed"] < 0:
        raise ScenarioError(f"seed: expected a non-negative integer, got {sc['seed']!r}")
    for key, allowed in (("mode", MODES), ("pace", PACES), ("sensing", SENSING)):
        if sc[key] not in allowed:
            raise ScenarioError(f"{key}: expected one of {', '.join(allowed)}, got {sc[key]!r}")
    _number("duration_s", sc["duration_s"], minimum=0, open_min=True)
    _number("hover_s", sc["hover_s"], minimum=0)
    _number("takeoff_altitude_m", sc["takeoff_altitude_m"], minimum=0.5, maximum=100)
    _number("takeoff_timeout_s", sc["takeoff_timeout_s"], minimum=1)
    _number("control_hz", sc["control_hz"], minimum=0.1, maximum=100)
    _number("physics_hz", sc["physics_hz"], minimum=sc["control_hz"], maximum=2000)
    _number("rangefinder_max_m", sc["rangefinder_max_m"], minimum=0, open_min=True)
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
    sc["flocking"] = asdict(fp)
    s = sc["start"]
    if s["spacing_m"] is None:
        s["spacing_m"] = fp.d_des
    _number("start.spacing_m", s["spacing_m"], minimum=0.8)
    _number("start.jitter_m", s["jitter_m"], minimum=0, maximum=s["spacing_m"] / 2 - 0.35)
    _number("start.heading_spread_deg", s["heading_spread_deg"], minimum=0, maximum=180)
    if s["heading_rad"] is not None:
        _number("start.heading_rad", s["heading_rad"])
    tr = sc["tracker"]
    for k in tr:
        _number(f"tracker.{k}", tr[k], minimum=0, open_min=True)
    _number("radio.delay_ms", sc["radio"]["delay_ms"], minimum=0)
    _number("lockstep.tick_timeout_s", sc["lockstep"]["tick_timeout_s"], minimum=0.05)
    _number("lockstep.startup_timeout_s", sc["lockstep"]["startup_timeout_s"], minimum=1)
    return sc
