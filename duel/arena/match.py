"""Matches that stop when decided: ``duel match A B --scenario S --sprt elo0=0,elo1=20 --max-games N``.

A match is a two-agent tournament on one scenario (the same folder format, lock and resume:
:mod:`duel.arena.tournament`), played pair by pair, each seeded start with both colours, until the sequential
probability ratio test of :mod:`duel.arena.paired` accepts H0 or H1, or ``max_games`` are played. The LLR is taken
over the complete pairs so far after every game; with several workers, the pairs finish in an order that depends on
them, so where exactly a match stops may move by a pair or two.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

from duel import bounds
from duel.arena.paired import SPRT, pentanomial, summary
from duel.arena.standings import read_results
from duel.arena.tournament import Tournament, run
from duel.errors import DuelError


@dataclass
class MatchState:
    games: int
    llr: float
    decision: str
    stats: dict


class _Decided(Exception):
    """Raised from the progress callback to stop the games: the test has decided."""


def state_of(results: list[dict], a: str, b: str, scenario: str, sprt: SPRT) -> MatchState:
    counts = pentanomial(results, a, b, scenario)
    llr = sprt.llr(counts)
    games = sum(1 for r in results if {r["red"], r["blue"]} == {a, b} and r["scenario"] == scenario)
    return MatchState(games, llr, sprt.decision(llr), summary(counts))


def history(results: list[dict], a: str, b: str, scenario: str, sprt: SPRT) -> list[dict]:
    """The match after each of its games, in the order they were played (``--plot``): the games, the LLR
    and its bounds, and the Elo estimate with its interval (None until a pair is complete, or on a sweep)."""
    mine = [r for r in results if {r["red"], r["blue"]} == {a, b} and r["scenario"] == scenario]
    lower, upper = sprt.bounds
    path = []
    for i in range(1, len(mine) + 1):
        state = state_of(mine[:i], a, b, scenario, sprt)
        elo, interval = state.stats["elo"], state.stats["elo_ci95"] or [None, None]
        path.append({"games": i, "llr": state.llr, "lower": lower, "upper": upper, "elo": elo, "elo_ci95": interval})
    return path


def play_match(
    a: str,
    b: str,
    scenario: str,
    sprt: SPRT,
    max_games: int,
    out: str | Path,
    seed: int = 0,
    workers: int = 1,
    time_limit_s: float = 1.0,
    report: Callable[[MatchState], None] | None = None,
    restart: bool = False,
) -> MatchState:
    """Play (or resume) the match in ``out``; returns where it stands when it stops.

    The folder is checked as a tournament's is (its agents, what they load, the scenario, seed, time limit
    and test must be this match's) before any game already there counts."""
    bounds.games(max_games, "--max-games", least=2)
    if max_games % 2:
        raise DuelError(f"--max-games {max_games}: must be an even number (games come in pairs)")
    tournament = Tournament((a, b), (scenario,), max_games // 2, seed, time_limit_s, sprt=asdict(sprt))
    a, b = tournament.agents
    out = Path(out)
    played: list[dict] = []

    def decide(lines: list[dict], tell: Callable[[MatchState], None] | None = None) -> None:
        played.extend(lines)
        state = state_of(played, a, b, scenario, sprt)
        if tell is not None:
            tell(state)
        if state.decision != "inconclusive":
            raise _Decided

    def starting(already: int, total: int) -> None:
        if already:
            decide(read_results(out, report=False))

    def progress(line: dict, done: int, total: int) -> None:
        decide([line], report)

    try:
        run(tournament, out, workers, progress=progress, starting=starting, restart=restart)
    except _Decided:
        pass
    return state_of(read_results(out, report=False), a, b, scenario, sprt)


__all__ = ["MatchState", "play_match", "state_of"]
