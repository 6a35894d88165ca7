"""duel_agents.train.loop.Run: the run loop every trainer stands on."""

import json
from dataclasses import dataclass
from pathlib import Path

import pytest
from duel_agents.train.config import setting
from duel_agents.train.loop import Run

from duel.errors import UserInterrupt


@dataclass(frozen=True)
class Toy:
    steps: int = setting(100, "env steps in all")
    every: int = setting(30, "env steps between evaluations")


def test_evaluations_come_every_n_env_steps_and_at_the_end_and_the_best_is_kept(tmp_path):
    run = Run("toy", Toy(), tmp_path / "run", preset="fast", resume=False, total_steps=100, progress=False)
    kept = []
    with run:
        scores = iter([0.2, 0.5, 0.1, 0.4])
        while run.env_steps < 100:
            run.advance(10)
            if run.due(30) and run.evaluated({"score": next(scores)}):
                kept.append(run.env_steps)
    record = json.loads((tmp_path / "run" / "provenance.json").read_text())
    assert [e["env_steps"] for e in record["evaluations"]] == [30, 60, 90, 100]
    assert kept == [30, 60] and record["best"]["env_steps"] == 60 and record["best"]["score"] == 0.5
    assert record["trainer"] == "toy" and record["config"] == {"steps": 100, "every": 30}
    assert record["commands"] == [f"duel train toy --preset fast --out {tmp_path / 'run'} --steps 100 --every 30"]
    assert record["env_steps"] == 100 and record["wall_time_s"] >= 0


def test_ctrl_c_saves_the_last_state_and_the_provenance_and_a_resume_goes_on(tmp_path):
    saved = []
    run = Run(
        "toy",
        Toy(),
        tmp_path / "run",
        preset="fast",
        resume=False,
        total_steps=100,
        progress=False,
        save_last=lambda: saved.append(run.env_steps),
    )
    with pytest.raises(UserInterrupt), run:
        run.advance(40)
        raise UserInterrupt
    record = json.loads((tmp_path / "run" / "provenance.json").read_text())
    assert saved == [40] and record["interrupted_at_env_steps"] == 40 and record["env_steps"] == 40
    again = Run("toy", Toy(), tmp_path / "run", preset="fast", resume=True, total_steps=100, progress=False)
    assert again.env_steps == 40 and len(again.record["commands"]) == 2


def test_egreedy_trains_on_the_loop(tmp_path):
    from duel_agents.train.egreedy import train

    small = dict(steps=8, games=4, eval_every=4, eval_games=2, scenario="training")
    record = train("fast", 0, tmp_path / "eg", progress=False, **small)
    assert record["trainer"] == "egreedy" and record["episodes"] >= 8 and len(record["evaluations"]) == 2
    assert record["evaluations"][0]["episodes"] >= 4 and (tmp_path / "eg" / "selector.pt").is_file()
    assert (
        record["commands"][0].startswith("duel train egreedy --preset fast --out")
        and "--seed 0" in record["commands"][0]
    )


def test_a_second_ctrl_c_during_a_save_leaves_the_last_whole_state(tmp_path, monkeypatch):
    import torch
    from duel_agents.train.loop import load_state, save_state

    path = tmp_path / "last.pt"
    save_state({"step": torch.tensor(1)}, path)

    def torn(state, file):  # half a file written, then the interrupt
        Path(file).write_bytes(b"PK\x03\x04 half")
        raise KeyboardInterrupt

    monkeypatch.setattr(torch, "save", torn)
    with pytest.raises(KeyboardInterrupt):
        save_state({"step": torch.tensor(2)}, path)
    kept = []
    load_state(path, kept.append)
    assert kept[0]["step"].item() == 1 and [p.name for p in tmp_path.iterdir()] == ["last.pt"]
