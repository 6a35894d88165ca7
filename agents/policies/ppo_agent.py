"""``flat_ppo``: one PPO policy for the whole game, trained on the batch core (:mod:`duel_agents.train.ppo`).

``duel run --red flat_ppo --blue pursuit`` flies the shipped policy
(``agents/checkpoints/PPO/policy.json`` and its weights); ``flat_ppo[checkpoint=DIR]``
flies another. It plays either colour. Its checkpoint is data, never code, in the one format
(:mod:`duel.io.checkpoint`, :mod:`duel_agents.policies.policy_file`): network ``ppo``, the hidden widths of the actor and the critic (tanh between), and a ``prior``: the controller whose
actions it corrects (action = prior + 2 x policy, clipped), one of :data:`duel_agents.options.PRIORS`, or null.

The network reads the 15-vector of the options (eq. 8 and the opponent's pitch
and heading) through the ``heading`` features of :mod:`duel_agents.policies.features` (the
opponent in our own frame), normalised by running statistics kept with the
weights; its action is tanh of a Gaussian's mean (the mean itself when playing).
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
from duel_agents.options import OBS_SIZE
from duel_agents.policies import option_agent
from duel_agents.policies.features import OptionFeatures
from duel_agents.policies.policy_file import PolicyCheckpoint, PPOCheckpoint, load_policy_file, policy_fields
from duel_agents.torch_threads import torch
from torch import nn

from duel.io.checkpoint import write_checkpoint

CHECKPOINT = Path(__file__).resolve().parents[1] / "checkpoints" / "PPO"


def mlp(width: int, hidden: tuple[int, ...], out: int, last_gain: float) -> nn.Sequential:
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
        self.actor = mlp(size, self.hidden, 3, 0.01)
        self.log_std = nn.Parameter(torch.zeros(3))
        self.critic = mlp(size, self.hidden, 1, 1.0)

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


def save_policy(net: PPONet, path: str | Path, prior: str | None, about: dict | None = None, task="FLAT") -> Path:
    """Write ``net`` as the checkpoint ``path`` (a .json; its weights the .pt beside it), trained for ``task``
    (an option, or the whole game: FLAT, or game as ``--task`` says it); ``about``: what the trainer notes in its
    provenance."""
    task = "FLAT" if task == "game" else task
    fields = policy_fields("ppo", task, "heading", prior, OBS_SIZE, list(net.hidden))
    return write_checkpoint(path, PolicyCheckpoint, fields, net.state_dict(), about)


def load_policy(path: str | Path) -> tuple[PPONet, dict]:
    """(the network, its description) from a ``policy.json`` or its folder, or one line naming the fault."""
    net, meta = load_policy_file(path, PPOCheckpoint)
    return net, meta.model_dump()


class FlatPPO(option_agent.PolicyAgent):
    """One PPO policy for the whole game, trained on the batch core against scripted and pursuit over wide starts."""

    def __init__(self, checkpoint: str | None = None):
        checkpoint = str(checkpoint or CHECKPOINT)
        super().__init__(checkpoint, option_agent.load_policy(checkpoint, PPOCheckpoint))
        self.prior = self.policy.prior
