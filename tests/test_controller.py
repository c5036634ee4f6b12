"""The controller interface: loading a law by name or file, the built-in law unchanged
behind it, a failing controller caught in the brain (held, logged once, counted)."""

import logging
import math
import textwrap

import numpy as np
import pytest

from zswarm.agent import controller
from zswarm.agent.controller import Command, Controller, ControllerError, Observation
from zswarm.agent.flocking import ProximalFlocking
from zswarm.agent.node import Brain
from zswarm.cli.inprocess import run_inprocess
from zswarm.scenario import Scenario, ScenarioError, decode
from zswarm.wire.messages import FIX_VALID, RX_DTYPE, Phase, SensorFrame


def frame(tick, t, phase=Phase.FLOCK, pos=(0.0, 0.0, 5.0), heading=0.0):
    return SensorFrame(0, tick, t, phase, pos, (0.5, 0.0, 0.0), heading, 5.0, FIX_VALID)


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
