"""The semi-Markov view of whole games that an option chooser learns from (paper §3.2).

:class:`ChooserGames` plays n games at once on :func:`duel.batch_env` (a
:class:`duel.envs.batch.LearnerGames`, red the learner's side): red is the
hierarchy (:class:`duel_agents.policies.hierarchy.Hierarchy`, the four options
batched in torch) with the chooser being trained, blue a plug-in or a mix of them.
Each :meth:`ChooserGames.step` reports the decision points (the option
observation, the option chosen, the game's clock) and the games that ended,
with their eq. 9 return:

| event | fields |
|---|---|
| decisions | ``decided`` (games), ``seen`` (k, 15), ``chosen`` (k,), ``clock`` (k,) steps since the game's start |
| ends | ``ended`` (games), ``success`` (red captured), ``draw`` (nobody won), ``returns`` (eq. 9), ``steps`` (the game's length) |

``scenario`` may name several scenarios (``training,active_capture,pursued``):
each game then starts from one of them, drawn at random (:class:`duel.sim.scenario.MixedStarts`).

Eq. 9: R = r(tau) / total_steps on a capture, -3 otherwise, where r(tau) sums
the per-step rewards (the ``reward_set``'s) of the options that ran. With a
``draw_return`` a game nobody won (timeout, mutual capture, collision) returns
that instead of -3, so that a chooser can tell holding an opponent it cannot
beat to a draw from losing to it. Finished
games restart at once, from the batch env's next start; episode number e
(counting from ``first_episode``, in the order games start) gets blue's seed from e.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from duel_agents.options import FLAT, OPTIONS, option_names, terms
from duel_agents.policies.hierarchy import Chooser, Hierarchy, OptionSet

import duel
from duel.arena.standings import DRAW, LOSS, WIN
from duel.envs.batch import LearnerGames
from duel.plugins import BatchPlayer
from duel.sim.rules import Outcome
from duel.sim.scenario import MixedStarts
from duel.sim.seeds import agent_seed

if TYPE_CHECKING:  # the league's player is handed in by its trainer; an env imports no trainer
    from duel_agents.train.league import LeagueOpponents

FAILURE_RETURN = -3.0
"""Eq. 9: the return of every decision of an episode that did not capture."""
DRAWS = [int(o) for o in Outcome if o is not Outcome.NONE and o.winner is None]
"""Outcome codes of games nobody won."""


def episode_return(
    success: np.ndarray,
    reward_sum: np.ndarray,
    steps: np.ndarray,
    draw: np.ndarray | None = None,
    draw_return: float = FAILURE_RETURN,
) -> np.ndarray:
    """Eq. 9 per game: r(tau)/total_steps on a capture, -3 otherwise; ``draw_return`` for the games
    in ``draw`` (no winner), which eq. 9 counts as failures (its default)."""
    failed = np.where(draw, draw_return, FAILURE_RETURN) if draw is not None else FAILURE_RETURN
    return np.where(success, reward_sum / np.maximum(steps, 1), failed)


def step_rewards(running: np.ndarray, obs: np.ndarray, reward_set: str) -> np.ndarray:
    """Each game's running option's per-step reward (paper §3.1) at ``obs`` (k, 13+); 0 with no option."""
    rewards = np.zeros(len(running))
    for index, option in enumerate((*OPTIONS.values(), FLAT)):  # FLAT: a fifth option's (QP's terms)
        rows = running == index
        if rows.any():
            rewards[rows] = option.rewards[reward_set](terms(obs[rows]))
    return rewards


@dataclass
class Events:
    decided: np.ndarray
    seen: np.ndarray
    chosen: np.ndarray
    clock: np.ndarray
    ended: np.ndarray
    success: np.ndarray
    draw: np.ndarray
    returns: np.ndarray
    steps: np.ndarray


class ChooserGames(LearnerGames):
    """n whole games of red's hierarchy, choosing with ``chooser``, against ``opponents`` (see the module doc)."""

    def __init__(
        self,
        chooser: Chooser,
        option_paths: list[str],
        opponents: list[str] | LeagueOpponents,
        n: int,
        scenario: str = "training",
        seed: int = 0,
        reward_set: str = "paper",
        first_episode: int = 0,
        draw_return: float = FAILURE_RETURN,
    ):
        self.seed, self.reward_set, self.draw_return = seed, reward_set, draw_return
        starts = MixedStarts(scenario.split(","))
        env = duel.batch_env(n, starts.scenario, seed=seed, starts=starts)
        names = option_names(len(option_paths))
        self.red = Hierarchy(chooser, options=OptionSet(dict(zip(names, option_paths)), names))
        if isinstance(opponents, list):  # plug-in specs: game g flown by spec g mod len(specs)
            groups = [np.arange(j, n, len(opponents)) for j in range(len(opponents))]
            blue = [(rows, 1, BatchPlayer(spec, "blue", len(rows))) for rows, spec in zip(groups, opponents)]
        else:  # one player for every game, told how each ended (the league's)
            blue = [(np.arange(n), 1, opponents)]
        self.episode = np.arange(n) + first_episode  # the number of the episode each game is playing
        self.next_episode = first_episode + n
        super().__init__(env, np.arange(n), np.zeros(n), blue, self._blue_seeds)
        self.reset()
        self.red.reset("red", seed)
        self.reward_sum = np.zeros(n)
        self.clock = np.zeros(n, dtype=np.int64)

    def _blue_seeds(self, games: np.ndarray, side: int) -> list[int]:
        return [agent_seed(self.seed * 1_000_003 + int(e), "blue") for e in self.episode[games]]

    def step(self) -> Events:
        red = self.red.act_batch(self.mine(), self.info)
        decided = self.red.decided
        decisions = (decided, self.red.seen[decided], self.red.running[decided].copy(), self.clock[decided].copy())
        self.play(red)
        self.clock += 1
        self.reward_sum += step_rewards(self.red.running, self.info["final_obs"][:, 0], self.reward_set)
        outcome = self.info["outcome"]
        ended = np.flatnonzero(outcome)
        won, drawn = outcome == Outcome.RED_CAPTURE, np.isin(outcome, DRAWS)
        success, draw = won[ended], drawn[ended]
        steps = self.info["episode_steps"][ended]
        returns = episode_return(success, self.reward_sum[ended], steps, draw, self.draw_return)
        if ended.size:
            self.reward_sum[ended] = 0.0
            self.clock[ended] = 0
            self.red.reset_games(ended, None)
            self.episode[ended] = np.arange(self.next_episode, self.next_episode + ended.size)
            self.next_episode += ended.size
            self.restart(outcome != Outcome.NONE, np.where(won, WIN, np.where(drawn, DRAW, LOSS)))
        return Events(*decisions, ended, success, draw, returns, steps)
