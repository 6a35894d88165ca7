"""Standings from arrays: the counts against a slow reference, the reader against read_results, the batched
Bradley–Terry fit against choix, the bootstrap's determinism, prior and coverage."""

import json
import math
import random
from collections import Counter

import numpy as np
import pytest

from duel.arena import standings as st
from duel.arena.paired import pentanomial
from duel.arena.standings import (
    OUTCOME_COLUMNS,
    Games,
    bootstrap_elo,
    bradley_terry_batch,
    format_table,
    head_to_head,
    read_games,
    read_results,
    standings,
)

AGENTS = ["ann", "bob", "cy", "dee"]
ENDINGS = {
    "red": ["red_capture", "blue_ground", "forfeit"],
    "blue": ["blue_capture", "red_ground", "forfeit"],
    None: ["timeout", "mutual_capture", "collision", "double_ground"],
}


def random_results(seed: int, games: int = 400) -> list[dict]:
    """Games of four agents on two scenarios and a few seeds: most starts played with both colours, some with
    one, some twice with the same colours, a few lines without a scenario or a seed."""
    rng = random.Random(seed)
    lines = []
    for _ in range(games):
        red, blue = rng.sample(AGENTS, 2)
        winner = rng.choice(["red", "blue", None])
        line = {
            "red": red,
            "blue": blue,
            "scenario": rng.choice(["s1", "s2"]),
            "seed": rng.randrange(12),
            "outcome": rng.choice(ENDINGS[winner]),
            "winner": winner,
            "steps": rng.randrange(100),
            "error": None,
        }
        lines.append(line)
        if rng.random() < 0.6:
            lines.append({**line, "red": blue, "blue": red, "winner": rng.choice(["red", "blue", None])})
            lines[-1]["outcome"] = rng.choice(ENDINGS[lines[-1]["winner"]])
        if rng.random() < 0.03:
            del lines[-1][rng.choice(["scenario", "seed"])]
    rng.shuffle(lines)
    return lines


def reference(results: list[dict], agents: list[str]) -> dict:
    """Everything exact in a standings table, counted one line at a time."""
    out = {}
    for agent in agents:
        mine = [r for r in results if agent in (r["red"], r["blue"])]
        won = sum(1 for r in mine if r["winner"] and r[r["winner"]] == agent)
        drawn = sum(1 for r in mine if r["winner"] is None)
        ended = Counter(r["outcome"] for r in mine)
        outcomes = {column: sum(ended[o] for o in labels) for column, labels in OUTCOME_COLUMNS.items()}
        outcomes["forfeits_lost"] = sum(1 for r in mine if r["outcome"] == "forfeit" and r[r["winner"]] != agent)
        against = {}
        for other in agents:
            games = [r for r in results if {r["red"], r["blue"]} == {agent, other}]
            if other == agent or not games:
                continue
            scenarios = sorted({r["scenario"] for r in games if "scenario" in r})
            against[other] = (
                pentanomial(games, agent, other),
                {s: pentanomial(games, agent, other, s) for s in scenarios},
            )
        out[agent] = (len(mine), won, drawn, len(mine) - won - drawn, outcomes, against)
    return out


def exact(table) -> dict:
    return {
        s.agent: (
            s.games,
            s.wins,
            s.draws,
            s.losses,
            s.outcomes,
            {
                o: (v["pentanomial"], {k: w["pentanomial"] for k, w in v["per_scenario"].items()})
                for o, v in s.against.items()
            },
        )
        for s in table
    }


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_counts_equal_a_slow_reference(seed):
    results = random_results(seed)
    table = standings(results, AGENTS)
    assert exact(table) == reference(results, AGENTS)
    assert all(s.score == pytest.approx((s.wins + s.draws / 2) / s.games) for s in table)
    slow = np.array(
        [
            [
                sum(
                    (r["winner"] is None) * 0.5 + (r["winner"] is not None and r[r["winner"]] == a)
                    for r in results
                    if r["red"] in (a, b) and r["blue"] in (a, b) and a != b
                )
                / max(1, sum(1 for r in results if {r["red"], r["blue"]} == {a, b}))
                if a != b
                else np.nan
                for b in AGENTS
            ]
            for a in AGENTS
        ]
    )
    np.testing.assert_allclose(head_to_head(results, AGENTS), slow)
    shuffled = random.Random(9).sample(results, len(results))
    assert [s.as_dict() for s in standings(shuffled, AGENTS)] == [s.as_dict() for s in table]  # order-free


def write(path, lines: list[bytes]) -> None:
    path.mkdir(exist_ok=True)
    (path / "results.jsonl").write_bytes(b"".join(lines))


def canonical(**fields) -> bytes:
    line = {
        "red": "ann",
        "blue": "bob",
        "scenario": "s1",
        "seed": 3,
        "outcome": "red_capture",
        "winner": "red",
        "steps": 10,
        "error": None,
        "fingerprints": {"red": "ab", "blue": "cd", "scenario": "ef"},
        **fields,
    }
    return (json.dumps(line) + "\n").encode()


def same_games(a: Games, b: Games) -> None:
    def rows(g):
        return [
            (g.agents[r], g.agents[bl], p, g.outcomes[o], g.scenarios[s])
            for r, bl, p, o, s in zip(g.red, g.blue, g.points, g.outcome, g.scenario)
        ]

    assert rows(a) == rows(b) and len(a) == len(b)


@pytest.mark.parametrize("chunk", [64, 1 << 23])
def test_read_games_reads_what_read_results_reads(tmp_path, capsys, monkeypatch, chunk):
    monkeypatch.setattr(st, "_CHUNK", chunk)  # 64 bytes: every line crosses a block's edge
    lines = [
        canonical(),
        canonical(seed=4, winner=None, outcome="timeout"),
        canonical(red="bob", blue="ann", winner="blue", outcome="blue_capture"),
        canonical(red="bob", blue="ann"),  # the same game again: not kept
        canonical(red="é\u00e9", seed=5),  # UTF-8 names
        canonical(red='a"b', seed=6),  # an escape: json.loads reads it
        canonical(seed=7, extra=[1, {"x": None}]),  # other members are ignored
        canonical(seed=8, error="ann (red): act raised", outcome="forfeit", winner="blue"),
        canonical(seed=9, outcome="forfeit", winner=None),  # a forfeit is never a draw
        canonical(seed=10, outcome="eaten"),  # not an outcome
        canonical(seed=123456789012345678901234567890),  # a seed beyond 64 bits
        canonical(seed=11)[:-2] + b', "red": "cy"}\n',  # red again, later: json's last wins
        b"\n",
        b"   \n",
        b'{"red": "ann"\n',
        b"\xff\xfe not utf-8\n",
        b"[1, 2]\n",
        canonical(seed=12, steps=None),
        canonical(seed=13)[:-2] + b" }\n",
        canonical(seed=14)[:-1] + b"\r\n",
        canonical(seed=15)[:-1],
    ]  # the last one torn: cut off
    write(tmp_path, lines)
    games = read_games(tmp_path)
    said = capsys.readouterr().err
    results = read_results(tmp_path)
    assert said == capsys.readouterr().err and "skipped 5 line(s) that are not results (line 9, 10, 15, 16, 17)" in said
    same_games(games, Games.from_results(results))
    assert len(games) == 12 and "cy" in games.agents and 'a"b' in games.agents
    assert [s.as_dict() for s in standings(games)] == [s.as_dict() for s in standings(results)]
    assert format_table(standings(games), games) == format_table(standings(results), results)
    write(tmp_path / "fast", [canonical(), canonical(seed=11)[:-2] + b', "red": "cy"}\n', canonical(seed=12)])
    fast = read_games(tmp_path / "fast")
    assert [fast.agents[r] for r in fast.red] == ["ann", "cy", "ann"]  # json.loads keeps the last "red"


def test_read_games_on_a_real_tournament(tmp_path):
    from duel.arena.tournament import Tournament, run

    results = run(Tournament(("pursuit", "hold"), ("pursued",), games=1), tmp_path)
    games = read_games(tmp_path)
    same_games(games, Games.from_results(read_results(tmp_path)))
    assert len(games) == len(results) == 2
    assert len(st._LINE.findall((tmp_path / "results.jsonl").read_bytes())) == 2  # duel's own lines: the fast road


def test_the_batched_fit_is_choix():
    import choix

    rng = np.random.default_rng(0)
    for k in (2, 3, 5, 8):
        wins = rng.gamma(rng.uniform(0.05, 5.0, size=(50, k, k)))
        wins[:, np.arange(k), np.arange(k)] = 0.0
        wins[:5, 0, 1:] *= 100.0  # near sweeps
        wins[5:10, 1:, 0] = 0.0  # an unbeaten agent
        fitted = bradley_terry_batch(wins)
        for w, elo in zip(wins, fitted):
            strength = choix.ilsr_pairwise_dense(w, alpha=st.ALPHA)
            np.testing.assert_allclose(elo, st.ELO_PER_NAT * (strength - strength.mean()), atol=1e-5)


def sweep(games: int) -> list[dict]:
    return [
        {"red": a, "blue": b, "scenario": "s", "seed": i, "outcome": o, "winner": w}
        for i in range(games // 2)
        for a, b, w, o in (("A", "B", "red", "red_capture"), ("B", "A", "blue", "blue_capture"))
    ]


def test_a_sweep_has_an_interval_of_some_width_around_its_estimate():
    table = {s.agent: s for s in standings(sweep(12), ["A", "B"])}
    low, high = table["A"].elo_ci95
    assert 60 < low < table["A"].elo < high < 1000 and high - low > 100
    assert table["B"].elo_ci95 == pytest.approx((-high, -low))
    assert table["A"].against["B"]["sweep"] == "won" and table["B"].against["A"]["sweep"] == "lost"
    resampled = bootstrap_elo(Games.from_results(sweep(12)).in_order(["A", "B"]), np.random.default_rng(0))
    assert (low, high) == tuple(np.percentile(resampled[:, 0], [2.5, 97.5]))  # standings' seed 0
    text = format_table(list(table.values()), sweep(12))
    assert "≥ +124  [+124, +inf]" in text and "elo (logistic)" in text


def test_the_table_is_the_same_for_the_same_seed():
    results = random_results(3)
    one, two = standings(results, AGENTS, seed=5), standings(results, AGENTS, seed=5)
    assert [s.as_dict() for s in one] == [s.as_dict() for s in two]
    assert [s.elo_ci95 for s in standings(results, AGENTS, seed=6)] != [s.elo_ci95 for s in one]


def test_the_bootstrap_interval_covers_the_true_rating():
    """200 simulated matches of 20 pairs at each of 0 and 400 Elo: the 95% interval for A's rating (half the
    gap: two agents, centred) holds it in 88–99% of them (benchmarks/interval_coverage.py: 10,000 each)."""
    rng = np.random.default_rng(1)
    for elo, draws in ((0.0, 0.2), (400.0, 0.1)):
        score = 1.0 / (1.0 + 10.0 ** (-elo / 400.0))
        p = [1.0 - score - draws / 2.0, draws, score - draws / 2.0]
        covered = 0
        for _ in range(200):
            a = rng.choice(3, size=40, p=p)  # A's half-points, red in the first 20 games
            red = np.r_[np.zeros(20, dtype=np.int64), np.ones(20, dtype=np.int64)]
            points = np.where(red == 0, a, 2 - a).astype(np.int8)
            games = Games(
                ["A", "B"],
                ["s"],
                ["timeout"],
                40,
                red,
                1 - red,
                points,
                np.zeros(40, dtype=np.int64),
                np.zeros(40, dtype=np.int64),
                np.arange(40),
            )
            low, high = np.percentile(bootstrap_elo(games, rng, 400)[:, 0], [2.5, 97.5])
            covered += low <= elo / 2 <= high
        assert 0.88 <= covered / 200 <= 0.99, (elo, covered)


def test_no_games_between_two_agents_gives_no_pairing_and_no_prior():
    results = [r for r in random_results(4) if {r["red"], r["blue"]} != {"ann", "bob"}]
    table = {s.agent: s for s in standings(results, AGENTS)}
    assert "bob" not in table["ann"].against and math.isfinite(table["ann"].elo)


def test_an_evaluations_tally_and_score_go_by_each_outcomes_winner():
    from duel.arena.evaluate import Evaluation
    from duel.sim.rules import OUTCOME_LABELS

    outcomes = dict.fromkeys(OUTCOME_LABELS, 0)
    outcomes.update(red_capture=3, blue_ground=1, blue_capture=2, red_ground=1, timeout=2, mutual_capture=1)
    result = Evaluation("a", "b", "training", 0, 10, outcomes, 100.0)
    assert result.tally("red") == (4, 3, 3) and result.tally("blue") == (3, 3, 4)
    assert result.score("red") == (4 + 3 / 2) / 10 and result.score("blue") == (3 + 3 / 2) / 10
