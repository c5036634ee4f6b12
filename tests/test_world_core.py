"""The world core driven directly, with every agent's brain in process (no Zenoh):
failsafe timing, world-side faults and their undo, the reference gate, determinism."""

from pathlib import Path

import msgspec
import numpy as np
import pytest

from zswarm.config import Scenario, resolve
from zswarm.launch.inprocess import InProcessLink, run_inprocess
from zswarm.wire.messages import Phase, Reference
from zswarm.world.core import WorldCore
from zswarm.world.events import EventKind
from zswarm.world.failsafe import Control


def small(**over):
    """A quick world: 60 m of dunes, short hover, no wind, exact GNSS unless asked."""
    base = {
        "agents": 4,
        "seed": 3,
        "duration_s": 20.0,
        "hover_s": 2.0,
        "terrain": {"extent_m": 60.0},
        "wind": {"speed": 0.0},
        "record": False,
    }
    for k, v in over.items():
        base[k] = {**base.get(k, {}), **v} if isinstance(v, dict) else v
    return resolve(base)


def events_of(summary, kind):
    return [e for e in summary.events if e.kind == kind]


def flock_start(summary) -> float:
    return events_of(summary, "flocking_started")[0].t


@pytest.mark.integration
def test_a_silent_agent_hovers_lands_and_recovers_on_time():
    # one UAV: a silenced agent's UAV hovers where it is, and a flock flying into it would
    # crash (the others cannot see a silent agent): this test is about the timing
    sc = small(agents=1, duration_s=40.0, failsafe={"reference_timeout_s": 1.0, "land_after_s": 5.0})
    mute_at = {}

    def on_tick(core, link, row):
        if core.phase == Phase.FLOCK and not mute_at:
            mute_at["t"] = core.t + 2.0
        if mute_at and abs(core.t - mute_at["t"]) < 1e-9:
            link.mute.add(0)
        if mute_at and abs(core.t - (mute_at["t"] + 14.0)) < 1e-9:
            link.mute.discard(0)

    core, s = run_inprocess(sc, on_tick=on_tick)
    t_mute = mute_at["t"]
    hover = [e for e in events_of(s, "failsafe_hover") if "agent 0" in e.detail]
    land = [e for e in events_of(s, "failsafe_land") if "agent 0" in e.detail]
    landed = [e for e in events_of(s, "landed") if "agent 0" in e.detail]
    recover = [e for e in events_of(s, "recovering") if "agent 0" in e.detail]
    resumed = [e for e in events_of(s, "agent_resumed") if "agent 0" in e.detail]
    assert len(hover) == len(land) == len(recover) == 1, s.events
    # its last reference answered the tick at t_mute - 0.2: silent once that is over 1 s old
    assert t_mute + 0.8 - 1e-6 <= hover[0].t <= t_mute + 1.0 + 1e-6
    assert land[0].t == pytest.approx(hover[0].t + 5.0, abs=1e-6)
    assert landed and land[0].t < landed[0].t < t_mute + 14.0  # touched down before it came back
    assert recover[0].t == pytest.approx(t_mute + 14.2, abs=0.21)  # the first tick after it spoke again
    assert resumed and resumed[-1].t > recover[0].t  # once back at the take-off altitude
    assert s.control_final["0"] == "agent" and s.silent_agent_ticks == pytest.approx(14.0 / 0.2, abs=1)
    assert s.collisions == 0 and not s.landed_agents


def test_a_lost_liveliness_token_hovers_at_once():
    fired = {}

    def on_tick(core, link, row):
        if core.phase == Phase.FLOCK and "t" not in fired:
            fired["t"] = core.t
            link.dead.add(1)

    core, s = run_inprocess(small(duration_s=4.0), on_tick=on_tick)
    lost = events_of(s, "agent_lost")
    hover = [e for e in events_of(s, "failsafe_hover") if "agent 1" in e.detail]
    # on_tick runs after a tick: core.t is already the next tick's time
    assert [e.detail for e in lost] == ["agent 1"] and lost[0].t == pytest.approx(fired["t"])
    assert hover[0].t == lost[0].t
    assert s.control_final["1"] == "hold"


class Probe(InProcessLink):
    """Keeps every sensor frame and radio delivery the world sent, by tick and agent."""

    def __init__(self, sc):
        super().__init__(sc)
        self.frames: dict[int, dict] = {}  # tick -> agent -> frame
        self.heard: dict[int, dict] = {}  # tick -> agent -> sorted senders delivered

    def send(self, frames, radio, detections):
        for f in frames:
            self.frames.setdefault(f.tick, {})[f.agent] = f
        for rx in radio or ():
            self.heard.setdefault(rx.tick, {})[rx.agent] = sorted(int(p["sender"]) for p in rx.packets)
        super().send(frames, radio, detections)


def fly(sc, until_s, at=None):
    """Tick a core through a Probe; ``at(core, link)`` runs before every tick."""
    core = WorldCore(sc)
    link = Probe(sc)
    rows = []
    try:
        while core.t < until_s - 1e-9:
            if at is not None:
                at(core, link)
            rows.append(core.tick(link))
    finally:
        core.close()
    return core, link, rows


def test_gnss_outage_and_jump_start_and_end_on_time():
    sc = small(
        control_phases="aligned",  # every frame at the start of its tick, where the truth is read
        gnss={"sigma": 0.0, "common_sigma": 0.0, "heading_sigma_deg": 0.0},
        faults=[
            {"t": 3.0, "action": "gnss-outage", "agent": 1, "duration": 2.0},
            {"t": 3.0, "action": "gnss-jump", "agent": 2, "dx": 4.0, "dy": -3.0, "duration": 1.0},
        ],
    )
    truth = {}

    def at(core, link):
        truth[core.tick_count] = core.swarm.state.position.copy()

    core, link, _ = fly(sc, 6.0, at)
    assert len(link.frames) == 30
    for k, frames in link.frames.items():
        t = k * 0.2
        out = 3.0 - 1e-9 <= t < 5.0 - 1e-9
        assert frames[1].fix_valid is (not out), t
        if out:
            assert frames[1].position == (0.0, 0.0, 0.0)
        jumped = 3.0 - 1e-9 <= t < 4.0 - 1e-9
        offset = np.array(frames[2].position) - truth[k][2]
        assert np.allclose(offset, [4.0, -3.0, 0.0] if jumped else 0.0, atol=1e-9), (t, offset)
        assert np.allclose(np.array(frames[0].position), truth[k][0], atol=1e-9)  # the others untouched
    ends = {e.detail for e in core.events if e.kind == EventKind.FAULT_END}
    assert ends == {"gnss-outage duration=2.0 agent=1", "gnss-jump dx=4.0 dy=-3.0 dz=0.0 duration=1.0 agent=2"}


@pytest.mark.integration
def test_radio_faults_partition_heal_and_degrade():
    # every agent on air at every instant, all at once: what each hears is easy to say
    sc = small(
        radio_hz=5.0,
        control_phases="aligned",
        wifi={"distance_loss_ref_m": 0.0},
        faults=[
            {"t": 4.0, "action": "partition", "groups": [[0, 1], [2, 3]]},
            {"t": 6.0, "action": "heal"},
            {"t": 8.0, "action": "degrade", "agent": 3, "loss": 1.0, "duration": 2.0},
        ],
    )
    core, link, _ = fly(sc, 11.0)
    assert len(link.heard) == 55
    for k, got in link.heard.items():
        if k == 0:
            assert got[0] == []  # nothing on air yet
            continue
        t = (k - 1) * 0.2  # heard at tick k what went on air at the instant before (one round trip)
        if 4.0 - 1e-9 <= t < 6.0 - 1e-9:
            assert got[0] == [1] and got[2] == [3], t
        elif 8.0 - 1e-9 <= t < 10.0 - 1e-9:
            assert got[3] == [] and 3 not in got[0], t  # every link of agent 3 lost
        else:
            assert got[0] == [1, 2, 3] and got[3] == [0, 1, 2], t


def test_camera_failure_and_gust_are_undone():
    sc = small(
        sensing="uvdar",
        faults=[
            {"t": 2.0, "action": "camera-fail", "agent": 0, "camera": 1, "duration": 1.0},
            {"t": 2.0, "action": "gust", "speed": 4.0, "direction_deg": 90.0, "duration": 1.0},
        ],
    )
    seen = {}

    def at(core, link):
        seen[round(core.t, 3)] = (core.uvdar.camera_ok.copy(), core.gust.copy())

    fly(sc, 4.0, at)
    # the state the tick before acts on: faults start at the tick at t, end at t + duration
    cams, gust = seen[2.2]
    assert not cams[0, 1] and cams[0, 0] and cams[1:].all()
    assert np.allclose(gust, [0.0, 4.0, 0.0], atol=1e-9)
    cams, gust = seen[3.2]
    assert cams.all() and not gust.any()


def test_reference_gate_rejects_garbage_clamps_the_ceiling_and_ignores_non_agents():
    sc = small(failsafe={"ceiling_above_takeoff_m": 10.0})
    core = WorldCore(sc)
    link = InProcessLink(sc)
    try:
        assert not core.apply_reference(Reference(0, 0, 0.0, (1.0, 1.0, 6.0), 0.0))  # not flocking yet
        while core.phase != Phase.FLOCK:
            core.tick(link)
        p = core.swarm.state.position[0]
        assert core.apply_reference(Reference(0, core.tick_count, core.t, (p[0], p[1], 500.0), 0.0))
        assert core.swarm.tracker.goal[0, 2] == pytest.approx(core.takeoff_z + 10.0)
        assert core.gate.clamped == 1
        for bad in ((1e4, 0.0, 5.0), (0.0, 0.0, 2000.0), (0.0, 0.0, -50.0)):
            assert not core.apply_reference(Reference(1, core.tick_count, core.t, bad, 0.0))
        assert core.gate.rejected == 3
        s = core.summary(1.0)
        assert s.rejected_by_kind["reference_out_of_bounds"] == 3 and s.references_clamped == 1
        core.swarm.crashed[3] = True
        assert not core.apply_reference(Reference(3, core.tick_count, core.t, (0.0, 0.0, 5.0), 0.0))
    finally:
        core.close()


@pytest.mark.integration
def test_the_same_seed_gives_the_same_ticks_and_summary():
    sc = small(
        agents=5,
        duration_s=20.0,
        gnss={"sigma": 0.3},
        wind={"speed": 2.5},
        wifi={"loss": 0.2, "delay_ms": 50.0, "jitter_ms": 20.0},
    )
    a_core, _, a_rows = fly(sc, 30.0)
    b_core, _, b_rows = fly(sc, 30.0)
    assert len(a_rows) == 150 and a_rows == b_rows
    # and the summaries of those two flights (not two more flights of their own)
    s1, s2 = a_core.summary(1.0), b_core.summary(1.0)
    strip = ("wall_time_s", "real_time_factor", "wall_breakdown_s")
    assert {k: v for k, v in _dict(s1).items() if k not in strip} == {k: v for k, v in _dict(s2).items() if k not in strip}
    c_rows = fly(msgspec.structs.replace(sc, seed=4), 10.0)[2]
    assert c_rows != a_rows[: len(c_rows)]  # a different seed is a different flight, from its first 10 s on


def _dict(s):
    return msgspec.to_builtins(s)


@pytest.mark.integration
@pytest.mark.parametrize("law", ["paper", "flown"])
def test_2d_mode_flies_one_common_altitude(law):
    # the law's altitude alone: the MPC's collision avoidance climbs over a conflict on
    # purpose (tests/test_avoidance.py), so it is off here
    sc = small(sensing="uvdar", agents=5, duration_s=30.0, flocking={"altitude_law_2d": law}, tracker={"avoidance": False})
    assert sc.mode == "2d"
    z = []

    def at(core, link):
        if core.phase == Phase.FLOCK:
            z.append(core.swarm.state.position[:, 2].copy())

    core, _, _ = fly(sc, 45.0, at)
    z = np.array(z)
    assert len(z) > 100
    if law == "paper":
        assert (z.max(axis=1) - z.min(axis=1)).max() < 0.3  # one altitude: the flock follows its highest
        assert z.min() > core.takeoff_z - 0.3  # never below the take-off altitude
    else:  # the authors' code: each holds its current altitude, lifted only by h_push
        assert np.abs(z - core.takeoff_z).max() < 1.0


def test_failsafe_control_values_are_what_files_show():
    assert [str(c) for c in Control] == ["agent", "hold", "land", "landed", "recover"]
    assert str(EventKind.FAILSAFE_HOVER) == "failsafe_hover"


@pytest.mark.integration
def test_at_1_hz_each_neighbour_is_heard_once_a_second_at_its_phase():
    sc = small(agents=5, radio_hz=1.0, wifi={"distance_loss_ref_m": 0.0}, gnss={"sigma": 0.0})
    core, link, _ = fly(sc, 20.0)
    sched = core.schedule
    assert len(set(sched.control_step.tolist())) > 1  # seeded phases, not all at once
    for i in range(5):
        ticks_heard = {j: [k for k, got in link.heard.items() if j in got.get(i, [])] for j in range(5) if j != i}
        for j, ticks in ticks_heard.items():
            assert len(ticks) in (19, 20), (i, j, ticks)  # once a second over 20 s
            gaps = np.diff(ticks)
            assert set(gaps.tolist()) == {5}, (i, j, gaps)  # every 5th control tick, at its phase
    s = core.summary(1.0)
    # held data ages between 0 and 1 s (a little more across phases): uniform, so p50 ≈ 0.5 s
    assert 0.35 <= s.neighbour_age_p50_s <= 0.65 and 0.75 <= s.neighbour_age_p90_s <= 1.05, s
    assert 0.35 <= s.neighbour_age_mean_s <= 0.65


@pytest.mark.integration
def test_uvdar_swapped_ids_come_at_the_configured_rate_and_after_the_latency():
    sc = small(sensing="uvdar", agents=5, duration_s=15.0, uvdar={"id_swap_rate": 0.1, "latency_s": 0.2})
    core, link, _ = fly(sc, 20.0)
    s = core.summary(1.0)
    rate = s.uvdar_id_swaps / s.uvdar_reported
    sigma = (0.1 * 0.9 / s.uvdar_reported) ** 0.5
    assert s.uvdar_reported > 2000 and abs(rate - 0.1) < 4 * sigma + 0.01  # others may not be visible to swap with


@pytest.mark.integration
def test_uvdar_phantoms_come_at_the_configured_rate():
    sc = small(sensing="uvdar", agents=4, duration_s=10.0, uvdar={"false_rate_hz": 2.0})
    core, _, _ = fly(sc, 12.0)
    s = core.summary(1.0)
    expected = 2.0 * 4 * core.t  # per live observer with a working camera, every second
    assert abs(s.uvdar_phantoms - expected) < 4 * expected**0.5, (s.uvdar_phantoms, expected)
    sc0 = small(sensing="uvdar", agents=4, duration_s=10.0, uvdar={"false_rate_hz": 0.0})
    core0, _, _ = fly(sc0, 4.0)
    assert core0.summary(1.0).uvdar_phantoms == 0


@pytest.mark.integration
def test_uvdar_range_bias_persists_while_the_geometry_holds():
    """Hovering UAVs, no range noise: each pair's relative range error is one constant
    (its persistent bias), frame after frame; without bias it is zero."""

    def range_errors(bias):
        sc = small(
            sensing="uvdar",
            agents=3,
            duration_s=30.0,
            hover_s=30.0,
            uvdar={"latency_s": 0.0, "range_noise_scale": 0.0, "bias_range_rel": bias, "false_rate_hz": 0.0, "id_swap_rate": 0.0},
        )
        errs: dict[tuple[int, int], list[float]] = {}
        core = WorldCore(sc)

        class Eyes(Probe):
            def send(self, frames, radio, detections):
                pos = core.swarm.state.position
                for det in detections or ():
                    for r in det.tracks:
                        if not r["bearing_only"]:
                            true = np.linalg.norm(pos[int(r["id"])] - pos[det.agent])
                            errs.setdefault((det.agent, int(r["id"])), []).append(np.linalg.norm(r["position"]) / true - 1)
                super().send(frames, radio, detections)

        link = Eyes(sc)
        try:
            while core.t < 10.0:
                core.tick(link)
        finally:
            core.close()
        return {k: np.array(v) for k, v in errs.items() if len(v) > 20}

    biased = range_errors(0.2)
    assert len(biased) >= 2
    for e in biased.values():
        assert np.std(e) < 0.005 and abs(np.mean(e)) > 0.005  # one persistent error per pair
    assert len({round(float(np.median(e)), 3) for e in biased.values()}) == len(biased)  # drawn per pair
    for e in range_errors(0.0).values():
        assert np.median(np.abs(e)) < 0.01


def test_uvdar_measurements_reach_the_agent_after_the_processing_latency():
    sc = small(sensing="uvdar", agents=3, duration_s=5.0, uvdar={"latency_s": 0.25})
    ages = []

    class Eyes(Probe):
        def send(self, frames, radio, detections):
            for d in detections or ():
                if len(d.tracks):
                    ages.extend(d.t - d.tracks["t"])
            super().send(frames, radio, detections)

    core = WorldCore(sc)
    link = Eyes(sc)
    try:
        while core.t < 12.0:
            core.tick(link)
    finally:
        core.close()
    ages = np.array(ages)
    assert ages.size > 100 and ages.min() >= 0.25 - 1e-6 and ages.max() < 0.25 + 0.2 + 0.11


@pytest.mark.integration
def test_one_uav_left_flying_gives_no_order_value():
    """ψ of one UAV is always 1: with fewer than two flying in μ̄'s window there is no
    order value, the summary says why, and the terminal summary warns."""
    from zswarm.launch.launcher import format_summary

    sc = Scenario.load(agents=3, duration_s=20.0, hover_s=1.0, record=False)

    def silence(core, link, row):
        if row["phase"] == "flock":
            link.dead |= {1, 2}  # their agents are gone: hover, then land

    _, s = run_inprocess(sc, on_tick=silence)
    assert s.landed_agents == [1, 2] and s.flying_final == 1
    assert s.order_valid is False and s.order_steady_state is None and s.order_steady_state_motion is None
    assert "only 1 UAV flying" in (s.order_invalid_reason or "")
    text = format_summary(s, Path("runs/x"))
    assert "order (flock)       n/a" in text and "warning: no order value" in text


@pytest.mark.integration
def test_the_summary_reports_the_flock_centre_and_both_orders():
    sc = Scenario.load(agents=4, duration_s=20.0, hover_s=1.0, record=False)
    _, s = run_inprocess(sc)
    assert s.order_valid is True and s.flying_final == 4
    assert 0.0 < s.order_steady_state_motion <= 1.0 and 0.0 < s.order_steady_state <= 1.0
    # the bias moves the flock (0.29 m/s once up to speed: the MPC tracker's answer to B_s)
    assert 0.08 < s.centre_speed_mps < 0.6 and s.centre_displacement_m > 1.5
    assert s.mean_nn_distance_m > 3.0
