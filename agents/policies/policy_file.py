"""The checkpoints of duel_agents in the one format (:mod:`duel.io.checkpoint`), and the SAC actor.

| ``kind`` | ``network`` | written by | flown by |
|---|---|---|---|
| ``option`` | ``sac_actor`` | ``duel train option AG`` (``best.json``) | ``option-AG`` |
| ``game`` | ``sac_actor`` | ``duel train option FLAT`` (``best.json``) | ``flat_sac`` |
| ``game`` (``option`` with ``--task``) | ``ppo`` | ``duel train ppo`` (``policy.json``) | ``flat_ppo``, or as a selector's option |
| ``selector`` | ``logits`` | ``duel train selector``, ``pg-option`` (``selector.json``) | ``pg_option`` |
| ``selector`` | ``q_values`` | ``duel train egreedy`` (``selector.json``) | ``egreedy_option`` |

A policy's description adds ``task`` (the option, AG ... QP, or FLAT: the whole game), ``features`` (what it
reads of the option observation, :mod:`duel_agents.policies.features`) and ``prior`` (the controller whose
actions it corrects, one of :data:`duel_agents.options.PRIORS`, or null); a selector's, ``features`` and its
``options`` (:mod:`duel_agents.policies.selector`). Checkpoints an earlier version wrote are refused in one
line naming :data:`UPGRADE`, which rewrites them (:mod:`duel_agents.policies.upgrade`).

SB3's zip unpickles on load (a crafted one runs its payload): the plug-ins never load one. A SAC training writes
its actor's deterministic path (features, hidden layers, ReLU between, the mean, tanh) as a checkpoint beside
its ``last.zip``, which ``duel train export-policy`` converts too, for a zip one trusts.
"""

from __future__ import annotations

from pathlib import Path
from typing import ClassVar, Literal

import gymnasium as gym
import numpy as np
from duel_agents.options import FLAT, OBS_SIZE, PRIORS, STATES, TASKS
from duel_agents.policies.features import OptionFeatures
from duel_agents.torch_threads import torch
from pydantic import model_validator
from torch import nn

from duel.errors import PluginError
from duel.io.checkpoint import Checkpoint, load_checkpoint, read_description, read_weights, write_checkpoint

UPGRADE = "duel train upgrade-checkpoint FOLDER"
OBSERVATION_SIZES = (OBS_SIZE, 13)
"""15: the eq. 8 vector and the opponent's pitch and heading; 13: the eq. 8 vector alone."""
POLICY_FILES = ("best.json", "policy.json")
"""A policy's description in a training's folder: SAC's, then PPO's."""


def kind_of(task: str) -> str:
    return "game" if task == FLAT.name else "option"


class PolicyCheckpoint(Checkpoint):
    """A policy's description: an option's or the whole game's, a SAC actor or a PPO network."""

    upgrade: ClassVar[str] = UPGRADE
    kind: Literal["option", "game"]
    network: Literal["sac_actor", "ppo"]
    task: Literal[tuple(TASKS)]
    features: Literal[STATES]
    prior: Literal[tuple(PRIORS)] | None

    @model_validator(mode="after")
    def _fits(self):
        if self.kind != kind_of(self.task):
            raise ValueError(f"kind {self.kind!r} for task {self.task}: expected {kind_of(self.task)!r}")
        # the heading features read the opponent's pitch and heading, which 13 observations lack
        reads = (OBS_SIZE,) if self.features == "heading" else OBSERVATION_SIZES
        if self.network == "ppo" and self.features != "heading":
            raise ValueError(f"features {self.features!r}: a ppo network reads 'heading'")
        if self.sizes.observation not in reads or self.sizes.action != 3:
            raise ValueError(
                f"sizes {self.sizes.observation} -> {self.sizes.action}: a policy reading {self.features} "
                f"features takes {' or '.join(map(str, reads))} and gives 3"
            )
        return self


class PPOCheckpoint(PolicyCheckpoint):
    network: Literal["ppo"]


class OptionActor(nn.Module):
    """The SAC actor's deterministic action: tanh(mu(hidden(features(obs))))."""

    def __init__(self, observation_size: int, state: str, net_arch: list[int]):
        super().__init__()
        space = gym.spaces.Box(-np.inf, np.inf, (observation_size,), np.float32)
        self.features_extractor = OptionFeatures(space, state)
        layers, width = [], self.features_extractor.features_dim
        for hidden in net_arch:
            layers += [nn.Linear(width, hidden), nn.ReLU()]
            width = hidden
        self.latent_pi = nn.Sequential(*layers)
        self.mu = nn.Linear(width, 3)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.mu(self.latent_pi(self.features_extractor(obs))))


def network(meta: PolicyCheckpoint) -> nn.Module:
    """The (untrained) network a policy's description describes."""
    if meta.network == "ppo":
        from duel_agents.policies.ppo_agent import PPONet  # it imports this module

        return PPONet(tuple(meta.sizes.hidden))
    return OptionActor(meta.sizes.observation, meta.features, meta.sizes.hidden)


def policy_fields(network: str, task: str, features: str, prior, observation: int, hidden: list) -> dict:
    """A policy's description but for its format, weights and provenance (as ``write_checkpoint`` takes it)."""
    described = {"kind": kind_of(task), "network": network, "task": task, "features": features, "prior": prior}
    return described | {"sizes": {"observation": observation, "action": 3, "hidden": hidden}}


def export_policy(model, path: str | Path, task: str) -> Path:
    """Write ``model``'s actor (an SB3 SAC model of an option task, or FLAT) as the checkpoint ``path`` (.json)."""
    actor = model.policy.actor
    prior, observation = getattr(model, "option_prior", None), int(model.observation_space.shape[0])
    hidden = [m.out_features for m in actor.latent_pi if isinstance(m, nn.Linear)]
    fields = policy_fields("sac_actor", task, actor.features_extractor.state, prior, observation, hidden)
    weights = {
        k: v for k, v in actor.state_dict().items() if k.split(".")[0] in ("features_extractor", "latent_pi", "mu")
    }
    return write_checkpoint(path, PolicyCheckpoint, fields, weights)


def policy_path(path: str | Path) -> Path:
    """A policy's description: the file, or in a folder its ``best.json`` (SAC) or ``policy.json`` (PPO)."""
    path = Path(path)
    if not path.is_dir():
        return path
    return next((path / name for name in POLICY_FILES if (path / name).is_file()), path / POLICY_FILES[0])


def load_policy_file(path: str | Path, schema: type[PolicyCheckpoint] | None = None):
    """(the network, its description) of a policy's checkpoint (the file or its folder; a description of ``schema``,
    by default :class:`PolicyCheckpoint`), or one line naming the file and the fault."""
    path = policy_path(path)
    if path.suffix == ".zip":
        raise PluginError(
            f"{path}: an SB3 training checkpoint, which unpickles (it can run code) and is "
            "not loaded as a policy; use the best.json written beside it, or convert a zip you "
            "trust with: duel train export-policy ZIP TASK"
        )
    return load_checkpoint(path, schema or PolicyCheckpoint, network)


def check_policy_file(path: str | Path) -> PolicyCheckpoint:
    """A policy's description, with its weights checked as :func:`load_policy_file` checks them, and nothing
    built or loaded."""
    path = policy_path(path)
    meta = read_description(path, PolicyCheckpoint)
    read_weights(path, meta, network)
    return meta


def widths_problem(name: str, widths) -> str | None:
    """Why ``widths`` are no hidden layers (1 to 8 widths of 1 to 4096), or None."""
    if isinstance(widths, list) and 1 <= len(widths) <= 8 and all(type(w) is int and 1 <= w <= 4096 for w in widths):
        return None
    return f"{name} is not 1 to 8 widths of 1 to 4096"
