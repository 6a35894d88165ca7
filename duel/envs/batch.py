"""The batch face: n games at once on the numpy core, each resetting itself when it ends.

``env = duel.batch_env(n, scenario="training", seed=0)``

| call | returns |
|---|---|
| ``reset(seed=None)`` | ``(obs (n, 2, 13) float32, info)`` |
| ``step(actions (n, 2, 3))`` | ``(obs, rewards (n, 2), terminated (n,), truncated (n,), info)`` |

The rules, spaces, observations and rewards are those of :class:`duel.envs.env.DuelEnv`
(side 0 is red, side 1 blue). A game that ends is reset in the same call: ``obs``
is then its new start, and ``info`` keeps what ended:

| key | shape | meaning |
|---|---|---|
| ``outcome`` | (n,) int8 | :class:`duel.sim.rules.Outcome` code of the step just played (0 = still playing) |
| ``final_obs`` | (n, 2, 13) | the last observation of each game that ended (rows of others: their current obs) |
| ``final_state`` | (n, 2, 6) | the kinematic state that goes with ``final_obs`` |
| ``episode_steps`` | (n,) | steps played by each game that ended (0 for the others) |
| ``state`` | (n, 2, 6) | both aircraft's full kinematic state now (x, y, z, v, theta, phi) |
| ``capture_timer`` | (n, 2) | each side's consecutive in-zone steps now |
| ``step`` | (n,) | steps played in each game now (0 for a game just reset) |

**The arrays are the env's own**, allocated once and rewritten in place by the
next ``step`` (as PufferLib's are): ``.copy()`` what you keep across steps.
A step allocates no array of n games, so a trainer's loop runs at the speed of
the compiled core.

Starts are drawn in game order from one generator seeded by ``seed``, by the
scenario (rules §10) or by a ``starts(rng, k)`` function of your own; with the
same seed and actions a batch env replays exactly, and at n = 1 it plays the same
game as ``DuelEnv.reset(seed)``.

``threads`` (default 1, see :mod:`duel.threads`): the threads a step of 256 or
more games may use; the games come out the same whatever the number.

``restart(games)`` ends games early and starts them afresh: ``games`` is a 1-D
array of game numbers, integers from 0 to n − 1 (negative numbers are refused,
not counted from the end), or a boolean mask of shape (n,). A bad action
raises :class:`duel.errors.ActionError` (a ``ValueError``) naming the game and
side; a bad game number, or ``step`` or ``restart`` before ``reset``, raise
:class:`duel.errors.DuelError`, and no game is touched. A ``starts`` function
that returns the wrong shape raises it too, before compiled code reads it; from
``step``, that is after the games moved (the games it was asked to restart stay
ended).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from duel import bounds
from duel.actions import first_not_finite
from duel.envs.env import (
    StepReward,
    action_space,
    batch_numbers,
    check_step_reward,
    observation_space,
    terminal_rewards,
)
from duel.errors import ActionError, DuelError
from duel.sim.core import OBS_SIZE, SIDES, Core
from duel.sim.physics import jit
from duel.sim.rules import Outcome
from duel.sim.scenario import Scenario, load_scenario

StartSampler = Callable[[np.random.Generator, int], np.ndarray]
"""(rng, k) -> k starts (k, 2, 6); the default draws the scenario's (rules §10)."""


class BatchEnv:
    __doc__ = __doc__

    def __init__(
        self,
        n: int,
        scenario: str | Scenario = "training",
        seed: int | None = None,
        step_reward: StepReward | None = None,
        starts: StartSampler | None = None,
        threads: int | None = None,
        **overrides,
    ):
        bounds.games(n, "n", most=bounds.MAX_BATCH)
        self.n = n
        self.scenario = load_scenario(scenario, **overrides)
        self.step_reward = check_step_reward(step_reward, self.scenario.game_rules())
        self.core = Core(n, self.scenario.game_rules(), self.scenario.max_steps, threads)
        self._sample = starts if starts is not None else self.scenario.starts().sample
        self._own_starts = starts is not None
        self._rng = np.random.default_rng(seed)
        self._started = False
        self._actions = np.zeros((n, 2, 3))
        self._buffers = {  # what step() returns, allocated once and rewritten in place by every step
            "obs": np.zeros((n, 2, OBS_SIZE), dtype=np.float32),
            "final_obs": np.zeros((n, 2, OBS_SIZE), dtype=np.float32),
            "rewards": np.zeros((n, 2)),
            "terminated": np.zeros(n, dtype=bool),
            "truncated": np.zeros(n, dtype=bool),
            "outcome": np.zeros(n, dtype=np.int8),
            "episode_steps": np.zeros(n, dtype=np.int64),
            "state": np.zeros((n, 2, 6)),
            "final_state": np.zeros((n, 2, 6)),
            "capture_timer": np.zeros((n, 2), dtype=np.int64),
            "step": np.zeros(n, dtype=np.int64),
        }

    @property
    def single_observation_space(self):
        """One side's observation in one game, (13,), as in Gymnasium's vector envs."""
        return observation_space()

    @property
    def single_action_space(self):
        """One side's action in one game, (3,)."""
        return action_space()

    @property
    def observation_space(self):
        """What :meth:`reset` and :meth:`step` return: (n, 2, 13), both sides of every game."""
        return _stacked(observation_space(), self.n)

    @property
    def action_space(self):
        """What :meth:`step` takes: (n, 2, 3)."""
        return _stacked(action_space(), self.n)

    def reset(self, seed: int | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self.core.reset(np.arange(self.n), self._draw(self.n))
        self._started = True
        return self.core.observe(), {"outcome": self.core.outcome.copy(), **self.state_info()}

    def step(self, actions: np.ndarray):
        if not self._started:
            raise DuelError("call reset() before step(): no game has a start yet")
        actions = batch_numbers(actions)
        if actions.shape != (self.n, 2, 3):
            raise ActionError(f"actions have shape {actions.shape}, expected {(self.n, 2, 3)}")
        np.copyto(self._actions, actions)
        bad = first_not_finite(self._actions)  # one per side of each game: game * 2 + side
        if bad >= 0:
            game, side = divmod(bad, 2)
            raise ActionError(f"game {game}, {SIDES[side]}: action is not finite")
        core, buffers = self.core, self._buffers
        final_obs = buffers["final_obs"]
        core.step(self._actions, final_obs)
        ended = _score(
            core.outcome,
            core.steps,
            _TERMINAL_REWARDS,
            buffers["outcome"],
            buffers["rewards"],
            buffers["terminated"],
            buffers["truncated"],
            buffers["episode_steps"],
        )
        rewards = buffers["rewards"]
        if self.step_reward is not None:
            rewards += self.step_reward(final_obs)
        obs, final_state = final_obs, buffers["state"]
        if ended:
            final_state = buffers["final_state"]
            np.copyto(final_state, core.state)
            done = np.flatnonzero(buffers["outcome"])
            core.reset(done, self._draw(done.size))
            obs = buffers["obs"]
            np.copyto(obs, final_obs)
            core.observe(obs, rows=done)
        np.copyto(buffers["state"], core.state)
        np.copyto(buffers["capture_timer"], core.timers)
        np.copyto(buffers["step"], core.steps)
        info = {
            "state": buffers["state"],
            "capture_timer": buffers["capture_timer"],
            "step": buffers["step"],
            "rules": core.rules,
            "outcome": buffers["outcome"],
            "final_obs": final_obs,
            "final_state": final_state,
            "episode_steps": buffers["episode_steps"],
        }
        return obs, rewards, buffers["terminated"], buffers["truncated"], info

    def restart(self, games: np.ndarray) -> np.ndarray:
        """End ``games`` now and start them afresh; returns the new obs (n, 2, 13).

        ``games``: game numbers (1-D integers from 0 to n - 1) or a boolean mask (n,)."""
        if not self._started:
            raise DuelError("call reset() before restart(): no game has a start yet")
        index = game_numbers(games, self.n, "restart")
        self.core.reset(index, self._draw(index.size))
        return self.core.observe()

    def _draw(self, k: int) -> np.ndarray:
        """k starts from the sampler; one of the caller's own is checked, since its rows go to compiled code."""
        starts = self._sample(self._rng, k)
        if self._own_starts:
            starts = np.asarray(starts, dtype=np.float64)
            if starts.shape != (k, 2, 6):
                raise DuelError(f"starts returned shape {starts.shape} for {k} games, expected {(k, 2, 6)}")
            if not np.isfinite(starts).all():
                row = np.argwhere(~np.isfinite(starts))[0][0]
                raise DuelError(f"starts returned a start that is not finite (row {row} of {k})")
        return starts

    def state_info(self) -> dict:
        """``state``, ``capture_timer`` and ``step`` of every game now (see the table above)."""
        return {
            "state": self.core.state.copy(),
            "capture_timer": self.core.timers.copy(),
            "step": self.core.steps.copy(),
            "rules": self.core.rules,
        }


def game_numbers(games, n: int, what: str) -> np.ndarray:
    """``games`` (integers 0..n-1, 1-D, or a boolean mask (n,)) as int64 indices, or :class:`DuelError` naming ``what``.

    Negative numbers are refused rather than counted from the end: the compiled loops index with them as
    given, and a -1 from an off-by-one would silently restart the last game."""
    try:
        index = np.asarray(games)
    except ValueError:
        raise DuelError(f"{what}: games must be a 1-D array of game numbers, got {games!r}") from None
    if index.dtype == np.bool_:
        if index.shape != (n,):
            raise DuelError(f"{what}: a boolean mask of games has shape {index.shape}, expected ({n},)")
        return np.flatnonzero(index)
    if index.ndim != 1:
        raise DuelError(f"{what}: games must be a 1-D array of game numbers, got shape {index.shape}")
    if index.size == 0:  # [] is float64 to numpy: no game to check
        return np.empty(0, dtype=np.int64)
    if index.dtype.kind not in "iu":
        raise DuelError(f"{what}: game numbers must be integers, got {index.dtype} {_shown(index)}")
    bad = (index < 0) | (index >= n)
    if bad.any():
        game = index[bad][0]
        why = " (a negative number does not count from the end)" if game < 0 else ""
        raise DuelError(f"{what}: game {game} is out of range: the games are 0 to {n - 1}{why}")
    return index.astype(np.int64)


def _shown(values: np.ndarray) -> str:
    return str(values[:4].tolist())[:-1] + (", ...]" if values.size > 4 else "]")


def _stacked(space, n: int):
    from gymnasium.spaces import Box

    return Box(
        np.broadcast_to(space.low, (n, 2, *space.shape)),
        np.broadcast_to(space.high, (n, 2, *space.shape)),
        dtype=space.dtype,
    )


@jit
def _score(outcome, steps, table, outcome_out, rewards, terminated, truncated, episode_steps):
    """Rewards, termination and truncation of every game from its outcome code, in one pass; returns how
    many games ended."""
    ended = 0
    for i in range(outcome.shape[0]):
        code = outcome_out[i] = outcome[i]
        rewards[i, 0], rewards[i, 1] = table[code, 0], table[code, 1]
        truncated[i] = code == Outcome.TIMEOUT
        terminated[i] = code != Outcome.NONE and code != Outcome.TIMEOUT
        episode_steps[i] = steps[i] if code != Outcome.NONE else 0
        ended += code != Outcome.NONE
    return ended


# (red, blue) terminal reward of every outcome code: the table of duel.envs.env.terminal_rewards.
_TERMINAL_REWARDS = np.array([terminal_rewards(o) for o in Outcome])


def batch_env(
    n: int,
    scenario: str | Scenario = "training",
    seed: int | None = None,
    step_reward: StepReward | None = None,
    starts: StartSampler | None = None,
    threads: int | None = None,
    **overrides,
) -> BatchEnv:
    """n games at once; see :class:`BatchEnv`."""
    return BatchEnv(n, scenario, seed=seed, step_reward=step_reward, starts=starts, threads=threads, **overrides)
