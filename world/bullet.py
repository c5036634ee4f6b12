"""The PyBullet scene: the terrain body and one rigid body per quadrotor.

PyBullet runs in DIRECT mode (no GUI). The rotors' thrusts and reaction torques, summed
into one force and one torque at the centre of mass, and the linear drag are applied each
step. State reads are two calls per body and force writes one or two (PyBullet has no
batch API for them: :meth:`Scene.read`, :meth:`Scene.push`); everything between them is
numpy, or compiled (world/kernels.py), over all UAVs.
"""

from __future__ import annotations

import numpy as np
import pybullet as p

from zswarm.geometry import matvec
from zswarm.world.airframe import Airframe
from zswarm.world.terrain import Terrain


class Scene:
    """Terrain + N quadrotors. ``dt``: physics step [s] (100 Hz by default)."""

    def __init__(self, terrain: Terrain, airframe: Airframe, starts: np.ndarray, headings, dt: float = 0.01):
        self.af = airframe
        self.dt = dt
        self.cid = p.connect(p.DIRECT)
        p.setGravity(0, 0, -9.81, physicsClientId=self.cid)
        p.setTimeStep(dt, physicsClientId=self.cid)
        h = terrain.heights
        n = terrain.size
        shape = p.createCollisionShape(
            p.GEOM_HEIGHTFIELD,
            meshScale=[terrain.resolution, terrain.resolution, 1.0],
            heightfieldData=h.ravel().tolist(),
            numHeightfieldRows=n,
            numHeightfieldColumns=n,
            physicsClientId=self.cid,
        )
        # Bullet centres a heightfield on its height range: shift it back to true heights.
        self.terrain_id = p.createMultiBody(0, shape, basePosition=[0, 0, (h.max() + h.min()) / 2], physicsClientId=self.cid)
        box = p.createCollisionShape(p.GEOM_BOX, halfExtents=list(airframe.half_extents), physicsClientId=self.cid)
        self.ids: list[int] = []
        for pos, yaw in zip(np.asarray(starts, dtype=float), np.asarray(headings, dtype=float)):
            body = p.createMultiBody(
                airframe.mass,
                box,
                basePosition=pos.tolist(),
                baseOrientation=p.getQuaternionFromEuler([0, 0, float(yaw)]),
                physicsClientId=self.cid,
            )
            p.changeDynamics(
                body,
                -1,
                localInertiaDiagonal=list(airframe.inertia),
                linearDamping=0.0,
                angularDamping=0.0,
                physicsClientId=self.cid,
            )
            self.ids.append(body)
        self._index = {b: i for i, b in enumerate(self.ids)}
        self._allocation_T = airframe.allocation().T  # rotor thrusts (·, 4) @ this = (T, Mx, My, Mz)

    @property
    def n(self) -> int:
        return len(self.ids)

    def read(self) -> np.ndarray:
        """Every body's state as one new array (N, 13): position [m], quaternion (x, y, z, w),
        velocity [m/s], world rates [rad/s]. Two Bullet calls per body — PyBullet has no call
        that reads several bodies (``getLinkStates`` reads the links of one body) nor one that
        reads a base's pose and velocity together —, each body's row filled from them at once."""
        cid, out = self.cid, np.empty((len(self.ids), 13))
        pose, twist = p.getBasePositionAndOrientation, p.getBaseVelocity
        for i, b in enumerate(self.ids):
            x, q = pose(b, cid)
            v, w = twist(b, cid)
            out[i] = x + q + v + w
        return out

    def state(self):
        """(positions (N,3) [m], quaternions (N,4) xyzw, velocities (N,3) [m/s], world rates (N,3) [rad/s])."""
        raw = self.read()
        return raw[:, 0:3].copy(), raw[:, 3:7].copy(), raw[:, 7:10].copy(), raw[:, 10:13].copy()

    def apply(self, pos, R, thrusts, air_velocity, powered) -> None:
        """Apply rotor thrusts (N,4) [N], yaw torque and drag for one step; unpowered UAVs get drag only.

        Four rotor forces along the body z axis at the rotor positions and the rotors'
        reaction torque are exactly one force and one torque at the centre of mass (a
        rigid body): F = R·(0, 0, ΣT) + drag, τ = R·(Σ y·T, −Σ x·T, −Σ spin·k·T) — the
        airframe's allocation matrix. Two Bullet calls per UAV instead of six."""
        af = self.af
        # (N, 4): T, Mx, My, Mz, the rotors summed in order (no BLAS: see zswarm.geometry)
        thrusts = np.asarray(thrusts, dtype=float)
        A = self._allocation_T
        wrench = thrusts[:, 0:1] * A[0]
        for r in range(1, A.shape[0]):
            wrench = wrench + thrusts[:, r : r + 1] * A[r]
        on = np.asarray(powered, dtype=bool)
        force = -af.drag * np.asarray(air_velocity, dtype=float)
        force[on] += R[on, :, 2] * wrench[on, :1]
        torque = matvec(R, wrench[:, 1:]) * on[:, None]
        self.push(force, torque, pos, on)

    def push(self, force, torque, pos, on) -> None:
        """One force (N, 3) [N] at each body's position (N, 3) [m] and, where ``on`` (N,), one
        torque (N, 3) [N·m], world frame: the Bullet calls of :meth:`apply`."""
        force_l, torque_l, pos_l, on_l = force.tolist(), torque.tolist(), pos.tolist(), np.asarray(on).tolist()
        cid, world = self.cid, p.WORLD_FRAME
        push_force, push_torque = p.applyExternalForce, p.applyExternalTorque
        # the fewest calls the model allows: a single force's torque about the centre of mass
        # is perpendicular to it, so the rotors' yaw torque (along the thrust) needs its own
        for i, b in enumerate(self.ids):
            push_force(b, -1, force_l[i], pos_l[i], world, cid)
            if on_l[i]:
                push_torque(b, -1, torque_l[i], world, cid)

    def step(self) -> None:
        p.stepSimulation(physicsClientId=self.cid)

    def place(self, i: int, position) -> None:
        """Put body ``i`` at ``position`` (3,) [m], its orientation kept, at rest."""
        b = self.ids[i]
        _, quat = p.getBasePositionAndOrientation(b, physicsClientId=self.cid)
        p.resetBasePositionAndOrientation(b, [float(v) for v in position], quat, physicsClientId=self.cid)
        p.resetBaseVelocity(b, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], physicsClientId=self.cid)

    def contacts(self):
        """Contacts this step: (UAV–UAV pairs as (i, j) with i < j, UAVs touching the terrain)."""
        pairs, ground = set(), set()
        for c in p.getContactPoints(physicsClientId=self.cid):
            a, b = c[1], c[2]
            ia, ib = self._index.get(a), self._index.get(b)
            if ia is not None and ib is not None:
                pairs.add((min(ia, ib), max(ia, ib)))
            elif ia is not None and b == self.terrain_id:
                ground.add(ia)
            elif ib is not None and a == self.terrain_id:
                ground.add(ib)
        return sorted(pairs), sorted(ground)

    def rangefinder(self, pos: np.ndarray, max_range: float) -> np.ndarray:
        """Downward ray cast from just under each body: distance [m] from the body's centre
        to the first hit, or ``max_range`` when nothing is within it."""
        below = self.af.half_extents[2] + 0.01
        start = pos.copy()
        start[:, 2] -= below
        end = start.copy()
        end[:, 2] -= max(max_range - below, 0.0)
        hits = p.rayTestBatch(start.tolist(), end.tolist(), physicsClientId=self.cid)
        return np.array([below + h[2] * (max_range - below) if h[0] >= 0 else max_range for h in hits])

    def line_of_sight(self, pos: np.ndarray, pairs: np.ndarray) -> np.ndarray:
        """For (m, 2) index pairs (i, j): True where the ray from UAV i's centre to UAV j's
        centre first hits UAV j (terrain and other UAVs occlude). Batches of 16,384 rays."""
        out = np.zeros(len(pairs), dtype=bool)
        for start in range(0, len(pairs), 16384):
            chunk = pairs[start : start + 16384]
            hits = p.rayTestBatch(pos[chunk[:, 0]].tolist(), pos[chunk[:, 1]].tolist(), physicsClientId=self.cid)
            target = np.array([self.ids[j] for j in chunk[:, 1]])
            first = np.array([h[0] for h in hits])
            out[start : start + len(chunk)] = (first == target) | (first < 0)
        return out

    def close(self) -> None:
        if p.isConnected(self.cid):
            p.disconnect(self.cid)
