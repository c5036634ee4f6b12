"""The world's sensor suite: what each UAV's own sensors report, from ground truth.

* :class:`OwnSensors` — the GNSS fix (5 Hz, with the models of :mod:`zswarm.sensors.gnss`
  and the GNSS faults) and the downward rangefinder, one :class:`SensorFrame` per agent
  and control tick;
* :class:`UvdarSensing` — the UVDAR pipeline: 10 Hz camera frames (geometry, occlusion
  by ray casts, noise), the per-observer tracker, and each agent's tracks in its heading
  frame as :class:`Detections`.

Every model draws from its own seeded stream, so switching one off leaves the others'
draws unchanged.
"""

from __future__ import annotations

import numpy as np

from zswarm.geometry import world_to_heading, wrap_angle, yaw_matrix
from zswarm.scenario import GnssParams, RangefinderParams, UvdarParams
from zswarm.sensors import rangefinder, uvdar
from zswarm.sensors.gnss import Gnss
from zswarm.wire.messages import DET_DTYPE, FIX_VALID, RADIO_SLOT, Detections, Phase, SensorFrame
from zswarm.world.swarm import Swarm


class OwnSensors:
    """GNSS fix + rangefinder for ``n`` UAVs; ``error`` is the error of the fix they hold now."""

    def __init__(self, n: int, gnss: GnssParams, rf: RangefinderParams, seed: int):
        self.n = n
        self.gnss = Gnss(n, gnss, seed)
        self.rf = rf
        self._rf_rng = np.random.default_rng([seed, 0x4A6E])
        self.error = self.gnss.error  # (n, 3) [m]: fix = truth + error
        self.outage = np.zeros(n, dtype=bool)  # fault: no valid fix
        self.jump = np.zeros((n, 3))  # fault: fix offset [m]

    def advance(self, tick: int, dt: float) -> None:
        """The receivers' errors at control tick ``tick``: they refresh every ``dt`` [s] (5 Hz, robotsim)."""
        self.error = (self.gnss.step(dt) if tick > 0 else self.gnss.error) + self.jump

    def read(
        self, agents: list[int], tick: int, t: float, swarm: Swarm, phases: list[Phase], slots: list[bool]
    ) -> list[SensorFrame]:
        """The frames of ``agents`` at their control instant (sim time ``t`` [s]): the fix they
        hold, a fresh heading and rangefinder reading; ``slots``: whose radio slot it is."""
        idx = np.asarray(agents, dtype=int)
        st = swarm.state
        pos = st.position[idx] + self.error[idx]
        heading = wrap_angle(st.heading[idx] + self.gnss.heading_noise(len(idx)))
        true_range = swarm.scene.rangefinder(st.position[idx], self.rf.max_range)
        hag = rangefinder.measure(true_range, self.rf, self._rf_rng)
        frames = []
        zero = (0.0, 0.0, 0.0)
        for k, i in enumerate(agents):
            ok = not self.outage[i]
            flags = (FIX_VALID if ok else 0) | (RADIO_SLOT if slots[k] else 0)
            frames.append(
                SensorFrame(
                    i,
                    tick,
                    t,
                    phases[k],
                    tuple(pos[k]) if ok else zero,
                    tuple(st.velocity[i]) if ok else zero,
                    float(heading[k]),
                    float(hag[k]),
                    flags,
                )
            )
        return frames


class UvdarSensing:
    """UVDAR for ``n`` UAVs: frames at ``params.rate_hz``, tracks held per observer."""

    def __init__(self, n: int, params: UvdarParams, seed: int, substeps: int, control_dt: float):
        self.n = n
        self.p = params
        self.tracker = uvdar.UvdarTracker(n, params)
        self._rng = np.random.default_rng([seed, 0x0FDA])
        #: a camera frame every this many physics steps
        self.period = max(1, int(round(substeps / (params.rate_hz * control_dt))))
        self.camera_ok = np.ones((n, len(params.cameras_deg)), dtype=bool)
        self.seen = 0  # detections made (observer–neighbour pairs), for the summary
        self.seen_by = np.zeros(n, dtype=int)  # the same, per observer

    def frame_due(self, global_step: int) -> bool:
        """Is a camera frame due before physics step ``global_step`` (counted from the start)?"""
        return global_step % self.period == 0

    def frame(self, swarm: Swarm) -> None:
        """One camera frame: who sees whom, measured in each observer's heading frame."""
        n = self.n
        st = swarm.state
        live = ~swarm.crashed
        pos, hdg = st.position, st.heading
        d = np.linalg.norm(pos[:, None] - pos[None], axis=2)
        cand = np.argwhere((d <= self.p.max_range) & ~np.eye(n, dtype=bool) & live[:, None] & live[None, :])
        los = np.zeros((n, n), dtype=bool)
        if len(cand):
            los[cand[:, 0], cand[:, 1]] = swarm.scene.line_of_sight(pos, cand)
        vis = uvdar.visible(pos, hdg, los, self.p, self.camera_ok)
        offsets = np.zeros((n, n, 3))
        covs = np.zeros((n, n, 3, 3))
        obs, nb = np.nonzero(vis)
        if obs.size:
            rel_body = world_to_heading(pos[nb] - pos[obs], hdg[obs])
            meas, cov, _ = uvdar.measure(rel_body, self.p, self._rng)
            # store in world axes: a track held while unseen then moves with its observer
            R = yaw_matrix(hdg[obs])
            offsets[obs, nb] = np.einsum("mij,mj->mi", R, meas)
            covs[obs, nb] = np.einsum("mij,mjk,mlk->mil", R, cov, R)
            self.seen += obs.size
            self.seen_by += np.bincount(obs, minlength=n)
        self.tracker.update(swarm.t, vis, offsets, covs)

    def detections(self, agents: list[int], tick: int, t: float, swarm: Swarm) -> list[Detections]:
        """The tracks of ``agents`` now (as of the last camera frame), in each one's heading frame."""
        st = swarm.state
        out = []
        for i in agents:
            ids, off, cov, age = self.tracker.tracks(i, swarm.t)
            rec = np.zeros(len(ids), dtype=DET_DTYPE)
            if len(ids):
                Rt = np.ascontiguousarray(yaw_matrix(st.heading[i]).T)  # world -> heading frame
                rec["id"] = ids
                rec["t"] = swarm.t - age
                rec["position"] = off @ Rt.T
                rec["cov"] = np.einsum("ij,mjk,lk->mil", Rt, cov, Rt)
            out.append(Detections(i, tick, t, rec))
        return out

    def rays(self, swarm: Swarm) -> np.ndarray:
        """(m, 2, 3) [m]: from each observer to where it believes each tracked neighbour is."""
        pos = swarm.state.position
        rays = []
        for i in range(self.n):
            _, off, _, _ = self.tracker.tracks(i, swarm.t)
            for o in off:
                rays.append((pos[i], pos[i] + o))
        return np.array(rays, dtype=float).reshape(-1, 2, 3)
