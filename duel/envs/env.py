"""The PettingZoo face: one game, red against blue.

### Description
Two UAVs with identical kinematics (paper eq. 4, Table 2) chase each other in
3D. Each has a threat cone ahead of it (eq. 5): the opponent is inside when it
is between ``d_min`` = 1 km and ``d_max`` = 3 km away and less than
``q_max`` = 20° off the nose. Holding the opponent inside for more than
``t_max`` = 2 s (the 21st consecutive step of 0.1 s) captures it. The game is
symmetric: either colour can be any plug-in.

### Agents
``["red", "blue"]``; both act every step, simultaneously.

### Action space
``Box(-1, 1, (3,), float32)``, scaled per step and clipped (rules §2):

| index | action | per step at ±1 | limits |
|---|---|---|---|
| 0 | a_v: speed change | ±10 m/s | v in [40, 200] m/s |
| 1 | a_theta: pitch change | ±4° | theta in [-60°, 60°] |
| 2 | a_phi: heading change | ±10° | phi wrapped to (-180°, 180°] |

``step`` takes a dict ``{"red": action, "blue": action}``. Anything else (a
list, a missing or unknown agent), or an action that is not three finite
numbers (a NaN, an infinity, a wrong shape, a string), raises
:class:`duel.errors.ActionError` (a ``ValueError``) naming the side; it never
reaches the state.

### Observation space
``Box((13,), float32)``, eq. 8 from the observing side's view, SI units: field i's name, meaning, unit and
bounds are row i of :data:`duel.sim.observation.OBS`. Indices 0, 1, 2, 6, 8, 9, 10, 11, 12 form the eq. 6
meta-policy state (:data:`duel.sim.observation.META_STATE_INDEX`).

### Rewards
+1 to the winner, −1 to the loser, 0 to both on a draw, at the last step;
0 otherwise. ``step_reward`` adds a per-step term for training: a function of
an observation array (..., 13) returning (...), called with both sides'
observations after every step (anything that cannot be called with one
argument is refused when the env is made).

### Starting state
The scenario's table start (Tables 4–6), every coordinate of both aircraft
moved by a uniform offset in ±``position_m`` (1000 m in the shipped scenarios)
at each reset, drawn from the env's seeded generator.

### Episode end (rules §4, checked in this order after every step)
| outcome | when | winner | PettingZoo |
|---|---|---|---|
| ``collision`` | d < d_min | none | termination |
| ``red_ground`` / ``blue_ground`` | that side at Y <= 0 (rule ``ground``) | the other | termination |
| ``double_ground`` | both at Y <= 0 | none | termination |
| ``red_capture`` / ``blue_capture`` | capture timer reaches 21 steps | that side | termination |
| ``mutual_capture`` | both on the same step | none | termination |
| ``timeout`` | ``max_steps`` steps played (2000) | none | truncation |

### Infos
``infos[side]`` (one dict per side, the same content) holds ``outcome`` (None while playing, else the label above),
``winner`` (``"red"``, ``"blue"`` or None), ``step``, ``red`` and ``blue``
(dicts of x, y, z, v, theta, phi: the full kinematic state, as from a ground
command centre), ``capture_timer`` (``{"red": steps, "blue": steps}``: how
long each side has held the other in its zone) and ``rules`` (the game's
:class:`duel.sim.rules.Rules`: the zone an agent should judge by).

### Rendering
``render_mode=None`` (the default), ``"rgb_array"`` (``render()`` returns an
H×W×3 uint8 frame of both tracks seen from above) or ``"rerun"`` (each step
is logged live to a running Rerun viewer, where each game is a recording of
its own, or to the ``.rrd`` at ``rerun_path``, which holds the latest game),
under the entities of ``duel run --out``: :mod:`duel.envs.render`.

### Arguments
``duel.parallel_env(scenario="training", step_reward=None, render_mode=None, rerun_path=None, **overrides)``;
``scenario`` is a name, a path or a :class:`duel.sim.scenario.Scenario`;
``overrides`` as for :func:`duel.sim.scenario.load_scenario` (``max_steps``,
``position_m``, ``ground``...).
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping

import numpy as np
from gymnasium import logger as gymnasium_logger
from gymnasium import spaces
from pettingzoo import ParallelEnv

from duel.actions import first_not_finite, numbers
from duel.envs.render import RENDER_MODES, LiveRecording, check_render_mode, game_frame
from duel.errors import ActionError, DuelError
from duel.sim import physics
from duel.sim.core import OBS_SIZE, SIDES, STATE_FIELDS, Core
from duel.sim.observation import OBS_HIGH, OBS_LOW, Q_M, D, normalize
from duel.sim.rewards import SHAPING, Shaping
from duel.sim.rules import DEFAULT_RULES, Outcome, Rules
from duel.sim.scenario import Scenario, load_scenario

StepReward = Callable[[np.ndarray], np.ndarray] | str


def action_space() -> spaces.Box:
    return spaces.Box(-1.0, 1.0, (3,), np.float32)


def observation_space(normalized: bool = False) -> spaces.Box:
    """Eq. 8's bounds (:data:`duel.sim.observation.OBS`); ``normalized``, unbounded: the sb3 plug-in tells a
    model trained on :func:`duel.sim.observation.normalize` by that."""
    return spaces.Box(*((-np.inf, np.inf) if normalized else (OBS_LOW, OBS_HIGH)), (OBS_SIZE,), np.float32)


def check_actions(actions, shape: tuple, name: Callable[[int], str], per: str = "") -> np.ndarray:
    """A batch of actions as floats of ``shape`` (..., 3), every one finite (as they are, when they already are
    floats), or :class:`ActionError`: ``name(i)`` names the i-th action (counted over the leading axes),
    ``per`` what one action is for."""
    if type(actions) is not np.ndarray or actions.dtype.kind != "f":
        converted = numbers(actions)
        if converted is None:
            raise ActionError(
                f"actions are not numbers: {type(actions).__name__}"
                + (f" of {actions.dtype}" if isinstance(actions, np.ndarray) else "")
            )
        actions = converted
    # Exactly the shape asked for: numpy would broadcast (3,), (1, 3) or a scalar to every game.
    if actions.shape != shape:
        raise ActionError(
            f"actions have shape {actions.shape}, expected {shape}" + (f": one action per {per}" if per else "")
        )
    bad = first_not_finite(actions)
    if bad >= 0:
        raise ActionError(f"{name(bad)}: action is not finite: {actions.reshape(-1, 3)[bad].tolist()}")
    return actions


def check_action(action, side: str) -> list[float]:
    """Three finite floats from ``action``, or :class:`ActionError` naming ``side``."""
    if type(action) is np.ndarray and action.shape == (3,) and action.dtype.kind == "f":  # kept cheap
        values = action.tolist()
        total = values[0] + values[1] + values[2]
        if total - total == 0.0:  # nan or +-inf anywhere makes this nan
            return values
    values = numbers(action)
    if values is None:
        raise ActionError(f"{side}: action is not numeric: {action!r}")
    if values.shape != (3,):
        raise ActionError(f"{side}: action has shape {values.shape}, expected (3,)")
    if first_not_finite(values) >= 0:
        raise ActionError(f"{side}: action is not finite: {values.tolist()}")
    return values.tolist()


def check_step_reward(step_reward, rules: Rules | None = None) -> StepReward | None:
    """``step_reward`` if it is None or can be called with one argument (the observation array); a shaping
    name of :data:`duel.sim.rewards.SHAPING` as that set under the game's ``rules``; else :class:`DuelError`:
    checked when the env is made, not at its first step, which may be hours of setup later."""
    if step_reward is None:
        return None
    if isinstance(step_reward, str):
        if step_reward not in SHAPING:
            raise DuelError(
                f"step_reward {step_reward!r}: no such shaping set; known: {', '.join(SHAPING)} "
                '(docs/env.md, "Shaping"), or pass a function of an observation array (..., 13)'
            )
        return Shaping(step_reward, rules=rules or Rules())
    name = getattr(step_reward, "__qualname__", None) or repr(step_reward)
    if not callable(step_reward):
        raise DuelError(
            f"step_reward {step_reward!r}: not a function; pass a function of an observation "
            "array (..., 13) returning (...)"
        )
    try:
        signature = inspect.signature(step_reward)
    except (TypeError, ValueError):  # some builtins have no signature to read: they are taken as given
        return step_reward
    try:
        signature.bind(np.empty((0, OBS_SIZE), dtype=np.float32))
    except TypeError:
        raise DuelError(
            f"step_reward {name}{signature}: it is called with one argument, an observation array (..., 13)"
        ) from None
    return step_reward


class Wrappers:
    """Normalisation and shaping, the two wrappers a face puts on what it shows (Gymnasium's
    ``TransformObservation`` and ``TransformReward``), written once for every face.

    ``observation(obs)`` is :func:`duel.sim.observation.normalize` of ``obs`` when ``normalize``, and
    ``observation_space`` its space; ``reward(rewards, obs)`` adds ``step_reward(obs)`` to the rewards of the
    observations ``obs`` (..., 13). ``step_reward`` is checked here, when the face is made. The two-sided
    faces (:class:`DuelEnv`, :class:`duel.envs.batch.BatchEnv`) shape both sides' rewards; the one-sided ones
    (:mod:`duel.envs.single`, :mod:`duel.envs.vector` and the SB3 face on it) also normalise their side's
    observations.
    """

    def __init__(self, normalize: bool = False, step_reward: StepReward | None = None, rules: Rules | None = None):
        self.normalize, self.step_reward = bool(normalize), check_step_reward(step_reward, rules)
        self.observation_space = observation_space(self.normalize)

    def observation(self, obs: np.ndarray) -> np.ndarray:
        return normalize(obs) if self.normalize else obs

    def reward(self, rewards, obs: np.ndarray):
        if self.step_reward is None:
            return rewards
        # In float64 whatever the function returns: a Python float plus a float32 would be a float32 (NEP 50).
        return np.add(rewards, self.step_reward(obs), dtype=np.float64)


def game_info(
    state: np.ndarray, timers: np.ndarray, step: int, outcome: Outcome = Outcome.NONE, rules: Rules | None = None
) -> dict:
    """The per-side info dict of one game (see "Infos" above) from its state (2, 6), timers (2,) and the
    game's :class:`duel.sim.rules.Rules`."""
    red, blue = state.tolist()
    red_timer, blue_timer = timers.tolist()
    return {
        "outcome": outcome.label,
        "winner": outcome.winner,
        "step": step,
        "red": dict(zip(STATE_FIELDS, red)),
        "blue": dict(zip(STATE_FIELDS, blue)),
        "capture_timer": {"red": red_timer, "blue": blue_timer},
        "rules": rules or DEFAULT_RULES,
    }


def terminal_rewards(outcome: Outcome) -> tuple[float, float]:
    """(red, blue) rewards for an outcome: +1 / −1 to winner / loser, else 0."""
    return _TERMINAL_REWARDS[outcome]


_TERMINAL_REWARDS = tuple(
    (0.0, 0.0) if o.winner is None else (1.0, -1.0) if o.winner == "red" else (-1.0, 1.0) for o in Outcome
)


class DuelEnv(ParallelEnv):
    __doc__ = __doc__
    metadata = {"name": "duel_v0", "render_modes": list(RENDER_MODES), "render_fps": round(1 / physics.DT)}

    def __init__(
        self,
        scenario: str | Scenario = "training",
        step_reward: StepReward | None = None,
        render_mode: str | None = None,
        rerun_path: str | None = None,
        **overrides,
    ):
        check_render_mode(render_mode)
        self.scenario = load_scenario(scenario, **overrides)
        self.wrappers = Wrappers(step_reward=step_reward, rules=self.scenario.game_rules())
        self.step_reward = self.wrappers.step_reward
        self.render_mode, self.rerun_path = render_mode, rerun_path
        self._tracks: list[tuple[np.ndarray, np.ndarray]] = []  # (state, timers) of every step, for rgb_array
        self._title = ""
        self.options: dict[str, str | None] = {}
        """The option each side is running, for the live recording's option timeline: a face whose agent
        shows one (``duel.single_agent_env``'s opponent) sets it before each step."""
        self._live = None
        self.possible_agents = list(SIDES)
        self.agents: list[str] = []
        self.core = Core(1, self.scenario.game_rules(), self.scenario.max_steps)
        self._starts = self.scenario.starts()
        self._actions = np.zeros((1, 2, 3))
        self._obs = np.empty((1, 2, OBS_SIZE), dtype=np.float32)
        self._action_space = action_space()
        self._observation_space = observation_space()
        self._rng = np.random.default_rng()
        self.outcome = Outcome.NONE

    def observation_space(self, agent: str) -> spaces.Box:
        return self._observation_space

    def action_space(self, agent: str) -> spaces.Box:
        return self._action_space

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self.core.reset(_FIRST, self._starts.sample(self._rng, 1))
        self.outcome = Outcome.NONE
        self.agents = list(SIDES)
        observations = self._observations()
        if self.render_mode is not None:
            self._tracks = []
            self._title = f"{self.scenario.name}, seed {seed}"
            if self.render_mode == "rerun":
                self.close()
                self._live = LiveRecording(self.scenario.game_rules(), self._title, self.rerun_path)
            self._render_step(observations)
        return observations, self._infos()

    def step(self, actions: dict):
        if not self.agents:
            raise DuelError("the game is over: call reset() before step()")
        if type(actions) is not dict or len(actions) != 2:
            _check_agents(actions)
        try:
            red_action, blue_action = actions["red"], actions["blue"]
        except KeyError as err:
            raise ActionError(f"{err.args[0]}: no action given") from None
        return self._play(check_action(red_action, "red"), check_action(blue_action, "blue"))

    def _play(self, red_action, blue_action):
        """:meth:`step` from two actions already checked (three finite numbers each), for the faces that check
        their own side before its opponent moves, and so check each action once."""
        self._actions[0, 0] = red_action
        self._actions[0, 1] = blue_action
        self.outcome = outcome = _OUTCOMES[self.core.step(self._actions, self._obs)[0]]
        observations = self._observations(observed=True)
        red_reward, blue_reward = map(float, self.wrappers.reward(terminal_rewards(outcome), self._obs[0]))
        truncated = outcome is Outcome.TIMEOUT
        terminated = outcome is not Outcome.NONE and not truncated
        infos = self._infos()
        if self.render_mode is not None:
            self._render_step(observations)
        if outcome is not Outcome.NONE:
            self.agents = []
        return (
            observations,
            {"red": red_reward, "blue": blue_reward},
            {"red": terminated, "blue": terminated},
            {"red": truncated, "blue": truncated},
            infos,
        )

    def render(self) -> np.ndarray | None:
        """``rgb_array``: the frame of both tracks so far; ``rerun``: nothing (every step is already logged)."""
        if self.render_mode is None:
            gymnasium_logger.warn("render() without a render_mode: pass render_mode='rgb_array' or 'rerun'")
            return None
        if self.render_mode == "rgb_array" and self._tracks:
            states, timers = zip(*self._tracks)
            return game_frame(
                np.array(states), np.array(timers), self.scenario.game_rules(), self._title, self.outcome.label
            )
        return None

    def close(self) -> None:
        if self._live is not None:
            self._live.close()
            self._live = None

    def _render_step(self, observations: dict) -> None:
        state = self.core.state[0]
        if self.render_mode == "rgb_array":
            self._tracks.append((state.copy(), self.core.timers[0].copy()))
        if self._live is not None:
            red, blue = observations["red"], observations["blue"]
            self._live.log(
                int(self.core.steps[0]),
                state,
                float(red[D]),
                np.array([red[Q_M], blue[Q_M]]),
                self.core.timers[0],
                self.outcome.label,
                self.options,
            )

    def _observations(self, observed: bool = False) -> dict[str, np.ndarray]:
        """Both sides' observations as fresh arrays (callers may keep them); ``observed``: the step wrote them."""
        obs = (self._obs if observed else self.core.observe(self._obs))[0].copy()
        return {"red": obs[0], "blue": obs[1]}

    def _infos(self) -> dict[str, dict]:
        red = game_info(self.core.state[0], self.core.timers[0], int(self.core.steps[0]), self.outcome, self.core.rules)
        # One dict per side: wrappers (SuperSuit) write a side's own terminal_observation into it.
        return {"red": red, "blue": {**red}}

    def state(self) -> np.ndarray:
        """Both aircraft's full state (2, 6), red first, STATE_FIELDS order."""
        return self.core.state[0].copy()


def _check_agents(actions) -> None:
    """:class:`ActionError` unless ``actions`` is a mapping whose keys are agents of the game."""
    if not isinstance(actions, Mapping):
        raise ActionError(
            f"step takes a dict {{agent: action}} for the agents red and blue, got {type(actions).__name__}"
        )
    stranger = next((agent for agent in actions if agent not in SIDES), None)
    if stranger is not None:
        raise ActionError(f"{stranger!r}: not an agent of this game (the agents are red and blue)")


_FIRST = np.zeros(1, dtype=np.int64)
_OUTCOMES = tuple(Outcome)  # code -> member, faster than Outcome(code) in the per-step loop


parallel_env = DuelEnv  # the lower-case name PettingZoo and Gymnasium users call
