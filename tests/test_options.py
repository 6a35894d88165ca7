"""The four options: situations, rewards by hand, terminations, and their training envs."""

import math
import re

import gymnasium
import numpy as np
import pytest
from duel_agents.envs.option_env import OptionEnv, OptionGames, OptionVecEnv, SituationStarts, _observe_red
from duel_agents.options import NAMES, OPTIONS, get_option, load_prior, situation, terms, with_prior
from stable_baselines3.common.env_checker import check_env

import duel
from duel.errors import PluginError


def obs13(q_m_deg, q_t_deg, d):
    obs = np.zeros(13)
    obs[10], obs[11], obs[12] = d, math.radians(q_m_deg), math.radians(q_t_deg)
    return obs


@pytest.mark.parametrize(
    "q_m, q_t, d, expected",
    [
        (10, 10, 2000, "AG"),  # both in each other's zone
        (60, 10, 2000, "QE"),  # we are in its zone only
        (90, 40, 5000, "SC"),  # neither, it points at us more
        (40, 90, 5000, "QP"),  # neither, we point at it more
        (10, 90, 2000, "QP"),  # it is in our zone, we are not in its: converting a capture
        (10, 10, 4000, "QP"),  # out of range: neither zone; q_m = q_t is no advantage for it
        (10, 10, 900, "QP"),
    ],
)
def test_situations(q_m, q_t, d, expected):
    assert NAMES[situation(obs13(q_m, q_t, d))] == expected


def test_paper_rewards_by_hand():
    obs = obs13(10, 90, 2000)  # in our zone, in range
    t = terms(obs)
    assert (t["R_mq1"], t["R_mq2"], t["R_tq1"], t["R_tq2"]) == pytest.approx((-10 / 180, 1, -0.5, 0))
    assert (t["R_d1"], t["R_d2"], t["R_d3"]) == pytest.approx((1, 0, 2 / 3))
    no = np.array(False)
    reward = {name: float(OPTIONS[name].reward("paper", obs, no, no)) for name in NAMES}
    assert reward["QP"] == pytest.approx(0.5 * (1 - 10 / 180) + 0.5 * 1)
    assert reward["AG"] == pytest.approx(0.4 * (1 - 10 / 180) - 0.4 * (-0.5) + 0.2 * (1 + 0 + 2 / 15))
    assert reward["QE"] == pytest.approx(0.5 * (-0.5) - 0.5 * (1 + 2 / 15))
    assert reward["SC"] == pytest.approx(0.4 * (1 - 10 / 180) - 0.2 * (-0.5) + 0.4 * 2 / 3)
    far = obs13(30, 30, 6000)
    assert float(OPTIONS["QP"].reward("paper", far, no, no)) == pytest.approx(0.5 * (-30 / 180) + 0.5 * (-3 / 5))


def test_corrected_rewards_fix_the_signs_and_pay_the_ends():
    yes, no = np.array(True), np.array(False)
    qe = OPTIONS["QE"]
    # Escaping raises q_t: the corrected QE pays more at q_t = 90 than at q_t = 10; the paper's the reverse.
    assert qe.reward("corrected", obs13(90, 90, 2500), no, no) > qe.reward("corrected", obs13(90, 10, 2500), no, no)
    assert qe.reward("paper", obs13(90, 90, 2500), no, no) < qe.reward("paper", obs13(90, 10, 2500), no, no)
    qp = OPTIONS["QP"]
    base = qp.reward("corrected", obs13(10, 90, 2000), no, no)
    # By hand: the best QP step pays 0.5 (1 + 0) + 0.5 (1 + 0) = 1 (q_m = 0, in range, off its nose), the
    # worst 0.5 (-1 + 0) + 0.5 (0 - 3/5) - 0.5 = -1.3; success and failure bound what flying on could earn.
    assert qp.terminal_values("corrected") == pytest.approx((-1.3 / 0.01 - 5, 1.0 / 0.01 + 5))
    assert qp.reward("corrected", obs13(10, 90, 2000), yes, no) == pytest.approx(base + 105)
    assert qp.reward("corrected", obs13(10, 90, 2000), no, yes) == pytest.approx(base - 135)
    # A longer horizon raises the stakes with it, so that reaching the goal still pays more than hovering.
    assert qp.terminal_values("corrected", gamma=0.995) == pytest.approx((-1.3 / 0.005 - 5, 1.0 / 0.005 + 5))
    assert qp.reward("corrected", obs13(10, 90, 2000), yes, no, gamma=0.995) == pytest.approx(base + 205)
    assert qp.reward("paper", obs13(10, 90, 2000), yes, no) == qp.reward("paper", obs13(10, 90, 2000), no, no)


def test_terminations():
    ag, qe, sc, qp = (OPTIONS[n] for n in NAMES)
    captured, not_captured = np.array(True), np.array(False)
    assert ag.success(obs13(10, 40, 3500), not_captured) and not ag.success(obs13(10, 40, 4500), not_captured)
    assert not ag.success(obs13(10, 10, 2000), not_captured)
    assert qe.success(obs13(90, 25, 2000), not_captured) and not qe.success(obs13(90, 15, 2000), not_captured)
    assert sc.success(obs13(40, 90, 5000), not_captured) and sc.failure(obs13(90, 10, 2000))
    assert qp.success(obs13(10, 90, 2000), captured) and not qp.success(obs13(10, 90, 2000), not_captured)
    assert qp.failure(obs13(40, 10, 2000)) and not qp.failure(obs13(40, 10, 3500))


def test_unknown_option_is_refused():
    with pytest.raises(ValueError, match="unknown option 'XX'; known: AG, QE, SC, QP"):
        get_option("XX")
    assert get_option("qp").name == "QP"


@pytest.mark.parametrize("name", NAMES)
def test_starts_are_in_the_option_situation(name):
    starts = SituationStarts(get_option(name))(np.random.default_rng(0), 64)
    assert starts.shape == (64, 2, 6)
    assert (situation(_observe_red(starts)) == NAMES.index(name)).all()


def test_starts_mix_paper_scenarios_with_random_geometry():
    starts = SituationStarts(get_option("SC"), paper_share=1.0)(np.random.default_rng(1), 32)
    import duel

    table = np.stack([duel.load_scenario(s).nominal_start() for s in ("training", "active_capture", "pursued")])
    offsets = np.abs(starts[:, None, :, :3] - table[None, :, :, :3]).max(axis=(2, 3)).min(axis=1)
    assert (offsets <= 1000).all()  # every start is a paper table start, randomised


@pytest.mark.parametrize("name", NAMES)
def test_gymnasium_registration_and_sb3_check_env(name):
    env = gymnasium.make(f"duel/Option-{name}-v0")
    check_env(env.unwrapped)
    obs, _ = env.reset(seed=3)
    again, _ = env.reset(seed=3)
    assert obs.shape == (15,) and np.array_equal(obs, again)
    blue = env.unwrapped.games.info["state"][0, 1]
    assert np.array_equal(obs[13:], blue[4:6].astype(np.float32))  # blue's pitch and heading


def put(games, red, blue):
    """Restart game 0 of ``games`` at red and blue states (x, y, z, v, theta, phi)."""
    games.env.core.reset(np.zeros(1, np.int64), np.array([[red, blue]], dtype=float))
    games.obs = games.env.core.observe()
    games.info = games.env.state_info()


def test_gym_env_ends_on_the_option_termination_with_its_verdict():
    env = OptionEnv("QE", opponent="hold")
    env.reset(seed=0)
    # Blue 2 km behind red, red 15 degrees off its nose (QE); red turns hard away from that nose.
    put(env.games, [0, 3000, 0, 100, 0, 0], [-2000, 3000, 0, 100, 0, math.radians(15)])
    for step in range(1, 501):
        obs, _, terminated, truncated, info = env.step(np.array([0.0, 0.0, -1.0]))
        if terminated or truncated:
            break
    assert terminated and info == {"success": True, "failure": False, "outcome": None} and step < 21
    assert math.degrees(obs[12]) > 20  # q_t: out of its cone

    env.reset(seed=0)
    put(env.games, [0, 3000, 0, 100, 0, 0], [-2000, 3000, 0, 100, 0, 0])  # dead astern: no escape in 2 s
    for step in range(1, 501):
        _, _, terminated, truncated, info = env.step(np.array([0.0, 0.0, -1.0]))
        if terminated or truncated:
            break
    assert terminated and info == {"success": False, "failure": True, "outcome": "blue_capture"} and step == 21


def test_vec_env_is_seeded_and_flags_truncations_with_final_observations():
    a, b = OptionVecEnv("AG", 4, opponent="hold"), OptionVecEnv("AG", 4, opponent="hold")
    a.seed(5)
    b.seed(5)
    assert np.array_equal(a.reset(), b.reset())
    env = OptionVecEnv("SC", 2, opponent="hold", seed=1)
    env.reset()
    # Blue 5 km astern, pointing at red, out of range; both hold: SC's situation for its whole 500 steps.
    starts = np.zeros((2, 2, 6))
    starts[:, 0, :3] = [0, 3000, 0]
    starts[:, 1, :3] = [-5000, 3000, 0]
    starts[:, :, 3] = 100.0
    starts[:, 1, 4] = 0.01  # blue climbs a little: its pitch is in the option's observation
    env.games.env.core.reset(np.arange(2), starts)
    env.games.obs = env.games.env.core.observe()
    env.games.info = env.games.env.state_info()
    for step in range(500):
        env.step_async(np.zeros((2, 3)))
        obs, rewards, dones, infos = env.step_wait()
        if dones.any():
            break
    assert step == 499 and dones.all()
    assert all(info["TimeLimit.truncated"] for info in infos)
    final = infos[0]["terminal_observation"]
    assert final.shape == (15,) and final[10] == pytest.approx(5000, abs=1)  # still 5 km apart
    assert final[13] == pytest.approx(0.01) and final[14] == 0.0  # blue's attitude at the end, not the restart's
    assert not np.array_equal(final, obs[0])  # the game restarted


def test_a_zero_correction_on_the_pursuit_prior_flies_pursuit_exactly():
    on_prior = OptionGames("QP", 8, opponent="scripted", seed=4, prior="pursuit")
    plain = OptionGames("QP", 8, opponent="scripted", seed=4)
    on_prior.reset(), plain.reset()
    pursuit = duel.load_agent("pursuit")
    for _ in range(200):
        a = on_prior.step(np.zeros((8, 3)))
        b = plain.step(pursuit.act_batch(plain.obs[:, 0], plain.info))
        for x, y in zip(a[:4], b[:4]):
            assert np.array_equal(x, y)


def test_a_prior_is_a_shipped_controller_by_name_never_a_plugin_to_import(tmp_path):
    marker = tmp_path / "imported"
    plugin = tmp_path / "evil.py"
    plugin.write_text(
        f"from pathlib import Path\nPath({str(marker)!r}).write_text('x')\n"
        "class Evil:\n    def act(self, obs, info): return [0, 0, 0]\n"
        "    def act_batch(self, obs, info): return obs[:, :3] * 0\n"
    )
    for name in (f"{plugin}:Evil", "os:system[command='true']", "scripted", "pursuit[close_m=1]"):
        with pytest.raises(PluginError, match=re.escape(f"prior {name!r} is none of evade, hold, pursuit (or none)")):
            load_prior(name)
    assert not marker.exists()
    assert load_prior("pursuit").__self__.__class__.__name__ == "Pursuit" and load_prior(None) is None
    assert np.array_equal(with_prior(None, np.zeros((2, 13)), {}, np.full((2, 3), 0.5)), np.full((2, 3), 0.5))


def test_a_correction_can_turn_a_prior_at_full_rate_the_other_way():
    def turning_right(obs, info):
        return np.tile([0.0, 0.0, 1.0], (len(obs), 1))

    flown = with_prior(turning_right, np.zeros((3, 13)), {}, np.array([[0, 0, -1.0], [0, 0, -0.5], [0, 0, 0.5]]))
    assert flown[:, 2].tolist() == [-1.0, 0.0, 1.0]


def test_task_score_names_the_episodes_lost_at_once():
    from duel_agents.train.scores import task_score

    pursuit, holding = task_score("SC", "pursuit", episodes=60), task_score("SC", "hold", episodes=60)
    assert len(pursuit["quick_failures"]) <= 60 - pursuit["successes"]
    # An opponent that starts 20-30 degrees off our nose turns onto us in a step or two, whatever we do:
    # most episodes lost at once by pursuit are lost at once by holding still too.
    common = set(pursuit["quick_failures"]) & set(holding["quick_failures"])
    assert pursuit["quick_failures"] and len(common) >= 0.8 * len(pursuit["quick_failures"])


def test_an_option_reads_the_opponents_attitude_from_either_kind_of_info():
    from duel_agents.options import option_observation

    obs = np.zeros((1, 13))
    one_game = {"red": {"theta": 0.1, "phi": 0.2}, "blue": {"theta": 0.3, "phi": 0.4}}
    assert option_observation(obs, one_game, side=0)[0, 13:] == pytest.approx([0.3, 0.4])  # red sees blue
    assert option_observation(obs, one_game, side=1)[0, 13:] == pytest.approx([0.1, 0.2])  # blue sees red
    batch = {"state": np.array([[[0, 0, 0, 100, 0.1, 0.2], [0, 0, 0, 100, 0.3, 0.4]]])}
    assert option_observation(obs, batch, side=0)[0, 13:] == pytest.approx([0.3, 0.4])


def test_heading_features_give_the_opponents_flight_direction_in_our_frame():
    import torch
    from duel_agents.envs.option_env import observation_space
    from duel_agents.policies.features import OptionFeatures

    obs = torch.zeros(1, 15)
    obs[0, 9] = math.radians(90.0)  # we fly east
    obs[0, 14] = math.radians(180.0)  # it flies south: to our right
    relative = OptionFeatures(observation_space(), "relative")(obs)
    heading = OptionFeatures(observation_space(), "heading")(obs)
    assert torch.equal(heading[0, :12], relative[0])
    assert heading[0, 12:].tolist() == pytest.approx([0.0, 0.0, 1.0], abs=1e-6)  # ahead, above, right
