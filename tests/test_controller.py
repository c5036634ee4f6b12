"""The controller interface: loading a law by name or file, the built-in law unchanged
behind it, a failing controller caught in the brain (held, logged once, counted)."""

import logging
import math
import textwrap

import numpy as np
import pytest

from zswarm.agent import controller
from zswarm.agent.brain import Brain
from zswarm.agent.controller import Command, Controller, ControllerError, Observation
from zswarm.agent.flocking import ProximalFlocking
from zswarm.config import Scenario, ScenarioError, decode
from zswarm.launch.inprocess import run_inprocess
from zswarm.sensors import registry
from zswarm.wire.messages import FIX_VALID, RX_DTYPE, Phase


def frame(tick, t, phase=Phase.FLOCK, pos=(0.0, 0.0, 5.0), heading=0.0):
    return registry.frame(
        0, tick, t, phase, FIX_VALID, position=pos, velocity=(0.5, 0.0, 0.0), heading=heading, height_above_ground=5.0
    )


class Boom(Controller):
    def decide(self, obs):
        raise RuntimeError("boom")


class NotANumber(Controller):
    def decide(self, obs):
        return Command((math.nan, 0.0, 0.0), 0.0)


def test_the_default_controller_is_the_papers_law():
    sc = Scenario.load()
    assert sc.controller.name == controller.DEFAULT == "zswarm.agent.flocking:ProximalFlocking"
    law = controller.build(3, sc)
    assert isinstance(law, ProximalFlocking) and law.id == 3 and law.law == sc.flocking and law.mode == "3d"
    # [controller.params] over [flocking]
    law = controller.build(0, sc.replace(controller={"params": {"d_des": 9.0, "mode": "2d"}}))
    assert law.law.d_des == 9.0 and law.mode == "2d"


def test_load_by_module_and_by_file(tmp_path):
    assert controller.load("zswarm.agent.vasarhelyi:Vasarhelyi").__name__ == "Vasarhelyi"
    f = tmp_path / "mylaw.py"
    f.write_text(
        textwrap.dedent(
            """
            from zswarm.agent.controller import Command, Controller

            class Still(Controller):
                def decide(self, obs):
                    return Command.hold(obs)
            """
        )
    )
    cls = controller.load(f"{f}:Still")
    assert issubclass(cls, Controller) and controller.is_file_spec(f"{f}:Still")


@pytest.mark.parametrize(
    "spec, message",
    [
        ("nocolon", "expected MODULE:CLASS"),
        ("no_such_module_xyz:Law", "cannot import no_such_module_xyz"),
        ("zswarm.agent.flocking:Nope", "has no Nope"),
        ("zswarm.agent.flocking:MAX_STEP_M", "not a class with a decide(obs) method"),
        ("/no/such/file.py:Law", "no such file"),
    ],
)
def test_a_bad_controller_spec_is_a_one_line_error(spec, message):
    with pytest.raises(ControllerError, match=message.replace("(", r"\(").replace(")", r"\)")) as e:
        controller.load(spec)
    assert "\n" not in str(e.value)


def test_scenario_controller_forms():
    assert decode({"controller": "a.b:C"}).controller.name == "a.b:C"  # controller = "MODULE:CLASS"
    sc = decode({"controller": {"name": "a.b:C", "params": {"gain": 0.5}}})
    assert sc.controller.params == {"gain": 0.5}
    with pytest.raises(ScenarioError, match="controller.name"):
        decode({"controller": {"name": "no class"}})


def test_a_failing_controller_holds_the_uav_logs_once_and_counts(caplog):
    b = Brain(0, Boom(0), "3d")
    with caplog.at_level(logging.ERROR, logger="zswarm.agent"):
        refs = [b.decide(frame(k, 0.2 * k, pos=(float(k), 2.0, 5.0), heading=0.4)) for k in range(5)]
    assert b.controller_errors == 5
    assert [r.position for r in refs] == [(float(k), 2.0, 5.0) for k in range(5)] and refs[0].heading == 0.4
    failures = [r for r in caplog.records if "controller Boom failed" in r.getMessage()]
    assert len(failures) == 1 and failures[0].exc_info is not None  # once, with the traceback
    n = Brain(0, NotANumber(0), "3d")
    assert n.decide(frame(0, 0.0, pos=(1.0, 1.0, 4.0))).position == (1.0, 1.0, 4.0) and n.controller_errors == 1


def test_the_observation_holds_what_the_uav_knows():
    seen: list[Observation] = []

    class Spy(Controller):
        def decide(self, obs):
            seen.append(obs)
            return Command.hold(obs)

    b = Brain(2, Spy(2), "3d")
    pkt = np.zeros(1, dtype=RX_DTYPE)
    pkt["sender"], pkt["t"], pkt["position"], pkt["velocity"], pkt["height"] = 5, 0.5, (0.0, 10.0, 5.0), (1.0, 0.0, 0.0), 4.0
    b.hear(pkt)
    b.decide(frame(5, 1.0, heading=math.pi / 2))
    (obs,) = seen
    assert obs.agent == 2 and obs.t == 1.0 and obs.sensing == "gnss" and list(obs.neighbour_ids) == [5]
    assert obs.neighbours == pytest.approx(np.array([[10.0, 0.0, 0.0]]), abs=1e-9)  # ahead, in the heading frame
    assert obs.neighbours_world() == pytest.approx(np.array([[0.0, 10.0, 0.0]]), abs=1e-9)
    assert obs.neighbour_ages == pytest.approx([0.5]) and obs.neighbour_heights == pytest.approx([4.0])
    assert obs.neighbour_velocities == pytest.approx(np.array([[1.0, 0.0, 0.0]]))


def test_reset_when_flocking_restarts():
    resets = []

    class Counting(Controller):
        def reset(self):
            resets.append(True)

        def decide(self, obs):
            return Command.hold(obs)

    b = Brain(0, Counting(0), "3d")
    for k, phase in enumerate([Phase.HOVER, Phase.FLOCK, Phase.FLOCK, Phase.HOVER, Phase.FLOCK]):
        b.decide(frame(k, 0.2 * k, phase))
    assert len(resets) == 2


@pytest.mark.integration
def test_a_run_goes_on_when_the_controller_fails(tmp_path):
    f = tmp_path / "flaky.py"
    f.write_text(
        textwrap.dedent(
            """
            from zswarm.agent.flocking import ProximalFlocking

            class Flaky(ProximalFlocking):
                # the paper's law, but agent 1 fails for its first fail_s seconds of flocking

                def decide(self, obs):
                    if not hasattr(self, "t0"):
                        self.t0 = obs.t
                    if self.id == 1 and obs.t - self.t0 < self.params["fail_s"] - 1e-6:
                        raise ZeroDivisionError("flaky")
                    return super().decide(obs)
            """
        )
    )
    sc = Scenario.load(agents=3, duration_s=6.0, hover_s=1.0, record=False)
    _, s = run_inprocess(sc.replace(controller={"name": f"{f}:Flaky", "params": {"fail_s": 2.0}}))
    assert s.complete and s.collisions == 0
    assert s.controller_errors == 10 and s.agent_controller_errors == {"1": 10}  # 2 s at 5 Hz, agent 1 only
    assert s.agent_flock_instants is not None and s.failed_instant_share == pytest.approx(
        10 / sum(s.agent_flock_instants), abs=1e-4
    )


# --- the Vásárhelyi law, pure parts ---------------------------------------------------------

from zswarm.agent import vasarhelyi as vs  # noqa: E402


def test_braking_curve():
    a, p = 4.16, 3.2
    assert vs.braking(-1.0, a, p) == 0.0 and vs.braking(0.0, a, p) == 0.0
    assert vs.braking(0.1, a, p) == pytest.approx(0.32)  # linear part, r·p < a/p
    r = 10.0
    assert vs.braking(r, a, p) == pytest.approx(math.sqrt(2 * a * r - a * a / p**2))
    # continuous where the two parts meet, r = a/p²
    r0 = a / p**2
    assert vs.braking(r0 * (1 - 1e-9), a, p) == pytest.approx(vs.braking(r0 * (1 + 1e-9), a, p), rel=1e-6)


def test_scaling_keeps_the_law_and_changes_its_size_and_speed():
    same = vs.scaled(vs.V_PAPER, vs.R0_REP_PAPER)
    assert same == vs.PAPER
    half = vs.scaled(2.0, 12.5)  # s = 1/2, k = 1/2: times unchanged
    assert half["r0_frict"] == pytest.approx(85.3 / 2) and half["v_frict"] == pytest.approx(0.63 / 2)
    assert half["p_rep"] == pytest.approx(0.03) and half["a_frict"] == pytest.approx(4.16 / 2)


def _obs(neighbours, velocities=None, heading=0.0, position=(0.0, 0.0, 5.0), velocity=(1.0, 0.0, 0.0)):
    rel = np.asarray(neighbours, dtype=float).reshape(-1, 3)
    m = len(rel)
    return Observation(
        agent=0, t=0.0, position=np.array(position), velocity=np.array(velocity), heading=heading,
        height_above_ground=5.0, neighbour_ids=np.arange(1, m + 1), neighbours=rel,
        neighbour_velocities=np.asarray(velocities if velocities is not None else np.full((m, 3), np.nan), dtype=float).reshape(-1, 3),
        neighbour_heights=np.full(m, 5.0), neighbour_ages=np.zeros(m),
    )  # fmt: skip


def test_vasarhelyi_flies_on_and_is_pushed_away_from_a_close_neighbour():
    prm = {**vs.scaled(1.0, 6.0), "v_flock": 1.0, "v_max": 2.0, "r0_rep": 6.0}
    alone = vs.desired_velocity(_obs([]), prm)
    assert alone == pytest.approx([1.0, 0.0])  # self-propulsion along the own velocity
    left = vs.desired_velocity(_obs([[0.0, 2.0, 0.0]]), prm)  # a neighbour 2 m to the left
    assert left[1] < 0 and left[1] == pytest.approx(-prm["p_rep"] * 4.0)
    far = vs.desired_velocity(_obs([[0.0, 7.0, 0.0]]), prm)  # beyond r0_rep: no repulsion
    assert far == pytest.approx([1.0, 0.0])


def test_vasarhelyi_aligns_with_a_neighbour_moving_otherwise_and_ignores_unknown_velocities():
    prm = {**vs.scaled(1.0, 6.0), "v_flock": 1.0, "v_max": 5.0, "r0_rep": 6.0}
    v = vs.desired_velocity(_obs([[0.0, 10.0, 0.0]], velocities=[[0.0, 1.0, 0.0]]), prm)
    assert v[1] > 0 and v[0] < 1.0  # towards the neighbour's velocity (north), less east
    nan = vs.desired_velocity(_obs([[0.0, 10.0, 0.0]]), prm)  # UVDAR: no velocities
    assert nan == pytest.approx([1.0, 0.0])


def test_vasarhelyi_walls_push_inwards():
    square = [(-50.0, -50.0), (50.0, -50.0), (50.0, 50.0), (-50.0, 50.0)]
    prm = vs.scaled(1.0, 6.0)
    near_east = vs.wall_velocity(
        np.array([49.0, 0.0]), np.array([1.0, 0.0]), square, prm["r0_shill"], prm["v_shill"], prm["a_shill"], prm["p_shill"]
    )
    assert near_east[0] < 0 and abs(near_east[1]) < 1e-9  # flying at the east wall: pushed back west
    centre = vs.wall_velocity(
        np.array([0.0, 0.0]), np.array([1.0, 0.0]), square, prm["r0_shill"], prm["v_shill"], prm["a_shill"], prm["p_shill"]
    )
    assert np.allclose(centre, 0.0)  # 50 m from every wall at 1 m/s: nothing to brake for
    cw = vs.wall_velocity(
        np.array([49.0, 0.0]), np.array([1.0, 0.0]), square[::-1], prm["r0_shill"], prm["v_shill"], prm["a_shill"], prm["p_shill"]
    )
    assert cw == pytest.approx(near_east)  # corner order does not matter


def test_a_bad_vasarhelyi_parameter_is_refused():
    with pytest.raises(ControllerError, match="unknown parameter"):
        vs.Vasarhelyi(0, {"vflock": 1.0})


def test_a_controller_not_derived_from_controller_flies_without_reset():
    class Duck:  # decide only: no reset, no base class
        def __init__(self, agent_id, params):
            self.id = agent_id

        def decide(self, obs):
            return Command(obs.position + np.array([0.3, 0.0, 0.0]), obs.heading)

    b = Brain(0, Duck(0, {}), "3d")
    refs = [b.decide(frame(k, 0.2 * k)) for k in range(3)]
    assert b.controller_errors == 0 and refs[-1].position == pytest.approx((0.3, 0.0, 5.0))


def test_d_lim_follows_d_des_given_as_a_controller_parameter():
    sc = Scenario.load()
    assert controller.build(0, sc.replace(controller={"params": {"d_des": 9.0}})).law.d_lim == pytest.approx(1.8 * 9.0)
    assert controller.build(0, sc.replace(controller={"params": {"lambda": 2.0}})).law.d_lim == pytest.approx(2.0 * 6.0)
    assert controller.build(0, sc.replace(controller={"params": {"d_des": 9.0, "d_lim": 12.0}})).law.d_lim == 12.0


def test_replace_follows_derived_defaults_and_takes_aliases():
    sc = Scenario.load()
    s7 = sc.replace(seed=7)
    assert s7.terrain.seed == 7 and s7.start.spacing_m == sc.start.spacing_m
    d8 = sc.replace(flocking={"d_des": 8.0})
    assert d8.flocking.d_lim == pytest.approx(1.8 * 8.0) and d8.start.spacing_m == 8.0
    assert sc.replace(flocking={"lambda": 2.0}).flocking.lam == 2.0  # the documented spelling
    assert sc.replace(**{"flocking.lambda": 2.5}).flocking.lam == 2.5
    kept = sc.replace(flocking={"d_lim": 9.0}).replace(flocking={"d_des": 7.0})
    assert kept.flocking.d_lim == 9.0  # set by hand: it stays
    assert sc.replace(sensing="uvdar").mode == "2d"


def test_read_metrics_drops_a_row_caught_mid_write_and_types_text_columns(tmp_path):
    from zswarm.launch.api import read_metrics

    f = tmp_path / "metrics.csv"
    f.write_text("t,order,groups,phase,events\n0.2,0.9,1,hover,\n0.4,0.95,1,flock,x:y\n0.6,0.9,1,fl")
    m = read_metrics(f)
    assert list(m["t"]) == [0.2, 0.4] and list(m["phase"]) == ["hover", "flock"] and m["events"][1] == "x:y"
    f.write_text("t,order,groups,phase,events\n")
    empty = read_metrics(f)
    assert len(empty) == 0 and empty.dtype["phase"].kind == "U"


@pytest.mark.integration
def test_an_agent_process_imports_no_heavy_library():
    import subprocess
    import sys

    code = (
        "import sys, zswarm, zswarm.agent.__main__, zswarm.agent.node, zswarm.agent.vasarhelyi; "
        "print([m for m in ('rerun', 'matplotlib', 'tqdm', 'click', 'pybullet', 'zswarm.launch.api') if m in sys.modules])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def _observation(m: int, sensing: str = "gnss", seed: int = 0) -> Observation:
    rng = np.random.default_rng(seed)
    rel = rng.uniform(-8.0, 8.0, (m, 3))
    nan = np.full(m, np.nan)
    return Observation(
        agent=0,
        t=12.0,
        position=np.array([1.0, 2.0, 5.0]),
        velocity=np.array([0.3, 0.0, 0.0]),
        heading=0.4,
        height_above_ground=4.5,
        neighbour_ids=np.arange(1, m + 1),
        neighbours=rel,
        neighbour_velocities=np.full((m, 3), np.nan) if sensing == "uvdar" else rng.normal(0, 0.3, (m, 3)),
        neighbour_heights=nan if sensing == "uvdar" else np.full(m, 4.0),
        neighbour_ages=np.full(m, 0.4),
        sensing=sensing,
    )


@pytest.mark.parametrize("spec", controller.BUILT_INS)
def test_every_built_in_law_conforms(spec):
    """One check over every law that ships (as PyFlyt's check_env over every env): it loads
    by its spec, builds from the default scenario, answers a finite command alone, among
    neighbours and with UVDAR's NaN velocities, the same on the same input, without
    touching its input; and three UAVs fly it to the end with no error and no collision."""
    sc = Scenario.load(agents=3, duration_s=4.0, hover_s=1.0, record=False).replace(controller=spec)
    law, twin = controller.build(0, sc), controller.build(0, sc)
    assert callable(law.decide)
    for m, sensing in ((0, "gnss"), (5, "gnss"), (4, "uvdar")):
        obs = _observation(m, sensing)
        before = obs.neighbours.copy()
        for c in (law, twin):
            if hasattr(c, "reset"):
                c.reset()
        cmd, again = law.decide(obs), twin.decide(obs)
        position, heading = cmd.finite()
        assert (position, heading) == again.finite()
        assert np.array_equal(obs.neighbours, before)
        assert np.linalg.norm(np.subtract(position, obs.position)) < 50.0  # a reference near the UAV
    _, s = run_inprocess(sc)
    assert s.complete and s.controller_errors == 0 and s.collisions == 0 and s.crashed_agents == []
    assert s.controller == spec
