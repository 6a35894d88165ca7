"""Plug-ins: loading by registered name, module:attr and file, parameters, and misbehaviour."""

import re

import numpy as np
import pytest
from duel_opponents.scripted import Scripted
from hypothesis import given, settings
from hypothesis import strategies as st

import duel
from duel.arena.evaluate import evaluate
from duel.arena.play import play_game
from duel.errors import PluginError
from duel.plugins import AgentSpec, load_agent, parse_spec, registered
from duel.sim.seeds import game_seeds

BAD_AGENTS = """
import numpy as np

class Raises:
    def act(self, obs, info):
        if info["step"] >= 5:
            raise RuntimeError("boom")
        return np.zeros(3)

class WrongShape:
    def act(self, obs, info):
        return np.zeros(2)

class NotFinite:
    def act(self, obs, info):
        return np.array([0.0, np.nan if info["step"] >= 3 else 0.0, 0.0])

class Strings:
    def act(self, obs, info):
        return ["0.5", "0", "0"]

class BatchStrings:
    def act(self, obs, info):
        return np.zeros(3)

    def act_batch(self, obs, info):
        return np.full((len(obs), 3), "0")

class NoAct:
    pass

ready = Raises()
"""


@pytest.fixture
def bad_file(tmp_path):
    path = tmp_path / "bad_agents.py"
    path.write_text(BAD_AGENTS)
    return path


def test_shipped_opponents_are_registered_through_entry_points():
    assert {"hold", "random", "scripted", "pursuit", "evade"} <= set(registered())
    assert registered()["scripted"] == "duel_opponents.scripted:Scripted"


def test_load_by_name_module_and_file():
    assert type(load_agent("scripted")) is Scripted
    assert type(load_agent("duel_opponents.scripted:Scripted")) is Scripted
    assert type(load_agent("opponents/scripted.py:Scripted")).__name__ == "Scripted"
    assert type(duel.load_agent("examples/weave.py:Weave")).__name__ == "Weave"


def test_inline_parameters_are_toml_literals():
    spec = parse_spec("scripted[noise=0.25, engage_deg=45, programme=[[10, 80, 0, 5]]]")
    assert spec == AgentSpec("scripted", {"noise": 0.25, "engage_deg": 45, "programme": [[10, 80, 0, 5]]})
    agent = load_agent(spec)
    assert agent.noise == 0.25 and agent.programme.tolist() == [[10.0, 80.0, 0.0, 5.0]]
    assert str(spec) == "scripted[noise=0.25,engage_deg=45,programme=[[10,80,0,5]]]"
    assert parse_spec("evade[name=fast,flag=true]").params == {"name": "fast", "flag": True}


@settings(max_examples=300, deadline=None)
@given(text=st.text(st.characters(exclude_categories=("Cs",)), max_size=12), other=st.text(max_size=4))
def test_a_spec_printed_and_parsed_back_keeps_its_text_parameters(text, other):
    # Provenance and results lines store specs as text: a Windows path or a quote must come back as it was.
    spec = AgentSpec("x", {"path": text, "names": [other, text], "n": 2})
    assert parse_spec(str(spec)) == spec


@pytest.mark.parametrize(
    "spec, message",
    [
        (
            "nosuch",
            "unknown agent 'nosuch'; registered: egreedy_option, evade, flat_ppo, flat_sac, hold, option-AG, option-QE, "
            "option-QP, option-SC, pg_option, pg_option_joint, pg_option_paper, pursuit, random, rule_option, sb3, scripted",
        ),
        ("pursuti", "unknown agent 'pursuti' (did you mean 'pursuit'?); registered: egreedy_option, evade, "),
        ("runs/nothere", "runs/nothere: no such folder (an agent is a folder, a name, module:attr or file.py:attr)"),
        ("examples/weave.py", "examples/weave.py: a file; name the agent in it as examples/weave.py:ClassName"),
        ("duel_opponents.nosuch:X", "no module named 'duel_opponents.nosuch'"),
        ("duel_opponents.scripted:Nosuch", "module duel_opponents.scripted has no attribute 'Nosuch'"),
        ("missing/file.py:X", "missing/file.py: no such file"),
        ("scripted[wings=2]", "bad parameters {'wings': 2}"),
        (
            "examples/weave.py:Weave[amplitude=40]",
            "'amplitude'; it takes amplitude_deg=30.0, period_s=8.0 (did you mean 'amplitude_deg'?)",
        ),
        ("scripted[wings=2]", "; it takes programme=..., noise=0.1, engage_deg=30.0, engage_range=None, seed=None"),
        ("scripted[noise]", "parameter 'noise' is not key=value"),
    ],
)
def test_loading_errors_name_the_culprit(spec, message):
    with pytest.raises(PluginError, match=re.escape(message)):
        load_agent(spec)


def test_objects_without_act_and_instances_with_parameters_are_refused(bad_file):
    with pytest.raises(PluginError, match="has no act"):
        load_agent(f"{bad_file}:NoAct")
    with pytest.raises(PluginError, match="is an instance, it takes no parameters"):
        load_agent(f"{bad_file}:ready[x=1]")
    assert load_agent(f"{bad_file}:ready").act(np.zeros(13), {"step": 0}).shape == (3,)


@pytest.mark.parametrize(
    "attr, message",
    [
        ("Raises", r"Raises \(red\): act at step 6 raised RuntimeError: boom"),
        ("WrongShape", r"WrongShape \(red\) at step 1: act returned shape \(2,\), expected \(3,\)"),
        ("NotFinite", r"NotFinite \(red\) at step 4: act returned a non-finite action"),
        ("Strings", r"Strings \(red\) at step 1: act returned list, not numbers"),
    ],
)
def test_misbehaving_act_names_plugin_side_and_step(bad_file, attr, message):
    with pytest.raises(PluginError, match=message):
        play_game(f"{bad_file}:{attr}", "hold", "training", seed=0)


def test_the_batch_adapter_refuses_what_is_not_finite_numbers(bad_file):
    from duel.plugins import BatchPlayer

    obs, info = duel.batch_env(4, seed=0).reset()
    with pytest.raises(PluginError, match=r"BatchStrings \(red\): act_batch returned ndarray, not numbers"):
        BatchPlayer(f"{bad_file}:BatchStrings", "red", 4).act(obs[:, 0], info)
    with pytest.raises(PluginError, match=r"Strings \(red\) in game 0: act returned list, not numbers"):
        BatchPlayer(f"{bad_file}:Strings", "red", 4).act(obs[:, 0], info)
    late = BatchPlayer(f"{bad_file}:NotFinite", "red", 4)
    with pytest.raises(PluginError, match=r"NotFinite \(red\): non-finite action in game 0"):
        late.act(obs[:, 0], {**info, "step": np.full(4, 3)})


class SeedSpy:
    seen: list = []

    def reset(self, side, seed):
        self.seen.append((side, seed))

    def act(self, obs, info):
        return np.zeros(3)


def test_agents_get_reset_with_side_and_a_per_game_seed():
    scenario = duel.load_scenario("training", max_steps=3)
    for _ in range(2):
        play_game("tests.test_plugins:SeedSpy", "tests.test_plugins:SeedSpy", scenario, seed=9)
    play_game("tests.test_plugins:SeedSpy", "tests.test_plugins:SeedSpy", scenario, seed=10)
    sides, seeds = zip(*SeedSpy.seen)
    assert sides == ("red", "blue") * 3
    assert seeds[0] != seeds[1] and seeds[:2] == seeds[2:4] and seeds[4] != seeds[0]


def test_game_seeds_are_prefix_stable_and_distinct():
    assert game_seeds(0, 5) == game_seeds(0, 8)[:5]
    assert len(set(game_seeds(0, 100))) == 100 and game_seeds(1, 3) != game_seeds(0, 3)


def test_evaluation_repeats_exactly_whatever_the_workers():
    one = evaluate("random", "scripted", "training", episodes=6, seed=3, workers=1)
    two = evaluate("random", "scripted", "training", episodes=6, seed=3, workers=2)
    assert one.as_dict() == two.as_dict()
    assert sum(one.outcomes.values()) == 6


def test_success_rate_counts_red_captures_with_a_wilson_interval():
    result = evaluate("pursuit", "hold", duel.load_scenario("pursued"), episodes=10, seed=0)
    assert result.outcomes["red_capture"] == 10 and result.success_rate == 1.0
    low, high = result.ci95
    assert high == 1.0 and low == pytest.approx(0.7225, abs=1e-3)  # Wilson, 10/10


def test_batch_player_loops_plain_agents_and_matches_single_games():
    from duel.plugins import BatchPlayer

    k = 3
    env = duel.batch_env(k, "training", seed=4, position_m=0.0)
    obs, info = env.reset()
    blue = BatchPlayer("tests/plugins/one_by_one.py:scripted", "blue", k)
    assert not blue.batched and len(blue.agents) == k
    blue.reset([11, 12, 13])
    single = load_agent("scripted")
    single.reset("blue", 11)
    for _ in range(30):
        actions = np.zeros((k, 2, 3))
        actions[:, 1] = blue.act(obs[:, 1], info)
        expected = single.act(obs[0, 1], {})
        assert np.array_equal(actions[0, 1], expected)
        obs, _, _, _, info = env.step(actions)


def test_batch_player_uses_act_batch_when_offered_and_checks_it(bad_file):
    from duel.plugins import BatchPlayer

    player = BatchPlayer("random", "red", 5)
    assert player.batched and len(player.agents) == 1
    player.reset([1])
    actions = player.act(np.zeros((5, 13)), {})
    assert actions.shape == (5, 3) and np.abs(actions).max() <= 1
    broken = BatchPlayer(f"{bad_file}:WrongShape", "blue", 2)
    info = {"state": np.zeros((2, 2, 6)), "capture_timer": np.zeros((2, 2), int), "step": np.zeros(2, int)}
    with pytest.raises(PluginError, match=r"WrongShape \(blue\) in game 0: act returned shape \(2,\)"):
        broken.act(np.zeros((2, 13)), info)


@pytest.mark.parametrize(
    "folder, flown_by",
    [
        ("agents/checkpoints/PPO", "FlatPPO"),
        ("agents/checkpoints/selector", "PGOption"),
        ("agents/checkpoints/egreedy", "EGreedyOption"),
        ("agents/checkpoints/QP", "OptionQP"),
        ("agents/checkpoints/FLAT", "FlatSAC"),
    ],
)
def test_a_training_folder_is_an_agent_flown_by_what_it_holds(folder, flown_by):
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    agent = load_agent(str(root / folder))
    assert type(agent).__name__ == flown_by
    assert any(str(f).startswith(str(root / folder)) for f in agent.files)  # its own checkpoint, not the default


def test_a_folder_no_plugin_flies_is_one_line(tmp_path):
    (tmp_path / "notes.txt").write_text("nothing to fly")
    with pytest.raises(PluginError, match="a folder no plug-in flies"):
        load_agent(str(tmp_path))
    (tmp_path / "best.json").write_text('{"task": "XX"}')
    with pytest.raises(PluginError, match="best.json: not a duel-checkpoint description"):
        load_agent(str(tmp_path))
