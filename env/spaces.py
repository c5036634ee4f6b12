"""What a policy sees and does, as flat arrays: pure functions, numpy in, numpy out.

Observation of one UAV (``float32``, length ``OWN + K·PER_NEIGHBOUR + readings_size()``), from the
:class:`~zswarm.agent.controller.Observation` its controller would get at the same instant,
in the UAV's own **heading frame** (x forward along its heading, y to its left, z up), as the
paper's law sees its neighbours: nothing in it is a world position, and every entry is
within the bounds of :func:`observation_bounds` (clipped there; the box of
``SwarmParallelEnv.observation_space``):

====================  =====  =========================================================  ===============
slice                 size   what                                                       bound
====================  =====  =========================================================  ===============
0:3                   3      own velocity [m/s], heading frame (its GNSS fix)           ±``speed``
3:5                   2      cos, sin of its heading (world: 0 = east)                  ±1
5                     1      height above ground [m] (its rangefinder)                  0 … ``height``
6                     1      fix: 1 with a GNSS fix, 0 in an outage                     0 … 1
7                     1      age of the fix [s]: 0 with a fix, the time since the last  0 … ``age``
8 + 8k : + 3          3      neighbour k's position relative to it [m], heading frame   ±``range``
8 + 8k + 3 : + 6      3      neighbour k's velocity [m/s], heading frame (0: unknown)   ±``speed``
8 + 8k + 6            1      age of what it knows of neighbour k [s]                    0 … ``age``
8 + 8k + 7            1      mask: 1 for a neighbour, 0 for padding                     0 … 1
8 + 8K : …            r      the other sensors' own readings (:func:`extra_readings`),  declared
                             in the registry's order, flattened: ``baro_altitude`` [m]  bounds
====================  =====  =========================================================  ===============

The last part follows the sensor registry (``zswarm.sensors.registry``): every own-state
reading of the sensor frame that the fixed part above does not carry (position, velocity,
heading, height above ground), clipped to the bounds its sensor declares; a sensor added
to the registry adds its entries here (0, or its bound nearest 0, if an observation lacks it).

Neighbours are the K nearest the UAV knows of, nearest first; the rest is zeros. A vector
longer than its bound (a neighbour farther than ``range``, say) is scaled down onto the
box, its direction kept. A neighbour's velocity is unknown with UVDAR (the camera measures
none): 0.

**During a GNSS outage** the UAV has no fix: its observation is the one built on its
*last* fix (its velocity then, its neighbours relative to where it was then), with the fix
flag 0 and the fix's age, while its heading, height and what it hears of its neighbours
stay current. A policy learns that an outage happened and how stale its own state is, and
the UAV stays an agent of the episode; its actions are not flown during the outage (the
flight stack holds the last reference, as for any controller), and from the first fix on
it is steered again.

Action of one UAV (``float32``, 4): a position step (forward, left, up) [m] in its heading
frame and a heading step [rad], each at most the step at which the tracker's response
reaches its speed limits (:func:`action_limits`); the reference is the UAV's own position
plus the step, as a law's is (the paper's B_s = 0.3 m per tick flies at ≈ 0.3 m/s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from zswarm.agent.controller import Command, Observation
from zswarm.config import Scenario
from zswarm.geometry import heading_to_world
from zswarm.sensors import registry
from zswarm.wire.readings import Reading

OWN = 8
PER_NEIGHBOUR = 8
#: the largest age an observation carries [s] (a neighbour's, the fix's); older is this
AGE_MAX_S = 10.0


@dataclass(frozen=True)
class ObservationBounds:
    """The bounds of the observation's entries: ``speed`` [m/s] (own and neighbours'
    velocity components), ``height`` [m] (the rangefinder's range), ``range`` [m] (a
    neighbour's relative position components), ``age`` [s]."""

    speed: float = 5.0
    height: float = 40.0
    range: float = 100.0
    age: float = AGE_MAX_S


def observation_bounds(sc: Scenario) -> ObservationBounds:
    """The bounds for ``sc``: speed 5 m/s or twice the tracker's top speed if more (the
    fix's velocity carries wind, gusts and noise); the rangefinder's maximum range; the
    radio's range (GNSS sensing) or UVDAR's; :data:`AGE_MAX_S`."""
    tr = sc.tracker
    speed = max(5.0, 2.0 * max(tr.speed_mps, tr.vertical_speed_mps))
    reach = sc.wifi.range_m if sc.sensing == "gnss" else sc.uvdar.max_range
    return ObservationBounds(float(speed), float(sc.rangefinder.max_range), float(reach), AGE_MAX_S)


#: the own-state readings the fixed part of the vector carries already
IN_FIXED_PART = frozenset({"position", "velocity", "heading", "height_above_ground"})


def extra_readings() -> tuple[Reading, ...]:
    """The own-state readings of the registry's sensors at the end of the vector, in order."""
    return tuple(r for r in registry.layout().readings if r.name not in IN_FIXED_PART)


def readings_size() -> int:
    """How many entries :func:`extra_readings` take."""
    return sum(r.size for r in extra_readings())


def observation_size(k: int) -> int:
    return OWN + PER_NEIGHBOUR * k + readings_size()


def observation_box(k: int, bounds: ObservationBounds) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) of the flat observation with ``k`` neighbours, float32."""
    own_lo = [-bounds.speed] * 3 + [-1.0, -1.0, 0.0, 0.0, 0.0]
    own_hi = [bounds.speed] * 3 + [1.0, 1.0, bounds.height, 1.0, bounds.age]
    nb_lo = [-bounds.range] * 3 + [-bounds.speed] * 3 + [0.0, 0.0]
    nb_hi = [bounds.range] * 3 + [bounds.speed] * 3 + [bounds.age, 1.0]
    extra = extra_readings()
    r_lo = [r.low for r in extra for _ in range(r.size)]
    r_hi = [r.high for r in extra for _ in range(r.size)]
    return np.array(own_lo + nb_lo * k + r_lo, dtype=np.float32), np.array(own_hi + nb_hi * k + r_hi, dtype=np.float32)


def _finite(x: float, default: float = 0.0) -> float:
    return x if math.isfinite(x) else default


_DEFAULT_BOUNDS = ObservationBounds()


def flatten(obs: Observation, k: int, bounds: ObservationBounds | None = None, fix_age_s: float | None = None) -> np.ndarray:
    """``obs`` as the flat float32 vector above, with at most ``k`` neighbours, within
    ``bounds`` (default :class:`ObservationBounds`). ``fix_age_s``: None with a fix; in an
    outage, the age of the last fix that ``obs`` was built on [s]."""
    b = bounds or _DEFAULT_BOUNDS
    out = np.zeros(observation_size(k), dtype=np.float32)
    # rotations by −heading, as zswarm.geometry.world_to_heading (C-library cos and sin)
    c, s = math.cos(obs.heading), math.sin(obs.heading)
    vx, vy, vz = (_finite(float(x)) for x in obs.velocity)
    own = (c * vx + s * vy, -s * vx + c * vy, vz)
    big = max(abs(own[0]), abs(own[1]), abs(own[2]))
    scale = b.speed / big if big > b.speed else 1.0
    hag = _finite(float(obs.height_above_ground), b.height)
    age = 0.0 if fix_age_s is None else min(max(_finite(float(fix_age_s), b.age), 0.0), b.age)
    out[:OWN] = (own[0] * scale, own[1] * scale, own[2] * scale, c, s, min(max(hag, 0.0), b.height), fix_age_s is None, age)
    _readings(obs, out[OWN + PER_NEIGHBOUR * k :])
    rel = np.asarray(obs.neighbours, dtype=float).reshape(-1, 3)
    if not (len(rel) and k):
        return out
    order = np.argsort((rel * rel).sum(axis=1), kind="stable")[:k]
    m = len(order)
    rows = np.empty((m, PER_NEIGHBOUR))
    rows[:, 0:3] = rel[order]
    v = np.asarray(obs.neighbour_velocities, dtype=float).reshape(-1, 3)[order]
    rows[:, 3] = c * v[:, 0] + s * v[:, 1]
    rows[:, 4] = -s * v[:, 0] + c * v[:, 1]
    rows[:, 5] = v[:, 2]
    rows[:, 6] = np.asarray(obs.neighbour_ages, dtype=float).reshape(-1)[order]
    rows[:, 7] = 1.0
    if not np.isfinite(rows).all():  # unknown velocities (UVDAR): 0; an unknown age: the oldest
        rows[:, :6] = np.nan_to_num(rows[:, :6], nan=0.0, posinf=b.range, neginf=-b.range)
        rows[:, 6] = np.nan_to_num(rows[:, 6], nan=b.age, posinf=b.age, neginf=0.0)
    rows[:, 6] = np.minimum(np.maximum(rows[:, 6], 0.0), b.age)
    # a relative position or a velocity beyond its bound: scaled onto the box, its direction kept
    blocks = rows[:, :6].reshape(m, 2, 3)
    big3 = np.abs(blocks).max(axis=2)
    lim = np.array([b.range, b.speed])
    over = big3 > lim
    if over.any():
        blocks *= np.where(over, lim / np.where(over, big3, 1.0), 1.0)[:, :, None]
    out[OWN : OWN + PER_NEIGHBOUR * m] = rows.ravel()
    return out


def _readings(obs: Observation, out: np.ndarray) -> None:
    """The :func:`extra_readings` of ``obs`` into ``out``, each within its declared bounds."""
    at = 0
    for r in extra_readings():
        v = np.asarray(obs.readings.get(r.name, 0.0), dtype=float).reshape(-1)
        v = np.nan_to_num(v, nan=min(max(0.0, r.low), r.high), posinf=r.high, neginf=r.low)
        out[at : at + r.size] = np.clip(v, r.low, r.high)
        at += r.size


def action_limits(sc: Scenario) -> np.ndarray:
    """(4,) the largest step: forward, left, up [m], heading [rad] — the distance at which the
    tracker's response (velocity = gain × distance to the reference) reaches its speed limits,
    so that a step re-sent each tick can fly the UAV at any speed the tracker allows."""
    tr = sc.tracker
    g, gh = tr.position_gain_per_s, tr.heading_gain_per_s
    return np.array([tr.speed_mps / g, tr.speed_mps / g, tr.vertical_speed_mps / g, tr.heading_rate_radps / gh])


def command(obs: Observation, action: np.ndarray, limits: np.ndarray) -> Command:
    """The flight-stack reference for ``action`` (clipped to ``limits``) from ``obs``."""
    a = np.clip(np.nan_to_num(np.asarray(action, dtype=float).reshape(4)), -limits, limits)
    step = heading_to_world(a[None, :3], obs.heading)[0]
    return Command(np.asarray(obs.position, dtype=float) + step, float(obs.heading + a[3]))
