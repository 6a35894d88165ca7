"""Training grounds for one option: red learns it against a plug-in opponent (blue).

:class:`OptionGames` plays n option episodes at once on :func:`duel.batch_env`, a
:class:`duel.envs.batch.LearnerGames` whose learner is red in every game and whose opponent flies blue.
Two faces sit on it:

- :class:`OptionEnv`, a gymnasium env (one episode), registered as
  ``gymnasium.make("duel/Option-QP-v0")`` (and AG, QE, SC);
- :class:`OptionVecEnv`, a Stable-Baselines3 ``VecEnv`` over many games, which
  is what training uses.

| | |
|---|---|
| observation | red's eq. 8 13-vector, then blue's pitch and heading (15 numbers, physical units; :data:`duel_agents.options.OBS_SIZE`); the policy's first layer picks its state from it (:mod:`duel_agents.policies.features`: the paper's eq. 6 9-vector, the same read in red's own frame, or that and blue's flight direction) |
| action | ``Box(-1, 1, (3,))``, as in the game; with a prior (``prior="pursuit"``) red flies the prior's action plus twice this one, clipped (:func:`duel_agents.options.with_prior`) |
| reward | the option's per-step reward (:mod:`duel_agents.options`), ``corrected`` or ``paper`` set; ``corrected`` sizes its terminal values for the discount ``gamma`` the learner uses |
| start | a start in the option's situation: candidates drawn from the three paper scenarios (±1000 m) and from random geometry, kept when they are the option's |
| termination | the option's success or failure, or the game ending (capture, collision, ground) |
| truncation | 500 steps (:data:`duel_agents.options.OPTION_STEPS`) |
| info | ``success`` and ``failure`` of the option at the episode's end, ``outcome`` of the game |
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from duel_agents.options import (
    GAMMA,
    NAMES,
    OBS_SIZE,
    OPTION_STEPS,
    Option,
    get_option,
    load_prior,
    option_ends,
    with_prior,
)

import duel
import duel.envs.env
from duel.envs.batch import LearnerGames
from duel.envs.env import action_space
from duel.envs.sb3 import SB3VecEnv
from duel.plugins import BatchPlayer
from duel.sim.core import Core
from duel.sim.observation import PHI, THETA
from duel.sim.physics import THETA_MAX
from duel.sim.rules import Outcome
from duel.sim.scenario import MixedStarts
from duel.sim.seeds import agent_seed

PAPER_SCENARIOS = ("training", "active_capture", "pursued")
PAPER_SHARE = 0.3
"""Share of start candidates taken from the paper's scenarios; the rest is random geometry."""


def observation_space() -> gym.spaces.Box:
    """The eq. 8 space, then the opponent's pitch and heading, bounded as ours."""
    game = duel.envs.env.observation_space()
    low, high = (np.concatenate([bound, bound[[THETA, PHI]]]) for bound in (game.low, game.high))
    return gym.spaces.Box(low, high, (OBS_SIZE,), np.float32)


def _cone_vector(axis: np.ndarray, angle: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Unit vectors at ``angle`` from the unit vectors ``axis`` (k, 3), around it at random."""
    helper = np.where(np.abs(axis[:, 1:2]) < 0.9, [[0.0, 1.0, 0.0]], [[1.0, 0.0, 0.0]])
    p1 = np.cross(axis, helper)
    p1 /= np.linalg.norm(p1, axis=1, keepdims=True)
    p2 = np.cross(axis, p1)
    roll = rng.uniform(0.0, 2.0 * math.pi, (len(axis), 1))
    angle = angle[:, None]
    return np.cos(angle) * axis + np.sin(angle) * (np.cos(roll) * p1 + np.sin(roll) * p2)


def _unit(theta, phi):
    return np.stack([np.cos(theta) * np.cos(phi), np.sin(theta), np.cos(theta) * np.sin(phi)], axis=1)


def random_geometry(rng: np.random.Generator, k: int) -> np.ndarray:
    """k starts (k, 2, 6) spread over every relative geometry, biased towards the threat cones."""

    def off_nose(size):  # half near the 20 deg cone, half anywhere
        return np.where(rng.random(size) < 0.5, rng.uniform(0, math.radians(30), size), rng.uniform(0, math.pi, size))

    starts = np.zeros((k, 2, 6))
    red_pos = np.stack([np.zeros(k), rng.uniform(2500, 8000, k), np.zeros(k)], axis=1)
    red_theta, red_phi = rng.uniform(-0.2, 0.2, k), rng.uniform(-math.pi, math.pi, k)
    d = np.where(rng.random(k) < 0.6, rng.uniform(1200, 3200, k), rng.uniform(1200, 7000, k))
    line = _cone_vector(_unit(red_theta, red_phi), off_nose(k), rng)  # red -> blue
    blue_pos = red_pos + d[:, None] * line
    blue_dir = _cone_vector(-line, off_nose(k), rng)  # blue's velocity, q_t off the line to red
    blue_theta = np.arcsin(np.clip(blue_dir[:, 1], -1, 1))
    blue_phi = np.arctan2(blue_dir[:, 2], blue_dir[:, 0])
    starts[:, 0, :3], starts[:, 1, :3] = red_pos, blue_pos
    starts[:, 0, 3], starts[:, 1, 3] = rng.uniform(70, 200, k), rng.uniform(70, 200, k)
    starts[:, 0, 4], starts[:, 0, 5] = red_theta, red_phi
    starts[:, 1, 4], starts[:, 1, 5] = np.clip(blue_theta, -THETA_MAX, THETA_MAX), blue_phi
    return starts


class SituationStarts:
    """Starts (k, 2, 6) in one option's situation, by rejection from mixed candidates."""

    def __init__(self, option: Option, paper_share: float = PAPER_SHARE):
        self.option = option
        self.paper_share = paper_share
        self.paper = [duel.load_scenario(name).starts() for name in PAPER_SCENARIOS]

    def __call__(self, rng: np.random.Generator, k: int) -> np.ndarray:
        kept: list[np.ndarray] = []
        have = 0
        while have < k:
            m = max(64, 4 * (k - have))
            from_paper = rng.random(m) < self.paper_share
            candidates = random_geometry(rng, m)
            for i in np.flatnonzero(from_paper):
                candidates[i] = self.paper[rng.integers(len(self.paper))].sample(rng, 1)[0]
            fits = self.option.applies(_observe_red(candidates)) & (candidates[:, :, 1] > 500).all(axis=1)
            fits &= np.linalg.norm(candidates[:, 1, :3] - candidates[:, 0, :3], axis=1) > 1100
            kept.append(candidates[fits])
            have += int(fits.sum())
        return np.concatenate(kept)[:k]


class VisitedStarts:
    """Starts in one option's situation taken from games as they are flown, half of them (``share``); the rest
    from :class:`SituationStarts`.

    The situations an option meets in play are mostly not the scenes' starts: in the training scene against
    ``scripted`` the quick pursuit (QP) begins some 8 steps in, and the mutual zone (AG) some 150 steps in.
    So ``flyer`` (the options' prior) flies red against each of ``opponents`` from every scene's starts, and
    every ``every``-th state in which red is in the option's situation (above 500 m, more than 1.1 km apart)
    is kept in a bank that the starts are drawn from.
    """

    def __init__(
        self,
        option: Option,
        flyer: str,
        opponents: list[str],
        scenes: list[str],
        games: int = 128,
        every: int = 10,
        seed: int = 0,
        share: float = 0.5,
    ):
        self.situation = SituationStarts(option)
        self.share = share
        bank = []
        for scene in scenes:
            steps = duel.load_scenario(scene).max_steps
            for opponent in opponents:
                rows = np.arange(games)
                players = [(rows, 0, BatchPlayer(flyer, "red", games)), (rows, 1, BatchPlayer(opponent, "blue", games))]
                # No learner: two players, red seeded g in game g and blue g + games, at every start of it.
                view = LearnerGames(
                    duel.batch_env(games, scene, seed=seed), [], [], players, lambda g, side: g + side * games
                )
                view.reset()
                for t in range(steps):
                    if t % every == 0:
                        state = view.info["state"]
                        apart = np.linalg.norm(state[:, 1, :3] - state[:, 0, :3], axis=1) > 1100
                        keep = option.applies(view.obs[:, 0]) & (state[:, :, 1] > 500).all(axis=1) & apart
                        bank.append(state[keep].copy())
                    view.play(np.zeros((0, 3)))
                    view.restart(view.info["outcome"] != Outcome.NONE)
        self.bank = np.concatenate(bank) if bank else np.zeros((0, 2, 6))

    def __call__(self, rng: np.random.Generator, k: int) -> np.ndarray:
        starts = self.situation(rng, k)
        if len(self.bank):
            visited = rng.random(k) < self.share
            starts[visited] = self.bank[rng.integers(len(self.bank), size=int(visited.sum()))]
        return starts


def _observe_red(starts: np.ndarray) -> np.ndarray:
    core = Core(len(starts), duel.Rules(), OPTION_STEPS)
    core.reset(np.arange(len(starts)), starts)
    return core.observe()[:, 0]


def option_view(obs: np.ndarray, info: dict, games: np.ndarray, sides: np.ndarray) -> np.ndarray:
    """What an option policy reads (k, 15) at side ``sides[i]`` of game ``games[i]``: that side's eq. 8 vector,
    then its opponent's pitch and heading (:func:`duel_agents.options.option_observation`, row by row)."""
    return np.concatenate([obs[games, sides], info["state"][games, 1 - sides, 4:6]], axis=-1).astype(np.float32)


def option_results(option: Option, info: dict, game_over: np.ndarray, reward_set: str, gamma: float) -> tuple:
    """Red's episodes of ``option`` after a step of the batch env whose ``info`` this is: (success, failure,
    rewards), each (n,). Losing the game (or ending it without a capture) fails the option; a capture pays as a
    success. The whole-game task succeeds on a capture alone."""
    final, captured = info["final_obs"][:, 0], info["outcome"] == Outcome.RED_CAPTURE
    if option.whole_game:
        success, failure = captured, np.zeros_like(captured)
    else:
        success, failure = option_ends(np.full(len(final), option.index), final, captured, info["rules"])
    failure = (failure | (game_over & ~captured)) & ~success
    return success, failure, option.reward(reward_set, final, success | captured, failure, gamma, info["rules"])


class OptionGames(LearnerGames):
    """n option episodes at once; red's actions in, option rewards and ends out.

    With a ``prior`` (a plug-in name), red's actions are corrections added to
    the prior's; without one (the default) they are flown as they are.
    """

    def __init__(
        self,
        option: str | Option,
        n: int,
        opponent: str = "scripted",
        reward_set: str = "corrected",
        seed: int | None = None,
        prior: str | None = None,
        gamma: float = GAMMA,
    ):
        self.option = get_option(option) if isinstance(option, str) else option
        self.gamma = gamma
        self.prior = load_prior(prior)
        if reward_set not in self.option.rewards:
            raise ValueError(f"unknown reward set {reward_set!r}; known: {', '.join(self.option.rewards)}")
        self.reward_set = reward_set
        self.opponent = opponent
        env = (
            duel.batch_env(n, "training", seed=seed, starts=MixedStarts(list(PAPER_SCENARIOS)))
            if self.option.whole_game
            else duel.batch_env(n, "training", seed=seed, starts=SituationStarts(self.option), max_steps=OPTION_STEPS)
        )
        rows = np.arange(n)
        super().__init__(env, rows, np.zeros(n), [(rows, 1, BatchPlayer(opponent, "blue", n))], self._next_seeds)
        self.seed(seed)
        # As a Gymnasium vector env names them, for the SB3 face on it (OptionVecEnv).
        self.num_envs, self.single_observation_space, self.single_action_space = n, observation_space(), action_space()

    def seed(self, seed: int | None) -> None:
        self._seed = 0 if seed is None else int(seed)
        self._episodes = 0

    def _next_seeds(self, games: np.ndarray, side: int) -> list[int]:
        seeds = [agent_seed(self._seed, "blue") + self._episodes + i for i in range(len(games))]
        self._episodes += len(games)
        return seeds

    def reset(self, seed: int | None = None) -> np.ndarray:
        """Every game afresh (from ``seed``'s starts, or the games' own seed's); red's option observations (n, 15)."""
        if seed is not None:
            self.seed(seed)
        super().reset(self._seed)
        return option_view(self.obs, self.info, self.games, self.sides)

    def step(self, red_actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        """Returns (obs (n, 15), rewards, terminated, truncated, ends); finished episodes restart.

        ``ends`` holds, per game, ``final_obs`` (n, 15) and the bool arrays
        ``success``, ``failure``, and ``outcome`` codes of the step.
        """
        _, game_over, timeout = self.play(with_prior(self.prior, self.obs[:, 0], self.info, red_actions))
        info = self.info
        success, failure, rewards = option_results(self.option, info, game_over, self.reward_set, self.gamma)
        terminated = success | failure | game_over
        truncated = timeout & ~terminated
        ends = {
            "final_obs": option_view(info["final_obs"], {"state": info["final_state"]}, self.games, self.sides),
            "success": success,
            "failure": failure,
            "outcome": info["outcome"],
        }
        self.restart(terminated | truncated)
        obs = option_view(self.obs, self.info, self.games, self.sides)
        return obs, rewards.astype(np.float32), terminated, truncated, ends


class OptionEnv(gym.Env):
    """One option episode at a time, as a gymnasium env (see the module docstring)."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        option: str = "QP",
        opponent: str = "scripted",
        reward_set: str = "corrected",
        prior: str | None = None,
        gamma: float = GAMMA,
    ):
        self.games = OptionGames(option, 1, opponent, reward_set, prior=prior, gamma=gamma)
        self.observation_space = observation_space()
        self.action_space = action_space()
        self._obs = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None or self._obs is None:
            self._obs = self.games.reset(seed if seed is not None else int(self.np_random.integers(2**31)))
        return self._obs[0], {}

    def step(self, action):
        obs, reward, terminated, truncated, ends = self.games.step(np.asarray(action, dtype=np.float64)[None])
        self._obs = obs  # the next episode's start, should reset() be called without a seed
        info = {
            "success": bool(ends["success"][0]),
            "failure": bool(ends["failure"][0]),
            "outcome": Outcome(int(ends["outcome"][0])).label,
        }
        return ends["final_obs"][0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), info


for _name in NAMES:  # as training sees them, on the option's prior (none for the shipped options)
    gym.register(
        f"duel/Option-{_name}-v0", entry_point=OptionEnv, kwargs={"option": _name, "prior": get_option(_name).prior}
    )


class OptionVecEnv(SB3VecEnv):
    """Many option episodes for Stable-Baselines3, on one batch env: the SB3 face (:class:`duel.envs.sb3.SB3VecEnv`)
    on :class:`OptionGames`.

    Finished episodes restart at once (SB3's convention): their last observation
    is in ``infos[i]["terminal_observation"]``, and a truncation (500 steps) sets
    ``infos[i]["TimeLimit.truncated"]`` so that SAC bootstraps through it; ``success``
    and ``is_success`` say whether the option succeeded. ``seed(s)`` takes effect at the next ``reset()``.
    """

    def __init__(
        self,
        option: str | Option,
        n_envs: int,
        opponent: str = "scripted",
        reward_set: str = "corrected",
        seed: int | None = None,
        prior: str | None = None,
        gamma: float = GAMMA,
    ):
        super().__init__(OptionGames(option, n_envs, opponent, reward_set, seed, prior, gamma))

    def _reset(self, seed: int | None) -> np.ndarray:
        return self.games.reset(seed)

    def _ended(self, ends: dict, i: int) -> dict[str, Any]:
        return {"success": bool(ends["success"][i]), "is_success": bool(ends["success"][i])}


__all__ = ["OptionEnv", "OptionGames", "OptionVecEnv", "SituationStarts", "random_geometry"]
