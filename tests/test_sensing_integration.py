"""Realistic sensing through the real process graph: impaired Wi-Fi, UVDAR only, scenario files."""

import pytest

from conftest import COARSE_TERRAIN, read_summary, zswarm

pytestmark = pytest.mark.integration

SCENARIOS = __import__("pathlib").Path(__file__).resolve().parent.parent / "scenarios"


def test_lockstep_run_with_30_percent_loss_and_200_ms_delay(run_dir):
    res = zswarm(
        "run",
        "-n",
        4,
        "--duration",
        40,
        "--hover",
        2,
        "--wifi-loss",
        0.3,
        "--wifi-delay",
        200,
        "--wifi-distance-loss",
        0,
        "--set",
        "radio_hz=5",  # every instant on air: enough packets for the statistics
        "--out",
        run_dir,
        "-q",
        *COARSE_TERRAIN,
    )
    assert res.returncode == 0, res.stderr
    s = read_summary(run_dir)
    assert s["complete"]
    assert s["radio_sent"] > 2500  # binomial σ ≈ 0.9 points: ±3 points is > 3σ
    assert s["radio_loss_measured"] == pytest.approx(0.30, abs=0.03)
    assert s["radio_delay_p50_ms"] == pytest.approx(200.0) and s["radio_delay_p99_ms"] == pytest.approx(200.0)
    assert s["radio_delivered"] < s["radio_sent"]


def test_uvdar_only_run_uses_no_radio(run_dir):
    res = zswarm("run", "-n", 4, "--sensing", "uvdar", "--duration", 15, "--hover", 2, "--out", run_dir, "-q", *COARSE_TERRAIN)
    assert res.returncode == 0, res.stderr
    s = read_summary(run_dir)
    assert s["sensing"] == "uvdar" and s["mode"] == "2d"  # 2D by default, as in the authors' code
    assert s["radio_sent"] == 0 and s["uvdar_detections"] > 100
    assert s["complete"] and s["collisions"] == 0


def test_a_partition_splits_the_radio(run_dir):
    res = zswarm(
        "run",
        "-n",
        4,
        "--duration",
        5,
        "--hover",
        1,
        "--wifi-partition",
        "0,1|2,3",
        "--wifi-distance-loss",
        0,
        "--out",
        run_dir,
        "-q",
        *COARSE_TERRAIN,
    )
    assert res.returncode == 0, res.stderr
    s = read_summary(run_dir)
    # each of the 4 transmitters reaches 3 radios but only 1 of them is on its side
    assert s["radio_loss_measured"] == pytest.approx(2 / 3, abs=1e-6)


@pytest.mark.parametrize(
    "text, needle",
    [
        ("agents = 9\nbogus = 1\n", "bogus"),
        ("[wifi]\nlos = 0.3\n", "wifi.los"),
        ("[wifi]\nloss = 'lots'\n", "wifi.loss"),
        ("[gnss]\nsigma = -1.0\n", "gnss.sigma"),
        ("agents = 0\n", "agents"),
        ("agents = [9\n", "bad.toml"),
        ("mode = '4d'\n", "mode"),
    ],
)
def test_bad_scenario_files_are_one_line_exit_2(tmp_path, text, needle):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    res = zswarm("run", f, "--out", tmp_path / "never")
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], res.stderr
    assert "Traceback" not in res.stderr and not (tmp_path / "never").exists()


def test_cli_flags_override_the_file_and_seeds_make_a_table(tmp_path):
    out = tmp_path / "multi"
    res = zswarm(
        "run", SCENARIOS / "desert-gnss.toml", "-n", 3, "--duration", 4, "--hover", 1, "--seeds", 2, "--out", out, "-q",
        *COARSE_TERRAIN,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert "order μ̄" in res.stdout
    s1, s2 = read_summary(out / "seed-1"), read_summary(out / "seed-2")
    assert (s1["agents"], s1["seed"], s2["seed"]) == (3, 1, 2)
    table = (out / "seeds.md").read_text()
    assert "2 seeds" in table and "| 1 |" in table and "| 2 |" in table
    assert len((out / "seeds.csv").read_text().splitlines()) == 3
