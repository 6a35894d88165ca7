"""The batched hierarchy, the PG selector, its trainer and the pg_option / egreedy_option plug-ins."""

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from duel_agents.envs.selector_env import FAILURE_RETURN, ChooserGames, episode_return
from duel_agents.options import NAMES, OPTION_STEPS, option_ends, option_observation
from duel_agents.policies.hierarchy import Hierarchy, rule_chooser
from duel_agents.policies.selector import SelectorNet, load_selector, save_selector
from duel_agents.train.scores import option_paths
from duel_agents.train.selector import reinforce_loss

import duel
from duel.arena.evaluate import evaluate, play_batch, play_many
from duel.cli import main
from duel.errors import PluginError
from duel.plugins import BatchPlayer
from duel.sim.seeds import game_seeds


def _observations(k, seed=0):
    """k option observations from real games at random moments (every situation appears)."""
    env = duel.batch_env(k, "training", seed=seed)
    obs, info = env.reset()
    rng = np.random.default_rng(seed)
    for _ in range(40):
        obs, _, _, _, info = env.step(rng.uniform(-1, 1, (k, 2, 3)))
    return option_observation(obs[:, 0], info)


def test_option_ends_applies_each_games_own_option():
    # Real observations, then a grid through the zone's edges (q at 20 degrees, d at 1, 3 and 4 km), each
    # row once under every running option (-1: none, then AG, QE, SC, QP), captured or not.
    q = np.radians([0.0, 19.999, 20.0, 20.001, 90.0, 180.0])
    d = np.array([900.0, 1000.0, 1000.1, 2999.9, 3000.0, 3500.0, 4000.0, 4000.1, 5000.0])
    grid = np.repeat(_observations(1), q.size * q.size * d.size, axis=0)
    grid[:, 11], grid[:, 12], grid[:, 10] = (a.ravel() for a in np.meshgrid(q, q, d, indexing="ij"))
    rows = np.concatenate([_observations(64), grid])
    seen = np.tile(rows, (5, 1))
    n = len(seen)
    running = np.repeat(np.arange(5) - 1, len(rows))
    captured = np.arange(n) % 2 == 0
    success, failure = option_ends(running, seen, captured)
    # Table 1 written out again from rules §4 and §7, not through the options' own functions.
    q_max, d_min, d_max = math.radians(20.0), 1000.0, 3000.0  # Python floats: compared in the observations' float32
    d, q_m, q_t = seen[:, 10], seen[:, 11], seen[:, 12]
    ours = (q_m < q_max) & (d_min < d) & (d < d_max)
    theirs = (q_t < q_max) & (d_min < d) & (d < d_max)
    advantage = ~theirs & (ours | (q_t >= q_m))  # QP's situation: no threat, and the opponent no better off
    expected_success = {
        -1: np.zeros(n, bool),
        0: ~theirs & (d <= d_max + 1000.0),  # AG: out of the mutual zone, still within 4 km
        1: ~theirs,  # QE: out of its zone
        2: advantage,  # SC: an advantage reached
        3: captured,  # QP: a capture
    }
    never = np.zeros(n, bool)
    expected_failure = {-1: never, 0: never, 1: never, 2: theirs, 3: theirs}
    for option in range(-1, 4):
        games = running == option
        assert np.array_equal(success[games], expected_success[option][games]), option
        assert np.array_equal(failure[games], (expected_failure[option] & ~expected_success[option])[games]), option
    assert success[running >= 0].any() and failure[running >= 0].any() and (~success & ~failure)[running >= 0].any()


def test_hierarchy_restarting_one_game_keeps_the_others_running_option():
    agent = duel.load_agent("rule_option")
    env = duel.batch_env(4, "training", seed=1)
    obs, info = env.reset()
    player = BatchPlayer("rule_option", "red", 4)
    player.agents[0] = agent
    player.reset([0, 1, 2, 3])
    player.act(obs[:, 0], info)
    running, steps = agent.running.copy(), agent.steps.copy()
    assert (running >= 0).all() and (steps == 1).all()
    player.reset([7], games=[2])  # game 2 restarts; the shared instance is not reset
    assert agent.running[2] == -1 and agent.steps[2] == 0
    keep = [0, 1, 3]
    assert (agent.running[keep] == running[keep]).all() and (agent.steps[keep] == 1).all()


def test_a_batch_of_games_chooses_as_each_game_alone():
    seen_batch = _observations(8, seed=3)
    raw = seen_batch[:, :13]
    state = np.zeros((8, 2, 6))
    state[:, 1, 4:6] = seen_batch[:, 13:15]
    together = Hierarchy(rule_chooser)
    together.act_batch(raw, {"state": state})
    for i in range(8):
        alone = Hierarchy(rule_chooser)
        alone.act_batch(raw[i : i + 1], {"state": state[i : i + 1]})
        assert alone.running[0] == together.running[i]


def test_hierarchy_holds_an_option_until_it_ends_then_chooses_again():
    """Two games flying apart, 20 km and more: no zone is ever entered, so QP runs its 500 steps (Table 1),
    and the selector is asked at the first step and again at the 501st, for both games, and never between."""
    calls = []

    def always_qp(seen, info):
        calls.append((step, len(seen)))
        return np.full(len(seen), NAMES.index("QP"))

    def apart(_rng, k):
        starts = np.zeros((k, 2, 6))
        starts[:, :, 1], starts[:, :, 3] = 3000.0, 100.0
        starts[:, 1, 0], starts[:, 1, 5] = -20000.0, np.pi  # blue 20 km south, flying south; red north
        return starts

    agent = Hierarchy(always_qp)
    env = duel.batch_env(2, "training", starts=apart)
    obs, info = env.reset()
    for step in range(OPTION_STEPS + 2):
        agent.act_batch(obs[:, 0], info)
        obs, _, _, _, info = env.step(np.zeros((2, 2, 3)))
    assert calls == [(0, 2), (OPTION_STEPS, 2)]


def test_play_batch_plays_the_same_games_as_play_many():
    seeds = game_seeds(3, 12)
    one_by_one = [(r.outcome, r.steps, r.winner) for r in play_many("pursuit", "scripted", "training", seeds)]
    batched = [(r.outcome, r.steps, r.winner) for r in play_batch("pursuit", "scripted", "training", seeds, 5)]
    assert batched == one_by_one


def test_episode_return_is_eq_9():
    success = np.array([True, False, False])
    draw = np.array([False, True, False])
    plain = episode_return(success, np.array([50.0, 10.0, 10.0]), np.array([100, 10, 10]))
    assert plain.tolist() == [0.5, FAILURE_RETURN, FAILURE_RETURN]
    assert episode_return(success, np.array([50.0, 10.0, 10.0]), np.array([100, 10, 10]), draw, -1.5).tolist() == [
        0.5,
        -1.5,
        FAILURE_RETURN,
    ]


def test_reinforce_step_raises_the_probability_of_options_with_high_returns():
    torch.manual_seed(0)
    net = SelectorNet()
    seen = torch.as_tensor(_observations(32))
    chosen = torch.arange(32) % 4
    advantage = torch.where(chosen == 2, 1.0, -1.0)
    before = torch.softmax(net(seen), -1)[:, 2].mean()
    optimiser = torch.optim.SGD(net.parameters(), lr=0.5)
    loss, _ = reinforce_loss(net, seen, chosen, advantage, episodes=32, entropy_coef=0.0)
    loss.backward()
    optimiser.step()
    assert torch.softmax(net(seen), -1)[:, 2].mean() > before + 0.01


def _saved_selector(tmp_path):
    folder = tmp_path / "sel"
    save_selector(SelectorNet(), folder, option_paths(None))
    return folder


def test_a_saved_selector_loads_and_flies_with_its_options(tmp_path):
    folder = _saved_selector(tmp_path)
    net, paths = load_selector(folder)
    recorded = json.loads((folder / "selector.json").read_text())["options"]
    assert paths == [str(folder / recorded[name]["path"]) for name in NAMES]
    agent = duel.load_agent(f'pg_option[checkpoint="{folder}"]')
    result = evaluate(f'pg_option[checkpoint="{folder}"]', "scripted", "training", episodes=2, seed=0, batch=2)
    assert sum(result.outcomes.values()) == 2 and agent.option is None


@pytest.mark.parametrize(
    "break_it, message",
    [
        (
            lambda f: (f / "selector.json").write_text(
                json.dumps(
                    {
                        **json.loads((f / "selector.json").read_text()),
                        "sizes": {"observation": 9, "action": 4, "hidden": [64]},
                    }
                )
            ),
            "this version feeds",
        ),
        (
            lambda f: (f / "selector.json").write_text(
                json.dumps(
                    {
                        **json.loads((f / "selector.json").read_text()),
                        "options": {"A": {"path": "a", "sha256": "0" * 64}},
                    }
                )
            ),
            "chooses between",
        ),
        (
            lambda f: (f / "selector.json").write_text(
                json.dumps({**json.loads((f / "selector.json").read_text()), "network": "q_values"})
            ),
            "not a policy-gradient selector",
        ),
        (
            lambda f: (f / "selector.pt").write_bytes(b"not torch"),
            "selector.pt: does not match the SHA-256 in selector.json",
        ),
        (lambda f: (f / "selector.json").unlink(), "no selector.json"),
    ],
)
def test_a_selector_that_does_not_fit_is_refused_in_one_line(tmp_path, break_it, message):
    folder = _saved_selector(tmp_path)
    break_it(folder)
    with pytest.raises(PluginError, match=message):
        load_selector(folder)


def test_a_selector_is_refused_with_options_it_was_not_trained_on(tmp_path):
    options = tmp_path / "options"
    for name in NAMES:
        shutil.copytree(Path(option_paths(None)[NAMES.index(name)]).parent, options / name)
    folder = tmp_path / "sel"
    save_selector(SelectorNet(), folder, option_paths(options))
    for file in ("best.json", "best.pt"):  # QP swapped for AG
        shutil.copy(options / "AG" / file, options / "QP" / file)
    with pytest.raises(PluginError, match="option QP .* not the one the selector was trained with"):
        load_selector(folder)
    with pytest.raises(PluginError, match="no such selector folder"):
        load_selector(tmp_path / "missing")


def test_chooser_games_report_every_decision_and_end():
    games = ChooserGames(rule_chooser, option_paths(None), ["scripted", "pursuit"], 4, seed=0)
    decided = ended = 0
    for step in range(400):
        events = games.step()
        if step == 0:
            assert events.decided.tolist() == [0, 1, 2, 3] and (events.clock == 0).all()
        decided += events.decided.size
        ended += events.ended.size
        assert np.isin(events.returns[~events.success], [FAILURE_RETURN]).all()
    assert ended >= 1 and decided > 4


SHORT_SCENE = Path(__file__).parent / "data" / "short.toml"
"""The training scene cut to 200 steps: a trainer's test plays its whole games in seconds."""


def _train(out, *extra):
    return subprocess.run(
        [
            sys.executable,
            "-m",
            "duel.cli",
            "train",
            "selector",
            "--preset",
            "fast",
            "--seed",
            "1",
            "--out",
            str(out),
            "--steps",
            "50",
            "--games",
            "16",
            "--batch-episodes",
            "16",
            "--eval-every",
            "25",
            "--eval-games",
            "4",
            "--scenario",
            str(SHORT_SCENE),
            "--opponent",
            "scripted",
            *extra,
        ],
        capture_output=True,
        text=True,
    )


def test_train_selector_writes_checkpoint_curve_and_provenance_and_resumes(tmp_path):
    out = tmp_path / "sel"
    done = _train(out)
    assert done.returncode == 0, done.stderr
    provenance = json.loads((out / "provenance.json").read_text())
    assert provenance["episodes"] >= 50 and provenance["curve"][0]["episodes"] == 50
    assert (out / "curve.png").read_bytes()[:4] == b"\x89PNG" and (out / "last" / "state.pt").is_file()
    assert json.loads((out / "selector.json").read_text())["kind"] == "selector"
    resumed = subprocess.run(
        [sys.executable, "-m", "duel.cli", "train", "selector", "--out", str(out), "--resume", "--steps", "75"],
        capture_output=True,
        text=True,
    )
    assert resumed.returncode == 0, resumed.stderr
    provenance = json.loads((out / "provenance.json").read_text())
    assert provenance["episodes"] >= 75 and len(provenance["commands"]) == 2
    # the resumed run keeps its cadence: every 25 episodes (32, 64, 80: 16 games end together), not only at its end
    assert "--resume" in provenance["commands"][1] and len(provenance["evaluations"]) == 3


def test_the_same_seed_trains_the_same_selector(tmp_path):
    for name in ("a", "b"):
        assert _train(tmp_path / name, "--steps", "32", "--eval-every", "1000").returncode == 0
    a = torch.load(tmp_path / "a" / "last" / "selector.pt", weights_only=True)
    b = torch.load(tmp_path / "b" / "last" / "selector.pt", weights_only=True)
    assert all(torch.equal(a[key], b[key]) for key in a)


@pytest.mark.parametrize(
    "args, message",
    [
        (["--preset", "nosuch"], "unknown preset 'nosuch'"),
        (["--opponent", "scripted,nosuch"], "unknown agent 'nosuch'"),
        (["--options", "/nonexistent"], "no option checkpoints"),
        (["--resume"], "nothing to resume from"),
    ],
)
def test_train_selector_bad_input_is_one_line_and_writes_nothing(tmp_path, args, message, capsys):
    out = tmp_path / "sel"
    assert main(["train", "selector", "--out", str(out), *args]) == 2
    said = capsys.readouterr().err
    assert message in said and len(said.strip().splitlines()) == 1
    assert not out.exists()


def test_pg_option_with_a_missing_checkpoint_is_one_line(tmp_path, capsys):
    assert main(["run", "--red", f'pg_option[checkpoint="{tmp_path}/x"]', "--blue", "scripted"]) == 2
    said = capsys.readouterr().err
    assert "no such selector folder" in said and len(said.strip().splitlines()) == 1


TINY_OPTIONS = {
    name: {"steps": 64, "eval_every": 32, "games": 4, "learning_starts": 16, "eval_games": 4} for name in NAMES
}
"""A pipeline's option stages in seconds: 64 steps each."""
TINY_SELECTOR = {
    "steps": 16,
    "games": 8,
    "batch_episodes": 8,
    "eval_every": 16,
    "eval_games": 4,
    "opponent": "scripted",
    "scenario": str(SHORT_SCENE),
}


def test_pipeline_trains_options_then_a_selector_that_pg_option_flies(tmp_path):
    from duel_agents.train.pipeline import run_pipeline

    from duel.errors import DuelError

    tiny, settings = TINY_OPTIONS, TINY_SELECTOR
    record = run_pipeline("fast", 0, tmp_path / "run", option_settings=tiny, selector_settings=settings)
    assert [stage["stage"] for stage in record["stages"]] == [*NAMES, "selector"]
    assert all(stage["commands"][0].startswith("duel train") for stage in record["stages"])
    _, paths = load_selector(tmp_path / "run" / "selector")
    assert paths == [str(tmp_path / "run" / "selector" / ".." / name / "best.json") for name in NAMES]
    assert evaluate(f'pg_option[checkpoint="{tmp_path}/run/selector"]', "scripted", episodes=1, batch=1).episodes == 1
    with pytest.raises(DuelError, match="not empty: pass --resume"):
        run_pipeline("fast", 0, tmp_path / "run")
    again = run_pipeline("fast", 0, tmp_path / "run", resume=True, option_settings=tiny, selector_settings=settings)
    assert len(again["stages"]) == len(record["stages"])  # every stage was done: nothing trained again


def test_a_pipeline_cut_halfway_through_an_option_resumes_it_and_trains_the_rest(tmp_path):
    from duel_agents.train.pipeline import run_pipeline
    from duel_agents.train.sac_option import train

    tiny, selector = TINY_OPTIONS, TINY_SELECTOR
    # The QP stage cut at 32 of its 64 steps, before any other stage ran: its folder holds last.zip.
    train("QP", "fast", 0, tmp_path / "run" / "QP", progress=False, **{**tiny["QP"], "steps": 32})
    cut = json.loads((tmp_path / "run" / "QP" / "provenance.json").read_text())
    assert cut["env_steps"] == 32 and len(cut["commands"]) == 1
    record = run_pipeline("fast", 0, tmp_path / "run", resume=True, option_settings=tiny, selector_settings=selector)
    assert sorted(stage["stage"] for stage in record["stages"]) == sorted([*NAMES, "selector"])
    resumed = json.loads((tmp_path / "run" / "QP" / "provenance.json").read_text())
    assert resumed["env_steps"] == 64 and "--resume" in resumed["commands"][1]
    for name in ("AG", "QE", "SC"):  # trained from the start, once
        assert len(json.loads((tmp_path / "run" / name / "provenance.json").read_text())["commands"]) == 1
    assert evaluate(f'pg_option[checkpoint="{tmp_path}/run/selector"]', "scripted", episodes=1, batch=1).episodes == 1


@pytest.mark.slow  # six trainings end to end: the suite's longest test
def test_the_league5_pipeline_trains_a_flat_option_four_ppo_options_then_a_selector_over_five(tmp_path):
    from duel_agents.options import WITH_FLAT
    from duel_agents.train.pipeline import run_pipeline

    small = {
        "steps": 8192,
        "games": 64,
        "rollout": 16,
        "minibatches": 4,
        "eval_every": 8192,
        "eval_games": 4,
        "league_snapshot_every": 4096,
        "league_payoff_games": 2,
    }
    flat = {**small, "eval_scenarios": "training", "threads": 1}
    del flat["league_snapshot_every"], flat["league_payoff_games"]
    settings = {
        "steps": 16,
        "games": 8,
        "batch_episodes": 8,
        "eval_every": 16,
        "eval_games": 2,
        "league_snapshot_every": 8,
        "league_payoff_games": 2,
        "scenario": "training",
    }
    record = run_pipeline(
        "league5",
        0,
        tmp_path / "run",
        option_settings={name: small for name in NAMES},
        selector_settings=settings,
        flat_settings=flat,
    )
    assert [stage["stage"] for stage in record["stages"]] == ["FLAT", *NAMES, "selector"]
    assert (
        record["stages"][1]["commands"][0].startswith("duel train ppo")
        and "--task AG" in record["stages"][1]["commands"][0]
        and "--opponent league" in record["stages"][1]["commands"][0]
    )
    net, paths = load_selector(tmp_path / "run" / "selector")
    assert len(paths) == 5 and paths[-1].endswith("FLAT/policy.json")
    assert net(torch.zeros(3, 15)).shape == (3, len(WITH_FLAT))
    assert json.loads((tmp_path / "run" / "selector" / "league.json").read_text())["snapshots"]
    assert evaluate(str(tmp_path / "run"), "pursuit", episodes=2, batch=2).episodes == 2  # the folder flies


def test_the_paper_presets_pg_option_captures_scripted_in_the_training_scene():
    # 50 seeded games; docs/pg_option.md has the 500-game figures (97.4% on seeds 2026).
    result = evaluate("pg_option_paper", "scripted", "training", episodes=50, seed=0, batch=50)
    assert result.success_rate >= 0.95


@pytest.mark.parametrize("agent", ["pg_option", "pg_option_joint"])
def test_the_league_trained_pg_options_hold_pursuit_from_either_colour_and_capture_scripted(agent):
    # docs/pg_option.md: each loses at most 1 of 600 colour-swapped games to pursuit, and captures 99.6% or more
    # of 500 scripted games in active_capture; the paper preset's loses 93% to pursuit.
    seeds = game_seeds(7, 25)
    held = [r.winner != "blue" for r in play_batch(agent, "pursuit", "training", seeds, parallel=25)] + [
        r.winner != "red" for r in play_batch("pursuit", agent, "training", seeds, parallel=25)
    ]
    assert sum(held) >= 0.95 * 50
    assert evaluate(agent, "scripted", "active_capture", episodes=50, seed=0, batch=50).success_rate >= 0.95


def test_shipped_selectors_provenance_names_their_commands_and_options():
    from duel_agents.options import WITH_FLAT
    from duel_agents.policies.selector import DEFAULT_SELECTOR, PAPER_SELECTOR

    provenance = json.loads((PAPER_SELECTOR / "provenance.json").read_text())
    assert provenance["commands"][0].startswith("duel train selector") and "--init" in provenance["commands"][0]
    assert provenance["best"]["episodes"] <= provenance["episodes"]
    _, paths = load_selector(PAPER_SELECTOR)
    assert paths == [str(PAPER_SELECTOR / ".." / name / "best.json") for name in NAMES]
    pipeline = json.loads((DEFAULT_SELECTOR.parent / "provenance.json").read_text())
    # trained when today's --preset league5 was called league (CHANGELOG)
    assert pipeline["command"] == "duel train pg-option --preset league --seed 0 --out runs/pg_league5"
    assert [stage["stage"] for stage in pipeline["stages"]] == ["FLAT", *NAMES, "selector"]
    assert pipeline["wall_time_s"] <= 30 * 60
    _, paths = load_selector(DEFAULT_SELECTOR)
    assert paths == [str(DEFAULT_SELECTOR / ".." / name / "policy.json") for name in WITH_FLAT]


def test_shipped_egreedy_option_still_scores():
    # 50 seeded games per scene (measured when shipped: 34%, 20%, 66%); a broken checkpoint or option set scores 0.
    rates = [
        evaluate("egreedy_option", "scripted", scenario, episodes=50, seed=0, batch=50).success_rate
        for scenario in ("training", "pursued")
    ]
    assert rates[0] >= 0.2 and rates[1] >= 0.5


def test_a_boolean_setting_is_a_switch_and_also_takes_the_provenance_spelling():
    import argparse

    from duel_agents.train.config import add_flags, overrides
    from duel_agents.train.selector import SelectorConfig

    parser = argparse.ArgumentParser()
    add_flags(parser, SelectorConfig)
    assert overrides(parser.parse_args(["--value-baseline"]), SelectorConfig) == {"value_baseline": True}
    assert overrides(parser.parse_args(["--baseline", "false"]), SelectorConfig) == {"baseline": False}
    with pytest.raises(SystemExit):
        parser.parse_args(["--baseline", "maybe"])


def test_shipped_flat_sac_still_scores():
    # 50 seeded games; docs/pg_option.md has the 500-game figures (98.4% on seeds 2026).
    provenance = json.loads(
        (Path(__file__).resolve().parent.parent / "agents/checkpoints/FLAT/provenance.json").read_text()
    )
    assert provenance["env_steps"] == 3_893_248 and provenance["commands"][0].startswith("duel train option FLAT")
    result = evaluate("flat_sac", "scripted", "training", episodes=50, seed=0, batch=50)
    assert result.success_rate >= 0.9


def test_a_sampling_selector_plays_the_same_game_from_the_same_seed():
    from duel.arena.play import play_game

    spec = 'pg_option_paper[play="sample"]'
    first, again = (play_game(spec, "scripted", "training", seed=3, record=True) for _ in range(2))
    assert first.trace.options["red"] == again.trace.options["red"] and first.steps == again.steps
    other = play_game(spec, "scripted", "training", seed=4, record=True)
    assert other.trace.options["red"] != first.trace.options["red"]
    with pytest.raises(PluginError, match="play='often'; choose sample or greedy"):
        evaluate('pg_option[play="often"]', "scripted", episodes=1)


def test_ppo_over_options_trains_a_selector_with_a_value_head(tmp_path):
    from duel_agents.train.selector import train

    out = tmp_path / "ppo"
    record = train(
        "ppo",
        2,
        out,
        progress=False,
        steps=32,
        games=16,
        batch_episodes=16,
        eval_every=32,
        eval_games=4,
        opponent="scripted",
    )
    assert record["config"]["algo"] == "ppo" and record["episodes"] >= 32 and record["trainer"] == "selector"
    state = torch.load(out / "last" / "state.pt", weights_only=True)
    assert "critic" in state  # the value head trained beside the selector
    torch.manual_seed(2)
    before = SelectorNet((64, 64))  # the trainer's own start at seed 2
    assert all(a.shape == b.shape for a, b in zip(state["net"].values(), before.state_dict().values()))
    assert any(not torch.equal(a, b) for a, b in zip(state["net"].values(), before.state_dict().values()))
    refused = _train(tmp_path / "bad", "--algo", "sarsa")
    assert refused.returncode == 2 and refused.stderr.strip().endswith("--algo 'sarsa': choose reinforce or ppo")
