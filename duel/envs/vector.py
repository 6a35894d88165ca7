"""The Gymnasium vector face: n games of :func:`duel.single_agent_env` at once on the batch core.

``envs = duel.vector_env(64, opponent="scripted", scenario="training", side="red")``

A :class:`gymnasium.vector.VectorEnv`: ``single_observation_space`` (13,),
``single_action_space`` (3,), ``observation_space`` (n, 13), ``action_space``
(n, 3). One :func:`duel.batch_env` plays every game, seen from our side of each
(:class:`duel.envs.batch.LearnerGames`); the opponent is one
instance for all games if it has ``act_batch`` (``pursuit``, the option
plug-ins...), else one per game.

Autoreset is ``SAME_STEP``: a game that ends starts again in the same call,
``obs`` holds its new start and ``infos`` what ended:

| key | shape | meaning |
|---|---|---|
| ``final_obs`` | (n, 13) | the last observation of each game that ended (others: their current one) |
| ``_final_obs`` | (n,) bool | which games ended on this step |
| ``outcome`` | (n,) int8 | :class:`duel.sim.rules.Outcome` code of the step (0 = still playing) |
| ``episode_steps`` | (n,) | steps of each game that ended |

``step`` takes exactly (n, 3) finite numbers, one action per game (nothing is
broadcast); anything else raises :class:`duel.errors.ActionError` (a
``ValueError``) before any game or the opponent moves.

Rewards, ends, ``normalize`` and ``step_reward`` are those of
:class:`duel.envs.single.SingleAgentEnv`. ``reset(seed=s)`` fixes every game's start
and opponent seed that follows, so a seed replays the same games. ``threads``
as for :func:`duel.batch_env`.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode

from duel import bounds
from duel.envs.batch import BatchEnv, LearnerGames
from duel.envs.env import StepReward, Wrappers, action_space
from duel.errors import DuelError
from duel.plugins import AgentSpec, BatchPlayer
from duel.sim.core import SIDES
from duel.sim.scenario import Scenario


class SingleAgentVectorEnv(gym.vector.VectorEnv):
    __doc__ = __doc__
    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int,
        opponent: str | AgentSpec = "scripted",
        scenario: str | Scenario = "training",
        side: str = "red",
        step_reward: StepReward | None = None,
        normalize: bool = False,
        threads: int | None = None,
        **overrides,
    ):
        if side not in SIDES:
            raise DuelError(f"side {side!r}: choose red or blue")
        bounds.games(num_envs, "num_envs", most=bounds.MAX_BATCH)  # named as the caller named it, before BatchEnv's n
        self.num_envs, self.side = num_envs, side
        me, rows = SIDES.index(side), np.arange(num_envs)
        self.games = BatchEnv(num_envs, scenario, threads=threads, **overrides)
        self.opponent = BatchPlayer(opponent, SIDES[1 - me], num_envs)
        self.learner = LearnerGames(
            self.games, rows, np.full(num_envs, me), [(rows, 1 - me, self.opponent)], self._seeds
        )
        self.wrappers = Wrappers(normalize, step_reward, self.games.scenario.game_rules())
        self.single_action_space = action_space()
        self.single_observation_space = self.wrappers.observation_space
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, num_envs)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, num_envs)
        self.render_mode = None
        self._rng = np.random.default_rng()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self.learner.reset(int(self._rng.integers(2**63)))
        return self.wrappers.observation(self.learner.mine()), {}

    def step(self, actions):
        reward, terminated, truncated = self.learner.play(actions)
        info = self.learner.info
        final = self.learner.mine(info["final_obs"])
        reward = self.wrappers.reward(reward, final)
        ended = info["outcome"] != 0
        self.learner.restart(ended)
        # The batch env rewrites its arrays at the next step; a Gymnasium vector env's are the caller's to keep.
        infos = {
            "final_obs": self.wrappers.observation(final),
            "_final_obs": ended,
            "outcome": info["outcome"].copy(),
            "episode_steps": info["episode_steps"].copy(),
        }
        return self.wrappers.observation(self.learner.mine()), reward, terminated.copy(), truncated.copy(), infos

    def _seeds(self, games: np.ndarray, side: int) -> np.ndarray:
        return self._rng.integers(2**63, size=games.size)


vector_env = SingleAgentVectorEnv  # the lower-case name PettingZoo and Gymnasium users call


__all__ = ["SingleAgentVectorEnv", "vector_env"]
