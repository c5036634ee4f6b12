"""The emulated flight stack on real PyBullet bodies: hover, steps, limits, collisions."""

import msgspec
import numpy as np
import pytest

from zswarm.config import TrackerParams
from zswarm.world.airframe import Airframe
from zswarm.world.flightstack import ConstrainedTracker
from zswarm.world.swarm import Swarm
from zswarm.world.terrain import generate_dunes

FLAT = generate_dunes(1, extent_m=60, resolution=1.0, max_height=0.0)


def _fly(swarm, seconds, record=True):
    out = []
    for _ in range(int(round(seconds / swarm.dt))):
        swarm.step(np.zeros(swarm.n))
        if record:
            out.append((swarm.state.position.copy(), swarm.state.velocity.copy(), swarm.state.heading.copy()))
    return out


@pytest.fixture
def hovering():
    starts = np.array([[0.0, 0.0, 5.0], [10.0, 0.0, 5.0]])
    sw = Swarm(FLAT, starts, np.array([0.0, 1.0]))
    sw.rpm[:] = np.sqrt(Airframe().mass * 9.81 / 4 / Airframe().kf)  # spun up, as in flight
    yield sw
    sw.close()


@pytest.mark.integration
def test_hover_holds_altitude_within_10_cm(hovering):
    trace = _fly(hovering, 20.0)
    z = np.array([pos[:, 2] for pos, _, _ in trace])
    assert np.abs(z - 5.0).max() < 0.1
    xy = np.array([pos[:, :2] for pos, _, _ in trace])
    assert np.abs(xy[-1] - [[0, 0], [10, 0]]).max() < 0.05
    assert hovering.crashes == []


@pytest.mark.integration
def test_5_m_step_settles_without_overshoot_and_respects_the_speed_limit(hovering):
    lim = hovering.tracker.limits
    hovering.set_goals(slice(None), np.array([[0.0, 0.0, 10.0], [15.0, 0.0, 5.0]]), np.array([0.0, 1.0]))
    trace = _fly(hovering, 15.0)
    z = np.array([pos[0, 2] for pos, _, _ in trace])
    x = np.array([pos[1, 0] for pos, _, _ in trace])
    t = np.arange(1, len(trace) + 1) * hovering.dt
    for series, start, goal in ((z, 5.0, 10.0), (x, 10.0, 15.0)):
        step = goal - start
        overshoot = (series.max() - goal) / step
        assert overshoot <= 0.20
        outside = np.nonzero(np.abs(series - goal) > 0.05 * step)[0]  # settled: within 5 %
        assert t[outside[-1]] <= 10.0
    vz = np.array([vel[0, 2] for _, vel, _ in trace])
    vx = np.array([np.linalg.norm(vel[1, :2]) for _, vel, _ in trace])
    assert vz.max() <= 1.1 * lim.vertical_speed_mps and vx.max() <= 1.1 * lim.speed_mps
    assert vz.max() > 0.8 * lim.vertical_speed_mps  # it did use the speed it was allowed


def test_heading_reference_is_tracked(hovering):
    hovering.set_goals(slice(None), hovering.state.position.copy(), np.array([2.0, -2.5]))
    trace = _fly(hovering, 8.0)
    heading = trace[-1][2]
    assert heading == pytest.approx([2.0, -2.5], abs=0.02)
    assert np.abs(np.array([pos[:, 2] for pos, _, _ in trace]) - 5.0).max() < 0.1


@pytest.mark.integration
def test_take_off_from_the_ground_and_uav_collision_is_recorded():
    af = Airframe()
    starts = np.array([[0.0, 0.0, af.half_extents[2] + 0.005], [3.0, 0.0, af.half_extents[2] + 0.005]])
    sw = Swarm(FLAT, starts, np.zeros(2), airframe=af)
    try:
        sw.set_goals(slice(None), np.array([[0.0, 0.0, 5.0], [3.0, 0.0, 5.0]]), np.zeros(2))
        _fly(sw, 8.0, record=False)
        assert np.all(np.abs(sw.state.position[:, 2] - 5.0) < 0.1) and sw.crashes == []
        assert sw.airborne.all()
        # fly them into each other
        sw.set_goals(slice(None), np.array([[1.5, 0.0, 5.0], [1.5, 0.0, 5.0]]), np.zeros(2))
        _fly(sw, 6.0, record=False)
        assert sw.crashed.all()
        assert sw.crashes[0].kind == "uav" and sw.crashes[0].agents == (0, 1)
        # a crashed UAV's motors are off: it falls to the ground
        _fly(sw, 4.0, record=False)
        assert np.all(sw.state.position[:, 2] < 1.0)
    finally:
        sw.close()


def test_tracker_limits_horizontal_and_vertical_separately():
    tr = ConstrainedTracker(np.zeros((1, 3)), np.zeros(1), TrackerParams(speed_mps=1.0, accel_mps2=1.0))
    tr.set_goal(0, np.array([20.0, 0.0, 20.0]), 0.0)
    vmax_h = vmax_v = amax = 0.0
    for _ in range(3000):
        tr.step(0.01)
        vmax_h = max(vmax_h, np.linalg.norm(tr.v[0, :2]))
        vmax_v = max(vmax_v, abs(tr.v[0, 2]))
        amax = max(amax, np.linalg.norm(tr.a[0, :2]))
    assert vmax_h == pytest.approx(1.0, abs=1e-6)
    # vertically the cascade (velocity gain 4 x 1.07 /s, jerk 2 m/s^3) overshoots the speed
    # limit by 2 % before it settles on it: measured, not yet modelled away (the MRS MPC
    # holds its constraints hard)
    assert 0.99 <= vmax_v <= 1.025
    assert amax <= 1.0 + 1e-9
    assert tr.p[0] == pytest.approx([20.0, 0.0, 20.0], abs=1e-6)


def test_mixer_gives_up_yaw_before_thrust_and_roll():
    af = Airframe()
    hover = af.mass * 9.81
    # a roll demand plus an impossible yaw demand: thrust and roll survive, yaw is cut
    wrench = np.array([[hover, 0.3, 0.0, 5.0]])
    f = af.mix(wrench)
    out = f @ af.allocation().T
    assert out[0, 0] == pytest.approx(hover, rel=1e-6)
    assert out[0, 1] == pytest.approx(0.3, rel=1e-6)
    assert 0 < out[0, 3] < 5.0
    assert np.all(f >= af.thrust_min - 1e-9) and np.all(f <= af.thrust_max + 1e-9)
    # a feasible wrench is reproduced exactly
    ok = np.array([[hover, 0.1, -0.1, 0.05]])
    assert af.mix(ok) @ af.allocation().T == pytest.approx(ok)


def test_rotor_forces_summed_at_the_centre_of_mass_fly_as_four_rotor_forces():
    """One force and one torque at the centre of mass (what the scene applies) against the
    four rotor forces at the rotor positions plus the yaw torque, on a twin scene: the same
    flight to rounding."""
    import pybullet as pb

    from zswarm.world.bullet import Scene

    ter = generate_dunes(2, extent_m=40.0)
    starts = np.array([[0.0, 0.0, 5.0], [6.0, 0.0, 5.0]])
    a, b = Swarm(ter, starts, np.zeros(2)), Swarm(ter, starts, np.zeros(2))

    def per_rotor(self: Scene, pos, R, thrusts, air_velocity, powered) -> None:
        af = self.af
        rotor_body = np.zeros((4, 3))
        rotor_body[:, :2] = af.rotor_xy
        rotor_world = pos[:, None, :] + np.einsum("nij,rj->nri", R, rotor_body)
        force = R[:, :, 2][:, None, :] * thrusts[:, :, None]
        yaw = R[:, :, 2] * (-(np.asarray(af.spin, dtype=float) * thrusts).sum(axis=1) * af.torque_ratio)[:, None]
        for i, body in enumerate(self.ids):
            if powered[i]:
                for r in range(4):
                    pb.applyExternalForce(
                        body, -1, force[i, r].tolist(), rotor_world[i, r].tolist(), pb.WORLD_FRAME, physicsClientId=self.cid
                    )
                pb.applyExternalTorque(body, -1, yaw[i].tolist(), pb.WORLD_FRAME, physicsClientId=self.cid)
            pb.applyExternalForce(
                body, -1, (-af.drag * air_velocity[i]).tolist(), pos[i].tolist(), pb.WORLD_FRAME, physicsClientId=self.cid
            )

    b.scene.apply = per_rotor.__get__(b.scene)  # type: ignore[method-assign]
    try:
        for sw in (a, b):
            sw.rpm[:] = np.sqrt(sw.af.mass * 9.81 / 4 / sw.af.kf)
            sw.set_goals(slice(None), starts + [[4.0, 2.0, 1.0], [-3.0, 1.0, -1.0]], np.array([1.0, -0.5]))
        for _ in range(300):  # 3 s: a climb, a turn and a yaw
            a.step()
            b.step()
        assert np.abs(a.state.position - b.state.position).max() < 1e-6
        assert np.abs(a.state.heading - b.state.heading).max() < 1e-6
        assert np.linalg.norm(a.state.position[0] - starts[0]) > 2.0  # it flew somewhere
    finally:
        a.close()
        b.close()


def _reanchored(limits, step_m, step_rad, seconds=30.0, dt=0.01):
    """Speed [m/s] and turn rate [rad/s] when the goal is re-anchored ``step_m`` ahead and
    ``step_rad`` round every 0.2 s (as the formation node sends references, at 5 Hz)."""
    tr = ConstrainedTracker(np.zeros((1, 3)), np.zeros(1), limits)
    xs, hs = [], []
    for k in range(int(round(seconds / dt))):
        if k % int(round(0.2 / dt)) == 0:
            tr.set_goal(0, tr.p[0] + [step_m, 0.0, 0.0], tr.heading[0] + step_rad)
        tr.step(dt)
        xs.append(tr.p[0, 0])
        hs.append(tr.heading[0])
    half = len(xs) // 2
    hs = np.unwrap(hs)
    return (xs[-1] - xs[half]) / (seconds / 2), (hs[-1] - hs[half]) / (seconds / 2)


SLOW = TrackerParams()  # the MRS "slow" constraints the authors flew


def test_mpc_response_matches_the_measured_mrs_mpc_tracker():
    """The MRS MpcTracker (its solver, references re-anchored at 5 Hz) moves at 0.29 m/s for
    B_s = 0.3 m and turns at ≈ 0.10 rad/s for +0.1 rad: Table 2's "0.3 m/s"."""
    speed, rate = _reanchored(msgspec.structs.replace(SLOW, response="mpc"), 0.3, 0.1)
    assert speed == pytest.approx(0.29, abs=0.01)
    assert rate == pytest.approx(0.10, abs=0.01)
    # the time-optimal profile answers the same references much faster: what the MPC fixes
    fast, fast_rate = _reanchored(msgspec.structs.replace(SLOW, response="time_optimal"), 0.3, 0.1)
    assert fast > 1.5 * speed and fast_rate > 2 * rate


def test_mpc_response_respects_speed_acceleration_and_jerk_limits():
    lim = msgspec.structs.replace(SLOW, response="mpc")
    tr = ConstrainedTracker(np.zeros((1, 3)), np.zeros(1), lim)
    tr.set_goal(0, np.array([20.0, 0.0, 5.0]), 0.0)
    v, a, dt = [], [], 0.01
    for _ in range(3000):
        tr.step(dt)
        v.append(tr.v[0].copy())
        a.append(tr.a[0].copy())
    v, a = np.array(v), np.array(a)
    assert np.linalg.norm(v[:, :2], axis=1).max() <= lim.speed_mps + 1e-9
    assert np.abs(v[:, 2]).max() <= 1.025  # the cascade's 2 % vertical overshoot (see above)
    assert np.linalg.norm(a[:, :2], axis=1).max() <= lim.accel_mps2 + 1e-9
    assert np.abs(np.diff(a[:, 2])).max() <= lim.vertical_jerk_mps3 * dt + 1e-9
    assert tr.p[0] == pytest.approx([20.0, 0.0, 5.0], abs=0.01)  # and it gets there, no overshoot
    assert v[:, 0].min() >= -1e-6


@pytest.mark.integration
def test_a_steady_wind_offset_is_integrated_away(hovering):
    """MRS Se3Controller's world integrator: a steady wind pushes the UAV off its reference
    at first (the drag is not known to the controller), then the integral takes it back."""
    hovering.wind = np.array([3.0, 0.0, 0.0])  # [m/s]
    early = _fly(hovering, 5.0)
    late = _fly(hovering, 90.0)
    off_early = np.abs(early[-1][0][:, 0] - [0.0, 10.0]).max()
    off_late = np.abs(late[-1][0][:, 0] - [0.0, 10.0]).max()
    assert off_early > 0.05 and off_late < 0.3 * off_early


@pytest.mark.parametrize("path", ["numpy", "numba"])
def test_a_wreck_comes_to_rest_on_the_terrain_and_the_flying_uav_is_untouched(path, monkeypatch):
    """A UAV crashed at 12 m falls unpowered onto the dunes and stays on them (it used to
    tunnel through Bullet's heightfield and fall for ever); the other UAV's flight is the
    same bits as in a swarm where nothing crashed."""
    from zswarm.world.kernels import ENV
    from zswarm.world.terrain import height_at

    if path == "numba":
        pytest.importorskip("numba")
    monkeypatch.setenv(ENV, path)
    ter = generate_dunes(1, 100.0, 1.0, 2.5)
    starts = np.array([[0.0, 0.0, 12.0], [20.0, 0.0, 12.0]])
    runs = []
    for crash in (True, False):
        sw = Swarm(ter, starts, np.zeros(2))
        sw.airborne[:] = True
        sw.crashed[0] = crash
        clear = []
        for _ in range(600):  # 6 s: the fall takes ≈ 1.5 s
            sw.step(height_at(ter, sw.state.position[:, :2]))
            clear.append(sw.state.position[0, 2] - height_at(ter, sw.state.position[:1, :2])[0])
        runs.append((sw.state.position[1].tobytes(), clear, np.linalg.norm(sw.state.velocity[0])))
    (other, clear, speed), (other_ref, _, _) = runs
    assert min(clear) > -0.05 and clear[-1] < 0.5 and speed < 0.05  # on the ground, at rest
    assert clear[100] < 11.0  # it did fall
    assert other == other_ref
