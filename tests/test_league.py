"""The league (agents/train/league.py): PFSP draws, the pool, per-game opponents, the payoff table, its runs."""

import hashlib
import json

import numpy as np
import pytest
from duel_agents.train import league, ppo
from duel_agents.train.selector import train as train_selector

import duel
from duel.cli import main
from duel.errors import DuelError
from duel.plugins import BatchPlayer, load_agent
from duel.sim import scenarios

SMOKE = {
    "steps": 1024,
    "games": 16,
    "rollout": 16,
    "minibatches": 2,
    "eval_every": 1024,
    "eval_games": 2,
    "league_members": "scripted,pursuit",
    "league_snapshot_every": 512,
    "league_payoff_games": 2,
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


def test_each_game_is_flown_by_its_member_as_that_member_alone_flies_it_and_a_restart_draws_again():
    k, members = 12, ["scripted", "pursuit", "pg_option"]  # scripted and the hierarchy keep state per game
    env = duel.batch_env(k, "open", seed=1)
    obs, info = env.reset()
    pool = league.Pool(members, "uniform", keep=5, seed=2)  # blocks of 3 slots: a member flies one or more
    blue = league.LeagueOpponents(pool, "blue", k)
    alone = {spec: BatchPlayer(spec, "blue", k) for spec in members}  # each on every game, its per-game state reset
    blue.reset(list(range(k)))
    for player in alone.values():
        player.reset(list(range(k)))
    assert set(blue.spec) == set(members)
    for step in range(24):
        actions = blue.act(obs[:, 1], info)
        for spec, player in alone.items():
            mine = blue.spec == spec
            if spec == "pg_option":  # torch's float32 sums depend on how many rows a call has, by an ulp or so
                assert np.allclose(actions[mine], player.act(obs[:, 1], info)[mine], rtol=0, atol=1e-5)
            else:
                assert np.array_equal(actions[mine], player.act(obs[:, 1], info)[mine])
        obs, _, _, _, info = env.step(np.stack([np.zeros((k, 3)), actions], axis=1))
        restart = np.arange(step % 4, k, 4)
        before = blue.spec.copy()
        blue.finished(restart, np.ones(restart.size))
        blue.reset(list(100 * step + restart), games=restart)
        for player in alone.values():
            player.reset(list(100 * step + restart), games=restart)
        kept = np.setdiff1d(np.arange(k), restart)
        assert (blue.spec[kept] == before[kept]).all()
    assert pool.games.sum() == 24 * 3 and max(len(players) for players in blue.players.values()) > 1


COUNTER = """
import numpy as np

class Counter:
    given = []  # the observations of every call, by every instance

    def act_batch(self, obs, info):
        Counter.given.append(np.array(obs))
        return np.full((len(obs), 3), 0.25)

    def act(self, obs, info):
        return self.act_batch(np.asarray(obs)[None], info)[0]
"""


def test_a_member_is_asked_only_about_its_own_games(tmp_path):
    (tmp_path / "counter.py").write_text(COUNTER)
    counter, k = f"{tmp_path / 'counter.py'}:Counter", 32
    calls = type(load_agent(counter)).given
    env = duel.batch_env(k, "open", seed=3)
    obs, info = env.reset()
    blue = league.LeagueOpponents(league.Pool([counter, "hold"], "uniform", keep=1, seed=4), "blue", k)
    blue.reset(list(range(k)))
    for step in range(12):
        actions = blue.act(obs[:, 1], info)
        mine, given = blue.spec == counter, np.concatenate(calls)
        calls.clear()
        assert {row.tobytes() for row in given} == {row.tobytes() for row in obs[mine, 1]}  # its games, each
        assert len(given) < k and (actions[mine] == 0.25).all() and (actions[~mine] == 0.0).all()
        obs, _, _, _, info = env.step(np.stack([np.zeros((k, 3)), actions], axis=1))
        restart = np.arange(step % 3, k, 3)
        blue.finished(restart, np.zeros(restart.size))
        blue.reset(list(restart), games=restart)


GAMES_SHA256 = "53c4e5b638fb0ceb7c985930cd53cfe5f6d3717acf5c2a842158ab557f4da9a8"
"""Blue's actions in :func:`league_rollout` as the league flew them when every member flew all k games."""


def league_rollout(members: list[str], k: int = 16, steps: int = 120, every: int = 24) -> str:
    """The SHA-256 of blue's actions over ``steps`` steps of k games of ``training`` against a league of
    ``members``, red flying pursuit; each game also restarts every ``every`` steps (drawing again). The
    actions are rounded to 1e-6, as the games are fed them: another machine's last bit changes no game."""
    env = duel.batch_env(k, "training", seed=3)
    obs, info = env.reset()
    blue = league.LeagueOpponents(league.Pool(members, "uniform", keep=1, seed=4), "blue", k)
    blue.reset(list(range(100, 100 + k)))
    red = BatchPlayer("pursuit", "red", k)
    red.reset([0] * k)
    flown = np.empty((steps, k, 2, 3))
    for t in range(steps):
        flown[t] = np.stack([red.act(obs[:, 0], info), blue.act(obs[:, 1], info)], axis=1).round(6)
        obs, _, _, _, info = env.step(flown[t])
        ended = np.flatnonzero((info["outcome"] != 0) | (np.arange(k) % every == t % every))
        blue.finished(ended, np.full(ended.size, 0.5))
        blue.reset([1000 * t + int(g) for g in ended], games=ended)
    return hashlib.sha256(flown[:, :, 1].tobytes()).hexdigest()


def test_the_leagues_games_are_the_same_as_when_every_member_flew_every_game():
    assert league_rollout(["scripted", "pursuit", "evade"]) == GAMES_SHA256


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
def test_bad_league_settings_are_one_line_and_write_nothing(tmp_path, capsys, args, message):
    out = tmp_path / "run"
    tiny = [f"--{key.replace('_', '-')}={value}" for key, value in SMOKE.items() if "league" not in key]
    tiny += ["--eval-scenarios=open"]  # a setting not refused trains for seconds, not minutes, and fails
    refused(main(["train", "ppo", *tiny, "--opponent", "league", *args, "--out", str(out)]), capsys, message)
    assert not out.exists()


def refused(code: int, capsys, message: str) -> None:
    """``duel`` refused with exit status 2 and one line on stderr, holding ``message``."""
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and message in err, err


@pytest.fixture
def short(tmp_path) -> str:
    """The training scene's starts in games of 48 steps: the games end soon, in training and in evaluations."""
    path = tmp_path / "short.toml"
    path.write_text((scenarios.FOLDER / "training.toml").read_text().replace("max_steps = 2000", "max_steps = 48"))
    return str(path)


def test_a_ppo_league_run_snapshots_itself_writes_its_payoff_table_and_resumes_with_its_pool(tmp_path, capsys, short):
    out = tmp_path / "run"
    ppo.train(None, 0, out, progress=False, opponent="league", scenario=short, eval_scenarios=short, **SMOKE)
    state = json.loads((out / "league.json").read_text())
    assert state["snapshots"] == ["000000000512", "000000001024"]
    specs = [m["spec"] for m in state["members"]]
    assert specs[:2] == ["scripted", "pursuit"] and [m["snapshot"] for m in state["members"][2:]] == state["snapshots"]
    assert abs(sum(m["probability"] for m in state["members"]) - 1.0) < 1e-3
    assert sum(m["games"] for m in state["members"]) > 0
    (table,) = state["payoff"]
    assert table["at"] == 1024 and set(table["table"]) == set(specs)
    for cells in table["table"].values():
        assert set(cells[short]) == {"red", "blue"} and all(0 <= v <= 1 for v in cells[short].values())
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
    ppo.train(seed=0, out=out, resume=True, progress=False, steps=1536)
    again = json.loads((out / "league.json").read_text())
    assert not marker.exists() and again["members"][2]["spec"] == specs[2]
    assert again["snapshots"][:2] == state["snapshots"] and len(again["snapshots"]) == 3
    assert [m["games"] for m in again["members"][:2]] >= [m["games"] for m in state["members"][:2]]

    resume = ["train", "ppo", "--resume", "--out", str(out), "--steps", "2048"]
    outside = {**again, "snapshots": ["../../elsewhere", *again["snapshots"][1:]]}
    (out / "league.json").write_text(json.dumps(outside))
    refused(main(resume), capsys, "a snapshot there is not a folder of OUT/league")
    (out / "league.json").write_text(json.dumps(again))

    (out / "league" / state["snapshots"][0] / "policy.json").write_text('{"format": "something else"}')
    refused(main(resume), capsys, "league.json: its snapshot does not load as the learner's kind")


def test_a_selector_league_snapshots_the_selector_as_pg_option(tmp_path, short):
    out = tmp_path / "selector"
    train_selector(
        "fast",
        0,
        out,
        progress=False,
        steps=64,
        eval_every=64,
        eval_games=2,
        scenario=short,
        games=16,
        opponent="league",
        league_members="scripted,pursuit",
        league_snapshot_every=32,
        league_payoff_games=1,
    )
    state = json.loads((out / "league.json").read_text())
    snapshots = [m["spec"] for m in state["members"][2:]]
    assert len(state["snapshots"]) == 2 and all(s.startswith("pg_option[checkpoint=") for s in snapshots)
    assert set(state["payoff"][-1]["table"]) == {"scripted", "pursuit", *snapshots}
    BatchPlayer(snapshots[-1], "blue", 2)


def test_the_payoff_table_is_the_same_on_the_tournaments_worker_pool_as_batched():
    members, scenes = ["pursuit", "hold"], ["training"]
    batched = league.payoff("scripted", members, scenes, 6, seed=5)
    assert batched == league.payoff("scripted", members, scenes, 6, seed=5, backend="local", workers=2)
    assert batched["hold"]["training"]["red"] > batched["pursuit"]["training"]["red"]


@pytest.mark.slow  # ray's start-up alone takes half a minute
def test_the_payoff_table_is_the_same_on_ray_as_batched():
    pytest.importorskip("ray")
    members, scenes = ["pursuit", "hold"], ["training"]
    batched = league.payoff("scripted", members, scenes, 6, seed=5)
    assert league.payoff("scripted", members, scenes, 6, seed=5, backend="ray") == batched


def test_an_empty_league_is_refused():
    with pytest.raises(DuelError, match="one fixed member"):
        league.Pool([], "hard", 4, 0)


@pytest.mark.parametrize(
    "args, message",
    [
        (["--opponent", "league", "--league-pfsp", "cold"], "--league-pfsp 'cold': choose hard, var, uniform"),
        (["--opponent", "league", "--league-members", ","], "a league needs one fixed member at least"),
        (["--steps", "10"], "--steps 10: less than one update (64 episodes)"),
        (["--flat-option", "nowhere"], "--flat-option: nowhere"),
    ],
)
def test_bad_selector_settings_are_one_line_and_write_nothing(tmp_path, capsys, args, message):
    out = tmp_path / "run"
    refused(main(["train", "selector", "--preset", "fast", *args, "--out", str(out)]), capsys, message)
    assert not out.exists()
