"""The world's simulation core, without any networking: phases, physics, the radio
medium, sensor frames, metrics and the summary. ``world.node`` wires it to Zenoh.

One call to :meth:`WorldCore.advance` is one control tick (0.2 s at 5 Hz): the physics
runs ``physics_hz / control_hz`` steps of the vectorised flight stack.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from zswarm.sensors import rangefinder, uvdar
from zswarm.sensors.gnss import Gnss, GnssParams
from zswarm.sensors.medium import Medium, wifi_params
from zswarm.wire.messages import (
    DET_DTYPE,
    FIX_VALID,
    RX_DTYPE,
    Detections,
    Phase,
    RadioDelivery,
    RadioPacket,
    Reference,
    SensorFrame,
)
from zswarm.world.airframe import Airframe
from zswarm.world.faults import WORLD_ACTIONS, describe
from zswarm.world.flightstack import TrackerLimits
from zswarm.world.metrics import METRIC_COLUMNS, steady_state_order, tick_metrics
from zswarm.world.swarm import Swarm
from zswarm.world.terrain import Terrain, generate_dunes, height_at
from zswarm.world.wind import Wind, WindParams


def start_layout(n: int, spacing: float, jitter: float, heading: float | None, spread_deg: float, seed: int):
    """Seeded start: a near-square grid of ``spacing`` [m] with ±``jitter`` [m], centred on
    the origin, and headings within ±``spread_deg`` of a common direction [rad]."""
    rng = np.random.default_rng([seed, 1])
    cols = int(math.ceil(math.sqrt(n)))
    rows = int(math.ceil(n / cols))
    idx = np.arange(n)
    xy = np.stack([(idx % cols) - (cols - 1) / 2, (idx // cols) - (rows - 1) / 2], axis=1) * spacing
    xy = xy + rng.uniform(-jitter, jitter, size=(n, 2))
    common = rng.uniform(-np.pi, np.pi) if heading is None else heading
    headings = common + np.radians(rng.uniform(-spread_deg, spread_deg, size=n))
    return xy, (headings + np.pi) % (2 * np.pi) - np.pi


# Who flies each UAV (DESIGN: failsafes as real flight stacks have).
AGENT, HOLD, LAND, LANDED, RECOVER = "agent", "hold", "land", "landed", "recover"


@dataclass
class Event:
    t: float  # sim time [s]
    kind: str
    detail: str

    def as_dict(self) -> dict:
        return {"t": round(self.t, 3), "kind": self.kind, "detail": self.detail}


@dataclass
class _Acc:
    """Running aggregates for the summary."""

    t: list = field(default_factory=list)
    order: list = field(default_factory=list)
    min_pair: float = math.inf
    min_clearance: float = math.inf
    last: dict = field(default_factory=dict)


class WorldCore:
    def __init__(self, scenario: dict, out_dir: Path | None = None):
        self.sc = scenario
        self.n = int(scenario["agents"])
        self.seed = int(scenario["seed"])
        ter = scenario["terrain"]
        self.terrain: Terrain = generate_dunes(
            int(ter["seed"]), float(ter["extent_m"]), float(ter["resolution_m"]), float(ter["dune_height_m"])
        )
        st = scenario["start"]
        xy, headings = start_layout(
            self.n, float(st["spacing_m"]), float(st["jitter_m"]), st.get("heading_rad"), float(st["heading_spread_deg"]), self.seed
        )
        self.control_dt = 1.0 / float(scenario["control_hz"])
        physics_dt = 1.0 / float(scenario["physics_hz"])
        self.substeps = max(1, int(round(self.control_dt / physics_dt)))
        af = Airframe()
        # rest each UAV on the highest terrain under its footprint
        foot = np.array([[0, 0], [1, 1], [1, -1], [-1, 1], [-1, -1]]) * af.half_extents[0]
        ground = np.array([height_at(self.terrain, xy[i] + foot).max() for i in range(self.n)])
        starts = np.column_stack([xy, ground + af.half_extents[2] + 0.005])
        tr = scenario["tracker"]
        self.swarm = Swarm(
            self.terrain,
            starts,
            headings,
            airframe=af,
            limits=TrackerLimits(float(tr["speed_mps"]), float(tr["accel_mps2"]), float(tr["heading_rate_radps"])),
            dt=self.control_dt / self.substeps,
        )
        self.takeoff_z = float(ground.max() + scenario["takeoff_altitude_m"])
        self.swarm.set_goals(slice(None), np.column_stack([xy, np.full(self.n, self.takeoff_z)]), headings)
        # every model draws from its own seeded stream, so switching one off leaves the others
        self.sensing = scenario["sensing"]
        self.medium = Medium(self.n, wifi_params(scenario["wifi"]), self.seed)
        self.gnss = Gnss(self.n, GnssParams(**scenario["gnss"]), self.seed)
        self.gnss_error = self.gnss.error  # the error of the fix the agents hold now [m]
        self.rangefinder = rangefinder.RangefinderParams(**scenario["rangefinder"])
        self._rf_rng = np.random.default_rng([self.seed, 0x4A6E])
        self.wind = Wind(WindParams(**scenario["wind"]), self.seed)
        self.uvdar_params = uvdar.UvdarParams(**{k: tuple(v) if isinstance(v, list) else v for k, v in scenario["uvdar"].items()})
        self.uvdar = uvdar.UvdarTracker(self.n, self.uvdar_params)
        self._uv_rng = np.random.default_rng([self.seed, 0x0FDA])
        self._uv_period = max(1, int(round(self.substeps / (self.uvdar_params.rate_hz * self.control_dt))))
        self.uvdar_seen = 0  # detections made (observer–neighbour pairs), for the summary
        self.uvdar_seen_by = np.zeros(self.n, dtype=int)  # the same, per observer
        self.d_lim = float(scenario["flocking"]["d_lim"])
        self.mode = scenario["mode"]
        # failsafes: per-UAV control, fed by liveliness and the age of the last reference
        self.control = [AGENT] * self.n
        self.alive = np.ones(self.n, dtype=bool)
        self.last_ref_t = np.zeros(self.n)
        self.hold_since = np.zeros(self.n)
        self.failsafe = scenario["failsafe"]
        # world-side faults, applied at the first tick at or after their time
        self._faults = [f for f in scenario.get("faults", []) if f["action"] in WORLD_ACTIONS]
        self._undo: list[tuple[float, str, object]] = []  # (until [s], description, undo)
        self.outage = np.zeros(self.n, dtype=bool)
        self.jump = np.zeros((self.n, 3))
        self.camera_ok = np.ones((self.n, len(self.uvdar_params.cameras_deg)), dtype=bool)
        self.gust = np.zeros(3)
        self.tick = 0
        self.phase = Phase.TAKEOFF
        self.t_takeoff_end: float | None = None
        self.t_flock_start: float | None = None
        self.events: list[Event] = []
        self._events_logged = 0  # events already written to metrics.csv
        self.last_events: list[Event] = []  # the events of the last tick
        self._acc = _Acc()
        self._silent_ticks = 0
        self.rejected_references = 0  # decoded but out of bounds
        self.clamped_references = 0  # above the safety area's ceiling
        self.max_z = self.takeoff_z + float(scenario["failsafe"].get("ceiling_above_takeoff_m", 25.0))
        self._csv = None
        if out_dir is not None:
            self._csv_file = open(Path(out_dir) / "metrics.csv", "w", newline="", buffering=1)
            self._csv = csv.writer(self._csv_file)
            self._csv.writerow(METRIC_COLUMNS)
            # ground truth per UAV and tick, for reports (t [s], x y z [m], heading [rad])
            self._traj_file = open(Path(out_dir) / "trajectory.csv", "w", newline="", buffering=1 << 16)
            self._traj = csv.writer(self._traj_file)
            self._traj.writerow(("t", "id", "x", "y", "z", "heading", "control"))

    # -- time and phases ------------------------------------------------------------

    @property
    def t(self) -> float:
        """Sim time of the current tick [s]."""
        return self.tick * self.control_dt

    @property
    def flight_time(self) -> float:
        """Seconds of flocking so far [s]."""
        return 0.0 if self.t_flock_start is None else self.t - self.t_flock_start

    @property
    def done(self) -> bool:
        return self.phase == Phase.FLOCK and self.flight_time >= float(self.sc["duration_s"]) - 1e-9

    def _update_phase(self) -> None:
        s = self.swarm
        live = ~s.crashed
        if self.phase == Phase.TAKEOFF:
            pos, vel = s.state.position[live], s.state.velocity[live]
            settled = np.all(np.abs(pos[:, 2] - self.takeoff_z) < 0.15) and np.all(np.linalg.norm(vel, axis=1) < 0.15)
            if settled or self.t >= float(self.sc["takeoff_timeout_s"]) or not np.any(live):
                self.phase = Phase.HOVER
                self.t_takeoff_end = self.t
                self.events.append(Event(self.t, "takeoff_complete", f"{int(live.sum())} UAVs at {self.takeoff_z:.2f} m"))
        if self.phase == Phase.HOVER and self.t - self.t_takeoff_end >= float(self.sc["hover_s"]) - 1e-9:
            self.phase = Phase.FLOCK
            self.t_flock_start = self.t
            self.events.append(Event(self.t, "flocking_started", ""))
            self.last_ref_t[:] = self.t

    # -- sensors --------------------------------------------------------------------

    def sensor_frames(self) -> list[SensorFrame]:
        """This tick's own-sensor frame for every agent: GNSS fix (5 Hz), rangefinder height."""
        self._update_phase()
        self._apply_faults()
        self._update_control()
        st = self.swarm.state
        if self.tick > 0:
            self.gnss_error = self.gnss.step(self.control_dt) + self.jump
        pos = st.position + self.gnss_error
        heading = (st.heading + self.gnss.heading_noise() + np.pi) % (2 * np.pi) - np.pi
        true_range = self.swarm.scene.rangefinder(st.position, self.rangefinder.max_range)
        hag = rangefinder.measure(true_range, self.rangefinder, self._rf_rng)
        frames = []
        for i in range(self.n):
            ok = not self.outage[i]
            frames.append(SensorFrame(
                i, self.tick, self.t, self._phase_of(i),
                tuple(pos[i]) if ok else (0.0, 0.0, 0.0), tuple(st.velocity[i]) if ok else (0.0, 0.0, 0.0),
                float(heading[i]), float(hag[i]), FIX_VALID if ok else 0,
            ))
        return frames

    def _phase_of(self, i: int) -> Phase:
        if self.swarm.crashed[i]:
            return Phase.CRASHED
        if self.phase == Phase.FLOCK and self.control[i] != AGENT:
            return Phase.HOVER  # the failsafe flies it: the agent holds and re-inits later
        return self.phase

    # -- failsafes --------------------------------------------------------------------

    def set_alive(self, alive) -> None:
        """Liveliness of every agent (from the node's liveliness subscriber)."""
        alive = np.asarray(alive, dtype=bool)
        for i in np.nonzero(alive != self.alive)[0]:
            self.events.append(Event(self.t, "agent_alive" if alive[i] else "agent_lost", f"agent {i}"))
        self.alive = alive.copy()

    def _update_control(self) -> None:
        if self.phase != Phase.FLOCK:
            return
        sw = self.swarm
        st = sw.state
        timeout = float(self.failsafe["reference_timeout_s"])
        for i in range(self.n):
            if sw.crashed[i]:
                continue
            silent = not self.alive[i] or self.t - self.last_ref_t[i] > timeout
            c = self.control[i]
            if c == AGENT and silent:
                self._set_control(i, HOLD, "failsafe_hover", "silent agent: hovering in place")
                self.hold_since[i] = self.t
                sw.set_goals(i, st.position[i].copy(), st.heading[i])
            elif c == HOLD and not silent:
                self._set_control(i, AGENT, "agent_resumed", "agent took over from where the UAV is")
            elif c == HOLD and self.t - self.hold_since[i] >= float(self.failsafe["land_after_s"]):
                self._set_control(i, LAND, "failsafe_land", "agent silent too long: landing")
                ground = float(height_at(self.terrain, st.position[i:i + 1, :2])[0])
                sw.landing[i] = True
                sw.set_goals(i, np.array([st.position[i, 0], st.position[i, 1], ground - 1.0]), st.heading[i])
            elif c == LAND and sw.landed[i]:
                self._set_control(i, LANDED, "landed", "motors off")
            elif c in (LAND, LANDED) and not silent:
                if sw.landed[i]:
                    sw.rearm(i)
                sw.landing[i] = False
                self._set_control(i, RECOVER, "recovering", f"agent back: climbing to {self.takeoff_z:.1f} m")
                sw.set_goals(i, np.array([st.position[i, 0], st.position[i, 1], self.takeoff_z]), st.heading[i])
            elif c == RECOVER and abs(st.position[i, 2] - self.takeoff_z) < 0.3:
                self._set_control(i, AGENT, "agent_resumed", "agent took over from where the UAV is")

    def _set_control(self, i: int, to: str, kind: str, detail: str) -> None:
        self.control[i] = to
        self.events.append(Event(self.t, kind, f"agent {i}: {detail}"))

    # -- world-side faults --------------------------------------------------------------

    def _apply_faults(self) -> None:
        t = self.t
        for until, text, undo in [u for u in self._undo if t >= u[0] - 1e-9]:
            undo()
            self._undo.remove((until, text, undo))
            self.events.append(Event(t, "fault_end", text))
        while self._faults and self._faults[0]["t"] <= t + 1e-9:
            f = self._faults.pop(0)
            self._start_fault(f)

    def _start_fault(self, f: dict) -> None:
        a, t, text = f["action"], self.t, describe(f)
        self.events.append(Event(t, "fault", text))
        until = t + float(f.get("duration", 0.0))
        i = int(f.get("agent", -1))
        if a == "partition":
            self.medium.set_partitions(f["groups"])
        elif a == "heal":
            self.medium.set_partitions(())
        elif a == "degrade":
            self.medium.degrade(f["loss"], f["delay_ms"], i, until)
        elif a == "gnss-outage":
            self.outage[i] = True
            self._undo.append((until, text, lambda: self.outage.__setitem__(i, False)))
        elif a == "gnss-jump":
            self.jump[i] = [f["dx"], f["dy"], f["dz"]]
            self.gnss_error = self.gnss_error + self.jump[i] * (np.arange(self.n) == i)[:, None]
            self._undo.append((until, text, lambda: self.jump.__setitem__(i, 0.0)))
        elif a == "camera-fail":
            cams = slice(None) if int(f["camera"]) < 0 else int(f["camera"])
            self.camera_ok[i, cams] = False
            self._undo.append((until, text, lambda: self.camera_ok.__setitem__((i, cams), True)))
        elif a == "gust":
            d = np.radians(f["direction_deg"])
            self.gust = f["speed"] * np.array([np.cos(d), np.sin(d), 0.0])
            self._undo.append((until, text, lambda: setattr(self, "gust", np.zeros(3))))

    def _uvdar_update(self) -> None:
        """One UVDAR frame (10 Hz): who sees whom, measured in each observer's heading frame."""
        st = self.swarm.state
        live = ~self.swarm.crashed
        pos, hdg = st.position, st.heading
        d = np.linalg.norm(pos[:, None] - pos[None], axis=2)
        cand = np.argwhere((d <= self.uvdar_params.max_range) & ~np.eye(self.n, dtype=bool) & live[:, None] & live[None, :])
        los = np.zeros((self.n, self.n), dtype=bool)
        if len(cand):
            los[cand[:, 0], cand[:, 1]] = self.swarm.scene.line_of_sight(pos, cand)
        vis = uvdar.visible(pos, hdg, los, self.uvdar_params, self.camera_ok)
        offsets = np.zeros((self.n, self.n, 3))
        covs = np.zeros((self.n, self.n, 3, 3))
        obs, nb = np.nonzero(vis)
        if obs.size:
            rel_world = pos[nb] - pos[obs]
            c, s_ = np.cos(hdg[obs]), np.sin(hdg[obs])
            rel_body = np.stack([c * rel_world[:, 0] + s_ * rel_world[:, 1], -s_ * rel_world[:, 0] + c * rel_world[:, 1], rel_world[:, 2]], axis=1)
            meas, cov, _ = uvdar.measure(rel_body, self.uvdar_params, self._uv_rng)
            # store in world axes: a track held while unseen then moves with its observer
            R = np.zeros((obs.size, 3, 3))
            R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = c, -s_, s_, c, 1.0
            offsets[obs, nb] = np.einsum("mij,mj->mi", R, meas)
            covs[obs, nb] = np.einsum("mij,mjk,mlk->mil", R, cov, R)
            self.uvdar_seen += obs.size
            self.uvdar_seen_by += np.bincount(obs, minlength=self.n)
        self.uvdar.update(self.swarm.t, vis, offsets, covs)

    def uvdar_rays(self) -> np.ndarray:
        """(m, 2, 3) [m]: from each observer to where it believes each tracked neighbour is."""
        pos = self.swarm.state.position
        rays = []
        for i in range(self.n):
            ids, off, _, _ = self.uvdar.tracks(i, self.swarm.t)
            for o in off:
                rays.append((pos[i], pos[i] + o))
        return np.array(rays, dtype=float).reshape(-1, 2, 3)

    def detections(self) -> list[Detections]:
        """Each agent's UVDAR tracks now, in its heading frame (uvdar sensing)."""
        self._uvdar_update()
        st = self.swarm.state
        out = []
        for i in range(self.n):
            ids, off, cov, age = self.uvdar.tracks(i, self.swarm.t)
            rec = np.zeros(len(ids), dtype=DET_DTYPE)
            if len(ids):
                c, s_ = np.cos(st.heading[i]), np.sin(st.heading[i])
                Rt = np.array([[c, s_, 0.0], [-s_, c, 0.0], [0.0, 0.0, 1.0]])  # world -> heading frame
                rec["id"] = ids
                rec["t"] = self.swarm.t - age
                rec["position"] = off @ Rt.T
                rec["cov"] = np.einsum("ij,mjk,lk->mil", Rt, cov, Rt)
            out.append(Detections(i, self.tick, self.t, rec))
        return out

    def deliveries(self, everyone: bool = True) -> list[RadioDelivery]:
        """What the medium delivers by now, per agent (only non-empty ones unless ``everyone``)."""
        due = self.medium.deliver(self.swarm.t)
        return [
            RadioDelivery(i, self.tick, self.swarm.t, np.array(due.get(i, []), dtype=RX_DTYPE))
            for i in range(self.n)
            if everyone or i in due
        ]

    def final_frames(self) -> list[SensorFrame]:
        st = self.swarm.state
        return [
            SensorFrame(i, self.tick, self.t, Phase.DONE, tuple(st.position[i]), tuple(st.velocity[i]),
                        float(st.heading[i]), 0.0)
            for i in range(self.n)
        ]

    # -- inputs ---------------------------------------------------------------------

    def apply_reference(self, ref: Reference) -> bool:
        """Take a flight-stack reference; ignored outside flocking or for a crashed UAV."""
        i = ref.sender
        self.last_ref_t[i] = self.t  # the agent is there, whatever it asks
        if self.phase != Phase.FLOCK or self.swarm.crashed[i] or self.control[i] != AGENT or self.outage[i]:
            return False
        if not self._reference_in_bounds(ref):
            self.rejected_references += 1
            return False
        # the flight stack flies in the GNSS frame: a fix off by e puts the UAV off by −e
        target = np.asarray(ref.position, dtype=float) - self.gnss_error[i]
        if target[2] > self.max_z:
            # MRS's safety area: the law's altitude integrator can run away (a neighbour
            # right below pushes hard), the flight stack caps the reference
            target[2] = self.max_z
            self.clamped_references += 1
        self.swarm.set_goals(i, target, ref.heading)
        return True

    def _reference_in_bounds(self, ref: Reference) -> bool:
        """A reference must lie over the terrain and below 1 km: anything else is garbage."""
        x, y, z = ref.position
        half = self.terrain.extent_m / 2 + 50.0
        return abs(x) <= half and abs(y) <= half and -10.0 <= z <= 1000.0

    def transmit(self, pkt: RadioPacket) -> None:
        """Put an agent's radio packet on the medium at the current sim time."""
        rec = (pkt.sender, pkt.t, pkt.position, pkt.velocity, pkt.heading)
        self.medium.transmit(pkt.sender, rec, self.swarm.t, self.swarm.state.position)

    def note_silent(self, agents) -> None:
        self._silent_ticks += len(agents)

    # -- physics and metrics ----------------------------------------------------------

    def advance(self, between_steps=None) -> dict:
        """Run one control tick of physics, then record and return this tick's metrics.

        ``between_steps()``, if given, runs after every physics step (realtime pacing and
        radio delivery hook in there)."""
        s = self.swarm
        for k in range(self.substeps):
            s.wind = self.wind.step(s.dt) + self.gust
            ground = height_at(self.terrain, s.state.position[:, :2])
            for crash in s.step(ground):
                who = " and ".join(f"agent {a}" for a in crash.agents)
                self.events.append(Event(crash.t, "crash", f"{who} hit {'each other' if crash.kind == 'uav' else 'the terrain'}"))
            if self.sensing == "uvdar" and (k + 1) % self._uv_period == 0 and k + 1 < self.substeps:
                self._uvdar_update()  # the 10 Hz frames between ticks; the tick's own is in detections()
            if between_steps is not None:
                between_steps()
        self.tick += 1
        return self._record()

    def _record(self) -> dict:
        s = self.swarm
        live = ~s.crashed & ~s.landed  # the flying UAVs
        st = s.state
        clearance = st.position[:, 2] - height_at(self.terrain, st.position[:, :2])
        m = tick_metrics(st.position[live], st.velocity[live], st.heading[live], clearance[live], self.d_lim)
        m["alive"] = int((~s.crashed).sum())
        # clearance is a safety margin of flight: a failsafe landing or a climb back from
        # the ground approaches the terrain on purpose
        flying = live & np.array([c in (AGENT, HOLD) for c in self.control])
        if np.any(flying):
            m["min_clearance"] = float(np.min(clearance[flying]))
        new_events = self.events[self._events_logged:]
        self._events_logged = len(self.events)
        self.last_events = new_events
        m = {"t": round(self.t, 6), **m, "phase": self.phase.name.lower(),
             "events": ";".join(f"{e.kind}:{e.detail}".replace(",", " ") for e in new_events)}
        acc = self._acc
        if self.phase in (Phase.HOVER, Phase.FLOCK):
            if m["alive"] > 1:
                acc.min_pair = min(acc.min_pair, m["min_pair_distance"])
            if m["alive"] > 0:
                acc.min_clearance = min(acc.min_clearance, m["min_clearance"])
        if self.phase == Phase.FLOCK:
            acc.t.append(self.t)
            acc.order.append(m["order"])
        acc.last = m
        if self._csv is not None:
            self._csv.writerow(_fmt(m[c]) for c in METRIC_COLUMNS)
            for i in range(self.n):
                p = st.position[i]
                self._traj.writerow((f"{self.t:.3f}", i, f"{p[0]:.3f}", f"{p[1]:.3f}", f"{p[2]:.3f}",
                                     f"{st.heading[i]:.4f}", "crashed" if s.crashed[i] else self.control[i]))
        return m

    def summary(self, wall_time_s: float) -> dict:
        acc = self._acc
        sc = self.sc
        crashed = [int(i) for i in np.nonzero(self.swarm.crashed)[0]]
        last = acc.last or {}
        sim_time = self.t
        return {
            "agents": self.n,
            "sensing": sc["sensing"],
            "mode": sc["mode"],
            "pace": sc["pace"],
            "duration_s": float(sc["duration_s"]),
            "seed": self.seed,
            "order_steady_state": _round(steady_state_order(acc.t, acc.order, self.t, 100.0)),
            "order_final": _round(last.get("order", float("nan"))),
            "groups_final": int(last.get("groups", 0)),
            "min_pair_distance_m": _round(acc.min_pair),
            "collisions": len(self.swarm.crashes),
            "crashed_agents": crashed,
            "min_terrain_clearance_m": _round(acc.min_clearance),
            "wall_time_s": round(wall_time_s, 3),
            "real_time_factor": round(sim_time / wall_time_s, 3) if wall_time_s > 0 else None,
            "sim_time_s": round(sim_time, 3),
            "flight_time_s": round(self.flight_time, 3),
            "takeoff_time_s": None if self.t_takeoff_end is None else round(self.t_takeoff_end, 3),
            "ticks": self.tick,
            "landed_agents": [int(i) for i in np.nonzero(self.swarm.landed)[0]],
            "references_clamped": self.clamped_references,
            "control_final": {str(i): c for i, c in enumerate(self.control)},
            "silent_agent_ticks": self._silent_ticks,
            **self.medium.stats(),
            "uvdar_detections": self.uvdar_seen,
            "uvdar_detections_by_agent": [int(k) for k in self.uvdar_seen_by],
            "events": [e.as_dict() for e in self.events],
        }

    def close(self) -> None:
        if self._csv is not None:
            self._csv_file.close()
            self._traj_file.close()
            self._csv = None
        self.swarm.close()


def _fmt(v):
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.6g}"
    return v


def _round(v: float, nd: int = 6):
    if v is None or not math.isfinite(v):
        return None
    return round(float(v), nd)
