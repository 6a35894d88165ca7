"""Each shipped opponent does what its docstring says."""

import math

import numpy as np
import pytest

import duel
from duel.arena.play import play_game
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


def test_scripted_engages_within_the_games_own_zone_reach():
    # The same 5 km, in a game whose zone reaches 6 km: within reach, so blue turns onto red.
    scenario = make_scenario(aircraft(0, 3, 0), aircraft(0, 3, 5, yaw_deg=-70), max_steps=100, d_max=6000.0)
    history = fly("hold", "scripted[noise=0.0,programme=[[100, 80, 0, 0]]]", scenario, 30)
    assert np.degrees(history[-1, 1, 11]) < 3


@pytest.mark.parametrize("name", ["scripted", "evade"])
def test_a_batch_flies_exactly_what_single_games_with_the_same_seeds_fly(name):
    from duel.plugins import BatchPlayer
    from duel.sim.seeds import agent_seed, game_seeds

    scenario = duel.load_scenario("training", max_steps=400)
    seeds = game_seeds(5, 100)
    singles = []
    for seed in seeds:  # the single-game act, as play_game calls it
        env, red, blue = duel.parallel_env(scenario), Player("pursuit", "red"), Player(name, "blue")
        red.reset(agent_seed(seed, "red"))
        blue.reset(agent_seed(seed, "blue"))
        obs, infos = env.reset(seed=seed)
        states = [env.state()]
        while env.agents:
            obs, _, _, _, infos = env.step({p.side: p.act(obs[p.side], infos[p.side], 0) for p in (red, blue)})
            states.append(env.state())
        singles.append(np.array(states))
    starts = np.stack([s[0] for s in singles])
    batch = duel.batch_env(100, scenario, starts=lambda rng, k: starts[:k] if k == 100 else starts[:k] * 0 + starts[0])
    red, blue = BatchPlayer("pursuit", "red", 100), BatchPlayer(name, "blue", 100)
    assert blue.batched
    obs, info = batch.reset()
    red.reset([agent_seed(s, "red") for s in seeds])
    blue.reset([agent_seed(s, "blue") for s in seeds])
    flown, alive = [[info["state"][g]] for g in range(100)], np.ones(100, dtype=bool)
    while alive.any():
        obs, _, _, _, info = batch.step(np.stack([red.act(obs[:, 0], info), blue.act(obs[:, 1], info)], axis=1))
        for g in np.flatnonzero(alive):
            flown[g].append(info["final_state"][g].copy())  # the env rewrites its arrays at the next step
        alive &= info["outcome"] == 0
    for g in range(100):
        assert np.array_equal(np.array(flown[g]), singles[g]), f"game {g} flew otherwise in the batch"


@pytest.mark.parametrize("name", ["scripted", "evade"])
def test_eval_batch_and_the_vector_face_fly_the_opponent_as_one_instance_per_game_would(name):
    from duel.arena.evaluate import evaluate

    one_by_one = f"tests/plugins/one_by_one.py:{name}"
    batched = evaluate("pursuit", name, "training", episodes=100, seed=3, batch=40)
    assert (
        batched.as_dict()["outcomes"]
        == evaluate("pursuit", one_by_one, "training", episodes=100, seed=3, batch=40).outcomes
    )
    assert batched.outcomes == evaluate("pursuit", name, "training", episodes=100, seed=3).outcomes
    assert batched.mean_steps == evaluate("pursuit", name, "training", episodes=100, seed=3).mean_steps
    together, apart = (
        duel.vector_env(16, name, "training", max_steps=300),
        duel.vector_env(16, one_by_one, "training", max_steps=300),
    )
    assert together.opponent.batched and not apart.opponent.batched
    a, _ = together.reset(seed=9)
    b, _ = apart.reset(seed=9)
    actions = np.random.default_rng(0).uniform(-1, 1, (1200, 16, 3)).astype(np.float32)
    ended = 0
    for action in actions:  # long enough for games to end and restart
        assert np.array_equal(a, b)
        a, _, _, _, info = together.step(action)
        b, _, _, _, _ = apart.step(action)
        ended += int(info["_final_obs"].sum())
    assert ended >= 3 * 16


def test_scripted_act_batch_without_a_reset_is_seeded_by_its_constructor():
    obs = duel.batch_env(4, "training", seed=0).reset()[0][:, 1]
    a, b = duel.load_agent("scripted[seed=3]"), duel.load_agent("scripted[seed=3]")
    assert np.array_equal(a.act_batch(obs, {}), b.act_batch(obs, {}))
    assert not np.array_equal(a.act_batch(obs, {}), duel.load_agent("scripted[seed=4]").act_batch(obs, {}))
