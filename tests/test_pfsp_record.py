"""The league's recent scores (PFSP): a batch of k games moves a member's average as k one-game records do."""

import itertools

import numpy as np
import pytest
from duel_agents.train.league import WINDOW, Pool


def pool(score: float = 0.25, games: int = 10) -> Pool:
    """Three members that have each played ``games`` games, the learner's recent score ``score`` against each."""
    made = Pool(["scripted", "pursuit", "evade"], "hard", keep=2, seed=0)
    made.score[:], made.games[:] = score, games
    return made


def one_by_one(members, scores) -> Pool:
    singles = pool()
    for m, s in zip(members, scores):
        singles.record(np.array([m]), np.array([s]))
    return singles


@pytest.mark.parametrize("k", [1, 2, 7, 64, 300])
def test_a_batch_of_k_equal_games_is_k_one_game_records(k):
    batch = pool()
    batch.record(np.ones(k, dtype=np.int64), np.ones(k))
    singles = one_by_one([1] * k, [1.0] * k)
    np.testing.assert_allclose(batch.score, singles.score, rtol=1e-12)
    np.testing.assert_array_equal(batch.games, [10, 10 + k, 10])
    # and by the formula: after k wins, a 0.25 has kept (1 - 1/WINDOW)^k of its distance from 1
    assert batch.score[1] == pytest.approx(1 - 0.75 * (1 - 1 / WINDOW) ** k, rel=1e-12)


def test_a_mixed_batch_is_the_one_game_records_averaged_over_their_orders():
    """One game at a time, the order weighs the games; a batch has no order, and its average is the mean
    over every order of the same games (the recency weights sum to the batch's reach)."""
    scores = [1.0, 0.5, 0.0, 1.0]
    batch = pool()
    batch.record(np.zeros(len(scores), dtype=np.int64), np.array(scores))
    orders = [one_by_one([0] * len(scores), order).score[0] for order in itertools.permutations(scores)]
    assert batch.score[0] == pytest.approx(np.mean(orders), rel=1e-12)
    assert batch.games[0] == 10 + len(scores)


def test_a_batch_over_several_members_moves_each_by_its_own_games():
    members = np.array([0, 2, 0, 0, 2])
    scores = np.array([1.0, 0.0, 1.0, 1.0, 0.0])
    batch = pool()
    batch.record(members, scores)
    singles = one_by_one(members, scores)
    np.testing.assert_allclose(batch.score, singles.score, rtol=1e-12)
    np.testing.assert_array_equal(batch.games, singles.games)
    assert batch.score[1] == 0.25 and batch.games.tolist() == [13, 10, 12]


def test_a_members_first_games_set_its_score_to_their_mean():
    fresh = Pool(["scripted", "pursuit"], "hard", keep=2, seed=0)
    fresh.record(np.array([0, 0, 0, 1]), np.array([1.0, 0.0, 0.5, 1.0]))
    assert fresh.score.tolist() == [0.5, 1.0] and fresh.games.tolist() == [3, 1]
