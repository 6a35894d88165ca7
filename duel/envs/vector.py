"""The Gymnasium vector face: n games of :func:`duel.single_agent_env` at once on the batch core.

``envs = duel.vector_env(64, opponent="scripted", scenario="training", side="red")``

A :class:`gymnasium.vector.VectorEnv`: ``single_observation_space`` (13,),
``single_action_space`` (3,), ``observation_space`` (n, 13), ``action_space``
(n, 3). One :func:`duel.batch_env` plays every game; the opponent is one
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
from duel.actions import first_not_finite
from duel.envs.batch import BatchEnv
from duel.envs.env import StepReward, action_space, batch_numbers, check_step_reward, observation_space
from duel.envs.single import NORMALIZE_CENTER, NORMALIZE_SCALE
from duel.errors import ActionError, DuelError
from duel.plugins import AgentSpec, BatchPlayer
from duel.sim.core import OBS_SIZE, SIDES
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
        self.num_envs, self.side, self.normalize = num_envs, side, bool(normalize)
        self._me = SIDES.index(side)
        self.games = BatchEnv(num_envs, scenario, threads=threads, **overrides)
        self.opponent = BatchPlayer(opponent, SIDES[1 - self._me], num_envs)
        self.step_reward = check_step_reward(step_reward, self.games.scenario.game_rules())
        self.single_action_space = action_space()
        self.single_observation_space = (
            gym.spaces.Box(-np.inf, np.inf, (OBS_SIZE,), np.float32) if self.normalize else observation_space()
        )
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, num_envs)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, num_envs)
        self.render_mode = None
        self._rng = np.random.default_rng()
        self._obs = self._info = None
        self._actions = np.zeros((num_envs, 2, 3))
        self._action_shape = (num_envs, 3)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self._obs, self._info = self.games.reset(seed=int(self._rng.integers(2**63)))
        self.opponent.reset(self._seeds(self.num_envs))
        return self._observe(self._obs), {}

    def step(self, actions):
        if self._obs is None:
            raise DuelError("call reset() before step()")
        actions = batch_numbers(actions)
        # Exactly one action per game: numpy would broadcast (3,), (1, 3) or a scalar to every game.
        if actions.shape != self._action_shape:
            raise ActionError(f"actions have shape {actions.shape}, expected {self._action_shape}: one action per game")
        game = first_not_finite(actions)
        if game >= 0:
            raise ActionError(f"game {game}: action is not finite: {actions[game].tolist()}")
        self._actions[:, self._me] = actions
        self._actions[:, 1 - self._me] = self.opponent.act(self._obs[:, 1 - self._me], self._info)
        self._obs, rewards, terminated, truncated, self._info = self.games.step(self._actions)
        reward = rewards[:, self._me]
        final = self._info["final_obs"][:, self._me]
        if self.step_reward is not None:
            reward = reward + self.step_reward(final)
        ended = self._info["outcome"] != 0
        if ended.any():
            self.opponent.reset(self._seeds(int(ended.sum())), games=np.flatnonzero(ended))
        # The batch env rewrites its arrays at the next step; a Gymnasium vector env's are the caller's to keep.
        infos = {
            "final_obs": self._observe_side(final),
            "_final_obs": ended,
            "outcome": self._info["outcome"].copy(),
            "episode_steps": self._info["episode_steps"].copy(),
        }
        reward = reward.copy() if self.step_reward is None else reward  # shaping made a new array already
        return self._observe(self._obs), reward, terminated.copy(), truncated.copy(), infos

    def _seeds(self, k: int) -> list[int]:
        return [int(s) for s in self._rng.integers(2**63, size=k)]

    def _observe(self, obs: np.ndarray) -> np.ndarray:
        return self._observe_side(obs[:, self._me])

    def _observe_side(self, obs: np.ndarray) -> np.ndarray:
        return (obs - NORMALIZE_CENTER) / NORMALIZE_SCALE if self.normalize else obs.copy()  # float32 throughout


def vector_env(
    num_envs: int,
    opponent: str | AgentSpec = "scripted",
    scenario: str | Scenario = "training",
    side: str = "red",
    step_reward: StepReward | None = None,
    normalize: bool = False,
    threads: int | None = None,
    **overrides,
) -> SingleAgentVectorEnv:
    """``num_envs`` games of one side against a plug-in, as a Gymnasium VectorEnv; see :class:`SingleAgentVectorEnv`."""
    return SingleAgentVectorEnv(num_envs, opponent, scenario, side, step_reward, normalize, threads, **overrides)


__all__ = ["SingleAgentVectorEnv", "vector_env"]
