"""The option plug-ins ``option-AG``, ``option-QE``, ``option-SC``, ``option-QP``:
one learned option flown for the whole game.

``duel run --red option-QP --blue scripted`` loads the shipped checkpoint
(``agents/checkpoints/QP/best.zip``); ``option-QP[checkpoint=path/to/best.zip]``
loads another. The agent's ``option`` attribute names the option, so every
recorded game shows it on the option timeline.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np
import torch
from stable_baselines3 import SAC

from agents.options import OBS_SIZE, Controller, load_prior, option_observation, side_index, with_prior
from duel.errors import PluginError

CHECKPOINTS = Path(__file__).resolve().parent / "checkpoints"


def default_checkpoint(option: str) -> Path:
    return CHECKPOINTS / option / "best.zip"


def load_checkpoint(path: str | Path, env=None) -> SAC:
    """A saved option model, or one line naming the file and what is wrong with it."""
    path = Path(path)
    if not path.is_file():
        raise PluginError(f"{path}: no such checkpoint")
    try:
        model = SAC.load(str(path), env=env, device="cpu")
    except Exception as err:  # noqa: BLE001 - zip, pickle and torch errors alike mean an unusable file
        raise PluginError(f"{path}: not a readable SAC checkpoint ({type(err).__name__}: {err})") from None
    if model.observation_space.shape not in OBSERVATION_SHAPES or model.action_space.shape != (3,):
        raise PluginError(f"{path}: observation shape {model.observation_space.shape} and action shape "
                          f"{model.action_space.shape} do not match an option's ({OBS_SIZE},) and (3,)")
    return model


OBSERVATION_SHAPES = ((OBS_SIZE,), (13,))
"""(13,): checkpoints from before the opponent's attitude was added; their states read only those 13."""


class OptionPolicy:
    """A trained option as a batched controller: its SAC actor's mean action on its prior's.

    The prior the model was trained on is saved in the checkpoint (the model's
    ``option_prior`` attribute, None for none). Called with observations
    (k, 13), the info of their games (batch or single) and our side (0 red, 1 blue).
    """

    def __init__(self, model: SAC):
        self.actor = model.policy.actor
        self.reads = model.observation_space.shape[0]
        self.prior_name: str | None = getattr(model, "option_prior", None)
        self.prior: Controller | None = load_prior(self.prior_name)

    def __call__(self, obs: np.ndarray, info: dict, side: int = 0) -> np.ndarray:
        obs = np.asarray(obs)
        return self.fly(option_observation(obs, info, side), obs, info)

    def fly(self, seen: np.ndarray, obs: np.ndarray, info: dict) -> np.ndarray:
        """Actions (k, 3) from option observations ``seen`` (k, 15) already built; ``obs`` and
        ``info`` (the eq. 8 rows and their games' info) serve only a prior."""
        with torch.no_grad():
            own = self.actor(torch.as_tensor(seen[:, :self.reads]), deterministic=True).numpy()
        return with_prior(self.prior, obs, info, own.astype(np.float64))


@lru_cache(maxsize=16)
def load_policy(path: str) -> OptionPolicy:
    """The option policy of a checkpoint, loaded once per process."""
    return OptionPolicy(load_checkpoint(path))


class OptionAgent:
    """Flies one learned option for the whole game (a base: use OptionAG ... OptionQP)."""

    option: str = ""

    def __init__(self, checkpoint: str | None = None):
        self.checkpoint = str(checkpoint) if checkpoint else str(default_checkpoint(self.option))
        self.policy = load_policy(self.checkpoint)
        self.side = 0

    def reset(self, side, seed):
        self.side = side_index(side)

    def act(self, obs, info):
        return self.act_batch(np.asarray(obs)[None], info)[0]

    def act_batch(self, obs, info):
        return self.policy(obs, info, self.side)


class OptionAG(OptionAgent):
    """The AG option (advantage game: slip out of a mutual threat zone), learned with SAC."""

    option = "AG"


class OptionQE(OptionAgent):
    """The QE option (quick escape from the opponent's threat zone), learned with SAC."""

    option = "QE"


class OptionSC(OptionAgent):
    """The SC option (situation change: turn a disadvantage around), learned with SAC."""

    option = "SC"


class OptionQP(OptionAgent):
    """The QP option (quick pursuit to a capture), learned with SAC."""

    option = "QP"


class FlatSAC(OptionAgent):
    """One SAC policy for the whole game (the flat baseline), trained end to end on the outcome plus shaping."""

    option = "FLAT"
