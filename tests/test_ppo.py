"""duel train ppo: the run loop, the rewards, GAE, resume, bad input, and the policy as data."""

import json

import numpy as np
import pytest
import torch
from duel_agents.policies.ppo_agent import load_policy
from duel_agents.train.ppo import Games, gae, make_config, train

import duel
from duel.cli import main
from duel.errors import DuelError, PluginError

TINY = dict(
    steps=4096, games=64, rollout=16, eval_every=4096, eval_games=4, eval_scenarios="training", eval_opponents="pursuit"
)


def test_gae_matches_a_hand_computed_rollout():
    reward = torch.tensor([[1.0], [0.0], [2.0]])
    done = torch.tensor([[0.0], [1.0], [0.0]])  # the game ends at step 1; step 2 starts a new one
    value = torch.tensor([[0.5], [0.25], [1.0]])
    next_value = torch.tensor([4.0])
    g, lam = 0.9, 0.8
    d2 = 2.0 + g * 4.0 - 1.0
    d1 = 0.0 - 0.25  # no bootstrap through the end
    d0 = 1.0 + g * 0.25 - 0.5
    expected = torch.tensor([[d0 + g * lam * d1], [d1], [d2]])
    assert torch.allclose(gae(reward, done, value, next_value, g, lam), expected)


def test_the_learner_gets_the_outcome_the_draw_reward_and_telescoping_shaping():
    config = make_config(
        "smoke", games=8, opponent="hold", scenario="training", draw_reward=-0.25, shaping="angle", shaping_scale=0.5
    )
    games = Games(config, seed=0)
    games.env.core.max_steps = 30  # every game times out together: a draw for all
    start = games.potential.copy()
    for _ in range(30):
        before = games.potential.copy()
        reward, ended, outcome = games.step(np.zeros((8, 3)))
    assert ended.all() and (outcome == duel.Outcome.TIMEOUT).all()
    assert np.allclose(reward, -0.25 - before)  # the draw, and the potential left behind at the end
    # The shaping telescopes: the sum of gamma-discounted terms is -Phi(start) at the end, nothing else added.
    g = config.gamma
    games2 = Games(config, seed=0)
    games2.env.core.max_steps = 30
    discounted = np.zeros(8)
    for t in range(30):
        reward, _, _ = games2.step(np.zeros((8, 3)))
        discounted += g**t * (reward - (t == 29) * -0.25)
    assert np.allclose(discounted, -start)


def test_side_both_flies_both_colours_as_two_samples_per_game():
    games = Games(make_config("smoke", games=6, side="both", scenario="training"), seed=1)
    assert games.seen().shape == (12, 15) and not games.opponents
    reward, ended, outcome = games.step(np.zeros((12, 3)))
    assert reward.shape == ended.shape == (12,) and outcome.shape == (6,)


def test_a_run_trains_saves_a_policy_that_plays_and_records_its_provenance(tmp_path):
    out = tmp_path / "ppo"
    record = train("smoke", 3, out, progress=False, **TINY)
    assert record["trainer"] == "ppo" and record["env_steps"] == 4096 and len(record["evaluations"]) == 1
    assert record["config"]["games"] == 64 and record["commands"][0].startswith("duel train ppo --preset smoke")
    assert "--games 64" in record["commands"][0] and record["best"]["cells"]
    net, meta = load_policy(out)
    assert meta["format"] == "duel-checkpoint" and meta["provenance"]["env_steps"] == 4096
    result = duel.arena.play.play_game(f'flat_ppo[checkpoint="{out}"]', "pursuit", "training", seed=1)
    assert result.steps > 0
    again = train("smoke", 3, tmp_path / "again", progress=False, **TINY)  # one seed, one run
    assert (out / "policy.pt").read_bytes() == (tmp_path / "again" / "policy.pt").read_bytes()
    assert again["best"]["score"] == record["best"]["score"]


def test_resume_goes_on_with_the_runs_own_settings_and_keeps_every_command(tmp_path, capsys):
    out = tmp_path / "ppo"
    train("smoke", 0, out, progress=False, **{**TINY, "shaping": "none"})
    record = train(None, 0, out, resume=True, progress=False, steps=8192)
    assert record["env_steps"] == 8192 and len(record["commands"]) == 2 and len(record["evaluations"]) == 2
    assert record["config"]["shaping"] == "none" and record["config"]["games"] == 64  # the run's, not fast's
    assert "--resume" in record["commands"][1] and "--resume" not in record["commands"][0]
    assert main(["train", "ppo", "--out", str(out), "--resume", "--prior", "pursuit"]) == 2
    assert (
        "was trained with --prior none; --resume goes on with the same (not --prior pursuit)" in capsys.readouterr().err
    )
    (out / "last.pt").unlink()
    assert main(["train", "ppo", "--out", str(out), "--resume"]) == 2
    assert "no last.pt there" in capsys.readouterr().err


def test_a_policy_file_is_data_checked_before_use(tmp_path):
    out = tmp_path / "ppo"
    train("smoke", 0, out, progress=False, **TINY)
    weights = out / "policy.pt"
    weights.write_bytes(weights.read_bytes()[:-3] + b"abc")
    with pytest.raises(PluginError, match="does not match the SHA-256"):
        load_policy(out)
    meta = json.loads((out / "policy.json").read_text())
    (out / "policy.json").write_text(json.dumps({**meta, "weights": {**meta["weights"], "file": "../x.pt"}}))
    with pytest.raises(PluginError, match="must lie beside it"):
        load_policy(out)


@pytest.mark.parametrize(
    "args, message",
    [
        (["--preset", "huge"], "unknown preset 'huge'; known: fast, flat_ppo, smoke"),
        (["--side", "green"], "--side 'green': choose red, blue, either or both"),
        (["--shaping", "magic"], "--shaping 'magic': choose none, angle or angle_range"),
        (["--threads", "0"], "--threads 0: must be a whole number, 1 or more"),
        (["--games", "0"], "--games 0: must be a whole number from 1 to 65,536"),
        (["--eval-games", "70000"], "--eval-games 70000: must be a whole number from 1 to 65,536"),
        (["--learning-rate", "-1"], "--learning-rate -1.0: must be above 0"),
        (["--games", "1", "--rollout", "4", "--minibatches", "8"], "a rollout of 4 samples cannot fill them"),
        (["--games", "2", "--opponent", "scripted,pursuit,evade"], "3 opponents for 2 games"),
        (["--opponent", "nosuch"], "--opponent: unknown agent 'nosuch'"),
        (["--steps", "1000"], "--steps 1000: less than one update (1024 games x 64 steps)"),
        (["--task", "XY"], "--task 'XY': choose game, AG, QE, SC or QP"),
        (["--task", "QP", "--side", "either"], "an option is learnt as red"),
        (["--option-starts", "anywhere"], "--option-starts 'anywhere': choose situation or visited"),
        (["--init", "nowhere"], "--init: nowhere"),
        (["--scenario", "training,nowhere"], "unknown scenario 'nowhere'"),
    ],
)
def test_bad_settings_are_one_line_and_write_nothing(tmp_path, capsys, args, message):
    out = tmp_path / "ppo"
    assert main(["train", "ppo", "--out", str(out), *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err
    assert not out.exists()


def test_resume_of_another_trainers_folder_or_a_fresh_run_over_one_is_refused(tmp_path, capsys):
    other = tmp_path / "egreedy"
    other.mkdir()
    (other / "provenance.json").write_text(json.dumps({"command": "duel train egreedy"}))
    assert main(["train", "ppo", "--out", str(other), "--resume"]) == 2
    assert "written by duel train egreedy, not duel train ppo" in capsys.readouterr().err
    (other / "provenance.json").write_text(json.dumps({"trainer": "selector"}))
    assert main(["train", "ppo", "--out", str(other), "--resume"]) == 2
    assert "written by duel train selector, not duel train ppo" in capsys.readouterr().err
    assert main(["train", "ppo", "--out", str(other)]) == 2
    assert "holds a run already" in capsys.readouterr().err
    assert sorted(p.name for p in other.iterdir()) == ["provenance.json"]
    with pytest.raises(DuelError, match="no provenance.json there"):
        train("smoke", 0, tmp_path / "empty", resume=True)


def test_the_shipped_flat_ppo_still_scores_and_was_made_by_the_documented_command():
    from duel_agents.policies.ppo_agent import CHECKPOINT

    from duel.arena.evaluate import evaluate

    provenance = json.loads((CHECKPOINT / "provenance.json").read_text())
    command = "duel train ppo --preset flat_ppo --seed 0 --out agents/checkpoints/PPO"
    assert provenance["commands"][0].startswith(command)
    assert provenance["env_steps"] >= provenance["config"]["steps"] == 64_000_000
    meta = json.loads((CHECKPOINT / "policy.json").read_text())
    assert meta["provenance"]["env_steps"] == provenance["best"]["env_steps"] and meta["prior"] == "pursuit"
    training = evaluate("flat_ppo", "scripted", "training", episodes=60, seed=5, batch=60)
    assert training.success_rate >= 0.85  # pure pursuit, its prior, captures 37% of these games
    as_blue = evaluate("pursuit", "flat_ppo", "pursued", episodes=40, seed=5, batch=40)
    assert as_blue.outcomes["red_capture"] + as_blue.outcomes["blue_ground"] <= 2  # it does not lose to pursuit


def test_an_option_task_pays_the_options_reward_and_restarts_a_game_whose_option_ended():
    from duel_agents.options import get_option, situation, terms

    sc = get_option("SC")
    games = Games(make_config("smoke", task="SC", opponent="scripted", games=128, shaping="none"), seed=3)
    assert (situation(games.obs[:, 0]) == sc.index).all()  # every start is in the option's situation
    low, high = sc.terminal_values("corrected", 0.995)
    restarted = succeeded = 0
    for _ in range(60):
        reward, ended, outcome = games.step(np.zeros((128, 3)))
        per_step = sc.rewards["corrected"](terms(games.info["final_obs"][:, 0]))
        assert np.allclose(reward[~ended], per_step[~ended])  # on the way: the per-step reward alone
        assert (
            np.isclose(reward[ended] - per_step[ended], high)
            | np.isclose(reward[ended] - per_step[ended], low)
            | np.isclose(reward[ended], per_step[ended])
        ).all()  # at the end: success, failure, or 500 steps
        going_on = ended & (outcome == 0)
        assert (games.info["step"][going_on] == 0).all()  # a new start, in the situation again
        assert (situation(games.obs[going_on, 0]) == sc.index).all()
        restarted += going_on.sum()
        succeeded += np.isclose(reward[ended] - per_step[ended], high).sum()
    assert restarted > 10 and succeeded > 5


def test_a_hierarchy_flies_a_ppo_option_as_flat_ppo_flies_the_same_policy(tmp_path):
    from duel_agents.policies.hierarchy import Hierarchy
    from duel_agents.policies.ppo_agent import FlatPPO

    train(
        None,
        0,
        tmp_path / "QP",
        progress=False,
        task="QP",
        prior="pursuit",
        shaping="none",
        eval_opponents="scripted",
        **{k: v for k, v in TINY.items() if k != "eval_opponents"},
    )
    env = duel.batch_env(32, "open", seed=4)
    obs, info = env.reset()
    always_qp = Hierarchy(lambda seen, info: np.full(len(seen), 3), {"QP": str(tmp_path / "QP")})
    always_qp.reset("red", 0)
    flat = FlatPPO(str(tmp_path / "QP"))
    flat.reset("red", 0)
    assert np.array_equal(always_qp.act_batch(obs[:, 0], info), flat.act_batch(obs[:, 0], info))
    assert tmp_path / "QP" / "policy.pt" in always_qp.files


def test_visited_starts_are_states_met_in_play_in_the_options_situation():
    from duel_agents.envs.option_env import VisitedStarts, _observe_red
    from duel_agents.options import get_option, situation

    ag = get_option("AG")
    starts = VisitedStarts(ag, "pursuit", ["scripted"], ["training"], games=16)
    assert len(starts.bank) > 0 and (situation(_observe_red(starts.bank)) == ag.index).all()
    # the training scene's own starts are SC's: every banked state is one flown into
    assert (
        situation(_observe_red(duel.load_scenario("training").starts().sample(np.random.default_rng(0), 8))) != ag.index
    ).all()
    drawn = starts(np.random.default_rng(1), 400)
    assert (situation(_observe_red(drawn)) == ag.index).all()
    from_bank = (drawn[:, None] == starts.bank[None]).all(axis=(2, 3)).any(axis=1)
    assert 0.4 < from_bank.mean() < 0.6  # half from the bank, half from SituationStarts


def test_more_opponents_than_games_of_a_colour_is_refused_rather_than_never_met():
    # Four games of either colour are two a colour: a third opponent would sit out every game.
    config = make_config("smoke", games=4, side="either", opponent="hold,scripted,pursuit", scenario="training")
    with pytest.raises(
        DuelError, match="3 opponents but the learner has 2 games of a colour: raise --games to at least 6"
    ):
        Games(config, seed=0)
    assert len(Games(make_config("smoke", games=6, side="either", opponent="hold,scripted,pursuit"), 0).opponents) == 6
