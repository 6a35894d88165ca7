"""The whole game, or one option's task, as a flat policy learns it: :class:`Games`, PPO's view of the batch core.

``games = Games(config, seed, league=None)``: ``config`` holds the trainer's settings (``games``, ``side``,
``task``, ``opponent``, ``scenario``, ``prior``, ``shaping``... of :class:`duel_agents.train.ppo.PPOConfig`).

| | |
|---|---|
| learner | its rows of :class:`duel.envs.batch.LearnerGames`: ``side`` red or blue in every game, either (red in the first half of the games, blue in the rest) or both (two rows a game, red's then blue's: self-play) |
| opponents | the other side of each game: ``opponent``'s plug-ins, the games split evenly in order, or the ``league``'s players (``league.players(side, k)``) |
| observation | ``seen()``: each row's option observation (L, 15) (:func:`duel_agents.envs.option_env.option_view`) |
| action | (L, 3) in [-1, 1]; with a ``prior``, corrections to its actions (:func:`duel_agents.options.with_prior`) |
| reward (game) | the outcome at the game's end (+1, -1, ``draw_reward``), plus with ``shaping`` the potential-based term gamma Phi(s') - Phi(s) of each row |
| reward (task) | the option's ``corrected`` reward, learnt as red from starts in its situation (:func:`duel_agents.envs.option_env.option_results`) |
| end | the game's end, or the option's episode's (then the game restarts from a start in the situation) |

``step(actions)`` returns each row's reward and end (L,) and the games' outcome codes (n,); ``take_tally()``
the learner's win, draw and loss rates since the last call. The opponents' seeds are drawn from ``seed``.
"""

from __future__ import annotations

import numpy as np
from duel_agents.envs.option_env import SituationStarts, VisitedStarts, option_results, option_view
from duel_agents.options import OPTION_STEPS, get_option, load_prior, with_prior

import duel
from duel.arena.standings import DRAW, LOSS, WIN
from duel.envs.batch import LearnerGames
from duel.errors import DuelError
from duel.plugins import BatchPlayer, split_agents
from duel.sim.core import SIDES
from duel.sim.observation import Q_M, Q_T, D
from duel.sim.rules import Outcome
from duel.sim.scenario import MixedStarts

GAME = "game"
"""The task of winning the whole game; any other is an option's name."""
_DRAW = np.array([o is not Outcome.NONE and o.winner is None for o in Outcome])
_WINNER = np.array([SIDES.index(o.winner) if o.winner else -1 for o in Outcome])  # outcome code -> winning side


class Games(LearnerGames):
    __doc__ = __doc__

    def __init__(self, config, seed: int, league=None):
        self.config, self.rng = config, np.random.default_rng(seed)
        self.option = None if config.task == GAME else get_option(config.task)
        n = config.games
        if self.option is None:
            starts = MixedStarts(config.scenario.split(","))
            env = duel.batch_env(n, starts.scenario, seed=seed, starts=starts, threads=config.threads)
        else:
            flyer = config.prior if config.prior != "none" else "pursuit"
            met = split_agents(config.league_members if league is not None else config.opponent)
            starts = (
                SituationStarts(self.option)
                if config.option_starts == "situation"
                else VisitedStarts(self.option, flyer, met, sorted(set(config.scenario.split(","))), seed=seed)
            )
            env = duel.batch_env(
                n, "training", seed=seed, starts=starts, max_steps=OPTION_STEPS, threads=config.threads
            )
        half = n // 2 if config.side == "either" else n * (config.side == "red")
        self.side_of = (np.arange(n) >= half).astype(np.int64)  # the learner's side in each game
        both = config.side == "both"
        halves = [(1 - side, np.flatnonzero(self.side_of == side)) for side in (0, 1) if (self.side_of == side).any()]
        if both:
            opponents = []
        elif league is not None:  # each colour's games draw from the league
            opponents = [(rows, other, league.players(SIDES[other], len(rows))) for other, rows in halves]
        else:
            specs = split_agents(config.opponent)
            fewest = min(len(games) for _, games in halves)
            if fewest < len(specs):  # an opponent with no game would never be met, and its score never counted
                raise DuelError(
                    f"--opponent names {len(specs)} opponents but the learner has {fewest} games of a colour: "
                    f"raise --games to at least {len(specs) * (2 if config.side == 'either' else 1)}"
                )
            opponents = [
                (rows, other, BatchPlayer(spec, SIDES[other], len(rows)))
                for other, games in halves
                for rows, spec in zip(np.array_split(games, len(specs)), specs)
            ]
        super().__init__(
            env,
            np.tile(np.arange(n), 2) if both else np.arange(n),
            np.repeat([0, 1], n) if both else self.side_of,
            opponents,
            lambda games, side: self.rng.integers(2**63, size=games.size),
        )
        self.prior = load_prior(None if config.prior == "none" else config.prior)
        self.reset()
        self.potential = self._potential(self.obs)
        self.tally = np.zeros(3)  # the learner's wins, draws, losses since the last take_tally

    def seen(self) -> np.ndarray:
        return option_view(self.obs, self.info, self.games, self.sides)

    def step(self, policy_actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Fly the learner's actions; (rewards (L,), ended (L,), outcome codes (n,))."""
        # A prior reads the observation alone (duel_agents.options.PRIORS): the games' info is not sliced for it.
        rewards, over, timeout = self.play(with_prior(self.prior, self.mine(), self.info, policy_actions))
        outcome = self.info["outcome"]
        if self.option is not None:
            reward, ended, scores = self._task(over, timeout)
        else:
            reward, ended, scores = self._game(rewards, outcome)
        self.restart(ended, scores)
        return reward, ended[self.games], outcome

    def _game(self, rewards, outcome) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The whole game: the outcome, a draw's reward, the shaping; the learner's score in each game."""
        ended, winner = outcome != Outcome.NONE, _WINNER[outcome]
        scores = np.where(winner == self.side_of, WIN, np.where(winner == -1, DRAW, LOSS))
        done = ended[self.games]
        won, mine = winner[self.games][done], self.sides[done]
        self.tally += [(won == mine).sum(), (won == -1).sum(), (won == 1 - mine).sum()]
        reward = rewards + self.config.draw_reward * _DRAW[outcome][self.games]
        reward += self.config.gamma * np.where(done, 0.0, self._potential(self.info["final_obs"])) - self.potential
        self.potential = self._potential(self.obs)
        return reward, ended, scores

    def _task(self, over, timeout) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """An option's episodes (the learner red): each ends on success, failure, the game's end or 500 steps.
        The learner's score: 1 a success, 0 a failure, 1/2 neither."""
        success, failure, reward = option_results(self.option, self.info, over, "corrected", self.config.gamma)
        ended = success | failure | over | timeout
        self.tally += [success.sum(), (ended & ~success & ~failure).sum(), failure.sum()]
        return reward, ended, np.where(success, WIN, np.where(failure, LOSS, DRAW))

    def take_tally(self) -> dict:
        """The learner's win, draw and loss rates over the games that ended since the last call."""
        wins, draws, losses = self.tally / max(self.tally.sum(), 1.0)
        self.tally[:] = 0
        return {"charts/win_rate": wins, "charts/draw_rate": draws, "charts/loss_rate": losses}

    def _potential(self, obs: np.ndarray) -> np.ndarray:
        """Each row's shaping potential Phi at ``obs`` (n, 2, 13)."""
        if self.config.shaping == "none":
            return np.zeros(len(self.games))
        mine = self.mine(obs)
        potential = (mine[:, Q_T].astype(np.float64) - mine[:, Q_M].astype(np.float64)) / np.pi
        if self.config.shaping == "angle_range":
            potential -= np.minimum(mine[:, D].astype(np.float64) / 10_000.0, 1.0)
        return self.config.shaping_scale * potential
