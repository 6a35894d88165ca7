"""evade: break away from the opponent's nose. Turn across its line of sight,
change height (dive when high, climb when low) and fly flat out."""

import math

import numpy as np

from duel.sim.physics import jit, wrap_angle
from duel.steer import PHI, THETA, X_M, X_T, Y_M, Z_M, Z_T, pitch_to, turn_to


@jit
def fly(obs, pitch, pivot_height_m, out):
    for g in range(obs.shape[0]):
        o = obs[g]
        # Bearing from the opponent to us; flying square to it drags us across its nose fastest.
        away = math.atan2(float(o[Z_M]) - float(o[Z_T]), float(o[X_M]) - float(o[X_T]))
        left, right = away + math.pi / 2, away - math.pi / 2
        turn_left = abs(wrap_angle(left - o[PHI])) < abs(wrap_angle(right - o[PHI]))
        target_pitch = -pitch if o[Y_M] > pivot_height_m else pitch
        out[g, 0], out[g, 1] = 1.0, pitch_to(float(o[THETA]), target_pitch)
        out[g, 2] = turn_to(float(o[PHI]), left if turn_left else right)
    return out


class Evade:
    """Turns at right angles to the opponent's line of sight, changes height, speeds up."""

    def __init__(self, pitch_deg: float = 30.0, pivot_height_m: float = 4000.0):
        self.pitch = math.radians(pitch_deg)  # how steeply to climb or dive
        self.pivot_height_m = pivot_height_m  # above it we dive, below it we climb

    def act(self, obs, info):
        return self.act_batch(np.asarray(obs)[None], info)[0]

    def act_batch(self, obs, info):
        return fly(np.asarray(obs), self.pitch, self.pivot_height_m, np.empty((len(obs), 3)))
