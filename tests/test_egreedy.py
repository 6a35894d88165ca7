"""duel train egreedy: the ε-greedy option baseline trains, saves a selector that loads, and refuses bad counts."""

import json

import numpy as np
import pytest
from duel_agents.train.egreedy import train

import duel
from duel.errors import DuelError


def test_a_tiny_run_trains_saves_and_the_plugin_flies_it(tmp_path):
    out = tmp_path / "eg"
    record = train(
        seed=0,
        out=out,
        progress=False,
        episodes=64,
        games=32,
        epsilon_episodes=32,
        batch_size=32,
        buffer_size=2000,
        target_every=10,
        eval_every=64,
        eval_games=8,
        opponent="scripted",
        scenario="training",
    )
    provenance = json.loads((out / "provenance.json").read_text())
    assert provenance["trainer"] == "egreedy" and provenance == json.loads(json.dumps(record))
    assert provenance["episodes"] >= 64 and provenance["evaluations"]
    agent = duel.load_agent(f'egreedy_option[checkpoint="{out}"]')
    agent.reset("red", 0)
    action = agent.act(np.zeros(13, np.float32), duel.parallel_env().reset(seed=0)[1]["red"])
    assert action.shape == (3,) and np.isfinite(action).all() and agent.option in ("AG", "QE", "SC", "QP")


@pytest.mark.parametrize("setting", ["epsilon_episodes", "eval_every", "games"])
def test_counts_below_one_are_one_line_before_anything_is_written(setting, tmp_path):
    with pytest.raises(DuelError, match=f"--{setting.replace('_', '-')} must be at least 1, got 0"):
        train(out=tmp_path / "eg", progress=False, **{setting: 0})
    assert not (tmp_path / "eg").exists()
