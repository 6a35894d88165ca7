"""Every outcome of rules §4 at its exact step, and the order the rules are checked in."""

import math

import numpy as np
import pytest

import duel
from duel.sim.rules import Outcome, Rules, judge
from tests.conftest import HOLD, aircraft, make_scenario


def play_hold(scenario, limit=3000):
    """Both sides hold; returns every step's (outcome, infos, terminations, truncations)."""
    env = duel.parallel_env(scenario)
    env.reset(seed=0)
    history = []
    while env.agents and len(history) < limit:
        _, rewards, term, trunc, infos = env.step({"red": HOLD, "blue": HOLD})
        history.append((infos["red"]["outcome"], infos["red"], rewards, term, trunc))
    return history


def test_capture_needs_21_consecutive_steps_in_the_zone():
    assert Rules().capture_steps == 21
    # Blue flies 2 km straight ahead of red, same speed: always in red's zone, red never in blue's.
    history = play_hold(make_scenario(aircraft(0, 3, 0), aircraft(2, 3, 0)))
    assert len(history) == 21
    assert [h[0] for h in history[:20]] == [None] * 20
    assert history[19][1]["capture_timer"] == {"red": 20, "blue": 0}
    outcome, info, rewards, term, trunc = history[20]
    assert (outcome, info["winner"], info["step"]) == ("red_capture", "red", 21)
    assert rewards == {"red": 1.0, "blue": -1.0}
    assert term == {"red": True, "blue": True} and trunc == {"red": False, "blue": False}


def test_timer_resets_when_the_opponent_leaves_the_zone():
    # Blue runs away ahead of red, 6 m a step: d = 2900 + 6k leaves the 3 km zone on step 17.
    scenario = make_scenario(aircraft(0, 3, 0, speed=40), aircraft(2.9, 3, 0, speed=100), max_steps=30)
    history = play_hold(scenario)
    timers = [h[1]["capture_timer"]["red"] for h in history]
    assert timers[:17] == list(range(1, 17)) + [0]
    assert set(timers[17:]) == {0}
    assert history[-1][0] == "timeout"


def test_mutual_capture_when_both_hold_each_other_21_steps():
    # Head-on at 2.9 km, closing 8 m a step: both zones hold for 21 steps.
    history = play_hold(make_scenario(aircraft(0, 3, 0, speed=40), aircraft(2.9, 3, 0, speed=40, yaw_deg=180)))
    assert len(history) == 21
    assert history[-1][0] == "mutual_capture" and history[-1][1]["winner"] is None
    assert history[-1][2] == {"red": 0.0, "blue": 0.0}


def test_collision_below_d_min():
    # Head-on at 1010 m, closing 20 m a step: d = 990 m after the first step.
    history = play_hold(make_scenario(aircraft(0, 3, 0), aircraft(1.01, 3, 0, yaw_deg=180)))
    assert len(history) == 1
    assert history[0][0] == "collision" and history[0][1]["winner"] is None


def test_ground_loses_the_aircraft_on_the_step_it_reaches_y_zero():
    # From 100 m at -60° and 100 m/s, red sinks 8.66 m a step: at or below 0 on step 12.
    history = play_hold(make_scenario(aircraft(0, 0.1, 0, pitch_deg=-60), aircraft(0, 3, 5)))
    assert len(history) == 12
    assert history[-1][0] == "red_ground" and history[-1][1]["winner"] == "blue"
    assert history[-1][1]["red"]["y"] == pytest.approx(100 - 12 * 10 * math.sin(math.radians(60)))


def test_double_ground_is_a_draw():
    history = play_hold(make_scenario(aircraft(0, 0.1, 0, pitch_deg=-60), aircraft(0, 0.1, 5, pitch_deg=-60)))
    assert history[-1][0] == "double_ground" and history[-1][1]["winner"] is None


def test_ground_rule_can_be_switched_off():
    scenario = make_scenario(aircraft(0, 0.1, 0, pitch_deg=-60), aircraft(0, 3, 5), max_steps=30, ground=False)
    history = play_hold(scenario)
    assert history[-1][0] == "timeout" and history[-1][1]["red"]["y"] < 0


def test_timeout_is_a_truncation_not_a_termination():
    history = play_hold(make_scenario(aircraft(0, 3, 0), aircraft(0, 3, 8), max_steps=5))
    assert len(history) == 5
    outcome, info, rewards, term, trunc = history[-1]
    assert outcome == "timeout" and info["winner"] is None
    assert term == {"red": False, "blue": False} and trunc == {"red": True, "blue": True}
    assert all(h[0] is None for h in history[:-1])


@pytest.mark.parametrize(
    "d, red_y, blue_y, red_timer, blue_timer, steps, expected",
    [
        (900, -5, -5, 21, 21, 2000, Outcome.COLLISION),  # collision before everything
        (2000, -5, -5, 21, 21, 2000, Outcome.DOUBLE_GROUND),  # ground before capture
        (2000, 0, 50, 21, 0, 2000, Outcome.RED_GROUND),  # Y <= 0 counts, even capturing
        (2000, 50, -1, 0, 21, 10, Outcome.BLUE_GROUND),
        (2000, 50, 50, 21, 21, 2000, Outcome.MUTUAL_CAPTURE),  # capture before timeout
        (2000, 50, 50, 21, 20, 2000, Outcome.RED_CAPTURE),
        (2000, 50, 50, 3, 21, 10, Outcome.BLUE_CAPTURE),
        (2000, 50, 50, 20, 20, 2000, Outcome.TIMEOUT),
        (2000, 50, 50, 20, 20, 1999, Outcome.NONE),
    ],
)
def test_rules_are_checked_in_spec_order(d, red_y, blue_y, red_timer, blue_timer, steps, expected):
    rules = Rules()
    got = judge(
        float(d),
        float(red_y),
        float(blue_y),
        red_timer,
        blue_timer,
        steps,
        2000,
        rules.d_min,
        rules.capture_steps,
        rules.ground,
    )
    assert got == expected and type(got) is Outcome


def test_outcome_labels_and_winners():
    assert Outcome.RED_CAPTURE.label == "red_capture" and Outcome.NONE.label is None
    assert {o.label: o.winner for o in Outcome if o.winner} == {
        "red_capture": "red",
        "blue_ground": "red",
        "blue_capture": "blue",
        "red_ground": "blue",
    }


def test_the_zone_of_eq_5_is_open_at_every_edge_and_both_forms_agree():
    """In the zone: q_m < q_max and D_min < d < D_max, all strict (rules §4); the compiled test (in_zone)
    and the array form (zone_mask) say the same on a grid through every edge."""
    from duel.sim.rules import Rules, in_zone, zone_mask

    for rules in (Rules(), Rules(q_max_deg=30.0, d_min=500.0, d_max=4000.0)):
        q_max, d_min, d_max = rules.q_max, rules.d_min, rules.d_max
        edge = 1e-9
        assert in_zone(q_max - edge, (d_min + d_max) / 2, d_min, d_max, q_max)
        assert not in_zone(q_max, (d_min + d_max) / 2, d_min, d_max, q_max)
        assert not in_zone(0.0, d_min, d_min, d_max, q_max) and in_zone(0.0, d_min + edge, d_min, d_max, q_max)
        assert not in_zone(0.0, d_max, d_min, d_max, q_max) and in_zone(0.0, d_max - edge, d_min, d_max, q_max)
        q = np.array([0.0, q_max - edge, q_max, q_max + edge, np.pi])
        d = np.array([0.0, d_min, d_min + edge, (d_min + d_max) / 2, d_max - edge, d_max, 2 * d_max])
        grid_q, grid_d = np.meshgrid(q, d)
        compiled = np.array(
            [[in_zone(a, b, d_min, d_max, q_max) for a, b in zip(row_q, row_d)] for row_q, row_d in zip(grid_q, grid_d)]
        )
        assert np.array_equal(zone_mask(grid_q, grid_d, rules), compiled)
        assert compiled.sum() == 2 * 3  # two angles inside by three distances inside
