"""The option plug-ins ``option-AG``, ``option-QE``, ``option-SC``, ``option-QP``:
one learned option flown for the whole game.

``duel run --red option-QP --blue scripted`` loads the shipped policy
(``agents/checkpoints/QP/best.json`` and its weights, data only: see
:mod:`duel_agents.policies.policy_file`); ``option-QP[checkpoint=path/to/best.json]`` (or the
folder holding it) loads another. The agent's ``option`` attribute names the
option, so every recorded game shows it on the option timeline.
"""

from __future__ import annotations

import hashlib
from functools import lru_cache
from pathlib import Path

import numpy as np
from duel_agents.options import OBS_SIZE, Controller, load_prior, option_observation, side_index, with_prior
from duel_agents.policies.policy_file import OBSERVATION_SIZES, check_policy_file, load_policy_file, policy_path
from duel_agents.torch_threads import torch
from stable_baselines3 import SAC

from duel.errors import DuelError, PluginError
from duel.io.checkpoint import files
from duel.io.read import DESCRIPTION, read_bytes

CHECKPOINTS = Path(__file__).resolve().parents[1] / "checkpoints"


def default_checkpoint(option: str) -> Path:
    """The shipped policy of an option (or FLAT): its ``best.json``."""
    return CHECKPOINTS / option / "best.json"


def load_checkpoint(path: str | Path) -> SAC:
    """A saved SB3 model, for ``duel train export-policy``, or one line naming the file and the fault.

    It unpickles: only for the zips a training of one's own wrote. Playing loads :func:`load_policy`, and
    ``--resume`` reads ``last_state.pt`` (:mod:`duel_agents.train.sac_option`), neither ever this.
    """
    path = Path(path)
    if not path.is_file():
        raise PluginError(f"{path}: no such checkpoint")
    try:
        model = SAC.load(str(path), device="cpu")
    except Exception as err:  # noqa: BLE001 - zip, pickle and torch errors alike mean an unusable file
        raise PluginError(f"{path}: not a readable SAC checkpoint ({type(err).__name__}: {err})") from None
    if model.observation_space.shape not in [(size,) for size in OBSERVATION_SIZES] or model.action_space.shape != (3,):
        raise PluginError(
            f"{path}: observation shape {model.observation_space.shape} and action shape "
            f"{model.action_space.shape} do not match an option's ({OBS_SIZE},) and (3,)"
        )
    return model


class OptionPolicy:
    """A trained option as a batched controller: its actor's deterministic action on its prior's.

    Called with observations (k, 13), the info of their games (batch or single)
    and our side (0 red, 1 blue). ``actor`` maps option observations (k, reads)
    to actions; ``prior`` names the shipped controller it corrects (one of
    :data:`duel_agents.options.PRIORS`: pursuit, evade, hold), or is None for none.
    """

    def __init__(self, actor, reads: int, prior: str | None = None, files: list | None = None):
        self.actor = actor
        self.reads = reads
        self.prior_name = prior
        self.prior: Controller | None = load_prior(prior)
        self.files = files or []  # the checkpoint's, when loaded from one (duel.arena.fingerprint)

    @classmethod
    def of_model(cls, model: SAC) -> OptionPolicy:
        """The policy of an SB3 model in training (its prior: the model's ``option_prior`` attribute)."""
        actor = model.policy.actor
        return cls(
            lambda seen: actor(seen, deterministic=True),
            model.observation_space.shape[0],
            getattr(model, "option_prior", None),
        )

    def __call__(self, obs: np.ndarray, info: dict, side: int = 0) -> np.ndarray:
        obs = np.asarray(obs)
        return self.fly(option_observation(obs, info, side), obs, info)

    def fly(self, seen: np.ndarray, obs: np.ndarray, info: dict) -> np.ndarray:
        """Actions (k, 3) from option observations ``seen`` (k, 15) already built; ``obs`` and
        ``info`` (the eq. 8 rows and their games' info) serve only a prior."""
        with torch.no_grad():
            own = self.actor(torch.as_tensor(seen[:, : self.reads])).numpy()
        return with_prior(self.prior, obs, info, own.astype(np.float64))


option_file, check_option_file = policy_path, check_policy_file  # the names the trainers know them by


def load_policy(path: str | Path, schema=None) -> OptionPolicy:
    """The option policy of a checkpoint (the description or its folder, of ``schema``), as data: a SAC actor or
    a PPO network flown as an option. Loaded once per process for each content of the description, which names
    its weights' SHA-256: a training that saves new weights under the same name is flown with them."""
    try:
        described = read_bytes(policy_path(path), DESCRIPTION)
    except DuelError:
        described = b""  # the loader names the fault
    return _load_policy(str(path), schema, hashlib.sha256(described).hexdigest())


@lru_cache(maxsize=16)
def _load_policy(path: str, schema, _content: str) -> OptionPolicy:
    net, meta = load_policy_file(path, schema)
    actor = net.play if meta.network == "ppo" else net
    return OptionPolicy(actor, meta.sizes.observation, meta.prior, files(policy_path(path), meta))


class PolicyAgent:
    """Flies one policy, loaded from the checkpoint ``checkpoint``, for the whole game (a base)."""

    def __init__(self, checkpoint: str, policy: OptionPolicy):
        self.checkpoint = checkpoint
        self.policy = policy
        self.files = list(policy.files)
        self.side = 0

    def reset(self, side, seed):
        self.side = side_index(side)

    def act(self, obs, info):
        return self.act_batch(np.asarray(obs)[None], info)[0]

    def act_batch(self, obs, info):
        return self.policy(obs, info, self.side)


class OptionAgent(PolicyAgent):
    """Flies one learned option for the whole game (a base: use OptionAG ... OptionQP)."""

    option: str = ""

    def __init__(self, checkpoint: str | None = None):
        checkpoint = str(checkpoint) if checkpoint else str(default_checkpoint(self.option))
        super().__init__(checkpoint, load_policy(checkpoint))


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
