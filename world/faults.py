"""Scripted faults: parsing and checking, for scenario files and ``--fault``.

A fault is a dict ``{"t": sim time [s], "action": ..., params}``; on the command line
``"t=30 kill agent=3"``, in a scenario file a ``[[faults]]`` table. Process faults are
carried out by the launcher (it owns the processes), the others by the world at the
first control tick at or after ``t``.
"""

from __future__ import annotations

import math

#: action -> (required params, optional params with defaults)
ACTIONS: dict[str, tuple[tuple[str, ...], dict]] = {
    "kill": (("agent",), {}),  # SIGKILL the agent process
    "freeze": (("agent",), {"duration": 5.0}),  # SIGSTOP, SIGCONT after duration [s]
    "respawn": (("agent",), {}),  # start a new agent process for that id
    "router-kill": ((), {}),  # SIGKILL the router for good
    "router-restart": ((), {"down": 3.0}),  # SIGKILL the router, start it again after down [s of sim time]
    "partition": (("groups",), {}),  # radio groups that cannot hear each other
    "heal": ((), {}),  # end a partition
    "degrade": ((), {"loss": 0.0, "delay_ms": 0.0, "duration": 10.0, "agent": -1}),  # -1: every link
    "gnss-outage": (("agent",), {"duration": 10.0}),
    "gnss-jump": (("agent",), {"dx": 0.0, "dy": 0.0, "dz": 0.0, "duration": 10.0}),
    "camera-fail": (("agent",), {"camera": -1, "duration": 10.0}),  # -1: every camera
    "gust": ((), {"speed": 5.0, "direction_deg": 0.0, "duration": 5.0}),
}
LAUNCHER_ACTIONS = ("kill", "freeze", "respawn", "router-kill", "router-restart")
WORLD_ACTIONS = tuple(a for a in ACTIONS if a not in LAUNCHER_ACTIONS)


class FaultError(ValueError):
    pass


def parse(text: str) -> dict:
    """``"t=30 kill agent=3"`` -> ``{"t": 30.0, "action": "kill", "agent": 3}``."""
    fault: dict = {}
    for tok in text.split():
        if "=" in tok:
            k, v = tok.split("=", 1)
            fault[k.strip()] = _value(k.strip(), v.strip())
        elif "action" in fault:
            raise FaultError(f"fault {text!r}: two actions ({fault['action']}, {tok})")
        else:
            fault["action"] = tok
    return fault


def _value(key: str, v: str):
    if key == "groups":
        try:
            return [[int(i) for i in g.split(",") if i] for g in v.split("|")]
        except ValueError:
            raise FaultError(f"groups: expected like 0,1,2|3,4, got {v!r}") from None
    if key == "action":
        return v
    try:
        return int(v) if v.lstrip("-").isdigit() else float(v)
    except ValueError:
        raise FaultError(f"{key}: expected a number, got {v!r}") from None


def check(fault: dict, n_agents: int, where: str = "fault") -> dict:
    """Validate one fault and fill in its defaults; raise FaultError naming the key."""
    if not isinstance(fault, dict):
        raise FaultError(f"{where}: expected a table")
    action = fault.get("action")
    if action not in ACTIONS:
        raise FaultError(f"{where}.action: expected one of {', '.join(ACTIONS)}, got {action!r}")
    required, optional = ACTIONS[action]
    allowed = {"t", "action", *required, *optional}
    for k in fault:
        if k not in allowed:
            raise FaultError(f"{where}.{k}: not a parameter of {action} (allowed: {', '.join(sorted(allowed))})")
    out = {"t": fault.get("t"), "action": action, **optional}
    t = out["t"]
    if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t) or t < 0:
        raise FaultError(f"{where}.t: expected a sim time >= 0 [s], got {t!r}")
    for k in required:
        if k not in fault:
            raise FaultError(f"{where}: {action} needs {k}=")
    for k, v in fault.items():
        if k in ("t", "action"):
            continue
        if k == "groups":
            if not isinstance(v, list) or not all(isinstance(g, list) and all(isinstance(i, int) and 0 <= i < n_agents for i in g) for g in v):
                raise FaultError(f"{where}.groups: expected lists of agent ids in 0..{n_agents - 1}")
        elif isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise FaultError(f"{where}.{k}: expected a number, got {v!r}")
        out[k] = v
    if "agent" in out and not (-1 <= out["agent"] < n_agents) or ("agent" in required and out["agent"] < 0):
        raise FaultError(f"{where}.agent: expected an agent id in 0..{n_agents - 1}, got {out['agent']}")
    for k in ("duration", "down", "delay_ms", "speed"):
        if k in out and out[k] < 0:
            raise FaultError(f"{where}.{k}: must be >= 0, got {out[k]}")
    if "loss" in out and not 0 <= out["loss"] <= 1:
        raise FaultError(f"{where}.loss: must be in [0, 1], got {out['loss']}")
    out["t"] = float(t)
    return out


def describe(f: dict) -> str:
    """One line for logs and events: ``kill agent=3``."""
    params = " ".join(f"{k}={v}" for k, v in f.items() if k not in ("t", "action"))
    return f"{f['action']} {params}".strip()
