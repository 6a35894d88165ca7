"""``flat_ppo``: one PPO policy for the whole game, trained on the batch core (:mod:`duel_agents.train.ppo`).

``duel run --red flat_ppo --blue pursuit`` flies the shipped policy
(``agents/checkpoints/PPO/policy.json`` and its weights); ``flat_ppo[checkpoint=DIR]``
flies another. It plays either colour. As data, never code:

| key of ``policy.json`` | what |
|---|---|
| ``format`` | ``"duel-ppo-policy"``, version ``1`` |
| ``hidden`` | hidden widths of the actor and the critic (tanh between) |
| ``prior`` | the controller whose actions it corrects (action = prior + 2 x policy, clipped): one of :data:`duel_agents.options.PRIORS`, or null |
| ``weights`` | the weights file beside it and its SHA-256, read weights-only (:func:`duel.io.read.tensors`) |

The network reads the 15-vector of the options (eq. 8 and the opponent's pitch
and heading) through the ``heading`` features of :mod:`duel_agents.policies.features` (the
opponent in our own frame), normalised by running statistics kept with the
weights; its action is tanh of a Gaussian's mean (the mean itself when playing).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, ClassVar

import gymnasium as gym
import numpy as np
from duel_agents.options import OBS_SIZE, load_prior, option_observation, prior_problem, side_index, with_prior
from duel_agents.policies.features import OptionFeatures
from duel_agents.policies.policy_file import (
    Fields,
    Weights,
    equal,
    load_weights,
    policy_files,
    read_description,
    rule,
    version_rule,
    widths_rule,
    write_description,
)
from duel_agents.torch_threads import torch
from torch import nn

FORMAT, VERSION = "duel-ppo-policy", 1
CHECKPOINT = Path(__file__).resolve().parents[1] / "checkpoints" / "PPO"


def _mlp(width: int, hidden: tuple[int, ...], out: int, last_gain: float) -> nn.Sequential:
    layers = []
    for size in hidden:
        layers += [_init(nn.Linear(width, size), 2**0.5), nn.Tanh()]
        width = size
    return nn.Sequential(*layers, _init(nn.Linear(width, out), last_gain))


def _init(layer: nn.Linear, gain: float) -> nn.Linear:  # CleanRL's orthogonal init
    nn.init.orthogonal_(layer.weight, gain)
    nn.init.zeros_(layer.bias)
    return layer


class PPONet(nn.Module):
    """Features -> running normalisation -> actor (mean of a Gaussian, state-free log std) and critic."""

    def __init__(self, hidden: tuple[int, ...] = (64, 64)):
        super().__init__()
        self.hidden = tuple(hidden)
        self.features = OptionFeatures(gym.spaces.Box(-np.inf, np.inf, (OBS_SIZE,), np.float32), "heading")
        size = self.features.features_dim
        self.register_buffer("mean", torch.zeros(size))
        self.register_buffer("var", torch.ones(size))
        self.register_buffer("count", torch.tensor(1e-4))
        self.actor = _mlp(size, self.hidden, 3, 0.01)
        self.log_std = nn.Parameter(torch.zeros(3))
        self.critic = _mlp(size, self.hidden, 1, 1.0)

    def normalised(self, seen: torch.Tensor, update: bool = False) -> torch.Tensor:
        features = self.features(seen)
        if update:  # Welford's parallel update, as gymnasium's NormalizeObservation
            batch_mean, batch_var, n = features.mean(0), features.var(0, unbiased=False), features.shape[0]
            delta, total = batch_mean - self.mean, self.count + n
            self.mean += delta * n / total
            self.var.copy_((self.var * self.count + batch_var * n + delta**2 * self.count * n / total) / total)
            self.count.copy_(total)
        return ((features - self.mean) / torch.sqrt(self.var + 1e-8)).clamp(-5.0, 5.0)

    def distribution(self, x: torch.Tensor) -> torch.distributions.Normal:
        return torch.distributions.Normal(self.actor(x), self.log_std.exp().expand(x.shape[0], 3))

    def value(self, x: torch.Tensor) -> torch.Tensor:
        return self.critic(x)[:, 0]

    def play(self, seen: torch.Tensor) -> torch.Tensor:
        """The deterministic action: tanh of the mean."""
        return torch.tanh(self.actor(self.normalised(seen)))


def save_policy(net: PPONet, path: str | Path, prior: str | None, about: dict | None = None) -> Path:
    """Write ``net`` as ``path`` (a .json) and its weights (.pt beside it), data only."""
    return write_description(
        Path(path),
        net.state_dict(),
        {"format": FORMAT, "version": VERSION, "hidden": list(net.hidden), "prior": prior, **(about or {})},
    )


def load_policy(path: str | Path) -> tuple[PPONet, dict]:
    """(the network, its description) from a ``policy.json`` or its folder, or one line naming the fault."""
    path = Path(path)
    if path.is_dir():
        path = path / "policy.json"
    meta, weights = read_description(path, PPODescription, net_of)
    return load_weights(net_of(meta), weights, path.with_name(meta["weights"]["file"]), path), meta


def net_of(meta: dict) -> PPONet:
    """The (untrained) network a description describes."""
    return PPONet(tuple(meta["hidden"]))


class PPODescription(Fields):
    """A PPO policy's ``policy.json``."""

    not_an_object: ClassVar[str] = f"format is not {FORMAT!r}"
    format: Annotated[str, equal("format", FORMAT)]
    version: Annotated[int, version_rule(VERSION)]
    hidden: Annotated[list[int], widths_rule("hidden")]
    prior: Annotated[str | None, rule(prior_problem)]
    weights: Weights


class FlatPPO:
    """One PPO policy for the whole game, trained on the batch core against scripted and pursuit over wide starts."""

    def __init__(self, checkpoint: str | None = None):
        self.checkpoint = str(checkpoint or CHECKPOINT)
        # Read afresh (a few ms), not cached: a training's evaluations must fly its latest weights.
        self.net, meta = load_policy(self.checkpoint)
        self.files = policy_files(self.checkpoint, "policy.json")
        self.prior = load_prior(meta["prior"])
        self.side = 0

    def reset(self, side, seed):
        self.side = side_index(side)

    def act(self, obs, info):
        return self.act_batch(np.asarray(obs)[None], info)[0]

    def act_batch(self, obs, info):
        with torch.no_grad():
            own = self.net.play(torch.as_tensor(option_observation(np.asarray(obs), info, self.side))).numpy()
        return with_prior(self.prior, obs, info, own.astype(np.float64))


__all__ = ["FlatPPO", "PPODescription", "PPONet", "load_policy", "save_policy"]
