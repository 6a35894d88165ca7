"""Each shipped opponent does what its docstring says."""

import math

import numpy as np
import pytest

import duel
from duel.play import play_game
from duel.plugins import Player
from tests.conftest import aircraft, make_scenario


def fly(red, blue, scenario, steps, seed=0):
    """Play up to ``steps`` steps; returns the per-step observations (k, 2, 13)."""
    env = duel.parallel_env(scenario)
    players = [Player(red, "red"), Player(blue, "blue")]
    for i, p in enumerate(players):
        p.reset(seed + i)
    obs, infos = env.reset(seed=seed)
    history = []
    for step in range(1, steps + 1):
        obs, _, _, _, infos = env.step({p.side: p.act(obs[p.side], infos[p.side], step) for p in players})
        history.append(np.stack([obs["red"], obs["blue"]]))
        if not env.agents:
            break
    return np.array(history)


def test_hold_keeps_everything():
    agent = duel.load_agent("hold")
    assert np.array_equal(agent.act(np.zeros(13), {}), np.zeros(3))


def test_random_is_uniform_in_the_box_and_reseeded_by_reset():
    agent = duel.load_agent("random")
    agent.reset("red", 1)
    a = np.array([agent.act(None, None) for _ in range(2000)])
    agent.reset("red", 1)
    assert np.array_equal(a[0], agent.act(None, None))
    assert a.min() >= -1 and a.max() <= 1 and abs(a.mean()) < 0.05


def test_pursuit_turns_its_nose_onto_the_opponent_and_matches_height():
    history = fly("pursuit", "hold", duel.load_scenario("training", position_m=0.0), 300)
    q_m, height_gap = np.degrees(history[:, 0, 11]), history[:, 0, 4] - history[:, 0, 1]
    assert q_m[0] > 70 and q_m[60:].max() < 5
    assert abs(height_gap[-1]) < 0.5 * abs(height_gap[0])


def test_pursuit_captures_a_straight_flier():
    result = play_game("pursuit", "hold", "pursued", seed=2)
    assert result.outcome == "red_capture"


def test_evade_breaks_off_the_nose_changes_height_and_speeds_up():
    # Blue starts 2 km ahead of red, inside red's zone; a 10 s capture time gives it room to act.
    scenario = make_scenario(aircraft(0, 3, 0), aircraft(2, 3, 0), max_steps=60, t_max=10.0)
    history = fly("hold", "evade", scenario, 60)
    held = fly("hold", "hold", scenario, 60)
    assert held[-1, 0, 11] < math.radians(1)  # a holder stays on red's nose...
    assert history[-1, 0, 11] > math.radians(20)  # ...the evader leaves the cone
    assert play_game("hold", "evade", scenario, seed=0).outcome == "timeout"
    assert history[-1, 1, 6] == pytest.approx(200)
    assert abs(history[-1, 1, 1] - 3000) > 200


def test_scripted_flies_its_programme_without_noise():
    scenario = make_scenario(aircraft(0, 3, 0, speed=70), aircraft(0, 3, 20, yaw_deg=90), max_steps=400)
    programme = "[[10, 80, 0, 0], [10, 80, 0, 10]]"
    history = fly("hold", f"scripted[noise=0.0,programme={programme}]", scenario, 200)
    heading = np.degrees(history[:, 1, 9])
    assert history[50, 1, 6] == pytest.approx(80)  # speed target
    assert heading[99] == pytest.approx(90)  # straight for 10 s
    assert heading[149] == pytest.approx(90 + 50, abs=0.01)  # then 10 deg/s


def test_scripted_turns_onto_an_enemy_near_its_nose():
    scenario = make_scenario(aircraft(0, 3, 0), aircraft(0, 3, 2.5, yaw_deg=-70), max_steps=100)
    history = fly("hold", "scripted[noise=0.0,engage_deg=30]", scenario, 100)
    q_blue = np.degrees(history[:, 1, 11])
    assert q_blue[0] < 30 and q_blue[20:].max() < 3


def test_scripted_noise_depends_on_the_seed():
    scenario = duel.load_scenario("training", position_m=0.0)
    a = fly("hold", "scripted", scenario, 50, seed=0)
    b = fly("hold", "scripted", scenario, 50, seed=1)
    assert not np.array_equal(a[:, 1], b[:, 1])


def test_scripted_ignores_an_enemy_on_its_nose_beyond_its_engagement_range():
    # Red 5 km dead ahead but 20 deg to the side of blue's heading: out of reach, so blue flies its programme.
    scenario = make_scenario(aircraft(0, 3, 0), aircraft(0, 3, 5, yaw_deg=-70), max_steps=100)
    far = fly("hold", "scripted[noise=0.0,programme=[[100, 80, 0, 0]]]", scenario, 30)
    assert np.degrees(far[:, 1, 9]) == pytest.approx(-70)
    near = fly("hold", "scripted[noise=0.0,programme=[[100, 80, 0, 0]],engage_range=inf]", scenario, 30)
    assert np.degrees(near[-1, 1, 11]) < 3
