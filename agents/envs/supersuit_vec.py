"""``duel.parallel_env`` as a Stable-Baselines3 vector env through SuperSuit.

Both sides become envs of one vector env, so one SB3 model plays red and blue
at once (parameter sharing)::

    from stable_baselines3 import PPO
    from duel_agents.envs.supersuit_vec import sb3_vec_env

    venv = sb3_vec_env(copies=4, scenario="training", step_reward=my_reward)  # 8 envs: 4 games x 2 sides
    PPO("MlpPolicy", venv, seed=0).learn(50_000)

SuperSuit's own SB3 wrapper (``concat_vec_envs_v1(..., base_class="stable_baselines3")``)
has two defects: ``seed`` fails on it, and it never
sets ``info["TimeLimit.truncated"]``, so SB3 treats timeouts as terminal and
never bootstraps through them. :class:`SuperSuitVecEnv` is the small adapter
over SuperSuit's gymnasium-style vector env that fixes both: the seed given to
``seed()`` (SB3 calls it with ``seed=``) is used by the next ``reset()``, and a
truncation is flagged.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import supersuit as ss

import duel
from duel.envs.sb3 import OneProcessVecEnv


class SuperSuitVecEnv(OneProcessVecEnv):
    """SB3 ``VecEnv`` over a SuperSuit ``concat_vec_envs_v1(..., base_class="gymnasium")`` env."""

    def __init__(self, venv):
        self.venv = venv
        self.render_mode = None
        super().__init__(venv.num_envs, venv.observation_space, venv.action_space)
        self._actions = None

    def reset(self) -> np.ndarray:
        obs, self.reset_infos = self.venv.reset(seed=self._seeds[0])
        self._reset_seeds()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        obs, rewards, terminations, truncations, infos = self.venv.step(self._actions)
        dones = np.logical_or(terminations, truncations)
        infos: list[dict[str, Any]] = [dict(info) for info in infos]
        for i in np.flatnonzero(dones):
            infos[i]["TimeLimit.truncated"] = bool(truncations[i] and not terminations[i])
        return obs, np.asarray(rewards, dtype=np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()


def sb3_vec_env(copies: int = 4, scenario: str = "training", **env_kwargs) -> SuperSuitVecEnv:
    """``copies`` games of ``duel.parallel_env(scenario, **env_kwargs)``, both sides as envs (2 x copies)."""
    markov = ss.pettingzoo_env_to_vec_env_v1(duel.parallel_env(scenario, **env_kwargs))
    return SuperSuitVecEnv(ss.concat_vec_envs_v1(markov, copies, num_cpus=0, base_class="gymnasium"))
