"""The onboard UVDAR filter: one Kalman filter per identified neighbour, as the authors'
UAVs ran it (``uvdar_kalman_identified``: ctu-mrs/uvdar_core ``src/filter.cpp``).

Each neighbour's position is a random walk in the observer's odometry frame (no velocity
state, as the identified filter without ``use_velocity``). Its process noise per
prediction of dt covers both the static measurement noise and the drift of an unknown
velocity: q = ½·sn² + v²·dt²/6 per axis, with sn = 2 m (odometry available), v = 2 m/s
horizontally and 1 m/s vertically (outdoor). A measurement (position in the observer's
heading frame, with its covariance and the observer's own pose when it was taken) is
placed in the odometry frame and fused. A track is used once it has 10 measurements
(validated); it is dropped after 3 s without one (1 s while not validated).

Pure numpy, units metres and seconds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from zswarm.geometry import yaw_matrix

#: filter.cpp: sn (odometry available), vl, vv
SN_M, VL_MPS, VV_MPS = 2.0, 2.0, 1.0
#: filter.cpp: MIN_MEASUREMENTS_TO_VALIDATION, DECAY_AGE_NORMAL, DECAY_AGE_UNVALIDATED
VALIDATE_AFTER, DECAY_S, DECAY_UNVALIDATED_S = 10, 3.0, 1.0


def process_noise(dt: float) -> np.ndarray:
    """Q (3, 3) [m²] for a prediction over dt [s]."""
    q_h = 0.5 * SN_M**2 + VL_MPS**2 * dt * dt / 6.0
    q_v = 0.5 * SN_M**2 + VV_MPS**2 * dt * dt / 6.0
    return np.diag([q_h, q_h, q_v])


@dataclass
class Track:
    x: np.ndarray  # position, odometry frame [m]
    P: np.ndarray  # covariance [m²]
    t: float  # time of the last measurement [s]
    n: int = 1  # measurements fused

    @property
    def validated(self) -> bool:
        return self.n >= VALIDATE_AFTER


class UvdarFilter:
    """Tracks of identified neighbours, fed with ``DET_DTYPE`` measurements.

    ``kalman=False``: no filter, each neighbour at its latest measurement (validated at once)."""

    def __init__(self, kalman: bool = True):
        self.kalman = kalman
        self.tracks: dict[int, Track] = {}

    def update(self, dets: np.ndarray) -> None:
        """Fuse measurements (any order; each is placed with its own origin and time)."""
        for rec in sorted(dets, key=lambda r: float(r["t"])):
            R = yaw_matrix(float(rec["origin_heading"]))
            z = np.asarray(rec["origin"], dtype=float) + R @ np.asarray(rec["position"], dtype=float)
            Rz = R @ np.asarray(rec["cov"], dtype=float) @ R.T
            i, t = int(rec["id"]), float(rec["t"])
            tr = self.tracks.get(i)
            if not self.kalman:
                self.tracks[i] = Track(z, Rz, t, VALIDATE_AFTER)
                continue
            if tr is None or t - tr.t > (DECAY_S if tr.validated else DECAY_UNVALIDATED_S):
                self.tracks[i] = Track(z, Rz, t)
                continue
            dt = max(0.0, t - tr.t)
            P = tr.P + process_noise(dt)
            K = P @ np.linalg.inv(P + Rz)
            tr.x = tr.x + K @ (z - tr.x)
            tr.P = (np.eye(3) - K) @ P
            tr.t = max(tr.t, t)
            tr.n += 1

    def positions(self, now: float) -> tuple[np.ndarray, np.ndarray]:
        """(ids (m,), positions (m, 3) [m], odometry frame) of the validated tracks alive at ``now``."""
        for i in [i for i, tr in self.tracks.items() if now - tr.t > (DECAY_S if tr.validated else DECAY_UNVALIDATED_S)]:
            del self.tracks[i]
        live = sorted(i for i, tr in self.tracks.items() if tr.validated)
        return np.array(live, dtype=int), np.array([self.tracks[i].x for i in live], dtype=float).reshape(-1, 3)

    def ages(self, ids: np.ndarray, now: float) -> np.ndarray:
        """Seconds since the last measurement fused into each of the tracks ``ids`` (m,) [s]."""
        return np.array([now - self.tracks[int(i)].t for i in ids], dtype=float)
