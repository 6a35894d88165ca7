"""What an option policy sees: the env's eq. 8 13-vector, turned into features inside the network.

The envs hand out physical units (SPEC §5); this first layer of every option
policy makes features of order one. Being part of the network, it is saved with
the checkpoint and applies unchanged wherever the policy is loaded. Two states:

- ``eq6``: the paper's meta-policy state, the 9-vector of eq. 6
  [X_m, Y_m, Z_m, v, theta, phi, d, q_m, q_t], scaled (phi as cos, sin).
  It says how far the opponent is off the nose, never on which side: an
  option cannot tell whether to turn left or right.
- ``relative`` (the testbed's): the opponent's position in our own frame
  (ahead, above, to the right, over 3 km), d, q_m, q_t, both speeds, our
  height, pitch and heading. It is the same observation, only read in the
  frame the controls act in.
"""

from __future__ import annotations

import math

import gymnasium as gym
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

from agents.options import STATES
from duel.core import META_STATE_INDEX
# eq. 6 order: [X_m, Y_m, Z_m, v, theta, phi, d, q_m, q_t]
_CENTER = torch.tensor([0.0, 5000.0, 0.0, 120.0, 0.0, 0.0, 3000.0, math.pi / 2, math.pi / 2])
_SCALE = torch.tensor([10000.0, 5000.0, 10000.0, 80.0, 1.0, 1.0, 3000.0, math.pi / 2, math.pi / 2])


class OptionFeatures(BaseFeaturesExtractor):
    """The 13-vector in; 10 (eq6) or 12 (relative) features of order one out."""

    def __init__(self, observation_space: gym.spaces.Box, state: str = "relative"):
        if observation_space.shape != (13,):
            raise ValueError(f"expected the 13-vector of eq. 8, got an observation of shape {observation_space.shape}")
        if state not in STATES:
            raise ValueError(f"unknown option state {state!r}; known: {', '.join(STATES)}")
        super().__init__(observation_space, 10 if state == "eq6" else 12)
        self.state = state
        self.register_buffer("meta", torch.tensor(META_STATE_INDEX))
        self.register_buffer("center", _CENTER.clone())
        self.register_buffer("scale", _SCALE.clone())

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        phi, theta = obs[..., 9:10], obs[..., 8:9]
        if self.state == "eq6":
            scaled = (obs[..., self.meta] - self.center) / self.scale
            return torch.cat([scaled[..., :5], torch.cos(phi), torch.sin(phi), scaled[..., 6:]], dim=-1)
        rel = obs[..., 3:6] - obs[..., 0:3]  # opponent minus us, world frame (X north, Y up, Z east)
        cp, sp, ct, st = torch.cos(phi), torch.sin(phi), torch.cos(theta), torch.sin(theta)
        forward = (ct * cp, st, ct * sp)  # the velocity direction of eq. 4
        right = (-sp, torch.zeros_like(sp), cp)  # horizontal, 90 degrees clockwise of the heading
        up = (-st * cp, ct, -st * sp)
        def dot(axis):
            return (rel[..., 0:1] * axis[0] + rel[..., 1:2] * axis[1] + rel[..., 2:3] * axis[2]) / 3000.0
        return torch.cat([
            dot(forward), dot(up), dot(right),
            obs[..., 10:11] / 3000.0 - 1.0, obs[..., 11:13] / (math.pi / 2) - 1.0,
            (obs[..., 6:8] - 120.0) / 80.0, (obs[..., 1:2] - 5000.0) / 5000.0,
            theta, cp, sp,
        ], dim=-1)
