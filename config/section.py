"""The base of every scenario section: strict, immutable, range-checked in Python too.

Pure Python + msgspec (no numpy): every process, the agent's included, imports it.
"""

from __future__ import annotations

import math

import msgspec
from msgspec import Struct


class ScenarioError(ValueError):
    """A setting that is unknown, of the wrong type or out of range (the message names it).

    ``key`` is the dotted setting it is about (``wifi.loss``, ``faults[2].agent``), if any."""

    def __init__(self, message: str, key: str | None = None):
        super().__init__(message)
        self.key = key


class _Section(Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """Base of every section: strict, immutable, and checked again when built in Python.

    msgspec checks ``Meta`` limits while decoding; :meth:`__post_init__` re-checks them
    (and finiteness) so that ``GnssParams(sigma=-1)`` built in code fails the same way.
    Subclasses add cross-field checks in :meth:`check`.
    """

    def __post_init__(self) -> None:
        _check_fields(self)
        self.check()

    def check(self) -> None:
        """Cross-field checks; raise ValueError("field: ...")."""


_LIMITS: dict[type, list] = {}


def _limits_of(cls: type) -> list:
    """(name, float/int limits) of the struct's fields, read once from its ``Meta``."""
    if cls not in _LIMITS:
        out = []
        for f in msgspec.inspect.type_info(cls).fields:  # type: ignore[attr-defined]
            t = f.type
            if isinstance(t, msgspec.inspect.Metadata):
                t = t.type
            if isinstance(t, (msgspec.inspect.FloatType, msgspec.inspect.IntType)):
                out.append((f.name, t.ge, t.gt, t.le, t.lt))
            elif isinstance(t, msgspec.inspect.UnionType):
                for u in t.types:
                    if isinstance(u, msgspec.inspect.Metadata):
                        u = u.type
                    if isinstance(u, (msgspec.inspect.FloatType, msgspec.inspect.IntType)):
                        out.append((f.name, u.ge, u.gt, u.le, u.lt))
        _LIMITS[cls] = out
    return _LIMITS[cls]


def _check_fields(obj) -> None:
    for name, ge, gt, le, lt in _limits_of(type(obj)):
        v = getattr(obj, name)
        if v is None:
            continue
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ValueError(f"{name}: expected a number, got {v!r}")
        if not math.isfinite(v):
            raise ValueError(f"{name}: expected a finite number, got {v!r}")
        for bound, ok, word in (
            (ge, lambda a, b: a >= b, ">="),
            (gt, lambda a, b: a > b, ">"),
            (le, lambda a, b: a <= b, "<="),
            (lt, lambda a, b: a < b, "<"),
        ):
            if bound is not None and not ok(v, bound):
                raise ValueError(f"{name}: {v!r} is out of range (must be {word} {bound})")
