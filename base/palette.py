"""One colour per UAV, shared by the recording (rerun) and the report figures (matplotlib),
so that UAV 3 is the same colour in the viewer and in every PNG.

Pure, no plotting library imported: the colours are matplotlib's ``tab10`` cycle (colour
-blind-friendly enough, and distinct on sand), repeated beyond ten UAVs. :func:`uav_colour`
is UAV i's colour (every view calls it, through :func:`uav_colours` too); :func:`uav_key` is
the key the figures draw: one entry per UAV up to ten, one per colour beyond (UAV 0, 10, 20
share a colour), with :data:`REPEAT_NOTE` said beside it.
"""

from __future__ import annotations

import numpy as np

#: matplotlib's tab10, as 8-bit RGB.
TAB10 = np.array(
    [
        [31, 119, 180],
        [255, 127, 14],
        [44, 160, 44],
        [214, 39, 40],
        [148, 103, 189],
        [140, 86, 75],
        [227, 119, 194],
        [127, 127, 127],
        [188, 189, 34],
        [23, 190, 207],
    ],
    dtype=np.uint8,
)


#: Said beside the key when more UAVs than colours share it.
REPEAT_NOTE = f"colours repeat every {len(TAB10)} UAVs"


def uav_colour(i: int) -> tuple[int, int, int]:
    """UAV ``i``'s colour, 8-bit RGB: the same in the viewer and in every figure."""
    r, g, b = (int(x) for x in TAB10[int(i) % len(TAB10)])
    return r, g, b


def uav_colours(n: int) -> np.ndarray:
    """(n, 3) uint8 RGB [0, 255]: row i is :func:`uav_colour` (i)."""
    return np.array([uav_colour(i) for i in range(n)], dtype=np.uint8).reshape(n, 3)


def uav_key(n: int) -> list[tuple[str, int]]:
    """The colour key of ``n`` UAVs: (label, UAV whose colour it shows), at most
    ``len(TAB10)`` entries: "UAV 0" … "UAV 8" for nine; for 25, "UAV 0, 10, 20" … "UAV 9, 19"
    (then :data:`REPEAT_NOTE` goes with it); for hundreds, "UAV 0, 10, …, 990"."""
    out = []
    for k in range(min(n, len(TAB10))):
        ids = list(range(k, n, len(TAB10)))
        shown = ", ".join(map(str, ids)) if len(ids) <= 3 else f"{ids[0]}, {ids[1]}, …, {ids[-1]}"
        out.append((f"UAV {shown}", k))
    return out


def uav_colours_float(n: int) -> np.ndarray:
    """(n, 3) float RGB in [0, 1] (matplotlib's convention) of :func:`uav_colours`."""
    return uav_colours(n).astype(float) / 255.0
