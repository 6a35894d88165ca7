"""evade: break away from the opponent's nose. Turn across its line of sight,
change height (dive when high, climb when low) and fly flat out."""

import math

import numpy as np

from duel.steer import PHI, THETA, X_M, X_T, Y_M, Z_M, Z_T, heading_control, pitch_control


class Evade:
    """Turns at right angles to the opponent's line of sight, changes height, speeds up."""

    def __init__(self, pitch_deg: float = 30.0, pivot_height_m: float = 4000.0):
        self.pitch = math.radians(pitch_deg)  # how steeply to climb or dive
        self.pivot_height_m = pivot_height_m  # above it we dive, below it we climb

    def act(self, obs, info):
        # Bearing from the opponent to us; flying square to it drags us across its nose fastest.
        away = math.atan2(obs[Z_M] - obs[Z_T], obs[X_M] - obs[X_T])
        left, right = away + math.pi / 2, away - math.pi / 2
        turn_left = abs(math.remainder(left - obs[PHI], math.tau)) < abs(math.remainder(right - obs[PHI], math.tau))
        target_pitch = -self.pitch if obs[Y_M] > self.pivot_height_m else self.pitch
        return np.array([1.0, pitch_control(obs[THETA], target_pitch),
                         heading_control(obs[PHI], left if turn_left else right)])
