"""All UAVs as arrays: PyBullet bodies + motors + flight stack, stepped together.

``Swarm.step()`` advances one physics step (default 10 ms): read every body's state,
run the tracker and the SE(3) controller for all UAVs at once, mix to rotor thrusts,
apply motor lag, apply forces, step Bullet, and record collisions. A crashed UAV's
motors stop and it is out of the flight for good.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from zswarm.config import TrackerParams
from zswarm.geometry import cos_sin, matvec_t
from zswarm.world.airframe import Airframe, motor_step, rotor_thrust, thrust_to_rpm
from zswarm.world.avoidance import Avoidance
from zswarm.world.bullet import Scene
from zswarm.world.flightstack import (
    _TAN_MAX_TILT,
    ConstrainedTracker,
    SE3Controller,
    SE3Gains,
    heading_of,
    quat_to_rot,
)
from zswarm.world.kernels import chosen_path, compiled, params, tracker_params
from zswarm.world.terrain import Terrain, height_at

#: the collision avoidance's compiled parts (Avoidance.update's names → world/kernels.py's)
_AVOIDANCE = {"step": "avoidance", "predict": "predict", "check": "check"}


@dataclass
class Crash:
    t: float  # sim time [s]
    agents: tuple[int, ...]
    kind: str  # "uav" (UAV–UAV) or "terrain"


@dataclass
class SwarmState:
    """Ground truth after the last step, all world frame."""

    position: np.ndarray  # (N, 3) [m]
    velocity: np.ndarray  # (N, 3) [m/s]
    heading: np.ndarray  # (N,) [rad]
    R: np.ndarray = field(repr=False)  # (N, 3, 3) body → world


class Swarm:
    def __init__(
        self,
        terrain: Terrain,
        starts: np.ndarray,
        headings: np.ndarray,
        airframe: Airframe | None = None,
        limits: TrackerParams | None = None,
        gains: SE3Gains | None = None,
        dt: float = 0.01,
        avoidance: Avoidance | None = None,
    ):
        self.af = airframe or Airframe()
        self.gains = gains or SE3Gains()
        self.dt = dt
        self.steps = 0
        starts = np.asarray(starts, dtype=float)
        self.scene = Scene(terrain, self.af, starts, headings, dt)
        self.terrain = terrain
        self.n = starts.shape[0]
        self.tracker = ConstrainedTracker(starts, np.asarray(headings, dtype=float), limits or TrackerParams())
        self.rpm = np.full((self.n, 4), self.af.rpm_min)
        self.controller = SE3Controller(self.n, self.af, self.gains, dt)
        self.avoidance = avoidance  # the MPC tracker's collision avoidance, or None (off)
        self.crashed = np.zeros(self.n, dtype=bool)
        #: landing: terrain contact ends the landing (motors off), it is not a crash
        self.landing = np.zeros(self.n, dtype=bool)
        self.landed = np.zeros(self.n, dtype=bool)
        #: airborne: the UAV has left the ground once; terrain contact after that is a crash
        self.airborne = np.zeros(self.n, dtype=bool)
        self.crashes: list[Crash] = []
        self.wind = np.zeros(3)  # mean wind [m/s], world frame
        #: the per-step path below the tracker: "numpy" (the reference) or "numba"
        #: (world/kernels.py, the same bits), from ZSWARM_WORLD_KERNELS
        self.kernels = chosen_path()
        numba = self.kernels == "numba"
        self._control = compiled("control") if numba else None
        self._track = compiled("track") if numba else None
        #: the state's split, rotation matrices and headings (kernels.split_state), and the
        #: avoidance's prediction, check and per-step part (_AVOIDANCE), or None: NumPy's
        self._split = compiled("state") if numba else None
        self._avoid = {name: compiled(k) for name, k in _AVOIDANCE.items()} if numba else None
        self._none = np.zeros(0)  # "no floor", "no slow-down" for the tracker kernel
        if self._control is not None:
            self._p = params(self.af, self.gains, dt, _TAN_MAX_TILT)
            self._inv = np.ascontiguousarray(self.af._inv_allocation, dtype=float)
            self._alloc_t = np.ascontiguousarray(self.af.allocation().T, dtype=float)
            self._rd_prev = np.zeros((self.n, 3, 3))
            self._force = np.zeros((self.n, 3))
            self._torque = np.zeros((self.n, 3))
            self._q = tracker_params(self.tracker.limits, dt)
        self.state = self._read()

    @property
    def t(self) -> float:
        """Sim time [s], counted in whole steps so tick boundaries are exact."""
        return self.steps * self.dt

    def _read(self) -> SwarmState:
        raw = self.scene.read()  # (N, 13): every body's state in one pass over Bullet's calls
        if self._split is not None:
            pos, quat, vel, omega, R, heading = self._split(raw)
        else:
            pos, quat, vel, omega = raw[:, 0:3].copy(), raw[:, 3:7].copy(), raw[:, 7:10].copy(), raw[:, 10:13].copy()
            R = quat_to_rot(quat)
            heading = heading_of(R)
        self._omega_world = omega
        self.quaternion = quat  # (N, 4) x, y, z, w: the ground truth's orientation, as Bullet has it
        return SwarmState(pos, vel, heading, R)

    def set_goals(self, index, positions, headings) -> None:
        """New flight-stack references for UAVs ``index``: positions [m], headings [rad]."""
        self.tracker.set_goal(index, positions, headings)

    def step(self, ground_height: np.ndarray | None = None) -> list[Crash]:
        """One physics step. ``ground_height`` (N,) [m] marks UAVs > 0.5 m above it airborne."""
        s = self.state
        if self.avoidance is not None:
            # a landing UAV's MPC tracker is not in charge: it neither publishes nor avoids
            self.avoidance.update(
                self.t, self.dt, self.tracker, self.airborne & ~self.crashed & ~self.landed & ~self.landing, self._avoid
            )
        if self._track is not None and self.tracker.limits.response == "mpc":
            self._compiled_track()
        else:
            self.tracker.step(self.dt)
        tr = self.tracker
        powered = ~self.crashed & ~self.landed
        if self._control is not None:
            self._compiled_step(s, powered)
        else:
            omega_body = matvec_t(s.R, self._omega_world)  # no BLAS: see zswarm.geometry
            wrench = self.controller(s.position, s.velocity, s.R, omega_body, tr.p, tr.v, tr.a, tr.heading)
            f_cmd = self.af.mix(wrench)
            self.rpm = motor_step(self.rpm, thrust_to_rpm(f_cmd, self.af), self.dt, self.af)
            thrust = rotor_thrust(self.rpm, self.af)
            self.scene.apply(s.position, s.R, thrust, s.velocity - self.wind, powered)
        self.scene.step()
        self.steps += 1
        self.state = self._read()
        if self.crashed.any():
            self._rest_wrecks()
        if ground_height is not None:
            self.airborne |= (self.state.position[:, 2] - ground_height) > 0.5
        return self._check_contacts()

    def _rest_wrecks(self) -> None:
        """A wreck whose centre went below the terrain comes to rest on it. A crashed UAV falls
        unpowered, from 10 m at ≈ 14 m/s, 14 cm a step, and Bullet's heightfield (triangles
        with no thickness, no continuous collision) let it through: it fell for ever. Only
        crashed UAVs are moved, so a flight without a crash is the same bits."""
        idx = np.flatnonzero(self.crashed)
        pos = self.state.position[idx]
        ground = height_at(self.terrain, pos[:, :2])
        under = pos[:, 2] < ground
        if not under.any():
            return
        for i, xy, g in zip(idx[under], pos[under, :2], ground[under], strict=True):
            self.scene.place(int(i), (xy[0], xy[1], g + self.af.half_extents[2]))
        self.state = self._read()

    def _compiled_track(self) -> None:
        """The MPC-like tracker's whole step in one compiled call (world/kernels.py
        ``track_step``): the floor, the slow-down, the cascades and the heading's wraps."""
        tr = self.tracker
        none = self._none
        assert self._track is not None
        tr.p, tr.v, tr.a, tr.heading_rate, tr.heading_accel, tr.heading = self._track(
            tr.goal,
            none if tr.z_floor is None else tr.z_floor,
            none if tr.speed_scale is None else tr.speed_scale,
            tr.goal_heading,
            tr.heading,
            tr.p,
            tr.v,
            tr.a,
            tr.heading_rate,
            tr.heading_accel,
            float(tr.limits.speed_mps),
            self._q,
        )

    def _compiled_step(self, s: SwarmState, powered: np.ndarray) -> None:
        """The controller, mixer, motors and forces in one compiled call (world/kernels.py)."""
        c, tr = self.controller, self.tracker
        rpm = np.ascontiguousarray(self.rpm, dtype=float)
        assert self._control is not None
        self._control(
            s.position,
            s.velocity,
            s.R,
            self._omega_world,
            tr.p,
            tr.v,
            tr.a,
            *cos_sin(tr.heading),
            powered,
            np.asarray(self.wind, dtype=float),
            c.z_integral,
            c.xy_integral,
            c.omega_d,
            self._rd_prev,
            c._R_d_prev is not None,
            rpm,
            self._force,
            self._torque,
            self._p,
            self._inv,
            self._alloc_t,
        )
        self.rpm = rpm
        c._R_d_prev = self._rd_prev
        self.scene.push(self._force, self._torque, s.position, powered)

    def _check_contacts(self) -> list[Crash]:
        pairs, ground = self.scene.contacts()
        new = []
        for i, j in pairs:
            if not (self.crashed[i] and self.crashed[j]):
                new.append(Crash(self.t, (i, j), "uav"))
                self.crashed[[i, j]] = True
        for i in ground:
            if self.landing[i]:
                self.landed[i] = True
                self.landing[i] = False
                self.airborne[i] = False
            elif self.airborne[i] and not self.crashed[i] and not self.landed[i]:
                new.append(Crash(self.t, (i,), "terrain"))
                self.crashed[i] = True
        self.crashes.extend(new)
        return new

    @property
    def angular_velocity(self) -> np.ndarray:
        """(N, 3) [rad/s], world frame, after the last step."""
        return self._omega_world

    def rearm(self, i: int) -> None:
        """Motors back on for a landed UAV: it takes off from where it is."""
        self.landed[i] = False
        self.landing[i] = False
        self.airborne[i] = False
        self.tracker.reset(i, self.state.position[i], self.state.heading[i])

    def close(self) -> None:
        self.scene.close()
