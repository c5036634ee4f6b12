"""The flight area: the polygon test (pure), and a run that ends when a UAV reaches the
border (the paper's Sec. 6: "the whole experiment finishes if any individual reaches any of
the area borders"), in process (lockstep in process flies what the process graph flies)."""

from __future__ import annotations

from pathlib import Path

import msgspec
import numpy as np
import pytest

from zswarm.config import Scenario
from zswarm.config.sections import DESERT_SAFETY_AREA_M
from zswarm.launch.inprocess import run_inprocess
from zswarm.world.arena import Arena

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"


def test_inside_and_the_nearest_edge_of_a_square_and_a_concave_polygon():
    sq = Arena([(-10, -10), (10, -10), (10, 10), (-10, 10)])
    assert sq.enabled and not Arena([]).enabled
    assert sq.inside(np.array([[0, 0], [9.9, 9.9], [10.1, 0], [0, -11], [-30, 0]])).tolist() == [True, True, False, False, False]
    assert [sq.nearest_edge(p) for p in ((0, -9), (9, 0), (0, 9), (-9, 0))] == [0, 1, 2, 3]
    # an L shape: the notch's corner is outside
    ell = Arena([(0, 0), (10, 0), (10, 4), (4, 4), (4, 10), (0, 10)])
    assert ell.inside(np.array([[2, 8], [8, 2], [8, 8]])).tolist() == [True, True, False]


def test_the_default_world_is_the_desert_gnss_preset_with_its_border():
    d = msgspec.to_builtins(Scenario.load(None))
    f = msgspec.to_builtins(Scenario.load(SCENARIOS / "desert-gnss.toml"))
    assert {k for k in d if d[k] != f[k]} == {"name", "description"}
    assert Scenario.load(None).arena.polygon_m == DESERT_SAFETY_AREA_M
    centroid = np.mean(DESERT_SAFETY_AREA_M, axis=0)
    assert np.hypot(*centroid) < 1.0  # the corners are about their centroid, where the swarm starts


@pytest.mark.integration
def test_a_uav_reaching_the_border_ends_the_run():
    # a 24 m square about the start: the flock (0.3 m/s) reaches it within a minute or so
    sq = [[-12.0, -12.0], [12.0, -12.0], [12.0, 12.0], [-12.0, 12.0]]
    sc = Scenario.load(None, agents=3, seed=4, duration_s=300.0, hover_s=2.0, record=False, arena={"polygon_m": sq})
    _, s = run_inprocess(sc)
    assert s.ended_by == "arena" and s.arena_exit_agents and s.arena_exit_edge in (0, 1, 2, 3)
    assert s.arena_exit_t_s is not None and s.flight_time_s < 300.0 - 1.0
    assert s.order_valid and s.complete
    # no border: the same flight flies its whole duration
    _, s2 = run_inprocess(sc.replace(duration_s=40.0, arena={"polygon_m": []}))
    assert s2.ended_by == "duration" and s2.arena_exit_t_s is None


@pytest.mark.integration
def test_a_start_wider_than_the_arena_is_refused():
    """300 UAVs at 6 m start up to ±51 m from the centre, beyond the flown safety area: the run
    would end at take-off. It is bad input (one line, exit 2), unless the border is removed."""
    import subprocess
    import sys

    from zswarm.config import Scenario, ScenarioError

    Scenario.load(None, agents=100)  # ±27 m: inside
    with pytest.raises(ScenarioError, match="arena"):
        Scenario.load(None, agents=300)
    assert Scenario.load(None, agents=300, arena={"polygon_m": []}).arena.polygon_m == ()
    res = subprocess.run([sys.executable, "-m", "zswarm.cli.main", "scenario", "-n", "300"], capture_output=True, text=True)
    assert res.returncode == 2 and "arena.polygon_m=[]" in res.stderr and "Traceback" not in res.stderr
