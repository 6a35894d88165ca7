"""The SPRT's bounds are Wald's, A = (1 - β)/α and B = β/(1 - α), with α ≠ β: a swap of the two must show."""

import math

import pytest

from duel.arena.match import state_of
from duel.arena.paired import SPRT


def wald(alpha: float, beta: float) -> tuple[float, float]:
    return math.log(beta / (1.0 - alpha)), math.log((1.0 - beta) / alpha)


@pytest.mark.parametrize("alpha, beta", [(0.05, 0.2), (0.2, 0.05), (0.01, 0.1), (0.3, 0.001)])
@pytest.mark.parametrize("model", ["normalized", "logistic"])
def test_the_bounds_are_walds_with_alpha_and_beta_apart(alpha, beta, model):
    lower, upper = SPRT(0, 50, alpha=alpha, beta=beta, model=model).bounds
    assert (lower, upper) == pytest.approx(wald(alpha, beta), rel=1e-12)
    assert (lower, upper) != pytest.approx(wald(beta, alpha))


def test_the_parsed_alpha_and_beta_are_the_ones_named():
    assert SPRT.parse("elo0=0,elo1=50,beta=0.2,alpha=0.05").bounds == pytest.approx(wald(0.05, 0.2))
    # ln(0.2/0.95) and ln(0.8/0.05), by hand: not the same expression as the code's
    assert SPRT(alpha=0.05, beta=0.2).bounds == pytest.approx((-1.5581446180, 2.7725887222), abs=1e-9)


def games(outcomes: str) -> list[dict]:
    """The games of A against B, a colour-swapped pair per letter: W A wins both, L A loses both."""
    lines = []
    for seed, pair in enumerate(outcomes):
        winner = {"W": ("red", "blue"), "L": ("blue", "red")}[pair]
        lines.append({"red": "A", "blue": "B", "scenario": "s", "seed": seed, "winner": winner[0]})
        lines.append({"red": "B", "blue": "A", "scenario": "s", "seed": seed, "winner": winner[1]})
    return lines


def first_decision(sprt: SPRT, played: list[dict]) -> tuple[int, str]:
    """Where a match playing these games in order stops: (games, decision), as play_match asks after each."""
    for n in range(1, len(played) + 1):
        state = state_of(played[:n], "A", "B", "s", sprt)
        if state.decision != "inconclusive":
            return n, state.decision
    return len(played), "inconclusive"


def test_a_crafted_match_reaches_the_decision_walds_bounds_give():
    """14 won pairs lift the LLR to 1.87: past ln(0.95/0.2) = 1.56 (the swapped upper bound) and short of
    ln(0.8/0.05) = 2.77. 23 lost pairs after them bring it to -1.68, past ln(0.2/0.95) = -1.56."""
    sprt = SPRT(0, 50, alpha=0.05, beta=0.2, model="logistic")
    played = games("W" * 14 + "L" * 30)
    assert state_of(played[:28], "A", "B", "s", sprt).llr == pytest.approx(1.871, abs=1e-3)
    assert first_decision(sprt, played) == (2 * (14 + 23), "H0")
    # the same games under the swapped test accept H1 at the twelfth won pair: the test above tells them apart
    assert first_decision(SPRT(0, 50, alpha=0.2, beta=0.05, model="logistic"), played) == (24, "H1")


@pytest.mark.parametrize("alpha, beta, pairs", [(0.05, 0.2, 21), (0.2, 0.05, 12), (0.05, 0.05, 23)])
def test_won_pairs_accept_h1_where_the_llr_first_reaches_ln_a(alpha, beta, pairs):
    sprt = SPRT(0, 50, alpha=alpha, beta=beta, model="logistic")
    assert first_decision(sprt, games("W" * 40)) == (2 * pairs, "H1")
    llr = [state_of(games("W" * n), "A", "B", "s", sprt).llr for n in (pairs - 1, pairs)]
    assert llr[0] < math.log((1 - beta) / alpha) <= llr[1]
