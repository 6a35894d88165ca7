"""Scenario files: the three tables, overrides, and every kind of bad file."""

import math

import numpy as np
import pytest

import duel
from duel.errors import ScenarioError
from duel.sim.scenario import known_scenarios, load_scenario

GOOD = """
name = "mine"
description = "a test scenario"
[red]
position_km = [0, 3, 0]
pitch_deg = 0
yaw_deg = 0
speed = 100
[blue]
position_km = [5, 3, 0]
pitch_deg = 0
yaw_deg = 180
speed = 100
"""


def write(tmp_path, text, name="mine.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    "name, red, blue",
    [
        ("training", (2, 3.5, -3, 2, 50, 70), (-3.5, 3, 2, 1, -40, 75)),
        ("active_capture", (2, 2, 3, 2, 50, 70), (-2, 9, 3.5, 1, -40, 80)),
        ("pursued", (2.1, 2.9, 3.0, 2, 50, 70), (-1.8, 8.7, 3.6, 1, 70, 90)),
    ],
)
def test_shipped_scenarios_are_the_paper_tables(name, red, blue):
    scenario = load_scenario(name)
    assert scenario.max_steps == 2000 and scenario.randomize.position_m == 1000
    for side, row in (("red", red), ("blue", blue)):
        x, y, z, pitch, yaw, speed = row
        expected = [x * 1000, y * 1000, z * 1000, speed, math.radians(pitch), math.radians(yaw)]
        assert getattr(scenario, side).state() == pytest.approx(expected)
    assert np.allclose(
        scenario.sample_starts(np.random.default_rng(0), 3)[:, :, 3:], scenario.nominal_start()[None, :, 3:]
    )


def test_known_scenarios_and_paths(tmp_path):
    assert known_scenarios() == ["active_capture", "open", "pursued", "training"]
    scenario = load_scenario(write(tmp_path, GOOD))
    assert scenario.name == "mine" and scenario.max_steps == 2000 and scenario.rules.ground
    assert scenario.randomize.position_m == 0
    assert np.array_equal(scenario.sample_starts(np.random.default_rng(1), 1)[0], scenario.nominal_start())


def test_overrides():
    scenario = load_scenario("training", max_steps=10, position_m=0.0, ground=False, d_max=4000.0)
    assert (scenario.max_steps, scenario.randomize.position_m, scenario.rules.ground) == (10, 0, False)
    assert scenario.game_rules().d_max == 4000
    with pytest.raises(ScenarioError, match="unknown scenario override 'gravity'"):
        load_scenario("training", gravity=9.8)


def test_rules_table_in_a_file(tmp_path):
    scenario = load_scenario(write(tmp_path, GOOD + "[rules]\nground = false\nq_max_deg = 30\n"))
    assert not scenario.game_rules().ground and scenario.game_rules().q_max == pytest.approx(math.radians(30))


@pytest.mark.parametrize(
    "text, message",
    [
        ("name = ", "not valid TOML"),
        (GOOD.replace('description = "a test scenario"\n', ""), "missing key 'description'"),
        ("colour = 'red'\n" + GOOD, "unknown key 'colour'"),
        (GOOD.replace("[blue]", "[blue]\nwings = 2"), "unknown key 'blue.wings'"),
        (GOOD.replace("speed = 100\n[blue]", "speed = '100'\n[blue]"), "red.speed: Input should be a valid number"),
        (GOOD.replace("speed = 100\n[blue]", "speed = nan\n[blue]"), "red.speed: Input should be a finite number"),
        (GOOD.replace("speed = 100\n[blue]", "speed = inf\n[blue]"), "red.speed: Input should be a finite number"),
        (
            GOOD.replace("speed = 100\n[blue]", "speed = 250\n[blue]"),
            "red.speed: Input should be less than or equal to 200",
        ),
        (
            GOOD.replace("speed = 100\n[blue]", "speed = 30\n[blue]"),
            "red.speed: Input should be greater than or equal to 40",
        ),
        (
            GOOD.replace("pitch_deg = 0\nyaw_deg = 180", "pitch_deg = 75\nyaw_deg = 180"),
            "blue.pitch_deg: Input should be less than or equal to 60",
        ),
        (GOOD.replace("[5, 3, 0]", "[5, 3]"), "blue.position_km: List should have at least 3 items"),
        (GOOD.replace("[5, 3, 0]", "[0.5, 3, 0]"), "closer than d_min"),
        (GOOD + "[randomize]\nposition_m = 1500\n", "closer than d_min"),
        (GOOD.replace("[0, 3, 0]", "[0, -1, 0]"), "red can start at height"),
        ("max_steps = 0\n" + GOOD, "max_steps: Input should be greater than 0"),
        (GOOD + "[rules]\nground = 1\n", "rules.ground: Input should be a valid boolean"),
        (GOOD + "[rules]\nd_max = 500\n", "d_max (500.0) must exceed d_min"),
        (GOOD + "[randomize]\nspeed = [200, 60]\n", "randomize.speed: min 200 is above max 60"),
        (GOOD + "[randomize]\nspeed = [30, 60]\n", "randomize.speed.0: Input should be greater than or equal to 40"),
        (
            GOOD + "[randomize]\npitch_deg = [-70, 0]\n",
            "randomize.pitch_deg.0: Input should be greater than or equal to -60",
        ),
        (GOOD + "[randomize]\nyaw_deg = [0, 270]\n", "randomize.yaw_deg.1: Input should be less than or equal to 180"),
        (GOOD + "[randomize]\nrange_km = [3]\n", "randomize.range_km: List should have at least 2 items"),
        (GOOD + "[randomize]\nrange_km = [0.1, 5]\n", "closer than d_min"),
        (GOOD + "[randomize]\nheight_km = [0, 5]\n", "red can start at height 0 m"),
        (GOOD + "[randomize]\nwind = [0, 5]\n", "unknown key 'randomize.wind'"),
    ],
)
def test_bad_scenario_files_get_one_line_naming_the_file_and_fault(tmp_path, text, message):
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    line = str(err.value)
    assert "\n" not in line and line.startswith(str(path)) and message in line


def test_unknown_scenario_name_lists_the_known_ones():
    with pytest.raises(
        ScenarioError, match="unknown scenario 'trainig'; known: active_capture, open, pursued, training"
    ):
        load_scenario("trainig")
    with pytest.raises(ScenarioError, match="no such scenario file"):
        load_scenario("missing/file.toml")


def test_binary_file_is_refused(tmp_path):
    path = tmp_path / "bin.toml"
    path.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(path)


def test_env_takes_scenario_objects_and_paths(tmp_path):
    env = duel.parallel_env(write(tmp_path, GOOD))
    obs, _ = env.reset(seed=0)
    assert obs["red"][10] == pytest.approx(5000)


def test_open_draws_every_quantity_over_its_documented_range():
    starts = load_scenario("open").sample_starts(np.random.default_rng(0), 20_000)
    red, blue = starts[:, 0], starts[:, 1]
    horizontal = np.hypot(*(blue[:, [0, 2]] - red[:, [0, 2]]).T)
    assert 2000 <= horizontal.min() < 2100 and 14_900 < horizontal.max() <= 15_000
    bearing = np.degrees(np.arctan2(blue[:, 2] - red[:, 2], blue[:, 0] - red[:, 0]))
    assert bearing.min() < -175 and bearing.max() > 175
    assert np.all(np.histogram(bearing, bins=8, range=(-180, 180))[0] > 2000)  # every direction, evenly
    for column, low, high in ((1, 1000, 8000), (3, 60, 200)):
        values = starts[:, :, column]
        assert low <= values.min() < low + 0.01 * (high - low) and high - 0.01 * (high - low) < values.max() <= high
    assert np.degrees(starts[:, :, 4]).min() >= -20 and np.degrees(starts[:, :, 4]).max() <= 20
    yaw = np.degrees(starts[:, :, 5])
    assert yaw.min() > -180 and yaw.max() <= 180 and yaw.min() < -175 and yaw.max() > 175
    assert not np.array_equal(red[:, 1], blue[:, 1])  # each aircraft's own height
    again = load_scenario("open").sample_starts(np.random.default_rng(0), 20_000)
    assert np.array_equal(starts, again)


def test_a_drawn_quantity_replaces_the_tables_and_the_jitter_still_applies(tmp_path):
    scenario = load_scenario(write(tmp_path, GOOD + "[randomize]\nposition_m = 100\nspeed = [150, 160]\n"))
    starts = scenario.sample_starts(np.random.default_rng(3), 500)
    assert 150 <= starts[:, :, 3].min() and starts[:, :, 3].max() <= 160
    nominal = scenario.nominal_start()
    assert np.abs(starts[:, :, :3] - nominal[:, :3]).max() <= 100 and np.all(starts[:, :, 4:] == nominal[:, 4:])


@pytest.mark.parametrize("randomize", ["position_m = -0.0", "bearing_deg = [0.0, -0.0]", "yaw_deg = [0.0, -0.0]"])
def test_a_negative_zero_spread_or_span_plays_as_zero(tmp_path, randomize):
    # -0.0 passes ge=0.0 and min <= max, but rng.uniform(0.0, -0.0) refuses it: the first reset would crash.
    scenario = load_scenario(write(tmp_path, GOOD + f"[randomize]\n{randomize}\n"))
    starts = scenario.sample_starts(np.random.default_rng(0), 10)
    assert np.all(np.isfinite(starts))
    obs, _ = duel.parallel_env(scenario).reset(seed=0)
    assert np.all(np.isfinite(obs["red"]))
