"""One colour per UAV, shared by the recording (rerun) and the report figures (matplotlib),
so that UAV 3 is the same colour in the viewer and in every PNG.

Pure, no plotting library imported: the colours are matplotlib's ``tab10`` cycle (colour
-blind-friendly enough, and distinct on sand), repeated beyond ten UAVs.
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


def uav_colours(n: int) -> np.ndarray:
    """(n, 3) uint8 RGB [0, 255]: UAV i's colour, the same in every view."""
    return TAB10[np.arange(n) % len(TAB10)]


def uav_colours_float(n: int) -> np.ndarray:
    """(n, 3) float RGB in [0, 1] (matplotlib's convention) of :func:`uav_colours`."""
    return uav_colours(n).astype(float) / 255.0
