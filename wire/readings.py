"""The sensor frame's readings: one structured record whose fields the sensors declare.

A sensor model (``zswarm.sensors``) declares each value it reports as a :class:`Reading`
(name, unit, bounds, shape, dtype, whether it is about the UAV itself or its neighbours).
:class:`Layout` turns the declarations into a NumPy structured dtype — the record the
sensor frame carries, as ``RX_DTYPE`` is the record of a radio delivery — and checks a
decoded record against them (size, finiteness, bounds). :class:`Readings` is one record,
immutable and hashable, read by name.

Why the declarations come from above: the sensors sit above the wire (wire < config <
sensors), so the wire cannot import their list. It holds the mechanism (this module and
the frame codec in :mod:`~zswarm.wire.messages`), the sensors' registry
(``zswarm.sensors.registry``) builds the :class:`Layout`, and whoever decodes a frame
passes it. Both ends of a run build it from the same registry.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

__all__ = ["Layout", "Reading", "Readings"]


@dataclass(frozen=True)
class Reading:
    """One value a sensor reports: ``name`` (unique over the frame; a Python identifier),
    ``unit`` ("m", "m/s", "rad", "1" for none), ``low`` … ``high`` the bounds every value is
    within (a decoder refuses a frame outside them, NaN and inf included), ``shape`` (``()``
    a scalar, ``(3,)`` a vector), ``dtype`` (little-endian NumPy type), ``about``: "self"
    (own state, in the sensor frame) or "neighbours" (per neighbour, not in the frame), and
    ``what``: one line on what it is."""

    name: str
    unit: str
    low: float
    high: float
    shape: tuple[int, ...] = ()
    dtype: str = "<f8"
    about: Literal["self", "neighbours"] = "self"
    what: str = ""

    def __post_init__(self) -> None:
        if not self.name.isidentifier():
            raise ValueError(f"reading {self.name!r}: the name must be an identifier")
        if not self.unit:
            raise ValueError(f"reading {self.name}: no unit (use '1' for a pure number)")
        if not (self.low <= self.high):
            raise ValueError(f"reading {self.name}: low {self.low} above high {self.high}")
        if self.about not in ("self", "neighbours"):
            raise ValueError(f"reading {self.name}: about must be 'self' or 'neighbours'")

    @property
    def size(self) -> int:
        """How many numbers it is."""
        return int(np.prod(self.shape, dtype=int))


class Layout:
    """The record of the own-state readings ``readings`` (their "self" ones, in order)."""

    def __init__(self, readings: Sequence[Reading]):
        own = tuple(r for r in readings if r.about == "self")
        names = [r.name for r in own]
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise ValueError(f"readings declared twice: {twice}")
        self.readings = own
        self.names = tuple(names)
        self.dtype = np.dtype([(r.name, r.dtype, r.shape) for r in own])
        self.itemsize = self.dtype.itemsize
        self._by_name = {r.name: r for r in own}
        # every reading float64 (the usual case): one struct unpack decodes and checks a record
        self._struct = (
            struct.Struct("<" + "d" * sum(r.size for r in own))
            if all(np.dtype(r.dtype) == np.dtype("<f8") for r in own)
            else None
        )
        self._lo = [r.low for r in own for _ in range(r.size)]
        self._hi = [r.high for r in own for _ in range(r.size)]
        at, self._slices = 0, []
        for r in own:
            self._slices.append((r.name, at, at + r.size, bool(r.shape)))
            at += r.size

    def __getitem__(self, name: str) -> Reading:
        return self._by_name[name]

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Layout) and other.readings == self.readings

    def __hash__(self) -> int:
        return hash(self.readings)

    def records(self, n: int) -> np.ndarray:
        """``n`` zeroed records, to fill column by column."""
        return np.zeros(n, dtype=self.dtype)

    def pack(self, values: Mapping[str, Any]) -> Readings:
        """One record from ``values`` by name (a reading not given is 0)."""
        unknown = set(values) - set(self.names)
        if unknown:
            raise KeyError(f"no such reading: {sorted(unknown)} (the layout has {list(self.names)})")
        rec = self.records(1)
        for name, v in values.items():
            rec[name] = v
        return Readings(self, rec.tobytes())

    def rows(self, records: np.ndarray) -> list[Readings]:
        """Each record of a filled array (:meth:`records`) as its :class:`Readings`."""
        raw = np.ascontiguousarray(records, dtype=self.dtype).tobytes()
        k = self.itemsize
        return [Readings(self, raw[i * k : (i + 1) * k]) for i in range(len(records))]

    def check(self, raw: bytes) -> str | None:
        """What is wrong with the record ``raw`` (its size, a value not finite or out of its
        declared bounds), or None."""
        if len(raw) != self.itemsize:
            return f"readings of {len(raw)} bytes, expected {self.itemsize}"
        if self._struct is not None and all(lo <= x <= hi for x, lo, hi in zip(self._struct.unpack(raw), self._lo, self._hi)):
            return None  # NaN fails every comparison
        rec = np.frombuffer(raw, dtype=self.dtype, count=1)
        for r in self.readings:
            v = rec[r.name].astype(float, copy=False)
            if not bool(((v >= r.low) & (v <= r.high)).all()):  # NaN fails both
                return f"{r.name} not finite" if not np.isfinite(v).all() else f"{r.name} out of range"
        return None

    def values(self, raw: bytes) -> dict[str, Any]:
        """The record ``raw`` by name: a scalar as a float, a vector as a tuple of floats."""
        if self._struct is not None:
            v = self._struct.unpack(raw)
            return {name: (v[a:b] if vec else v[a]) for name, a, b, vec in self._slices}
        rec = np.frombuffer(raw, dtype=self.dtype, count=1)
        out = {}
        for r in self.readings:
            x = rec[r.name][0]
            out[r.name] = tuple(x.reshape(-1).tolist()) if x.ndim else x.item()
        return out

    def unpack(self, raw: bytes) -> Readings:
        """The record ``raw`` as :class:`Readings`; ValueError (what is wrong) unless it fits."""
        why = self.check(raw)
        if why is not None:
            raise ValueError(why)
        return Readings(self, bytes(raw))


class Readings(Mapping[str, Any]):
    """One record of a :class:`Layout`, immutable and hashable, read by name: a scalar as a
    float, a vector as a tuple of floats (as the frame's own attributes always were)."""

    __slots__ = ("_values", "layout", "raw")

    def __init__(self, layout: Layout, raw: bytes):
        self.layout = layout
        self.raw = bytes(raw)
        self._values: dict[str, Any] | None = None

    @property
    def record(self) -> np.ndarray:
        """The record as a read-only structured array of one row."""
        return np.frombuffer(self.raw, dtype=self.layout.dtype, count=1)

    def __getitem__(self, name: str) -> Any:
        if self._values is None:
            self._values = self.layout.values(self.raw)
        if name not in self._values:
            raise KeyError(f"no reading {name!r}: the frame has {list(self.layout.names)}")
        return self._values[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self.layout.names)

    def __len__(self) -> int:
        return len(self.layout.names)

    def __eq__(self, other: object) -> bool:
        if isinstance(other, Readings):
            return other.raw == self.raw and other.layout == self.layout
        return super().__eq__(other)

    def __hash__(self) -> int:
        return hash(self.raw)

    def __repr__(self) -> str:
        return "Readings(" + ", ".join(f"{k}={self[k]!r}" for k in self) + ")"

    def replace(self, **values: Any) -> Readings:
        """A copy with ``values`` by name."""
        rec = self.record.copy()
        for name, v in values.items():
            if name not in self.layout.names:
                raise KeyError(f"no reading {name!r}: the frame has {list(self.layout.names)}")
            rec[name] = v
        return Readings(self.layout, rec.tobytes())
