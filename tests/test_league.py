"""The league (agents/train/league.py): PFSP draws, the pool, per-game opponents, the payoff table, its runs."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from duel_agents.train import league, ppo
from duel_agents.train.selector import train as train_selector

import duel
from duel.errors import DuelError
from duel.plugins import BatchPlayer

ROOT = Path(__file__).resolve().parents[1]
SMOKE = {
    "steps": 65_536,
    "games": 64,
    "rollout": 32,
    "minibatches": 4,
    "eval_every": 65_536,
    "eval_games": 8,
    "eval_scenarios": "training",
    "league_members": "scripted,pursuit",
    "league_snapshot_every": 32_768,
    "league_payoff_games": 4,
}


@pytest.mark.parametrize(
    "weighting, expected",
    [
        ("hard", [0.81, 0.25, 0.01]),  # (1 - p)^2
        ("var", [0.09, 0.25, 0.09]),  # p (1 - p)
        ("uniform", [1.0, 1.0, 1.0]),
    ],
)
def test_pfsp_draws_each_member_by_its_weighting_of_the_learners_recent_score(weighting, expected):
    pool = league.Pool(["scripted", "pursuit", "evade"], weighting, keep=2, seed=0)
    pool.score[:] = [0.1, 0.5, 0.9]
    assert np.allclose(pool.probabilities(), np.array(expected) / sum(expected))
    drawn = np.bincount(pool.draw(100_000), minlength=3) / 100_000
    assert np.allclose(drawn, pool.probabilities(), atol=0.01)


def test_a_member_every_game_beats_falls_out_of_hard_draws_and_the_newest_snapshots_stay_in_play():
    pool = league.Pool(["scripted", "pursuit"], "hard", keep=2, seed=0)
    pool.record(np.zeros(300, dtype=int), np.ones(300))  # the learner wins every game against scripted
    pool.record(np.ones(10, dtype=int), np.zeros(10))
    assert pool.score[0] == 1.0 and pool.score[1] == 0.0 and pool.probabilities()[0] == 0.0
    pool.record(np.zeros(1, dtype=int), np.zeros(1))  # one loss moves the average by about 1 / WINDOW
    assert pool.score[0] == pytest.approx(1.0 - 1.0 / league.WINDOW)
    for n in range(3):
        pool.add_snapshot(f"snap{n}", f"{n:012d}")
    assert pool.members == ["scripted", "pursuit", "snap1", "snap2"] and pool.snapshots == ["snap0", "snap1", "snap2"]
    assert pool.as_dict()["snapshots"] == ["000000000000", "000000000001", "000000000002"]
    assert len(pool.score) == len(pool.games) == 4


def test_every_game_is_flown_by_the_member_it_drew_and_a_restart_draws_again():
    env = duel.batch_env(64, "open", seed=1)
    obs, info = env.reset()
    pool = league.Pool(["pursuit", "hold"], "uniform", keep=1, seed=2)
    blue = league.LeagueOpponents(pool, "blue", 64)
    blue.reset(list(range(64)))
    assert set(blue.spec) == {"pursuit", "hold"}
    actions = blue.act(obs[:, 1], info)
    for spec in ("pursuit", "hold"):
        player = BatchPlayer(spec, "blue", 64)
        player.reset(list(range(64)))
        mine = blue.spec == spec
        assert np.array_equal(actions[mine], player.act(obs[:, 1], info)[mine])
    before = blue.spec.copy()
    blue.finished(np.arange(32), np.ones(32))
    blue.reset(list(range(32)), games=np.arange(32))
    assert (blue.spec[32:] == before[32:]).all() and (blue.spec[:32] != before[:32]).any()
    assert pool.games.sum() == 32


@pytest.mark.parametrize(
    "args, message",
    [
        (["--league-pfsp", "harder"], "--league-pfsp 'harder': choose hard, var, uniform"),
        (["--league-members", ""], "a league needs one fixed member at least"),
        (["--league-members", "nosuch"], "--league-members: unknown agent 'nosuch'"),
        (["--league-backend", "cloud"], "--league-backend 'cloud': choose batch, local, ray"),
        (["--league-snapshots", "0"], "--league-snapshots 0: must be 1 or more"),
        (["--side", "both"], "--side both is self-play"),
    ],
)
def test_bad_league_settings_are_one_line_and_write_nothing(tmp_path, args, message):
    out = tmp_path / "run"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "duel.cli",
            "train",
            "ppo",
            "--preset",
            "smoke",
            "--opponent",
            "league",
            *args,
            "--out",
            str(out),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and message in proc.stderr, proc.stderr
    assert not out.exists()


def test_a_ppo_league_run_snapshots_itself_writes_its_payoff_table_and_resumes_with_its_pool(tmp_path):
    out = tmp_path / "run"
    ppo.train(None, 0, out, progress=False, opponent="league", **SMOKE)
    state = json.loads((out / "league.json").read_text())
    assert state["snapshots"] == ["000000032768", "000000065536"]
    specs = [m["spec"] for m in state["members"]]
    assert specs[:2] == ["scripted", "pursuit"] and [m["snapshot"] for m in state["members"][2:]] == state["snapshots"]
    assert abs(sum(m["probability"] for m in state["members"]) - 1.0) < 1e-3
    assert sum(m["games"] for m in state["members"]) > 0
    (table,) = state["payoff"]
    assert table["at"] == 65_536 and set(table["table"]) == set(specs)
    for cells in table["table"].values():
        assert set(cells["training"]) == {"red", "blue"} and all(0 <= v <= 1 for v in cells["training"].values())
    pursuit = table["table"]["pursuit"]["training"]  # a fresh learner never beats pure pursuit in training
    assert pursuit["red"] <= 0.5 and pursuit["blue"] <= 0.5
    assert specs[2].startswith("flat_ppo[checkpoint=") and BatchPlayer(specs[2], "red", 2)  # flies as flat_ppo

    # league.json is data: a spec written there is never loaded; the run rebuilds each snapshot from its folder
    marker = tmp_path / "ran"
    (tmp_path / "evil.py").write_text(f"open({str(marker)!r}, 'w').write('x')\nclass Evil:\n    pass\n")
    tampered = {
        **state,
        "members": [
            *state["members"][:2],
            {**state["members"][2], "spec": f"{tmp_path}/evil.py:Evil"},
            *state["members"][3:],
        ],
    }
    (out / "league.json").write_text(json.dumps(tampered))
    ppo.train(seed=0, out=out, resume=True, progress=False, steps=98_304)
    again = json.loads((out / "league.json").read_text())
    assert not marker.exists() and again["members"][2]["spec"] == specs[2]
    assert again["snapshots"][:2] == state["snapshots"] and len(again["snapshots"]) == 3
    assert [m["games"] for m in again["members"][:2]] >= [m["games"] for m in state["members"][:2]]

    outside = {**again, "snapshots": ["../../elsewhere", *again["snapshots"][1:]]}
    (out / "league.json").write_text(json.dumps(outside))
    proc = subprocess.run(
        [sys.executable, "-m", "duel.cli", "train", "ppo", "--resume", "--out", str(out), "--steps", "131072"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 2 and "a snapshot there is not a folder of OUT/league" in proc.stderr, proc.stderr
    (out / "league.json").write_text(json.dumps(again))

    (out / "league" / state["snapshots"][0] / "policy.json").write_text('{"format": "something else"}')
    proc = subprocess.run(
        [sys.executable, "-m", "duel.cli", "train", "ppo", "--resume", "--out", str(out), "--steps", "131072"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert "league.json: its snapshot does not load as the learner's kind" in proc.stderr


def test_a_selector_league_snapshots_the_selector_as_pg_option(tmp_path):
    out = tmp_path / "selector"
    train_selector(
        "fast",
        0,
        out,
        progress=False,
        episodes=128,
        eval_every=128,
        eval_games=4,
        games=16,
        opponent="league",
        league_members="scripted,pursuit",
        league_snapshot_every=64,
        league_payoff_games=2,
    )
    state = json.loads((out / "league.json").read_text())
    snapshots = [m["spec"] for m in state["members"][2:]]
    assert len(state["snapshots"]) == 2 and all(s.startswith("pg_option[checkpoint=") for s in snapshots)
    assert set(state["payoff"][-1]["table"]) == {"scripted", "pursuit", *snapshots}
    BatchPlayer(snapshots[-1], "blue", 2)


def test_the_payoff_table_is_the_same_on_the_tournaments_worker_pool_and_on_ray_as_batched():
    members, scenes = ["pursuit", "hold"], ["training"]
    batched = league.payoff("scripted", members, scenes, 6, seed=5)
    pooled = league.payoff("scripted", members, scenes, 6, seed=5, backend="local", workers=2)
    assert batched == pooled
    assert batched["hold"]["training"]["red"] > batched["pursuit"]["training"]["red"]
    pytest.importorskip("ray")
    assert league.payoff("scripted", members, scenes, 6, seed=5, backend="ray") == batched


def test_an_empty_league_is_refused():
    with pytest.raises(DuelError, match="one fixed member"):
        league.Pool([], "hard", 4, 0)


@pytest.mark.parametrize(
    "args, message",
    [
        (["--opponent", "league", "--league-pfsp", "cold"], "--league-pfsp 'cold': choose hard, var, uniform"),
        (["--opponent", "league", "--league-members", ","], "a league needs one fixed member at least"),
        (["--episodes", "10"], "--episodes 10: less than one update (64 episodes)"),
        (["--flat-option", "nowhere"], "--flat-option: nowhere"),
    ],
)
def test_bad_selector_settings_are_one_line_and_write_nothing(tmp_path, args, message):
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "duel.cli", "train", "selector", "--preset", "fast", *args, "--out", str(out)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and message in proc.stderr, proc.stderr
    assert not out.exists()
