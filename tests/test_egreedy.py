"""duel train egreedy: the ε-greedy option baseline trains (in a league too), saves a selector that loads, and
refuses bad counts."""

import json
from pathlib import Path

import numpy as np
import pytest
from duel_agents.train.egreedy import train

import duel
from duel.errors import DuelError

SHORT_SCENE = Path(__file__).parent / "data" / "short.toml"


def test_a_tiny_run_trains_saves_and_the_plugin_flies_it(tmp_path):
    out = tmp_path / "eg"
    record = train(
        seed=0,
        out=out,
        progress=False,
        steps=32,
        games=16,
        epsilon_episodes=16,
        batch_size=32,
        buffer_size=2000,
        target_every=10,
        eval_every=32,
        eval_games=4,
        opponent="league",  # the league's settings are every trainer's: scripted and the Q-network's snapshots
        league_members="scripted",
        league_snapshot_every=16,
        league_payoff_games=1,
        scenario="training",
    )
    provenance = json.loads((out / "provenance.json").read_text())
    assert provenance["trainer"] == "egreedy" and provenance == json.loads(json.dumps(record))
    assert provenance["episodes"] >= 32 and provenance["evaluations"]
    assert set(provenance["best"]["per_opponent"]) == {"scripted"}  # evaluated against the fixed members
    league = json.loads((out / "league.json").read_text())
    assert league["fixed"] == ["scripted"] and league["snapshots"] and league["payoff"]
    assert all(m["spec"].startswith("egreedy_option[checkpoint=") for m in league["members"][1:])
    assert sum(m["games"] for m in league["members"]) > 0
    agent = duel.load_agent(f'egreedy_option[checkpoint="{out}"]')
    agent.reset("red", 0)
    action = agent.act(np.zeros(13, np.float32), duel.parallel_env().reset(seed=0)[1]["red"])
    assert action.shape == (3,) and np.isfinite(action).all() and agent.option in ("AG", "QE", "SC", "QP")


@pytest.mark.parametrize(
    "setting, said",
    [
        ("epsilon_episodes", "--epsilon-episodes 0: must be 1 or more"),
        ("eval_every", "--eval-every 0: must be 1 or more"),
        ("games", "--games 0: must be a whole number from 1 to 65,536"),
    ],
)
def test_counts_below_one_are_one_line_before_anything_is_written(setting, said, tmp_path):
    with pytest.raises(DuelError, match=said):
        train(out=tmp_path / "eg", progress=False, **{setting: 0})
    assert not (tmp_path / "eg").exists()


def test_ctrl_c_keeps_the_learner_and_the_episodes_it_had_seen(tmp_path, monkeypatch):
    from duel_agents.train import egreedy

    made = egreedy.chooser_games

    def cut_at_step_450(*args):  # the 16 games of the 200-step scene end together: 32 episodes by then
        games, stepped = made(*args), []
        step = games.step

        def stepping():
            stepped.append(1)
            if len(stepped) > 450:
                raise KeyboardInterrupt
            return step()

        games.step = stepping
        return games

    monkeypatch.setattr(egreedy, "chooser_games", cut_at_step_450)
    out = tmp_path / "eg"
    settings = dict(games=16, epsilon_episodes=16, batch_size=32, buffer_size=2000, eval_every=1000, eval_games=2)
    with pytest.raises(KeyboardInterrupt):
        train(seed=0, out=out, progress=False, steps=10_000, scenario=str(SHORT_SCENE), **settings)
    provenance = json.loads((out / "provenance.json").read_text())
    assert provenance["interrupted_at_env_steps"] == 450 * 16 and not provenance["evaluations"]
    assert provenance["episodes"] == 32 and provenance["gradient_steps"] > 0  # what it learnt before the Ctrl-C
    saved = json.loads((out / "last" / "selector.json").read_text())
    assert saved["provenance"]["trained_episodes"] == 32
