"""The world's sensor suite: what each UAV's own sensors report, from ground truth.

* :class:`OwnSensors` — runs the sensors of the registry (:mod:`zswarm.sensors.registry`:
  the GNSS fix, 5 Hz, with the models of :mod:`zswarm.sensors.gnss` and the GNSS faults;
  the downward rangefinder; the barometer), one sensor frame per agent and control
  tick, its readings one record of the registry's layout, a tick's frames one array
  (:class:`~zswarm.wire.messages.SensorFrames`);
* :class:`UvdarSensing` — the UVDAR pipeline: 10 Hz camera frames (geometry, occlusion
  by ray casts, noise), the per-observer tracker, and each agent's tracks in its heading
  frame as :class:`Detections`.

Every model draws from its own seeded stream, so switching one off leaves the others'
draws unchanged.
"""

from __future__ import annotations

import numpy as np

from zswarm import seeds
from zswarm.config import Scenario, UvdarParams
from zswarm.geometry import atan2, matmul, matvec, world_to_heading, yaw_matrix
from zswarm.sensors import registry, uvdar
from zswarm.sensors.gnss import GnssSensor
from zswarm.sensors.sensor import GroundTruth
from zswarm.wire.messages import DET_DTYPE, FIX_VALID, RADIO_SLOT, Detections, Phase, SensorFrames
from zswarm.world.swarm import Swarm


class OwnSensors:
    """The registry's sensors for ``n`` UAVs (GNSS fix, rangefinder, barometer, …);
    ``error`` is the error of the GNSS fix they hold now; ``outage`` and ``jump`` are the
    GNSS faults' (no valid fix; the fix's offset [m])."""

    def __init__(self, sc: Scenario):
        n = self.n = sc.agents
        self.models = registry.build(sc)  # each seeded from sc.seed on its own stream
        self.layout = registry.layout()
        self.gnss_sensor = next(m for m in self.models if isinstance(m, GnssSensor))
        self.gnss = self.gnss_sensor.gnss
        self.outage = np.zeros(n, dtype=bool)  # fault: no valid fix
        self.jump = self.gnss_sensor.jump  # fault: fix offset [m]

    @property
    def error(self) -> np.ndarray:
        """(n, 3) [m]: fix = truth + error."""
        return self.gnss_sensor.error

    def advance(self, tick: int, dt: float) -> None:
        """Control tick ``tick`` starts (``dt`` [s] after the last): the sensors move on (the
        GNSS receivers' errors refresh, 5 Hz as robotsim's)."""
        for m in self.models:
            m.advance(tick, dt)

    def read(self, agents: list[int], tick: int, t: float, swarm: Swarm, phases: list[Phase], slots: list[bool]) -> SensorFrames:
        """The frames of ``agents`` at their control instant (sim time ``t`` [s]): the fix they
        hold, a fresh heading, rangefinder and barometer reading; ``slots``: whose radio slot it is.
        One record array for them all (:class:`SensorFrames`: encoded in one pass)."""
        idx = np.asarray(agents, dtype=int)
        st = swarm.state
        pos = st.position[idx]
        truth = GroundTruth(pos, st.velocity[idx], st.heading[idx], lambda max_range: swarm.scene.rangefinder(pos, max_range))
        frames = SensorFrames(self.layout, agents, tick, t, phases)
        rec = frames.records  # filled in place: the frames' own array
        for m in self.models:
            for name, v in m.read(idx, truth).items():
                rec[name] = v
        lost = self.outage[idx]
        if lost.any():
            rec["position"][lost] = 0.0  # no fix: position and velocity carry no information
            rec["velocity"][lost] = 0.0
        frames.flags[:] = [(0 if out else FIX_VALID) | (RADIO_SLOT if slot else 0) for out, slot in zip(lost.tolist(), slots)]
        return frames

    def done_frames(self, tick: int, t: float, swarm: Swarm) -> SensorFrames:
        """The end-of-run frame of every agent (phase DONE, the true state): they may exit."""
        st = swarm.state
        rec = self.layout.records(self.n)
        rec["position"], rec["velocity"], rec["heading"] = st.position, st.velocity, st.heading
        return SensorFrames(self.layout, range(self.n), tick, t, [Phase.DONE] * self.n, FIX_VALID, rec)


class UvdarSensing:
    """UVDAR for ``n`` UAVs: camera frames at ``params.rate_hz``; each observer's
    identified measurements wait (``latency_s``) and go to its agent at its instant; the
    agent filters them (the real filter ran onboard)."""

    def __init__(self, n: int, params: UvdarParams, seed: int, substeps: int, control_dt: float):
        self.n = n
        self.p = params
        self.tracker = uvdar.UvdarTracker(n, params)  # blink-ID decoding, and the last measurement per pair
        self._rng = np.random.default_rng([seed, seeds.UVDAR])
        self._swap_rng = np.random.default_rng([seed, seeds.UVDAR_ID_SWAP])
        self._phantom_rng = np.random.default_rng([seed, seeds.UVDAR_PHANTOM])
        # persistent errors: one draw per (observer, neighbour, visible LED pair) of
        # (relative range, azimuth, elevation), scaled by their σ
        bias_rng = np.random.default_rng([seed, seeds.UVDAR_BIAS])
        scale = np.array([params.bias_range_rel, *[np.radians(params.bias_bearing_deg)] * 2])
        self.bias = bias_rng.standard_normal((n, n, len(uvdar.LED_FACINGS), 3)) * scale
        self.phantoms = 0  # phantom detections handed on
        #: a camera frame every this many physics steps
        self.period = max(1, int(round(substeps / (params.rate_hz * control_dt))))
        self.camera_ok = np.ones((n, len(params.cameras_deg)), dtype=bool)
        self.seen = 0  # measurements made (observer–neighbour pairs), for the summary
        self.seen_by = np.zeros(n, dtype=int)  # the same, per observer
        self.swapped = 0  # measurements that carried a wrong ID
        self.reported = 0  # measurements with a decoded ID, handed on
        self._pending: list[list[np.ndarray]] = [[] for _ in range(n)]  # measured, not yet handed over

    def frame_due(self, global_step: int) -> bool:
        """Is a camera frame due before physics step ``global_step`` (counted from the start)?"""
        return global_step % self.period == 0

    def frame(self, swarm: Swarm, fix_error: np.ndarray | None = None) -> None:
        """One camera frame: who sees whom, measured in each observer's heading frame.

        ``fix_error`` (n, 3) [m]: the observers' own position error (their odometry), which
        travels with each measurement as its origin."""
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
        meas = cov = bearing_only = None
        if obs.size:
            rel_world = pos[nb] - pos[obs]
            rel_body = world_to_heading(rel_world, hdg[obs])
            # where the observer sits in the target's body frame sets which LEDs it sees
            view_az = atan2(-rel_world[:, 1], -rel_world[:, 0]) - hdg[nb]
            sep, pair = uvdar.visible_pair(view_az, self.p)
            meas, cov, bearing_only = uvdar.measure(rel_body, self.p, self._rng, sep, self.bias[obs, nb, pair])
            # store in world axes: a track held while unseen then moves with its observer
            R = yaw_matrix(hdg[obs])
            offsets[obs, nb] = matvec(R, meas)  # R·meas, R·cov·Rᵀ: no einsum/BLAS (zswarm.geometry)
            covs[obs, nb] = matmul(matmul(R, cov), R.transpose(0, 2, 1))
            self.seen += obs.size
            self.seen_by += np.bincount(obs, minlength=n)
        self.tracker.update(swarm.t, vis, offsets, covs)
        err = np.zeros((n, 3)) if fix_error is None else fix_error
        self._add_phantoms(swarm, live, err)
        if not obs.size:
            return
        assert meas is not None and cov is not None and bearing_only is not None
        # what the observers report: decoded neighbours only, some with a wrong identity
        decoded = self.tracker.decoded[obs, nb]
        ids = nb.copy()
        swap = (self._swap_rng.random(obs.size) < self.p.id_swap_rate) & decoded
        for k in np.nonzero(swap)[0]:
            others = np.nonzero(vis[obs[k]])[0]
            others = others[others != nb[k]]
            if others.size:
                ids[k] = others[self._swap_rng.integers(others.size)]
                self.swapped += 1
        self.reported += int(decoded.sum())
        for k in np.nonzero(decoded)[0]:
            self._hand_on(int(obs[k]), int(ids[k]), swarm, meas[k], cov[k], bearing_only[k], err)

    def _hand_on(self, i: int, nb_id: int, swarm: Swarm, meas, cov, bearing_only, err: np.ndarray) -> None:
        """Queue one identified measurement for observer i's agent (it waits ``latency_s``)."""
        rec = np.zeros(1, dtype=DET_DTYPE)
        rec["id"], rec["t"], rec["position"], rec["cov"] = nb_id, swarm.t, meas, cov
        rec["bearing_only"] = bearing_only
        rec["origin"], rec["origin_heading"] = swarm.state.position[i] + err[i], swarm.state.heading[i]
        self._pending[i].append(rec)

    def _add_phantoms(self, swarm: Swarm, live: np.ndarray, err: np.ndarray) -> None:
        """Phantom blobs: each live observer with a working camera sees one with chance
        ``false_rate_hz`` per second, carrying a random other UAV's ID."""
        if self.p.false_rate_hz <= 0 or self.n < 2:
            return
        chance = self.p.false_rate_hz / self.p.rate_hz
        hit = (self._phantom_rng.random(self.n) < chance) & live & self.camera_ok.any(axis=1)
        for i in map(int, np.nonzero(hit)[0]):
            working = np.nonzero(self.camera_ok[i])[0]
            cam = working[self._phantom_rng.integers(working.size)]
            rel = uvdar.phantoms(np.array([cam]), self.p, self._phantom_rng)
            meas, cov, bearing_only = uvdar.measure(rel, self.p, self._phantom_rng)
            others = np.delete(np.arange(self.n), i)
            self._hand_on(i, int(others[self._phantom_rng.integers(others.size)]), swarm, meas[0], cov[0], bearing_only[0], err)
            self.phantoms += 1

    def detections(self, agents: list[int], tick: int, t: float, swarm: Swarm) -> list[Detections]:
        """The measurements of ``agents`` that have come through processing by ``t`` [s]."""
        out = []
        for i in agents:
            ready = [r for r in self._pending[i] if r["t"][0] <= t - self.p.latency_s + 1e-9]
            self._pending[i] = [r for r in self._pending[i] if r["t"][0] > t - self.p.latency_s + 1e-9]
            recs = np.concatenate(ready) if ready else np.zeros(0, dtype=DET_DTYPE)
            out.append(Detections(i, tick, t, recs))
        return out

    def rays(self, swarm: Swarm) -> tuple[np.ndarray, np.ndarray]:
        """((m, 2, 3) [m], (m,) int): from each observer to where it last measured each
        tracked neighbour, and the observer of each ray."""
        pos = swarm.state.position
        rays, owners = [], []
        for i in range(self.n):
            _, off, _, _ = self.tracker.tracks(i, swarm.t)
            for o in off:
                rays.append((pos[i], pos[i] + o))
                owners.append(i)
        return np.array(rays, dtype=float).reshape(-1, 2, 3), np.array(owners, dtype=int)
