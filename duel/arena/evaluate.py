"""Evaluations: many seeded games of one pair, one by one, in the worker pool, or batched on the core.

``duel eval`` and every trainer's evaluation stand here, above the referee (:mod:`duel.arena.play`) and
the pool (:mod:`duel.arena.pool`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from duel import bounds
from duel.arena.play import GameResult, play_game
from duel.arena.pool import Game, play_local
from duel.arena.standings import DRAW, LOSS, WIN
from duel.envs.batch import BatchEnv
from duel.errors import DuelError, PluginError
from duel.plugins import AgentSpec, BatchPlayer
from duel.sim.core import SIDES
from duel.sim.rules import OUTCOME_LABELS, Outcome
from duel.sim.scenario import Scenario, load_scenario
from duel.sim.seeds import agent_seed, game_seeds


def wilson(count: int, total: int) -> tuple[float, float]:
    """The Wilson score 95% interval of a share ``count / total`` (scipy's binomtest): ``duel eval``'s rate and
    each outcome's share in ``--plot``."""
    from scipy.stats import binomtest

    interval = binomtest(count, total).proportion_ci(0.95, method="wilson")
    return float(interval.low), float(interval.high)


def play_many(
    red: str | AgentSpec,
    blue: str | AgentSpec,
    scenario: str | Scenario,
    seeds: list[int],
    workers: int = 1,
    time_limit_s: float | None = None,
) -> Iterator[GameResult]:
    """Play one game per seed; results in seed order.

    ``time_limit_s``: each decision's limit, past which the side forfeits. With it, or with ``workers`` > 1,
    the games are refereed in that many worker processes (the tournament's pool: a worker that dies or
    hangs, deaf to the alarm, forfeits its game for the side it was being called for, and is replaced);
    without either, they are played unrefereed in this process, a plug-in's fault raised.
    """
    if workers <= 1 and time_limit_s is None:
        for seed in seeds:
            yield play_game(red, blue, scenario, seed)
        return
    games = [Game(str(red), str(blue), scenario, seed) for seed in seeds]
    name = load_scenario(scenario).name
    index_of: dict[int, list[int]] = {}
    for i, seed in enumerate(seeds):
        index_of.setdefault(seed, []).append(i)
    finished: dict[int, dict] = {}
    waiting = 0
    limit = time_limit_s if time_limit_s is not None else bounds.MAX_TIME_LIMIT_S
    for line in play_local(games, limit, max(workers, 1)):
        if "fatal" in line:  # outside any side's decision (a plug-in that cannot be loaded there)
            raise DuelError(line["fatal"])
        finished[index_of[line["seed"]].pop(0)] = line
        while waiting in finished:
            line = finished.pop(waiting)
            ended = [line[key] for key in ("outcome", "winner", "steps")]
            yield GameResult(line["seed"], line["red"], line["blue"], name, *ended, error=line["error"])
            waiting += 1


def seeded_starts(scenario: Scenario, seeds: list[int], assigned: list[int | None] | None = None):
    """A :class:`~duel.envs.batch.BatchEnv` ``starts``: each start it asks for the next seed's, as
    :func:`play_game` draws it, then the nominal start once none is left; ``assigned`` gets each start's
    index in ``seeds`` (None for a nominal one)."""
    sampler = scenario.starts()
    waiting = iter(range(len(seeds)))
    assigned = [] if assigned is None else assigned

    def starts(_rng, k: int) -> np.ndarray:
        out = np.repeat(sampler.nominal[None], k, axis=0)
        for j in range(k):
            game = next(waiting, None)
            assigned.append(game)
            if game is not None:
                out[j] = sampler.sample(np.random.default_rng(seeds[game]), 1)[0]
        return out

    return starts


def play_batch(
    red: str | AgentSpec, blue: str | AgentSpec, scenario: str | Scenario, seeds: list[int], parallel: int = 64
) -> Iterator[GameResult]:
    """The games of :func:`play_many`, up to ``parallel`` at once on :func:`duel.batch_env`; results in seed order.

    Every game has the start and agent seeds :func:`play_game` gives it, so a
    deterministic agent plays the same game either way (an agent with
    ``act_batch`` draws any randomness from the one generator of its single
    instance). Plug-in faults raise :class:`duel.errors.PluginError`; nothing
    is refereed and nothing is recorded.
    """

    scenario = load_scenario(scenario)
    assigned: list[int | None] = []  # the game given each start the env asked for, in order
    n = max(1, min(parallel, len(seeds)))
    env = BatchEnv(n, scenario, starts=seeded_starts(scenario, seeds, assigned))
    players = [BatchPlayer(spec, side, n) for spec, side in zip((red, blue), SIDES)]
    names = (players[0].name, players[1].name)

    def reset(games: list[int | None], slots=None) -> None:
        """Reset ``slots`` (every one where None) for ``games``: their agent seeds, 0 where no game is left."""
        for player in players:
            player.reset([0 if g is None else agent_seed(seeds[g], player.side) for g in games], slots)

    obs, info = env.reset()
    slot_game = list(assigned)
    reset(slot_game)
    finished: dict[int, GameResult] = {}
    emitted, actions = 0, np.zeros((n, 2, 3))
    while emitted < len(seeds):
        actions[:, 0] = players[0].act(obs[:, 0], info)
        actions[:, 1] = players[1].act(obs[:, 1], info)
        asked = len(assigned)
        obs, _, _, _, info = env.step(actions)
        done = np.flatnonzero(info["outcome"])
        for slot, game in zip(done, assigned[asked:]):
            ended = slot_game[slot]
            if ended is not None:
                outcome = Outcome(int(info["outcome"][slot]))
                steps = int(info["episode_steps"][slot])
                finished[ended] = GameResult(seeds[ended], *names, scenario.name, outcome.label, outcome.winner, steps)
            slot_game[slot] = game
        restarted = [slot for slot in done if slot_game[slot] is not None]
        if restarted:
            reset([slot_game[slot] for slot in restarted], restarted)
        while emitted in finished:
            yield finished.pop(emitted)
            emitted += 1


@dataclass
class Evaluation:
    """Red's success over a set of games: captures / games (rules §4, paper §4.2)."""

    red: str
    blue: str
    scenario: str
    seed: int
    episodes: int
    outcomes: dict[str, int]
    mean_steps: float

    @property
    def successes(self) -> int:
        return self.outcomes["red_capture"]

    @property
    def success_rate(self) -> float:
        return self.successes / self.episodes

    @property
    def ci95(self) -> tuple[float, float]:
        """Wilson score interval at 95% of the success rate."""
        return wilson(self.successes, self.episodes)

    def tally(self, side: str) -> tuple[int, int, int]:
        """``side``'s (wins, draws, losses) over these games, by each outcome's winner (rules §4)."""
        won = sum(n for label, n in self.outcomes.items() if Outcome[label.upper()].winner == side)
        drawn = sum(n for label, n in self.outcomes.items() if Outcome[label.upper()].winner is None)
        return won, drawn, self.episodes - won - drawn

    def score(self, side: str) -> float:
        """``side``'s points per game (a win 1, a draw 1/2: :data:`duel.arena.standings.WIN`, ``DRAW``)."""
        won, drawn, lost = self.tally(side)
        return (won * WIN + drawn * DRAW + lost * LOSS) / self.episodes

    def as_dict(self) -> dict:
        head = {key: getattr(self, key) for key in ("red", "blue", "scenario", "seed", "episodes", "success_rate")}
        return {**head, "ci95": list(self.ci95), "outcomes": self.outcomes, "mean_steps": self.mean_steps}


def evaluate(
    red: str,
    blue: str,
    scenario: str | Scenario = "training",
    episodes: int = 100,
    seed: int = 0,
    workers: int = 1,
    progress: Callable[[GameResult], None] | None = None,
    batch: int = 0,
    time_limit_s: float | None = None,
) -> Evaluation:
    """Play ``episodes`` seeded games and count their outcomes; with ``batch`` > 0, that many
    at once in this process (:func:`play_batch`) instead of one by one in ``workers``.

    A side that faults (or, with ``time_limit_s``, decides too slowly; see :func:`play_many`) raises
    :class:`duel.errors.PluginError` naming it: an evaluation measures agents that play.
    """
    bounds.games(episodes, "--episodes")
    bounds.workers(workers)
    bounds.games(batch, "--batch", least=0, most=bounds.MAX_BATCH)
    given = scenario
    scenario = load_scenario(scenario)
    outcomes = dict.fromkeys(OUTCOME_LABELS, 0)
    total_steps = 0
    red_name = blue_name = None
    seeds = game_seeds(seed, episodes)
    games = (
        play_batch(red, blue, scenario, seeds, batch)
        if batch > 0
        else play_many(
            red, blue, scenario if workers <= 1 and time_limit_s is None else given, seeds, workers, time_limit_s
        )
    )
    for result in games:
        if result.outcome == "forfeit":
            raise PluginError(result.error)
        outcomes[result.outcome] += 1
        total_steps += result.steps
        red_name, blue_name = result.red, result.blue
        if progress is not None:
            progress(result)
    return Evaluation(
        red_name, blue_name, scenario.name, seed, episodes, outcomes, total_steps / episodes if episodes else math.nan
    )


__all__ = ["Evaluation", "evaluate", "play_batch", "play_many", "wilson"]
