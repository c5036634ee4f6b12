"""The world's simulation core, without any networking.

:meth:`WorldCore.tick` is one control tick (0.2 s at 5 Hz) and reads as the control loop
it emulates::

    liveliness → phases → faults → failsafe supervisor → sensor errors
      → for each physics sub-step (10 per tick):
            UVDAR camera frame (when due)
            → control instant of the agents due now (seeded phases): sensor frames and
              what the radio medium delivered out
            → the references (and radio packets) of the instants ``control_latency_s``
              ago take effect (lockstep: waited for; the agents think while physics steps)
            → physics + flight stack step
            → (realtime) references that arrived, held until their latency has passed
      → arena border → metrics log

Its parts each own their state and their step: :class:`~zswarm.world.phases.FlightPhases`,
:class:`~zswarm.world.faults.FaultSchedule`, :class:`~zswarm.world.failsafe.Supervisor`,
:class:`~zswarm.world.sensing.OwnSensors` and :class:`~zswarm.world.sensing.UvdarSensing`,
the :class:`~zswarm.sensors.medium.Medium`, the
:class:`~zswarm.world.references.ReferenceGate`, the :class:`~zswarm.world.swarm.Swarm`
(bodies and flight stack) with the wind, and the :class:`~zswarm.world.runlog.RunLog`.

The agents are reached through an :class:`AgentLink`, which the world node implements
over Zenoh (lockstep or realtime) and ``zswarm.launch.inprocess`` with agents' brains in
the same process. The core never touches the network.
"""

from __future__ import annotations

import math
import time
from collections import defaultdict, deque
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from zswarm.config import Scenario
from zswarm.geometry import start_grid, wrap_angle
from zswarm.records import EventRecord, Summary
from zswarm.sensors.medium import Medium
from zswarm.wire.messages import (
    TRUTH_DTYPE,
    Detections,
    Phase,
    RadioDelivery,
    RadioPacket,
    Reference,
    SensorFrame,
    Truth,
    rx_records,
    rx_row,
)
from zswarm.world.airframe import Airframe
from zswarm.world.arena import Arena
from zswarm.world.avoidance import Avoidance
from zswarm.world.events import Event, EventKind
from zswarm.world.failsafe import Control, Supervisor
from zswarm.world.faults import FaultSchedule, FaultTargets
from zswarm.world.metrics import group_gap
from zswarm.world.phases import FlightPhases
from zswarm.world.references import ReferenceGate
from zswarm.world.runlog import STEADY_WINDOW_S, AgeHistogram, RunLog, rounded
from zswarm.world.schedule import ControlSchedule
from zswarm.world.sensing import OwnSensors, UvdarSensing
from zswarm.world.swarm import Swarm
from zswarm.world.terrain import Terrain, generate_dunes, height_at
from zswarm.world.verdict import heading_held, judge
from zswarm.world.wind import Wind


def _heading_law(sc) -> str | None:
    """The built-in law's heading law as the agents fly it (a ``[controller.params]`` key
    overrides ``[flocking]``); None for any other controller."""
    if sc.controller.name != "zswarm.agent.flocking:ProximalFlocking":
        return None
    return str(sc.controller.params.get("heading_law", sc.flocking.heading_law))


class AgentLink(Protocol):
    """How the core reaches the agents (the node moves the bytes).

    At each agent's control instant the core sends its sensor frame (with what its radio
    received, or its UVDAR tracks). lockstep: :meth:`replies` waits for those agents'
    references (and radio packets, in their radio slot). realtime: the agents answer on
    their own; whatever arrived is taken after every physics step (:meth:`arrivals`) and
    :meth:`pace` keeps sim time on the wall clock.
    """

    lockstep: bool

    def alive(self) -> np.ndarray:
        """(n,) bool: whose liveliness token is visible now."""
        ...

    def send(self, frames: list[SensorFrame], radio: list[RadioDelivery] | None, detections: list[Detections] | None) -> None:
        """The frames of the agents at this instant, with their radio deliveries or UVDAR tracks."""
        ...

    def replies(self, tick: int, agents: list[int], radio_from: set[int]) -> tuple[list[Reference], list[RadioPacket], set[int]]:
        """lockstep: the references of ``agents`` for ``tick`` and the radio packets of
        ``radio_from``; the live ids still silent at the timeout."""
        ...

    def arrivals(self) -> tuple[list[Reference], list[RadioPacket]]:
        """realtime: the references and radio packets that arrived since the last call."""
        ...

    def pace(self, sim_t: float) -> None:
        """realtime: sleep until the wall clock reaches sim time ``sim_t`` [s]."""
        ...


@dataclass(frozen=True)
class TickView:
    """What one control tick looked like, for the recorder (arrays are the core's own: read
    them before the next tick). Positions [m] world frame, times [s] sim time."""

    t: float  # the end of the tick, when ``position`` holds
    position: np.ndarray  # (n, 3) true
    heading: np.ndarray  # (n,) true [rad]
    flying: np.ndarray  # (n,) bool: neither crashed nor landed
    control: list[str]  # (n,) who flies each UAV (Control values, or "crashed")
    believed: np.ndarray  # (n, 3) the GNSS fix each agent was sent this tick; NaN: none (outage)
    reference: np.ndarray  # (n, 3) the last reference each agent sent; NaN: none yet
    links: np.ndarray  # (m, 2) int (receiver, sender): whose packets each radio received this tick
    rays: np.ndarray | None  # UVDAR: (m, 2, 3) observer → where it believes the neighbour is
    ray_observers: np.ndarray | None  # (m,) int: the observer of each ray
    metrics: dict  # the tick's metrics row (zswarm.world.metrics.METRIC_COLUMNS)
    events: list[Event]  # what happened during the tick, each at its own sim time


def start_layout(n: int, spacing: float, jitter: float, heading: float | None, spread_deg: float, seed: int):
    """Seeded start: a near-square grid of ``spacing`` [m] with ±``jitter`` [m], centred on
    the origin, and headings within ±``spread_deg`` of a common direction [rad]."""
    rng = np.random.default_rng([seed, 1])
    xy = start_grid(n, spacing) + rng.uniform(-jitter, jitter, size=(n, 2))
    common = rng.uniform(-np.pi, np.pi) if heading is None else heading
    headings = common + np.radians(rng.uniform(-spread_deg, spread_deg, size=n))
    return xy, wrap_angle(headings)


class WorldCore:
    """The world of one resolved :class:`Scenario`; writes metrics.csv and trajectory.csv to ``out_dir``."""

    def __init__(self, sc: Scenario, out_dir: Path | None = None):
        self.sc = sc
        self.n = n = sc.agents
        self.seed = sc.seed
        ter, st = sc.terrain, sc.start
        seed_t, spacing, d_lim = ter.seed, st.spacing_m, sc.flocking.d_lim
        assert seed_t is not None and spacing is not None and d_lim is not None, "resolve() the scenario first"
        self.terrain: Terrain = generate_dunes(seed_t, ter.extent_m, ter.resolution_m, ter.dune_height_m)
        xy, headings = start_layout(n, spacing, st.jitter_m, st.heading_rad, st.heading_spread_deg, self.seed)
        self.control_dt = 1.0 / sc.control_hz
        self.substeps = max(1, int(round(self.control_dt / (1.0 / sc.physics_hz))))
        af = Airframe()
        # rest each UAV on the highest terrain under its footprint
        foot = np.array([[0, 0], [1, 1], [1, -1], [-1, 1], [-1, -1]]) * af.half_extents[0]
        ground = np.array([height_at(self.terrain, xy[i] + foot).max() for i in range(n)])
        starts = np.column_stack([xy, ground + af.half_extents[2] + 0.005])
        self.swarm = Swarm(
            self.terrain,
            starts,
            headings,
            airframe=af,
            limits=sc.tracker,
            dt=self.control_dt / self.substeps,
            avoidance=Avoidance(n, sc.tracker, sc.wifi.range_m, sc.wifi.loss, self.seed) if sc.tracker.avoidance else None,
        )
        self.takeoff_z = float(ground.max() + sc.takeoff_altitude_m)
        self.swarm.set_goals(slice(None), np.column_stack([xy, np.full(n, self.takeoff_z)]), headings)
        self.d_lim: float = d_lim
        # the parts, in the order of a tick
        self.phases = FlightPhases(self.takeoff_z, sc.hover_s, sc.takeoff_timeout_s, sc.duration_s)
        self.medium = Medium(n, sc.wifi, self.seed)
        self.sensors = OwnSensors(sc)
        self.uvdar = UvdarSensing(n, sc.uvdar, self.seed, self.substeps, self.control_dt)
        self.wind = Wind(sc.wind, self.seed)
        self.gust = np.zeros(3)  # fault: extra wind [m/s]
        self.faults = FaultSchedule(
            sc.world_faults(), FaultTargets(self.medium, self.sensors.outage, self.sensors.jump, self.uvdar.camera_ok, self.gust)
        )
        self.failsafe = Supervisor(n, sc.failsafe, self.takeoff_z, self.terrain)
        self.gate = ReferenceGate(
            self.terrain.extent_m,
            self.takeoff_z + sc.failsafe.ceiling_above_takeoff_m,
            lambda xy: height_at(self.terrain, xy),
        )
        self.log = RunLog(out_dir)
        self.radio_slots = sc.sensing == "gnss"  # agents put their state on the radio, in their slots
        self.radio_on = self.radio_slots and sc.comms == "medium"  # ... through the world's medium
        self.uvdar_on = sc.sensing == "uvdar"
        self.tick_count = 0
        self.events: list[Event] = []
        self.last_events: list[Event] = []  # the events of the last tick
        self._logged = 0  # events already written to metrics.csv
        self.silent_ticks = 0  # agent-ticks without a reference (lockstep)
        self.wall: dict[str, float] = defaultdict(float)  # wall time [s]: waiting_for_agents_s, physics_s
        self._waited = 0.0
        self.schedule = ControlSchedule(
            n, self.substeps, int(round(sc.control_hz / sc.radio_hz)), self.seed, aligned=sc.control_phases == "aligned"
        )
        # sensor sample → reference in effect, in physics steps (0: before the instant's own step)
        self.latency_steps = int(round(sc.control_latency_s * self.substeps * sc.control_hz))
        # lockstep: instants sent, not yet answered: (physics step their answers apply at, tick, agents, radio from)
        self._pending: deque[tuple[int, int, list[int], set[int]]] = deque()
        self._held: list[tuple[int, Reference | RadioPacket]] = []  # realtime: arrived, latency not yet passed
        self._rx: list[list[bytes]] = [[] for _ in range(n)]  # delivered records (rx_row), not yet handed to the agent
        self._heard = np.full((n, n), -np.inf)  # fix time of the newest packet i holds from j [s]
        self.ages = AgeHistogram()  # the age of every neighbour's data at every control instant
        self.arena = Arena(sc.arena.polygon_m)
        self.arena_exit: list[int] = []
        self.arena_exit_t: float | None = None  # when a UAV reached the border [s]
        self.arena_exit_edge: int | None = None  # which edge (corner k → k+1) it reached
        self.virtual = np.full(n, np.nan)  # the virtual heading each agent last moved along [rad]; NaN: none
        # for the recorder: what the agents were told and asked, and who heard whom
        self.believed = np.full((n, 3), np.nan)
        self.reference = np.full((n, 3), np.nan)
        self._links: list[tuple[int, int]] = []
        # UAVs flown from outside (the ROS 2 bridge): their agents still run and answer, but
        # the flight stack takes its reference from apply_command, at most once per control period
        self.external = np.zeros(n, dtype=bool)
        self.external[list(sc.external_control)] = True
        self._commanded_t = np.full(n, -np.inf)  # sim time of each UAV's last command taken [s]
        self.commands_applied = 0
        self.commands_rejected: dict[str, int] = defaultdict(int)
        # each agent's flocking instants, and those that failed: no reference taken by its next
        # instant (silent, late), or the one taken refused by the gate (controller health)
        self.flock_instants = np.zeros(n, dtype=np.int64)
        self.missed_instants = np.zeros(n, dtype=np.int64)
        self.refused_references = np.zeros(n, dtype=np.int64)
        self._flock_tick = np.full(n, -1, dtype=np.int64)  # the tick of each agent's last flocking instant (-1: none)
        self._heard_tick = np.full(n, -1, dtype=np.int64)  # the newest tick each agent's reference answered

    # -- time ---------------------------------------------------------------------------

    @property
    def t(self) -> float:
        """Sim time of the current tick [s]."""
        return self.tick_count * self.control_dt

    @property
    def phase(self) -> Phase:
        return self.phases.phase

    @property
    def done(self) -> bool:
        return self.phases.done(self.t)

    # -- one control tick -----------------------------------------------------------------

    def tick(self, link: AgentLink) -> dict:
        """One control tick through ``link``; returns the tick's metrics row."""
        t, k, sw = self.t, self.tick_count, self.swarm
        events = self.failsafe.observe_liveliness(t, link.alive())
        events += self.phases.advance(t, sw.state.position, sw.state.velocity, ~sw.crashed)
        events += self.faults.advance(t)
        events += self.failsafe.advance(t, self.phase, sw)
        self.events += events
        self.sensors.advance(k, self.control_dt)
        self._links = []
        t_tick = time.perf_counter()
        for step in range(self.substeps):
            g = k * self.substeps + step  # the physics step about to run, counted from t = 0
            if self.uvdar_on and self.uvdar.frame_due(g):
                self.uvdar.frame(sw, self.sensors.error)  # a camera frame (10 Hz)
            due = self.schedule.due(step)
            if due:
                self._control_instant(due, link, g)  # these agents sense and hear now, and start deciding
            if link.lockstep:
                self._collect(link, g)  # what the agents decided control_latency_s ago takes effect
            self._physics_step()
            if not link.lockstep:
                self._take_arrivals(link, g + 1)
        self.tick_count += 1
        self._check_arena()
        if self.done:
            self._collect(link, None)  # the last instants' answers: every frame sent is answered
        row = self._record()
        self.wall["physics_s"] += time.perf_counter() - t_tick - self._waited
        self.wall["waiting_for_agents_s"] += self._waited
        self._waited = 0.0
        return row

    def _check_arena(self) -> None:
        """A flying UAV at or beyond the arena's border ends the run (while flocking)."""
        if not self.arena.enabled or self.phase != Phase.FLOCK or self.phases.ended is not None:
            return
        sw = self.swarm
        out = ~self.arena.inside(sw.state.position[:, :2]) & ~sw.crashed & ~sw.landed
        if np.any(out):
            who = [int(i) for i in np.nonzero(out)[0]]
            self.arena_exit = who
            self.arena_exit_t = round(self.t, 6)
            self.arena_exit_edge = self.arena.nearest_edge(sw.state.position[who[0], :2])
            self.phases.end("arena", self.t)
            self.events.append(
                Event(self.t, EventKind.ARENA_BORDER, " and ".join(f"agent {i}" for i in who) + " reached the border")
            )

    def _control_instant(self, due: list[int], link: AgentLink, g: int) -> None:
        """The control instant of agents ``due``, before physics step ``g``: frames out; lockstep
        collects their answers ``latency_steps`` later."""
        k, sw = self.tick_count, self.swarm
        t_now = sw.t
        slots = [self.radio_slots and self.schedule.radio_slot(i, k) for i in due]
        frames = self.sensors.read(
            due, k, t_now, sw, [self.failsafe.phase_of(i, self.phase, bool(sw.crashed[i])) for i in due], slots
        )
        for f in frames:
            self.believed[f.agent] = f.position if f.fix_valid else np.nan
            self._count_instant(f)
        radio = self._radio_for(due, t_now) if self.radio_on else None
        link.send(frames, radio, self.uvdar.detections(due, k, t_now, sw) if self.uvdar_on else None)
        if link.lockstep:
            self._pending.append((g + self.latency_steps, k, due, {f.agent for f in frames if f.radio_slot and f.fix_valid}))

    def _count_instant(self, f: SensorFrame) -> None:
        """Count agent ``f.agent``'s flocking instant, and whether its last one went without a reference."""
        i = f.agent
        if self._flock_tick[i] >= 0 and self._heard_tick[i] < self._flock_tick[i]:
            self.missed_instants[i] += 1
        if f.phase == Phase.FLOCK and not self.external[i]:
            self._flock_tick[i] = f.tick
            self.flock_instants[i] += 1
        else:
            self._flock_tick[i] = -1

    def _collect(self, link: AgentLink, g: int | None) -> None:
        """lockstep: wait for the answers due before physics step ``g`` (``None``: all) and apply them."""
        while self._pending and (g is None or self._pending[0][0] <= g):
            _, k, due, radio_from = self._pending.popleft()
            t0 = time.perf_counter()
            refs, pkts, silent = link.replies(k, due, radio_from)
            self._waited += time.perf_counter() - t0
            self.silent_ticks += len(silent)
            for pkt in sorted(pkts, key=lambda p: p.sender):
                self.transmit(pkt)
            for ref in sorted(refs, key=lambda r: r.sender):
                self.apply_reference(ref)

    def _radio_for(self, due: list[int], t_now: float) -> list[RadioDelivery]:
        """What the radios of ``due`` received since their last instant (the medium delivers in sim time)."""
        for receiver, recs in self.medium.deliver(t_now).items():
            self._rx[receiver].extend(recs)
        out = []
        for i in due:
            rx = rx_records(self._rx[i])
            self._rx[i] = []
            if len(rx):
                np.maximum.at(self._heard[i], rx["sender"], rx["t"])
                self._links += [(i, int(j)) for j in np.unique(rx["sender"])]
            self.ages.add(t_now - np.delete(self._heard[i], i))
            out.append(RadioDelivery(i, self.tick_count, t_now, rx))
        return out

    def _take_arrivals(self, link: AgentLink, g: int) -> None:
        """realtime, after a physics step, before step ``g``: take what arrived whose latency has
        passed (hold the rest), keep pace with the wall clock."""
        refs, pkts = link.arrivals()
        ready = [m for at, m in self._held if at <= g]
        self._held = [(at, m) for at, m in self._held if at > g]
        for msg in [*pkts, *refs]:
            at = self._effect_step(msg)
            if at <= g:
                ready.append(msg)
            else:
                self._held.append((at, msg))
        for msg in ready:
            if isinstance(msg, Reference):
                self.apply_reference(msg)
            else:
                self.transmit(msg)
        link.pace(self.swarm.t)

    def _effect_step(self, msg: Reference | RadioPacket) -> int:
        """The physics step before which an agent's answer takes effect (its instant's step + the latency)."""
        if not self.latency_steps or not 0 <= msg.sender < self.n:
            return 0
        return msg.tick * self.substeps + int(self.schedule.control_step[msg.sender]) + self.latency_steps

    def _physics_step(self) -> None:
        sw = self.swarm
        sw.wind = self.wind.step(sw.dt) + self.gust
        # the ground only matters to UAVs that have not left it yet (airborne stays set)
        ground = None if sw.airborne.all() else height_at(self.terrain, sw.state.position[:, :2])
        for crash in sw.step(ground):
            who = " and ".join(f"agent {a}" for a in crash.agents)
            what = "each other" if crash.kind == "uav" else "the terrain"
            self.events.append(Event(crash.t, EventKind.CRASH, f"{who} hit {what}"))

    # -- inputs -----------------------------------------------------------------------

    def apply_reference(self, ref: Reference) -> bool:
        """Take a flight-stack reference; True if the flight stack now flies to it."""
        i = ref.sender
        self.failsafe.heard_from(i, self.swarm.t)  # the agent is there, whatever it asks
        self._heard_tick[i] = max(self._heard_tick[i], ref.tick)
        if self.external[i]:  # flown from outside: the agent is heard, its reference neither taken nor shown
            return False
        self.reference[i] = ref.position  # what it asked for, taken or not (for the recorder)
        self.virtual[i] = np.nan
        if self.phase != Phase.FLOCK or self.swarm.crashed[i] or not self.failsafe.flown_by_agent(i) or self.sensors.outage[i]:
            return False
        target = self.gate.target(ref, self.sensors.error[i])
        if target is None:
            self.refused_references[i] += 1
            return False
        self.swarm.set_goals(i, target, ref.heading)
        self.virtual[i] = ref.motion_heading
        return True

    def apply_commands(self, refs: Iterable[Reference]) -> int:
        """Take the commands from outside that arrived during one control period, in their
        order of arrival: for each UAV the latest wins; each earlier one is dropped and counted
        as ``superseded``. Returns how many were applied (:meth:`apply_command`)."""
        latest: dict[int, Reference] = {}
        for ref in refs:
            if ref.sender in latest:
                self.commands_rejected["superseded"] += 1
            latest[ref.sender] = ref
        return sum(self.apply_command(ref) for ref in latest.values())

    def apply_command(self, ref: Reference) -> bool:
        """Take a reference from outside the swarm (the ROS 2 bridge) for UAV ``ref.sender``,
        world frame [m, rad]: only for ``external_control`` UAVs while they fly and flock,
        at most one per control period, over the terrain; else dropped and counted by reason."""
        i, sw = ref.sender, self.swarm
        why = None
        if not 0 <= i < self.n or not self.external[i]:
            why = "not_external"
        elif self.phase != Phase.FLOCK or sw.crashed[i] or sw.landed[i] or not self.failsafe.flown_by_agent(i):
            why = "not_flown"
        elif sw.t - self._commanded_t[i] < self.control_dt - 1e-9:
            why = "rate"
        else:
            target = self.gate.target(ref, np.zeros(3))  # the truth's frame: no GNSS error to undo
            if target is None:
                why = "out_of_bounds"
        if why is not None:
            self.commands_rejected[why] += 1
            return False
        self._commanded_t[i] = sw.t
        sw.set_goals(i, target, ref.heading)
        self.reference[i] = ref.position
        self.commands_applied += 1
        return True

    def transmit(self, pkt: RadioPacket) -> None:
        """Put an agent's radio packet on the medium at the current sim time."""
        self.medium.transmit(pkt.sender, rx_row(pkt), self.swarm.t, self.swarm.state.position)

    # -- outputs ------------------------------------------------------------------------

    def _control_labels(self) -> list[str]:
        return ["crashed" if self.swarm.crashed[i] else str(c) for i, c in enumerate(self.failsafe.control)]

    def _record(self) -> dict:
        sw = self.swarm
        st = sw.state
        flying = ~sw.crashed & ~sw.landed
        agent_flown = flying & np.array([c in (Control.AGENT, Control.HOLD) for c in self.failsafe.control])
        clearance = st.position[:, 2] - height_at(self.terrain, st.position[:, :2])
        new = self.events[self._logged :]
        self._logged = len(self.events)
        self.last_events = new
        # a virtual heading counts while the agent flies the UAV; otherwise the velocity's
        agent = np.array([c == Control.AGENT for c in self.failsafe.control])
        virtual = np.where(agent, self.virtual, np.nan)
        return self.log.record(
            self.t,
            self.phase,
            st.position,
            st.velocity,
            st.heading,
            clearance,
            flying,
            agent_flown,
            int((~sw.crashed).sum()),
            self.d_lim,
            new,
            self._control_labels(),
            virtual,
            self.control_dt,
        )

    def view(self, metrics: dict) -> TickView:
        """The tick just done (its metrics row ``metrics``), for the recorder."""
        st, sw = self.swarm.state, self.swarm
        rays = owners = None
        if self.uvdar_on:
            rays, owners = self.uvdar.rays(sw)
        return TickView(
            t=self.t,
            position=st.position,
            heading=st.heading,
            flying=~sw.crashed & ~sw.landed,
            control=self._control_labels(),
            believed=self.believed,
            reference=self.reference,
            links=np.array(self._links, dtype=int).reshape(-1, 2),
            rays=rays,
            ray_observers=owners,
            metrics=metrics,
            events=self.last_events,
        )

    def truth(self, metrics: dict) -> Truth:
        """Every UAV's true state after the tick just done (its metrics row ``metrics``)."""
        sw = self.swarm
        st = np.zeros(self.n, dtype=TRUTH_DTYPE)
        st["position"] = sw.state.position
        st["quaternion"] = sw.quaternion
        st["velocity"] = sw.state.velocity
        st["angular_velocity"] = sw.angular_velocity
        st["flying"] = ~sw.crashed & ~sw.landed
        order = float(metrics.get("order", math.nan))
        return Truth(self.tick_count, self.t, order if math.isfinite(order) else math.nan, st)

    def final_frames(self) -> list[SensorFrame]:
        """The end-of-run frame for every agent (phase DONE): they may exit."""
        return self.sensors.done_frames(self.tick_count, self.t, self.swarm)

    def summary(
        self,
        wall_time_s: float,
        *,
        rejected_by_kind: dict[str, int] | None = None,
        wall_breakdown: bool = True,
        max_rss_mb: float = 0.0,
    ) -> Summary:
        """The world's summary of the run so far (``rejected_by_kind``: the node's decode rejects)."""
        acc = self.log.acc
        sc = self.sc
        last = acc.last or {}
        sim_time = self.t
        rejected = {
            **(rejected_by_kind or {}),
            "reference_out_of_bounds": self.gate.rejected,
            "reference_below_terrain": self.gate.below_terrain,
        }
        valid, why = acc.order_validity(self.t)
        c0, c1 = acc.centre_start, acc.centre_last
        moved = None if c0 is None or c1 is None else math.hypot(c1[0] - c0[0], c1[1] - c0[1])
        moving = acc.steady_state_order(self.t, acc.order_moving) if valid else None
        groups_final = int(last.get("groups", 0))
        turned = None if acc.heading_start is None else math.degrees(acc.heading_change_max)
        turn_rms = None if acc.heading_start is None else math.degrees(acc.heading_turn_rms)
        verdict = judge(moving, groups_final, moved, sc.flocking.d_des)
        gap = None if acc.last_positions is None else group_gap(acc.last_positions, self.d_lim)
        return Summary(
            order_steady_state_moving=rounded(moving),
            order_final_moving=rounded(last.get("order_moving", float("nan"))),
            order_start=rounded(acc.order_start),
            heading_change_max_deg=rounded(turned, 3),
            heading_turn_rms_deg=rounded(turn_rms, 3),
            heading_held=None if turn_rms is None else heading_held(turn_rms),
            flocked=verdict.flocked if acc.heading_start is not None else False,
            flocking_verdict=verdict.text if acc.heading_start is not None else "did not flock: the swarm never flocked",
            first_split_t_s=rounded(acc.first_split_t, 3),
            group_gap_m=rounded(gap, 3),
            group_link_m=rounded(self.d_lim, 3),
            agent_flock_instants=self.flock_instants.tolist(),
            agent_missed_instants=self.missed_instants.tolist(),
            agent_refused_references=self.refused_references.tolist(),
            order_steady_state_motion=rounded(acc.steady_state_order(self.t, acc.order_motion)) if valid else None,
            order_steady_state_velocity=rounded(acc.steady_state_order(self.t, acc.order_velocity)) if valid else None,
            order_final_motion=rounded(last.get("order_motion", float("nan"))),
            order_valid=valid,
            order_invalid_reason=why,
            flying_final=int(last.get("flying", 0)),
            centre_displacement_m=None if moved is None else rounded(moved, 3),
            centre_speed_mps=rounded(acc.window_mean(acc.centre_speed, self.t), 4),
            mean_nn_distance_m=rounded(acc.window_mean(acc.nn, self.t), 3),
            arena_exit_t_s=self.arena_exit_t,
            arena_exit_edge=self.arena_exit_edge,
            heading_law=_heading_law(sc),
            external_control=list(sc.external_control) or None,
            commands_applied=self.commands_applied if sc.external_control else None,
            commands_rejected=dict(self.commands_rejected) if sc.external_control else None,
            avoidance_climbs=None if self.swarm.avoidance is None else self.swarm.avoidance.climbs,
            agents=self.n,
            sensing=sc.sensing,
            mode=sc.resolved_mode,
            pace=sc.pace,
            duration_s=sc.duration_s,
            seed=self.seed,
            order_steady_state=rounded(acc.steady_state_order(self.t)) if valid else None,
            order_window_s=round(min(STEADY_WINDOW_S, self.phases.flight_time(self.t)), 3),
            ended_by=self.phases.ended[0] if self.phases.ended else ("duration" if self.done else "stopped"),
            arena_exit_agents=self.arena_exit,
            order_final=rounded(last.get("order", float("nan"))),
            groups_final=groups_final,
            min_pair_distance_m=rounded(acc.min_pair),
            collisions=len(self.swarm.crashes),
            crashed_agents=[int(i) for i in np.nonzero(self.swarm.crashed)[0]],
            min_terrain_clearance_m=rounded(acc.min_clearance),
            wall_time_s=round(wall_time_s, 3),
            real_time_factor=round(sim_time / wall_time_s, 3) if wall_time_s > 0 else None,
            sim_time_s=round(sim_time, 3),
            flight_time_s=round(self.phases.flight_time(self.t), 3),
            takeoff_time_s=None if self.phases.t_takeoff_end is None else round(self.phases.t_takeoff_end, 3),
            ticks=self.tick_count,
            landed_agents=[int(i) for i in np.nonzero(self.swarm.landed)[0]],
            references_clamped=self.gate.clamped,
            control_final={str(i): str(c) for i, c in enumerate(self.failsafe.control)},
            silent_agent_ticks=self.silent_ticks,
            **self.medium.stats(),
            neighbour_age_mean_s=self.ages.mean(),
            neighbour_age_p50_s=self.ages.percentile(50),
            neighbour_age_p90_s=self.ages.percentile(90),
            uvdar_detections=self.uvdar.seen,
            uvdar_id_swaps=self.uvdar.swapped,
            uvdar_reported=self.uvdar.reported,
            uvdar_phantoms=self.uvdar.phantoms,
            uvdar_detections_by_agent=[int(k) for k in self.uvdar.seen_by],
            events=[EventRecord(**e.as_dict()) for e in self.events],
            rejected_messages=sum(rejected.values()),
            rejected_by_kind=rejected,
            wall_breakdown_s={k: round(v, 3) for k, v in self.wall.items()} if wall_breakdown else {},
            world_max_rss_mb=max_rss_mb,
            complete=self.done,
            controller=sc.controller.name,
        )

    def close(self) -> None:
        self.log.close()
        self.swarm.close()
