"""pursuit: pure pursuit. Point the velocity at the opponent, climb or dive to it,
close fast when far and match its speed once in range."""

import numpy as np

from duel.steer import V, V_T, D, X_T, Y_T, Z_T, aim_at, speed_control


class Pursuit:
    """Pure pursuit: velocity onto the opponent, height matched, speed to close the range."""

    def __init__(self, close_m: float = 2000.0, sprint_mps: float = 200.0):
        self.close_m = close_m  # inside this range, match the opponent's speed
        self.sprint_mps = sprint_mps  # outside it, fly this fast

    def act(self, obs, info):
        a_theta, a_phi = aim_at(obs, obs[..., X_T], obs[..., Y_T], obs[..., Z_T])
        target_v = np.where(obs[..., D] < self.close_m, obs[..., V_T], self.sprint_mps)
        return np.stack([speed_control(obs[..., V], target_v), a_theta, a_phi], axis=-1)

    act_batch = act  # every step of it works on a batch of observations too
