"""``zswarm run``'s scenario flags, generated from the scenario tree.

Each flag names one setting of :mod:`zswarm.config`; its help text and default come
from the tree, and its value is checked only there (so a bad value reads the same from a
flag, a file or ``--set``, and the error names the flag it came from). A few flags take a
compact form that maps onto a table (``--wifi-burst``, ``--wifi-partition``,
``--uvdar-cameras``) or a fault (``--fault "t=30 kill agent=3"``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click
import msgspec

from zswarm.config import (
    Scenario,
    ScenarioError,
    apply_aliases,
    canonical_key,
    check_replaced,
    field_info,
    load_file,
    merge,
    parse_value,
    resolve,
    set_path,
)

#: flag names -> the setting it sets (help and default from the tree)
TREE_FLAGS: list[tuple[tuple[str, ...], str, str | None]] = [
    (("-n", "--agents"), "agents", None),
    (("--duration",), "duration_s", None),
    (("--seed",), "seed", None),
    (("--mode",), "mode", None),
    (("--pace",), "pace", None),
    (("--sensing",), "sensing", None),
    (("--controller",), "controller.name", "MODULE:CLASS"),
    (("--hover",), "hover_s", None),
    (("--dune-height",), "terrain.dune_height_m", None),
    (("--gnss-sigma",), "gnss.sigma", None),
    (("--gnss-common-sigma",), "gnss.common_sigma", None),
    (("--wind",), "wind.speed", None),
    (("--wifi-delay",), "wifi.delay_ms", "MS"),
    (("--wifi-jitter",), "wifi.jitter_ms", "MS"),
    (("--wifi-loss",), "wifi.loss", "P"),
    (("--wifi-range",), "wifi.range_m", "M"),
    (("--wifi-distance-loss",), "wifi.distance_loss_ref_m", "M"),
    (("--uvdar-range",), "uvdar.max_range", "M"),
    (("--uvdar-range-noise",), "uvdar.range_noise_scale", "X"),
    (("--tick-timeout",), "lockstep.tick_timeout_s", None),
    (("--b-s",), "flocking.b_s", None),
    (("--kappa1",), "flocking.kappa1", None),
    (("--kappa2",), "flocking.kappa2", None),
    (("--kappa3",), "flocking.kappa3", None),
    (("--alpha",), "flocking.alpha", None),
    (("--epsilon",), "flocking.epsilon", None),
    (("--d-des",), "flocking.d_des", None),
    (("--lambda", "--lam"), "flocking.lam", None),
    (("--gamma",), "flocking.gamma", None),
    (("--h-limit",), "flocking.h_limit", None),
    (("--d-lim",), "flocking.d_lim", None),
]


def _dest(path: str) -> str:
    return "tree__" + path.replace(".", "__")


def _click_type(t) -> Any:
    ts = t.types if isinstance(t, msgspec.inspect.UnionType) else (t,)
    for u in ts:
        while isinstance(u, msgspec.inspect.Metadata):
            u = u.type
        if isinstance(u, msgspec.inspect.LiteralType):
            return click.Choice([str(v) for v in u.values])
        if isinstance(u, msgspec.inspect.IntType):
            return click.INT
        if isinstance(u, msgspec.inspect.FloatType):
            return click.FLOAT
    return click.STRING


def _default_text(path: str, default) -> str:
    derived = {
        "mode": "3d; 2d with uvdar",
        "flocking.d_lim": "λ·d_des (10.8 m at λ 1.8, d_des 6 m: the authors' code; Table 2's D_p is 7.2)",
    }
    if path in derived:
        return derived[path]
    return f"{default:g}" if isinstance(default, float) else str(default)


def tree_options(f):
    """Decorate a click command with every flag of :data:`TREE_FLAGS`."""
    for names, path, metavar in reversed(TREE_FLAGS):
        default, desc, t = field_info(path)
        f = click.option(
            *names,
            _dest(path),
            type=_click_type(t),
            default=None,
            metavar=metavar,
            help=f"{desc}  [default: {_default_text(path, default)}]",
        )(f)
    return f


def _csv_floats(text: str, name: str, count: tuple[int, int]) -> list[float]:
    try:
        vals = [float(x) for x in text.split(",")]
    except ValueError:
        raise click.BadParameter(f"expected comma-separated numbers, got {text!r}", param_hint=name) from None
    if not count[0] <= len(vals) <= count[1]:
        raise click.BadParameter(f"expected {count[0]} to {count[1]} numbers, got {len(vals)}", param_hint=name)
    return vals


def _groups(text: str, name: str) -> list[list[int]]:
    try:
        return [[int(i) for i in g.split(",") if i.strip()] for g in text.split("|")]
    except ValueError:
        raise ScenarioError(f"{name}: expected groups like 0,1,2|3,4, got {text!r}") from None


def parse_fault(text: str) -> dict:
    """``"t=30 kill agent=3"`` -> ``{"t": 30.0, "action": "kill", "agent": 3}`` (checked by the tree)."""
    fault: dict = {}
    for tok in text.split():
        if "=" in tok:
            k, v = (x.strip() for x in tok.split("=", 1))
            if k == "groups":
                fault[k] = _groups(v, "groups")
            else:
                try:
                    fault[k] = int(v) if v.lstrip("-").isdigit() else float(v)
                except ValueError:
                    raise ScenarioError(f"{k}: expected a number, got {v!r}") from None
        elif "action" in fault:
            raise ScenarioError(f"two actions ({fault['action']}, {tok})")
        else:
            fault["action"] = tok
    return fault


class Sources:
    """The layers of one run's settings, and where each setting came from (for errors)."""

    def __init__(self, scenario_file: Path | None):
        self.file = scenario_file
        try:  # one spelling per setting (flocking.lambda is lam), so that a flag replaces the file's value
            self.base: dict = apply_aliases(load_file(scenario_file)) if scenario_file is not None else {}
        except ScenarioError as e:
            msg = str(e)
            raise ScenarioError(msg if msg.startswith(str(scenario_file)) else f"{scenario_file}: {msg}", e.key) from None
        self.over: dict = {}
        self.origin: dict[str, str] = {}  # dotted key -> the flag that set it
        self._faults: list[tuple[str, dict]] = []

    def flag(self, name: str, path: str, value) -> None:
        if value is None:
            return
        path = canonical_key(path)
        self.over = set_path(self.over, path, value)
        self.origin[path] = name

    def tree_flags(self, values: dict) -> None:
        for names, path, _ in TREE_FLAGS:
            self.flag(names[-1] if names[0] == "-n" else names[0], path, values.get(_dest(path)))

    def sets(self, items) -> None:
        for item in items:
            key, eq, text = item.partition("=")
            key = key.strip()
            if not eq or not key:
                raise ScenarioError(f"--set {item!r}: expected section.key=VALUE")
            self.flag(f"--set {key}", key, parse_value(text.strip()))

    def faults(self, specs) -> None:
        for spec in specs:
            try:
                self._faults.append((spec, parse_fault(spec)))
            except ScenarioError as e:
                raise ScenarioError(f"--fault {spec!r}: {e}") from None

    def tables(self, **extra) -> dict:
        t = merge(self.base, self.over)
        if self._faults:
            t["faults"] = list(self.base.get("faults", [])) + [f for _, f in self._faults]
        return merge(t, extra)

    def resolve(self, **extra) -> Scenario:
        """The resolved scenario; a bad setting is a one-line ScenarioError naming its source.
        A value in the file is checked even when a flag replaces it (the same message as
        without the flag)."""
        try:
            check_replaced(self.base, self.over)
        except ScenarioError as e:
            raise ScenarioError(f"{self.file}: {e}", e.key) from None
        from zswarm.sensors import registry  # numpy: not on the path of `zswarm --help`

        try:
            sc = resolve(self.tables(**extra))
            registry.check(sc)  # [sensors.NAME]: the registry's sensors and their settings
            return sc
        except ScenarioError as e:
            raise ScenarioError(self._where(e)) from None

    def _where(self, e: ScenarioError) -> str:
        key = e.key or ""
        msg = str(e)
        if key.startswith("faults[") and self._faults:
            k = int(key[7 : key.index("]")])
            n_file = len(self.base.get("faults", []))
            if k >= n_file:
                return f"--fault {self._faults[k - n_file][0]!r}: {msg}"
        for path, flag in self.origin.items():
            if key == path or key.startswith(path + "."):
                if flag.startswith("--set"):
                    return f"{flag}: {msg}"
                return f"{flag}: {msg.split(': ', 1)[1] if msg.startswith(key + ':') else msg}"
        if self.file is not None and not msg.startswith(str(self.file)):
            return f"{self.file}: {msg}"
        return msg
