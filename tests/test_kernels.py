"""The compiled per-step path (world/kernels.py) flies the same bits as the NumPy reference.

Both paths fly the same seeded lockstep run in process (real PyBullet, the real world core
and brains) and every UAV's true state at every tick must be equal bit for bit. The kernel's
source also runs uncompiled, as Python floats, against the reference on a real swarm: that
checks its arithmetic order wherever Numba is not installed.
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from zswarm.world import kernels
from zswarm.world.kernels import ENV, KernelError, chosen_path
from zswarm.world.swarm import Swarm
from zswarm.world.terrain import generate_dunes

from conftest import ROOT_DIR, require


def test_the_path_is_numpy_unless_asked_and_a_wrong_name_is_an_error():
    assert chosen_path({}) == "numpy"
    assert chosen_path({ENV: ""}) == "numpy"
    assert chosen_path({ENV: "Numba"}) == "numba"
    with pytest.raises(KernelError, match=f"{ENV} must be one of numpy, numba, got 'c'"):
        chosen_path({ENV: "c"})


@pytest.mark.integration
def test_zswarm_run_refuses_an_unknown_path_in_one_line_before_anything_starts(tmp_path):
    env = {**os.environ, ENV: "fortran"}
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "zswarm.cli.main",
            "run",
            "-n",
            "2",
            "--duration",
            "1",
            "--no-record",
            "--out",
            str(tmp_path / "r"),
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert res.returncode == 2
    assert "ZSWARM_WORLD_KERNELS must be one of numpy, numba, got 'fortran'" in res.stderr
    assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) <= 2
    assert not (tmp_path / "r" / "summary.json").exists()


def _flight(monkeypatch, path: str, seconds: float = 12.0):
    from zswarm.config import Scenario
    from zswarm.launch.inprocess import run_inprocess

    monkeypatch.setenv(ENV, path)
    sc = Scenario.load(ROOT_DIR / "scenarios" / "desert-gnss.toml", agents=9, duration_s=4.0, hover_s=3.0, record=False)
    rows: list[np.ndarray] = []

    def on_tick(core, link, row):
        st = core.swarm.state
        assert core.swarm.kernels == path
        rows.append(np.concatenate([st.position.ravel(), st.velocity.ravel(), st.R.ravel(), core.swarm.rpm.ravel()]))

    run_inprocess(sc, None, until_s=seconds, on_tick=on_tick)
    return np.stack(rows)


@pytest.mark.integration
def test_the_compiled_path_flies_the_reference_bit_for_bit(monkeypatch):
    require("the compiled path (the optional extra zswarm[kernels])", modules=("numba",))
    ref = _flight(monkeypatch, "numpy")
    compiled = _flight(monkeypatch, "numba")
    assert ref.shape == compiled.shape and ref.shape[0] > 50
    assert ref.tobytes() == compiled.tobytes(), f"first difference at tick {np.argmax((ref != compiled).any(axis=1))}"
    assert np.ptp(ref[:, 2::3]) > 1.0  # the UAVs took off: the flight is not a rest state


@pytest.mark.integration
def test_the_kernels_source_matches_the_reference_step_by_step():
    """Uncompiled (Python floats), the kernels drive one swarm and the NumPy path a twin."""
    ter = generate_dunes(3, extent_m=60, resolution=1.0, max_height=2.0)
    starts = np.array([[0.0, 0.0, 3.0], [6.0, 1.0, 3.5], [-4.0, 5.0, 4.0]])
    ref, k = Swarm(ter, starts, np.array([0.0, 2.0, -2.5])), Swarm(ter, starts, np.array([0.0, 2.0, -2.5]))
    try:
        k._control, k._track = kernels.control_step, kernels.track_step
        k._split = kernels.split_state
        k._avoid = {"step": kernels.avoidance_step, "predict": kernels.predict_paths, "check": kernels.check_pairs}
        k._q = kernels.tracker_params(k.tracker.limits, k.dt)
        from zswarm.world.flightstack import _TAN_MAX_TILT

        k._p = kernels.params(k.af, k.gains, k.dt, _TAN_MAX_TILT)
        k._inv, k._alloc_t = k.af._inv_allocation, k.af.allocation().T.copy()
        k._rd_prev, k._force, k._torque = np.zeros((3, 3, 3)), np.zeros((3, 3)), np.zeros((3, 3))
        goals = np.array([[5.0, -3.0, 8.0], [0.0, 9.0, 6.0], [-9.0, -2.0, 5.0]])
        for sw in (ref, k):
            sw.set_goals(slice(None), goals, np.array([1.5, -3.0, 3.1]))
            sw.wind = np.array([1.0, -0.5, 0.0])
        for step in range(300):
            if step == 100:  # the collision avoidance's slow-down and altitude floor, as it sets them
                for sw in (ref, k):
                    sw.tracker.speed_scale, sw.tracker.z_floor = np.array([0.25, 1.0, 0.6]), np.array([9.0, -np.inf, 2.0])
            ref.step(np.zeros(3))
            k.step(np.zeros(3))
            for a, b in (
                (ref.state.position, k.state.position),
                (ref.state.R, k.state.R),
                (ref.rpm, k.rpm),
                (ref.tracker.p, k.tracker.p),
                (ref.tracker.heading, k.tracker.heading),
            ):
                assert a.tobytes() == b.tobytes()
        assert np.abs(ref.state.position - starts).max() > 1.0
    finally:
        ref.close()
        k.close()


@pytest.mark.integration
def test_an_agent_process_never_imports_numba_even_when_the_world_uses_it():
    """The agent's entry modules, imported as an agent process imports them, with the world's
    path variable set: neither Numba, llvmlite nor world/kernels.py is loaded."""
    code = (
        "import sys, zswarm.agent.__main__, zswarm.agent.node, zswarm.agent.brain\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('numba', 'llvmlite') or m == 'zswarm.world.kernels'))"
    )
    res = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env={**os.environ, ENV: "numba"}, timeout=120
    )
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "[]"


def _kernel(how: str, name: str, source):
    if how == "python":
        return source
    require("the compiled path (the optional extra zswarm[kernels])", modules=("numba",))
    return kernels.compiled(name)


@pytest.mark.parametrize("how", ["python", "numba"])
def test_the_state_split_rotations_and_headings_are_numpys(how):
    from zswarm.world.flightstack import heading_of, quat_to_rot

    split = _kernel(how, "state", kernels.split_state)
    rng = np.random.default_rng(7)
    q = rng.normal(size=(200, 4))
    q[:100] /= np.linalg.norm(q[:100], axis=1, keepdims=True)  # unit ones and others
    q[100:110] = [[0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 1.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, -0.0, -1.0]] * 2 + [[0.0] * 4] * 2
    raw = np.column_stack([rng.normal(size=(200, 3)) * 50, q, rng.normal(size=(200, 6))])
    pos, quat, vel, omega, R, heading = split(raw)
    for got, want in ((pos, raw[:, 0:3]), (quat, raw[:, 3:7]), (vel, raw[:, 7:10]), (omega, raw[:, 10:13])):
        assert got.tobytes() == np.ascontiguousarray(want).tobytes()
    assert R.tobytes() == quat_to_rot(raw[:, 3:7]).tobytes()
    assert heading.tobytes() == heading_of(quat_to_rot(raw[:, 3:7])).tobytes()
    assert np.ptp(heading) > 5.0


@pytest.mark.parametrize("how", ["python", "numba"])
def test_the_height_look_up_is_numpys(how, monkeypatch):
    from zswarm.world import terrain as tm

    monkeypatch.delenv(ENV, raising=False)
    look = _kernel(how, "heights", kernels.heights_at)
    ter = generate_dunes(4, extent_m=50, resolution=0.5, max_height=2.5)
    rng = np.random.default_rng(3)
    edge = 25.0
    xy = np.concatenate(
        [
            rng.uniform(-30, 30, size=(500, 2)),  # inside and outside
            [[edge, edge], [-edge, -edge], [edge, -edge], [0.0, 0.0], [0.25, 0.25], [0.5, 0.0], [edge + 1e-9, 0.0]],
            [[np.nan, 0.0], [np.inf, 1.0], [-np.inf, -np.inf]],
        ]
    )
    with np.errstate(invalid="ignore"):  # NumPy casts NaN and ±inf to integers, then drops them
        want = tm.height_at(ter, xy)
    got = np.empty(xy.shape[0])
    look(ter.heights, ter.resolution, xy, got)
    assert got.tobytes() == want.tobytes()
    assert np.ptp(want) > 1.0 and (want == 0.0).sum() > 50
    if how == "numba":  # height_at itself takes the compiled path when the variable asks for it
        monkeypatch.setenv(ENV, "numba")
        assert tm.height_at(ter, xy).tobytes() == want.tobytes()


@pytest.mark.parametrize("how", ["python", "numba"])
def test_the_heading_wrap_is_numpys(how):
    from zswarm.geometry import wrap_angle

    wrap = _kernel(how, "wrap", kernels._wrap)
    a = np.concatenate([np.linspace(-20, 20, 4001), [np.pi, -np.pi, 3 * np.pi, -3 * np.pi, 0.0, -0.0, 1e-300, 7e5 + 0.1]])
    got = np.array([wrap(float(x)) for x in a])
    assert got.tobytes() == wrap_angle(a).tobytes()


@pytest.mark.parametrize("how", ["python", "numba"])
def test_the_avoidance_per_step_part_is_numpys(how):
    from zswarm.config import TrackerParams
    from zswarm.world.avoidance import Avoidance
    from zswarm.world.flightstack import ConstrainedTracker

    step = {"step": _kernel(how, "avoidance", kernels.avoidance_step), "predict": _kernel(how, "predict", kernels.predict_paths)}
    rng = np.random.default_rng(11)
    n = 40
    lim = TrackerParams()
    twins = []
    for _ in range(2):
        av = Avoidance(n, lim, 50.0, 0.0, 1)
        av._next_check = 1e9  # the 10 Hz part (prediction and check) not due: the per-step part alone
        tr = ConstrainedTracker(rng.normal(size=(n, 3)) * 0, np.zeros(n), lim)
        twins.append((av, tr))
    z = rng.uniform(0, 20, n)
    floor = np.where(rng.random(n) < 0.3, -np.inf, z + rng.uniform(-15, 5, n))
    yielding, slowing, slow = rng.random(n) < 0.3, rng.random(n) < 0.5, rng.uniform(0, 1, n)
    goal_z = z + rng.uniform(-3, 3, n)
    for av, tr in twins:
        av.floor, av.yielding, av.slowing, av.slow = floor.copy(), yielding.copy(), slowing.copy(), slow.copy()
        tr.p[:, 2], tr.goal[:, 2] = z, goal_z
    flying = np.ones(n, dtype=bool)
    for k in range(50):
        twins[0][0].update(0.01 * k, 0.01, twins[0][1], flying)
        twins[1][0].update(0.01 * k, 0.01, twins[1][1], flying, step)
        (a, ta), (b, tb) = twins
        assert a.floor.tobytes() == b.floor.tobytes()
        assert ta.speed_scale.tobytes() == tb.speed_scale.tobytes()
        assert tb.z_floor is b.floor
    lifted = twins[0][1].speed_scale
    assert (lifted < 1.0).any() and (lifted == 1.0).any() and np.isinf(twins[0][0].floor).sum() > np.isinf(floor).sum()


@pytest.mark.parametrize("how", ["python", "numba"])
def test_the_avoidance_prediction_and_check_are_numpys(how):
    """Twelve UAVs crossing in a small square, with radio loss: the compiled prediction and
    check against the NumPy ones, step by step, while both sides climb and slow down."""
    from zswarm.config import TrackerParams
    from zswarm.world.avoidance import Avoidance
    from zswarm.world.flightstack import ConstrainedTracker

    parts = {
        "step": _kernel(how, "avoidance", kernels.avoidance_step),
        "predict": _kernel(how, "predict", kernels.predict_paths),
        "check": _kernel(how, "check", kernels.check_pairs),
    }
    rng = np.random.default_rng(5)
    n, lim = 12, TrackerParams()
    start = np.column_stack([rng.uniform(-8, 8, (n, 2)), rng.uniform(4, 6, n)])
    goal = np.column_stack([-start[:, :2], start[:, 2] + rng.uniform(-0.5, 0.5, n)])
    twins = []
    for _ in range(2):
        av = Avoidance(n, lim, 30.0, 0.2, 9)
        tr = ConstrainedTracker(start, np.zeros(n), lim)
        tr.set_goal(slice(None), goal, np.zeros(n))
        twins.append((av, tr))
    flying = np.ones(n, dtype=bool)
    flying[3] = False
    for k in range(600):
        twins[0][0].update(0.01 * k, 0.01, twins[0][1], flying)
        twins[1][0].update(0.01 * k, 0.01, twins[1][1], flying, parts)
        (a, ta), (b, tb) = twins
        for name in ("own", "floor", "yielding", "slowing", "slow", "slow_t"):
            assert getattr(a, name).tobytes() == getattr(b, name).tobytes(), (k, name)
        assert a.climbs == b.climbs
        assert ta.speed_scale.tobytes() == tb.speed_scale.tobytes() and ta.z_floor.tobytes() == tb.z_floor.tobytes()
        ta.step(0.01)
        tb.step(0.01)
        assert ta.p.tobytes() == tb.p.tobytes()
    assert twins[0][0].climbs > 0 and twins[0][0].slow.max() > 0.5
