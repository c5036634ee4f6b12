"""The scenario tree: every setting of a run, typed, with its default, unit and range.

This package is the one source of truth for configuration. Each section is a frozen
``msgspec.Struct`` whose fields carry their default, their allowed range (``Meta``) and a
one-line description with the unit; the CLI's help, ``zswarm schema`` (JSON Schema) and
the models' parameters all come from here. The models take these structs directly
(``sensors.gnss.Gnss`` takes :class:`GnssParams`, the agent's law :class:`FlockingParams`).

A scenario file (TOML) and CLI flags are merged as plain tables, then decoded strictly by
:func:`resolve`: unknown keys, wrong types, NaN/inf and out-of-range values raise
:class:`ScenarioError` with a one-line message naming the key, the bad value and what is
allowed (with a did-you-mean for unknown keys). ``scenario.json`` in the run folder is
:func:`to_json` of the resolved tree; :func:`from_json` reads it back exactly.

Pure Python + msgspec: no numpy, so every process (the agent's included) can import it.

Where it lives: :mod:`~zswarm.config.section` (the strict base every section shares),
:mod:`~zswarm.config.sections` (the law, sensors and links, the world),
:mod:`~zswarm.config.faults` (scripted faults), :mod:`~zswarm.config.scenario` (the
whole tree; load, merge, resolve, JSON, schema). Import from here.
"""

from __future__ import annotations

from zswarm.config.faults import (
    FAULT_TYPES,
    FAULTS_BY_ACTION,
    LAUNCHER_ACTIONS,
    WORLD_ACTIONS,
    CameraFail,
    Degrade,
    Fault,
    Freeze,
    GnssJump,
    GnssOutage,
    Gust,
    Heal,
    Kill,
    Partition,
    Respawn,
    RouterKill,
    RouterRestart,
    check_carried_out,
    tags,
)
from zswarm.config.scenario import (
    MODES,
    PACES,
    PROVENANCE_KEY,
    RUN_KEYS,
    SENSING,
    ControllerParams,
    Mode,
    Pace,
    Scenario,
    Sensing,
    apply_aliases,
    canonical_key,
    check_replaced,
    decode,
    field_info,
    for_run,
    from_json,
    load_file,
    merge,
    parse_value,
    release_derived,
    resolve,
    schema,
    set_path,
    to_json,
)
from zswarm.config.section import (
    ScenarioError,
)
from zswarm.config.sections import (
    ALIASES,
    D_P_TABLE2_M,
    ArenaParams,
    Burst,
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
    derive_d_lim,
)

__all__ = [
    "ALIASES",
    "ArenaParams",
    "Burst",
    "CameraFail",
    "ControllerParams",
    "D_P_TABLE2_M",
    "Degrade",
    "FAULTS_BY_ACTION",
    "FAULT_TYPES",
    "FailsafeParams",
    "Fault",
    "FlockingParams",
    "Freeze",
    "GnssJump",
    "GnssOutage",
    "GnssParams",
    "Gust",
    "Heal",
    "Kill",
    "LAUNCHER_ACTIONS",
    "LockstepParams",
    "MODES",
    "Mode",
    "PACES",
    "PROVENANCE_KEY",
    "RUN_KEYS",
    "Pace",
    "Partition",
    "RangefinderParams",
    "Respawn",
    "RouterKill",
    "RouterRestart",
    "SENSING",
    "Scenario",
    "ScenarioError",
    "Sensing",
    "StartParams",
    "TerrainParams",
    "TrackerParams",
    "UvdarParams",
    "WORLD_ACTIONS",
    "WifiParams",
    "WindParams",
    "apply_aliases",
    "canonical_key",
    "check_carried_out",
    "check_replaced",
    "decode",
    "derive_d_lim",
    "field_info",
    "for_run",
    "from_json",
    "load_file",
    "merge",
    "parse_value",
    "release_derived",
    "resolve",
    "schema",
    "set_path",
    "tags",
    "to_json",
]
