"""What an option policy sees: the eq. 8 13-vector and the opponent's pitch and heading
(:data:`duel_agents.options.OBS_SIZE`), turned into features inside the network.

The envs hand out physical units (rules §5); this first layer of every option
policy makes features of order one. Being part of the network, it is saved with
the checkpoint and applies unchanged wherever the policy is loaded. Three states:

- ``eq6``: the paper's meta-policy state, the 9-vector of eq. 6
  [X_m, Y_m, Z_m, v, theta, phi, d, q_m, q_t], scaled (phi as cos, sin).
  It says how far the opponent is off the nose, never on which side: an
  option cannot tell whether to turn left or right.
- ``relative`` (the testbed's): the opponent's position in our own frame
  (ahead, above, to the right, over 3 km), d, q_m, q_t, both speeds, our
  height, pitch and heading. It is the same observation, only read in the
  frame the controls act in.
- ``heading``: ``relative`` plus the opponent's flight direction in our own
  frame (ahead, above, to the right), from its pitch and heading. With it a
  policy can tell which side of the opponent's nose it is on, and so which way
  round to come at its tail.
"""

from __future__ import annotations

import math

import gymnasium as gym
from duel_agents.options import OBS_SIZE, STATES
from duel_agents.torch_threads import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

from duel.sim import observation
from duel.sim.observation import META_STATE_INDEX, PHI, Q_M, Q_T, THETA, V_T, X_M, X_T, Y_M, Z_M, Z_T, D, V

# eq. 6 order, centred and scaled as the observation table, but the pitch stays in radians (the heading: cos, sin)
_CENTER = torch.tensor(observation.NORMALIZE_CENTER[list(META_STATE_INDEX)])
_SCALE = torch.tensor([1.0 if i in (THETA, PHI) else observation.NORMALIZE_SCALE[i] for i in META_STATE_INDEX])


class OptionFeatures(BaseFeaturesExtractor):
    """The 15-vector in; 10 (eq6), 12 (relative) or 15 (heading) features of order one out."""

    def __init__(self, observation_space: gym.spaces.Box, state: str = "relative"):
        if state not in STATES:
            raise ValueError(f"unknown option state {state!r}; known: {', '.join(STATES)}")
        # eq6 and relative read only the 13-vector: checkpoints from before the attitude was added have just that
        if observation_space.shape not in ([(OBS_SIZE,)] if state == "heading" else [(OBS_SIZE,), (13,)]):
            raise ValueError(f"expected an option observation of shape ({OBS_SIZE},), got {observation_space.shape}")
        super().__init__(observation_space, {"eq6": 10, "relative": 12, "heading": 15}[state])
        self.state = state
        self.register_buffer("meta", torch.tensor(META_STATE_INDEX))
        self.register_buffer("center", _CENTER.clone())
        self.register_buffer("scale", _SCALE.clone())

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        phi, theta = obs[..., PHI : PHI + 1], obs[..., THETA : THETA + 1]
        if self.state == "eq6":
            scaled = (obs[..., self.meta] - self.center) / self.scale
            return torch.cat([scaled[..., :5], torch.cos(phi), torch.sin(phi), scaled[..., 6:]], dim=-1)
        rel = (
            obs[..., X_T : Z_T + 1] - obs[..., X_M : Z_M + 1]
        )  # opponent minus us, world frame (X north, Y up, Z east)
        cp, sp, ct, st = torch.cos(phi), torch.sin(phi), torch.cos(theta), torch.sin(theta)
        forward = (ct * cp, st, ct * sp)  # the velocity direction of eq. 4
        right = (-sp, torch.zeros_like(sp), cp)  # horizontal, 90 degrees clockwise of the heading
        up = (-st * cp, ct, -st * sp)

        def dot(vector, axis):
            return vector[..., 0:1] * axis[0] + vector[..., 1:2] * axis[1] + vector[..., 2:3] * axis[2]

        features = [
            dot(rel, forward) / 3000.0,
            dot(rel, up) / 3000.0,
            dot(rel, right) / 3000.0,
            obs[..., D : D + 1] / 3000.0 - 1.0,
            obs[..., Q_M : Q_T + 1] / (math.pi / 2) - 1.0,
            (obs[..., V : V_T + 1] - 120.0) / 80.0,
            (obs[..., Y_M : Y_M + 1] - 5000.0) / 5000.0,
            theta,
            cp,
            sp,
        ]
        if self.state == "heading":
            their_theta, their_phi = obs[..., 13:14], obs[..., 14:15]
            flight = torch.cat(
                [
                    torch.cos(their_theta) * torch.cos(their_phi),
                    torch.sin(their_theta),
                    torch.cos(their_theta) * torch.sin(their_phi),
                ],
                dim=-1,
            )
            features += [dot(flight, forward), dot(flight, up), dot(flight, right)]
        return torch.cat(features, dim=-1)
