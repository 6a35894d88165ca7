"""weave: an example opponent to copy. It chases its enemy like `pursuit`, but
weaves left and right while it closes, which makes it harder to hold in a cone.

Play it:  duel run --red examples/weave.py:Weave --blue scripted
Tune it:  duel run --red "examples/weave.py:Weave[amplitude_deg=40,period_s=6]" --blue scripted
"""

import math

import numpy as np

from duel.sim.physics import DT
from duel.steer import PHI, V_T, X_M, X_T, Y_T, Z_M, Z_T, D, V, aim_at, heading_control, speed_control


class Weave:
    """Pursuit with a sinusoidal weave on top of the heading."""

    def __init__(self, amplitude_deg: float = 30.0, period_s: float = 8.0):
        self.amplitude = math.radians(amplitude_deg)
        self.period_s = period_s

    def reset(self, side, seed):
        self.t = 0.0  # called before every game

    def act(self, obs, info):
        self.t += DT
        a_theta, _ = aim_at(obs, obs[X_T], obs[Y_T], obs[Z_T])
        bearing = math.atan2(obs[Z_T] - obs[Z_M], obs[X_T] - obs[X_M])
        weave = self.amplitude * math.sin(2 * math.pi * self.t / self.period_s)
        a_phi = heading_control(obs[PHI], bearing + weave)
        a_v = speed_control(obs[V], obs[V_T] if obs[D] < 2000 else 200.0)
        return np.array([a_v, a_theta, a_phi])
