"""The batch face: n games at once on the numpy core, each resetting itself when it ends.

``env = duel.batch_env(n, scenario="training", seed=0)``

| call | returns |
|---|---|
| ``reset(seed=None)`` | ``(obs (n, 2, 13) float32, info)`` |
| ``step(actions (n, 2, 3))`` | ``(obs, rewards (n, 2), terminated (n,), truncated (n,), info)`` |

The rules, spaces, observations and rewards are those of :class:`duel.env.DuelEnv`
(side 0 is red, side 1 blue). A game that ends is reset in the same call: ``obs``
is then its new start, and ``info`` keeps what ended:

| key | shape | meaning |
|---|---|---|
| ``outcome`` | (n,) int8 | :class:`duel.rules.Outcome` code of the step just played (0 = still playing) |
| ``final_obs`` | (n, 2, 13) | the last observation of each game that ended (rows of others: their current obs) |
| ``episode_steps`` | (n,) | steps played by each game that ended (0 for the others) |
| ``state`` | (n, 2, 6) | both aircraft's full kinematic state now (x, y, z, v, theta, phi) |
| ``capture_timer`` | (n, 2) | each side's consecutive in-zone steps now |

Starts are drawn in game order from one generator seeded by ``seed``; with the
same seed and actions a batch env replays exactly, and at n = 1 it plays the same
game as ``DuelEnv.reset(seed)``.
"""

from __future__ import annotations

import numpy as np

from duel.core import Core
from duel.env import StepReward, terminal_rewards
from duel.rules import Outcome
from duel.scenario import Scenario, load_scenario


class BatchEnv:
    __doc__ = __doc__

    def __init__(self, n: int, scenario: str | Scenario = "training", seed: int | None = None,
                 step_reward: StepReward | None = None, **overrides):
        if n < 1:
            raise ValueError(f"n must be at least 1, got {n}")
        self.n = n
        self.scenario = load_scenario(scenario, **overrides)
        self.step_reward = step_reward
        self.core = Core(n, self.scenario.game_rules(), self.scenario.max_steps)
        self._rng = np.random.default_rng(seed)
        self._all = np.arange(n)

    def reset(self, seed: int | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self.core.reset(self._all, self.scenario.sample_starts(self._rng, self.n))
        return self.core.observe(), self._info(np.zeros(self.n, np.int8))

    def step(self, actions: np.ndarray):
        actions = np.asarray(actions, dtype=np.float64)
        if actions.shape != (self.n, 2, 3):
            raise ValueError(f"actions have shape {actions.shape}, expected {(self.n, 2, 3)}")
        if not np.isfinite(actions).all():
            game, side = np.argwhere(~np.isfinite(actions).all(axis=2))[0]
            raise ValueError(f"game {game}, {('red', 'blue')[side]}: action is not finite")
        outcome = self.core.step(actions).astype(np.int8)
        obs = self.core.observe()
        rewards = _TERMINAL_REWARDS[outcome]
        if self.step_reward is not None:
            rewards += self.step_reward(obs)
        truncated = outcome == Outcome.TIMEOUT
        terminated = (outcome != Outcome.NONE) & ~truncated
        done = np.flatnonzero(outcome)
        final_obs = obs
        episode_steps = np.zeros(self.n, np.int64)
        if done.size:
            final_obs = obs.copy()
            episode_steps[done] = self.core.steps[done]
            self.core.reset(done, self.scenario.sample_starts(self._rng, done.size))
            obs[done] = self.core.observe()[done]
        info = self._info(outcome)
        info["final_obs"] = final_obs
        info["episode_steps"] = episode_steps
        return obs, rewards, terminated, truncated, info

    def _info(self, outcome: np.ndarray) -> dict:
        return {"outcome": outcome, "state": self.core.kinematics(),
                "capture_timer": self.core.timers.T.copy()}


# (red, blue) terminal reward of every outcome code: the table of duel.env.terminal_rewards.
_TERMINAL_REWARDS = np.array([terminal_rewards(o) for o in Outcome])


def batch_env(n: int, scenario: str | Scenario = "training", seed: int | None = None,
              step_reward: StepReward | None = None, **overrides) -> BatchEnv:
    """n games at once; see :class:`BatchEnv`."""
    return BatchEnv(n, scenario, seed=seed, step_reward=step_reward, **overrides)
