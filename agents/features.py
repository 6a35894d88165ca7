"""Normalisation of the eq. 6 meta-policy state, inside the policy network.

The envs hand out physical units (SPEC §5); this first layer of every option
policy scales them to order one, and turns the heading into (cos, sin) so that
the wrap at ±180° is no cliff. Being part of the network, it is saved with the
checkpoint and applies unchanged wherever the policy is loaded.
"""

from __future__ import annotations

import math

import gymnasium as gym
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

# [X_m, Y_m, Z_m, v, theta, phi, d, q_m, q_t]
_CENTER = torch.tensor([0.0, 5000.0, 0.0, 120.0, 0.0, 0.0, 3000.0, math.pi / 2, math.pi / 2])
_SCALE = torch.tensor([10000.0, 5000.0, 10000.0, 80.0, 1.0, 1.0, 3000.0, math.pi / 2, math.pi / 2])
FEATURES = 10


class MetaStateScaler(BaseFeaturesExtractor):
    """9 physical quantities in, 10 features of order one out (phi as cos, sin)."""

    def __init__(self, observation_space: gym.spaces.Box):
        if observation_space.shape != (9,):
            raise ValueError(f"expected the 9-vector of eq. 6, got an observation of shape {observation_space.shape}")
        super().__init__(observation_space, FEATURES)
        self.register_buffer("center", _CENTER.clone())
        self.register_buffer("scale", _SCALE.clone())

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        scaled = (obs - self.center) / self.scale
        phi = obs[..., 5:6]
        return torch.cat([scaled[..., :5], torch.cos(phi), torch.sin(phi), scaled[..., 6:]], dim=-1)
