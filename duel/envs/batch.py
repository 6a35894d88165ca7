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

:class:`LearnerGames` is these games seen from one learner, flying its rows (a side of each game, or both)
among batched players: the base of the vector faces and of every trainer's games.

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
from duel.envs.env import StepReward, Wrappers, action_space, check_actions, observation_space, terminal_rewards
from duel.errors import DuelError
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
        self.wrappers = Wrappers(step_reward=step_reward, rules=self.scenario.game_rules())
        self.step_reward = self.wrappers.step_reward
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
        np.copyto(self._actions, check_actions(actions, (self.n, 2, 3), lambda i: f"game {i // 2}, {SIDES[i % 2]}"))
        return self._play(self._actions)

    def _play(self, actions: np.ndarray):
        """:meth:`step` on actions (n, 2, 3) already checked, for :class:`LearnerGames`, which checks each once."""
        core, buffers = self.core, self._buffers
        final_obs = buffers["final_obs"]
        core.step(actions, final_obs)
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
        np.copyto(rewards, self.wrappers.reward(rewards, final_obs))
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


class LearnerGames:
    """The games of a :class:`BatchEnv` seen from one learner: it flies its rows, batched players every other seat.

    The base of every trainer's games (PPO's, an option's task, the selector's decisions: :mod:`duel_agents.envs`)
    and of the vector faces (:mod:`duel.envs.vector`, and :mod:`duel.envs.sb3` on it).

    | argument | meaning |
    |---|---|
    | ``env`` | the :class:`BatchEnv` of n games |
    | ``games``, ``sides`` | the learner's rows (L,): row i is side ``sides[i]`` of game ``games[i]``; one row a game (red, blue, or each game its own side) or two (both sides, self-play) |
    | ``opponents`` | (games, side, player) for the seats the learner does not fly: a player has ``reset(seeds, games=None)`` and ``act(obs (k, 13), info) -> (k, 3)`` over its k games, as :class:`duel.plugins.BatchPlayer`; one with ``finished(games, scores)`` is told how its games ended |
    | ``seeds`` | ``seeds(games, side)``: the seeds of the player of ``side`` in the games ``games`` that start |

    | call | does |
    |---|---|
    | ``reset(seed=None)`` | every game afresh and every player reset; ``obs``, ``info`` the batch env's |
    | ``mine(obs=None)`` | the learner's rows of ``obs`` (n, 2, ...), by default the latest: (L, ...) |
    | ``play(actions)`` | one step: the learner's ``actions`` (L, 3), checked before any player moves, beside the players'; returns its rows' rewards (L,), and ``terminated``, ``truncated`` (n,) |
    | ``restart(ended, scores=None)`` | the games of the mask ``ended`` (n,) start afresh: the batch env restarts those still in play (the learner's episode ended, not the game), and their players are told ``scores`` (n,) and reset |

    ``obs`` and ``info`` hold the batch env's latest (its own arrays: copy what you keep).
    """

    def __init__(
        self, env: BatchEnv, games, sides, opponents=(), seeds: Callable[[np.ndarray, int], list] | None = None
    ):
        self.env, self.n = env, env.n
        self.games, self.sides = np.asarray(games, dtype=np.int64), np.asarray(sides, dtype=np.int64)
        self.opponents, self.seeds = list(opponents), seeds
        self.actions = np.zeros((env.n, 2, 3))
        self.obs: np.ndarray | None = None
        self.info: dict = {}
        self._two_rows = len(np.unique(self.games)) < len(self.games)  # some game has two: name the side too
        # One side of every game in order is a plain slice: numpy's fancy indexing costs as much as a step.
        one_side = len(self.games) == env.n and (self.games == np.arange(env.n)).all() and len(set(self.sides)) == 1
        self._seats = (slice(None), int(self.sides[0])) if one_side else (self.games, self.sides)

    def reset(self, seed: int | None = None) -> None:
        self.obs, self.info = self.env.reset(seed)
        self._start(np.ones(self.n, dtype=bool), first=True)

    def mine(self, obs: np.ndarray | None = None) -> np.ndarray:
        return self._take(self.obs if obs is None else obs)

    def play(self, actions) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self.obs is None:
            raise DuelError("call reset() before step()")
        per = "game and side" if self._two_rows else "game"
        self.actions[self._seats] = check_actions(actions, (len(self.games), 3), self._row, per)
        for rows, side, player in self.opponents:
            if len(rows) == self.n:
                self.actions[:, side] = player.act(self.obs[:, side], self.info)
            else:
                self.actions[rows, side] = player.act(self.obs[rows, side], rows_info(self.info, rows))
        self.obs, rewards, terminated, truncated, self.info = self.env._play(self.actions)
        return self._take(rewards), terminated, truncated

    def restart(self, ended: np.ndarray, scores: np.ndarray | None = None) -> None:
        going_on = np.flatnonzero(ended & (self.info["outcome"] == Outcome.NONE))
        if going_on.size:
            self.obs = self.env.restart(going_on)
            self.info.update(self.env.state_info())
        self._start(ended, scores)

    def _start(self, starting: np.ndarray, scores: np.ndarray | None = None, first: bool = False) -> None:
        """The players of the games ``starting`` (a mask) start them, in turn; at the ``first`` start, all at once."""
        for rows, side, player in self.opponents:
            mine = np.flatnonzero(starting[rows])
            if mine.size:
                if scores is not None and hasattr(player, "finished"):
                    player.finished(mine, scores[rows[mine]])
                seeds = [int(s) for s in self.seeds(rows[mine], side)]
                player.reset(seeds, games=None if first else mine)

    def _take(self, array: np.ndarray) -> np.ndarray:
        """The learner's rows of ``array`` (n, 2, ...) as an array of its own (fancy indexing copies already)."""
        rows = array[self._seats]
        return rows.copy() if isinstance(self._seats[0], slice) else rows

    def _row(self, i: int) -> str:
        return f"game {self.games[i]}" + (f", {SIDES[self.sides[i]]}" if self._two_rows else "")


def rows_info(info: dict, rows: np.ndarray) -> dict:
    """The batch ``info`` of the games ``rows`` alone: its per-game arrays sliced."""
    return {key: value[rows] if isinstance(value, np.ndarray) else value for key, value in info.items()}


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


batch_env = BatchEnv  # the lower-case name PettingZoo and Gymnasium users call
