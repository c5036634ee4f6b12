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

The core is a thin orchestrator; each stage of the tick is a part that owns its state and
its step: :class:`~zswarm.world.phases.FlightPhases`, :class:`~zswarm.world.faults.FaultSchedule`,
:class:`~zswarm.world.failsafe.Supervisor`, :class:`~zswarm.world.sensing.OwnSensors` and
:class:`~zswarm.world.sensing.UvdarSensing`, the :class:`~zswarm.world.exchange.Exchange`
(control instants out, answers in after their latency) with the
:class:`~zswarm.sensors.medium.Medium`, the :class:`~zswarm.world.intake.Intake` (admission of
references and outside commands through the :class:`~zswarm.world.references.ReferenceGate`),
the :class:`~zswarm.world.swarm.Swarm` (bodies and flight stack) with the wind, the arena's
:class:`~zswarm.world.arena.Border`, the :class:`~zswarm.world.runlog.RunLog` (metrics and
records), :mod:`zswarm.world.outputs` (the recorder's view, the truth, the last frames) and
:func:`zswarm.world.summary.build_summary`.

The agents are reached through an :class:`AgentLink`, which the world node implements
over Zenoh (lockstep or realtime) and ``zswarm.launch.inprocess`` with agents' brains in
the same process. The core never touches the network.
"""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Protocol

import numpy as np

from zswarm import seeds
from zswarm.config import Scenario
from zswarm.geometry import start_grid, wrap_angle
from zswarm.records import EventRecord, Summary
from zswarm.sensors.medium import Medium
from zswarm.wire.messages import (
    Detections,
    Phase,
    RadioDelivery,
    RadioPacket,
    Reference,
    SensorFrame,
    Truth,
)
from zswarm.world import outputs
from zswarm.world.airframe import Airframe
from zswarm.world.arena import Arena, Border
from zswarm.world.avoidance import Avoidance
from zswarm.world.events import Event, EventKind
from zswarm.world.exchange import Exchange
from zswarm.world.failsafe import Control, Supervisor
from zswarm.world.faults import FaultSchedule, FaultTargets
from zswarm.world.intake import Intake
from zswarm.world.outputs import TickView
from zswarm.world.phases import FlightPhases
from zswarm.world.references import ReferenceGate
from zswarm.world.runlog import RunLog
from zswarm.world.schedule import ControlSchedule
from zswarm.world.sensing import OwnSensors, UvdarSensing
from zswarm.world.summary import Flight, build_summary, ids_where
from zswarm.world.swarm import Swarm
from zswarm.world.terrain import Terrain, generate_dunes, height_at
from zswarm.world.wind import Wind

__all__ = ["AgentLink", "TickView", "WorldCore", "start_layout"]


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

    def send(self, frames: Sequence[SensorFrame], radio: list[RadioDelivery] | None, detections: list[Detections] | None) -> None:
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


def start_layout(n: int, spacing: float, jitter: float, heading: float | None, spread_deg: float, seed: int):
    """Seeded start: a near-square grid of ``spacing`` [m] with ±``jitter`` [m], centred on
    the origin, and headings within ±``spread_deg`` of a common direction [rad]."""
    rng = np.random.default_rng([seed, seeds.START])
    xy = start_grid(n, spacing) + rng.uniform(-jitter, jitter, size=(n, 2))
    common = rng.uniform(-np.pi, np.pi) if heading is None else heading
    headings = common + np.radians(rng.uniform(-spread_deg, spread_deg, size=n))
    return xy, wrap_angle(headings)


def _starts(sc: Scenario, terrain: Terrain, af: Airframe):
    """Where each UAV rests before take-off (on the highest terrain under its footprint) and
    its heading: (n, 3) [m], (n,) [rad], and the ground under each (n,) [m]."""
    st = sc.start
    assert st.spacing_m is not None, "resolve() the scenario first"
    xy, headings = start_layout(sc.agents, st.spacing_m, st.jitter_m, st.heading_rad, st.heading_spread_deg, sc.seed)
    foot = np.array([[0, 0], [1, 1], [1, -1], [-1, 1], [-1, -1]]) * af.half_extents[0]
    ground = np.array([height_at(terrain, xy[i] + foot).max() for i in range(sc.agents)])
    return np.column_stack([xy, ground + af.half_extents[2] + 0.005]), headings, ground


class WorldCore:
    """The world of one resolved :class:`Scenario`; writes metrics.csv and trajectory.csv to
    ``out_dir``. A thin orchestrator: each stage of :meth:`tick` is a part of its own (the
    module's docstring)."""

    def __init__(self, sc: Scenario, out_dir: Path | None = None):
        self.sc = sc
        self.n = n = sc.agents
        self.seed = sc.seed
        ter, d_lim = sc.terrain, sc.flocking.d_lim
        assert ter.seed is not None and d_lim is not None, "resolve() the scenario first"
        self.terrain: Terrain = generate_dunes(ter.seed, ter.extent_m, ter.resolution_m, ter.dune_height_m)
        self.control_dt = 1.0 / sc.control_hz  # [s]
        self.substeps = max(1, int(round(self.control_dt / (1.0 / sc.physics_hz))))  # physics steps per tick
        af = Airframe()
        starts, headings, ground = _starts(sc, self.terrain, af)
        avoidance = Avoidance(n, sc.tracker, sc.wifi.range_m, sc.wifi.loss, self.seed) if sc.tracker.avoidance else None
        dt = self.control_dt / self.substeps
        self.swarm = Swarm(self.terrain, starts, headings, airframe=af, limits=sc.tracker, dt=dt, avoidance=avoidance)
        self.takeoff_z = float(ground.max() + sc.takeoff_altitude_m)  # [m]
        self.swarm.set_goals(slice(None), np.column_stack([starts[:, :2], np.full(n, self.takeoff_z)]), headings)
        self.d_lim: float = d_lim  # [m]
        self._parts(sc)
        self.log = RunLog(out_dir)
        self.tick_count = 0
        self.events: list[Event] = []
        self.last_events: list[Event] = []  # the events of the last tick
        self._logged = 0  # events already written to metrics.csv
        self.wall: dict[str, float] = defaultdict(float)  # wall time [s]: waiting_for_agents_s, physics_s
        self.schedule = ControlSchedule(
            n, self.substeps, int(round(sc.control_hz / sc.radio_hz)), self.seed, aligned=sc.control_phases == "aligned"
        )
        # sensor sample → reference in effect, in physics steps (0: before the instant's own step)
        self.latency_steps = int(round(sc.control_latency_s * self.substeps * sc.control_hz))
        self.border = Border(Arena(sc.arena.polygon_m))
        self.intake = Intake(
            n, self.control_dt, sc.external_control, self.swarm, self.gate, self.failsafe, self.sensors, self.medium,
            lambda: self.phase,
        )  # fmt: skip
        radio_slots = sc.sensing == "gnss"  # agents put their state on the radio, in their slots
        self.uvdar_on = sc.sensing == "uvdar"
        self.exchange = Exchange(
            n,
            self.substeps,
            self.latency_steps,
            self.schedule,
            (radio_slots, radio_slots and sc.comms == "medium", self.uvdar_on),  # ... through the world's medium
            (self.swarm, self.sensors, self.uvdar, self.medium, self.failsafe, self.intake),
            lambda: self.phase,
            (lambda ref: self.apply_reference(ref), lambda pkt: self.transmit(pkt)),
        )

    def _parts(self, sc: Scenario) -> None:
        """The parts a tick runs, in its order (each seeded from the run's seed)."""
        n = self.n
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

    @property
    def reference(self) -> np.ndarray:
        """(n, 3) the last reference each agent (or the outside) sent [m]; NaN: none yet."""
        return self.intake.reference

    # -- one control tick -----------------------------------------------------------------

    def tick(self, link: AgentLink) -> dict:
        """One control tick through ``link``; returns the tick's metrics row."""
        t, k, sw, ex = self.t, self.tick_count, self.swarm, self.exchange
        events = self.failsafe.observe_liveliness(t, link.alive())
        events += self.phases.advance(t, sw.state.position, sw.state.velocity, ~sw.crashed)
        events += self.faults.advance(t)
        events += self.failsafe.advance(t, self.phase, sw)
        self.events += events
        self.sensors.advance(k, self.control_dt)
        ex.links = []
        t_tick = time.perf_counter()
        for step in range(self.substeps):
            g = k * self.substeps + step  # the physics step about to run, counted from t = 0
            if self.uvdar_on and self.uvdar.frame_due(g):
                self.uvdar.frame(sw, self.sensors.error)  # a camera frame (10 Hz)
            due = self.schedule.due(step)
            if due:
                ex.instant(due, link, k, g)  # these agents sense and hear now, and start deciding
            if link.lockstep:
                ex.collect(link, g)  # what the agents decided control_latency_s ago takes effect
            self._physics_step()
            if not link.lockstep:
                ex.take_arrivals(link, g + 1)
        self.tick_count += 1
        self._check_arena()
        if self.done:
            ex.collect(link, None)  # the last instants' answers: every frame sent is answered
        row = self._record()
        self.wall["physics_s"] += time.perf_counter() - t_tick - ex.waited
        self.wall["waiting_for_agents_s"] += ex.waited
        ex.waited = 0.0
        return row

    def _check_arena(self) -> None:
        """A flying UAV at or beyond the arena's border ends the run (while flocking)."""
        if self.phase != Phase.FLOCK or self.phases.ended is not None:
            return
        sw = self.swarm
        who = self.border.check(self.t, sw.state.position, ~sw.crashed & ~sw.landed)
        if who:
            self.phases.end("arena", self.t)
            self.events.append(
                Event(self.t, EventKind.ARENA_BORDER, " and ".join(f"agent {i}" for i in who) + " reached the border")
            )

    def _physics_step(self) -> None:
        sw = self.swarm
        sw.wind = self.wind.step(sw.dt) + self.gust
        # the ground only matters to UAVs that have not left it yet (airborne stays set)
        ground = None if sw.airborne.all() else height_at(self.terrain, sw.state.position[:, :2])
        for crash in sw.step(ground):
            who = " and ".join(f"agent {a}" for a in crash.agents)
            what = "each other" if crash.kind == "uav" else "the terrain"
            self.events.append(Event(crash.t, EventKind.CRASH, f"{who} hit {what}"))

    # -- inputs (world/intake.py) ---------------------------------------------------------

    def apply_reference(self, ref: Reference) -> bool:
        """Take a flight-stack reference; True if the flight stack now flies to it."""
        return self.intake.apply_reference(ref)

    def apply_commands(self, refs: Iterable[Reference]) -> int:
        """Take the commands from outside of one control period (:meth:`Intake.apply_commands`)."""
        return self.intake.apply_commands(refs)

    def apply_command(self, ref: Reference) -> bool:
        """Take a reference from outside the swarm for UAV ``ref.sender`` (:meth:`Intake.apply_command`)."""
        return self.intake.apply_command(ref)

    def transmit(self, pkt: RadioPacket) -> None:
        """Put an agent's radio packet on the medium at the current sim time."""
        self.intake.transmit(pkt)

    # -- outputs (world/outputs.py, world/summary.py) -------------------------------------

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
        virtual = np.where(agent, self.intake.virtual, np.nan)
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
            outputs.control_labels(sw, self.failsafe),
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
            control=outputs.control_labels(sw, self.failsafe),
            believed=self.exchange.believed,
            reference=self.intake.reference,
            links=np.array(self.exchange.links, dtype=int).reshape(-1, 2),
            rays=rays,
            ray_observers=owners,
            metrics=metrics,
            events=self.last_events,
        )

    def truth(self, metrics: dict) -> Truth:
        """Every UAV's true state after the tick just done (its metrics row ``metrics``)."""
        return outputs.truth(self.swarm, self.tick_count, self.t, metrics)

    def final_frames(self) -> Sequence[SensorFrame]:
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
        """The world's summary of the run so far (``rejected_by_kind``: the node's decode rejects;
        built by :func:`zswarm.world.summary.build_summary`)."""
        return build_summary(
            self.sc,
            self.flight(),
            wall_time_s=wall_time_s,
            rejected_by_kind=rejected_by_kind,
            wall_breakdown=wall_breakdown,
            max_rss_mb=max_rss_mb,
            kernels=self.swarm.kernels,
        )

    def flight(self) -> Flight:
        """What the world measured so far, for the summary."""
        sw, uv, ex = self.swarm, self.uvdar, self.exchange
        return Flight(
            t=self.t,
            ticks=self.tick_count,
            done=self.done,
            ended=self.phases.ended,
            flight_time_s=self.phases.flight_time(self.t),
            takeoff_end_t=self.phases.t_takeoff_end,
            acc=self.log.acc,
            d_lim=self.d_lim,
            flock_instants=self.exchange.flock_instants.tolist(),
            missed_instants=self.exchange.missed_instants.tolist(),
            refused_references=self.intake.refused_references.tolist(),
            gate={"rejected": self.gate.rejected, "below_terrain": self.gate.below_terrain, "clamped": self.gate.clamped},
            arena_exit_agents=self.border.exit_agents,
            arena_exit_t=self.border.exit_t,
            arena_exit_edge=self.border.exit_edge,
            commands_applied=self.intake.commands_applied,
            commands_rejected=dict(self.intake.commands_rejected),
            avoidance_climbs=None if sw.avoidance is None else sw.avoidance.climbs,
            collisions=len(sw.crashes),
            crashed=ids_where(sw.crashed),
            landed=ids_where(sw.landed),
            control_final={str(i): str(c) for i, c in enumerate(self.failsafe.control)},
            silent_ticks=self.exchange.silent_ticks,
            radio=self.medium.stats(),
            ages=(ex.ages.mean(), ex.ages.percentile(50), ex.ages.percentile(90)),
            uvdar={
                "detections": uv.seen,
                "id_swaps": uv.swapped,
                "reported": uv.reported,
                "phantoms": uv.phantoms,
                "detections_by_agent": [int(k) for k in uv.seen_by],
            },
            events=[EventRecord(**e.as_dict()) for e in self.events],
            wall=dict(self.wall),
        )

    def close(self) -> None:
        self.log.close()
        self.swarm.close()
