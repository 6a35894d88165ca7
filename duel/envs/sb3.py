"""The vector face as a Stable-Baselines3 ``VecEnv``: n games on the batch core, SB3's conventions.

    from stable_baselines3 import PPO
    import duel

    venv = duel.sb3_vec_env(64, opponent="scripted", step_reward="pursuit")
    PPO("MlpPolicy", venv, seed=0).learn(1_000_000)

It is :func:`duel.vector_env` (same games, rewards, ``normalize``, ``step_reward``,
opponents and seeds) with SB3's step API instead of Gymnasium's:

- ``step`` returns ``(obs, rewards, dones, infos)``, ``infos`` a list of one dict per game;
- a game that ends restarts at once: its last observation is in
  ``infos[i]["terminal_observation"]``; a timeout also sets
  ``infos[i]["TimeLimit.truncated"]``, so that PPO and SAC bootstrap through it;
  ``infos[i]["outcome"]`` is the ending's label and ``infos[i]["is_success"]`` whether we won;
- ``seed(s)`` is used by the next ``reset()``, as for SB3's own vector envs.

Wrap it in SB3's ``VecMonitor`` for episode returns in the logs, and in
``VecNormalize`` if you like: save its statistics with :func:`save_normalization`
beside the model, and the ``sb3`` plug-in flies the model on normalized observations
(SB3 pickles ``VecNormalize`` itself; the plug-in reads only that JSON).

Needs Stable-Baselines3 (``pip install 'duel[train]'``).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from duel.envs.vector import SingleAgentVectorEnv
from duel.errors import DuelError
from duel.io.files import write_text
from duel.sim.rules import OUTCOME_LABELS, Outcome

try:
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv
except ImportError:  # pragma: no cover - the core installs without SB3
    raise ImportError("duel.sb3_vec_env needs Stable-Baselines3: pip install 'duel[train]'") from None

NORMALIZATION_SUFFIX = ".vecnormalize.json"
"""``model.zip`` -> ``model.vecnormalize.json``: where :func:`save_normalization` writes and the ``sb3``
plug-in looks."""
_LABELS = (None, *OUTCOME_LABELS)


class OneProcessVecEnv(VecEnv):
    """What SB3's ``VecEnv`` asks of a vector env whose games all live in this process, in one object:
    attributes and methods reach that object, and nothing is wrapped. ``seed(s)`` is SB3's own: ``s`` is used
    by the next ``reset()``. :class:`SB3VecEnv` and SuperSuit's adapter (:mod:`duel_agents.envs.supersuit_vec`)
    stand on it."""

    def close(self) -> None:
        pass

    def get_attr(self, attr_name: str, indices=None) -> list:
        return [getattr(self, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name: str, value, indices=None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list:
        return [getattr(self, method_name)(*args, **kwargs) for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * len(self._indices(indices))

    def _indices(self, indices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        return [indices] if isinstance(indices, int) else list(indices)


class SB3VecEnv(OneProcessVecEnv):
    """SB3 ``VecEnv`` over n games of one learner (see the module docstring): ``games`` is
    :class:`duel.envs.vector.SingleAgentVectorEnv`, or any with ``num_envs``, the single spaces and a ``step``
    returning ``(obs, rewards, terminated, truncated, ends)`` with ``ends["final_obs"]``, given :meth:`_reset`
    and :meth:`_ended` of its own (the option trainer's :class:`duel_agents.envs.option_env.OptionVecEnv`)."""

    def __init__(self, games):
        self.games = games
        self.render_mode = None
        super().__init__(games.num_envs, games.single_observation_space, games.single_action_space)
        self._actions: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        obs = self._reset(self._seeds[0])
        self._reset_seeds()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.float64).reshape(self.num_envs, -1)

    def step_wait(self):
        obs, rewards, terminated, truncated, ends = self.games.step(self._actions)
        dones = terminated | truncated
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(dones):
            infos[i] = {
                "terminal_observation": ends["final_obs"][i],
                "TimeLimit.truncated": bool(truncated[i]),
                **self._ended(ends, i),
            }
        return obs, rewards.astype(np.float32), dones, infos

    def _reset(self, seed: int | None) -> np.ndarray:
        return self.games.reset(seed=seed)[0]

    def _ended(self, ends: dict, i: int) -> dict[str, Any]:
        """What SB3 is told of game ``i``, which ended, besides its last observation and truncation."""
        outcome = int(ends["outcome"][i])
        return {"outcome": _LABELS[outcome], "is_success": Outcome(outcome).winner == self.games.side}


def sb3_vec_env(
    num_envs: int,
    opponent="scripted",
    scenario="training",
    side: str = "red",
    step_reward=None,
    normalize: bool = False,
    threads: int | None = None,
    **overrides,
) -> SB3VecEnv:
    """``num_envs`` games against ``opponent`` as an SB3 ``VecEnv``; arguments as for :func:`duel.vector_env`."""
    return SB3VecEnv(
        SingleAgentVectorEnv(num_envs, opponent, scenario, side, step_reward, normalize, threads, **overrides)
    )


def save_normalization(vec_normalize, model_path: str | Path) -> Path:
    """SB3 ``VecNormalize`` statistics as data (JSON) beside ``model_path``, for the ``sb3`` plug-in.

    Only the observation's: the plug-in normalizes what it is shown as training did, and rewards do
    not reach a flying agent. Returns the file written.
    """
    if not getattr(vec_normalize, "norm_obs", False):
        raise DuelError(
            "save_normalization: this VecNormalize does not normalize observations; the model "
            "reads them raw and needs no statistics"
        )
    stats = vec_normalize.obs_rms
    data = {
        "format": "duel-vecnormalize-1",
        "mean": np.asarray(stats.mean, dtype=float).tolist(),
        "var": np.asarray(stats.var, dtype=float).tolist(),
        "clip_obs": float(vec_normalize.clip_obs),
        "epsilon": float(vec_normalize.epsilon),
    }
    return write_text(normalization_path(model_path), json.dumps(data) + "\n")


def normalization_path(model_path: str | Path) -> Path:
    """Where a model's observation statistics are kept: ``runs/ppo.zip`` -> ``runs/ppo.vecnormalize.json``."""
    model_path = Path(model_path)
    return model_path.with_name(model_path.name.removesuffix(".zip") + NORMALIZATION_SUFFIX)
