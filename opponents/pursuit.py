"""pursuit: pure pursuit. Point the velocity at the opponent, climb or dive to it,
close fast when far and match its speed once in range."""

import numpy as np

from duel.sim.physics import jit
from duel.steer import V_T, X_T, Y_T, Z_T, D, V, aim, speed_to


@jit
def fly(obs, close_m, sprint_mps, out):
    for g in range(obs.shape[0]):
        o = obs[g]
        out[g, 1], out[g, 2] = aim(o, float(o[X_T]), float(o[Y_T]), float(o[Z_T]))
        out[g, 0] = speed_to(float(o[V]), float(o[V_T]) if o[D] < close_m else sprint_mps)
    return out


class Pursuit:
    """Pure pursuit: velocity onto the opponent, height matched, speed to close the range."""

    def __init__(self, close_m: float = 2000.0, sprint_mps: float = 200.0):
        self.close_m = close_m  # inside this range, match the opponent's speed
        self.sprint_mps = sprint_mps  # outside it, fly this fast

    def act(self, obs, info):
        return self.act_batch(np.asarray(obs)[None], info)[0]

    def act_batch(self, obs, info):  # one compiled loop over the games: game g flies what a single game would
        return fly(np.asarray(obs), self.close_m, self.sprint_mps, np.empty((len(obs), 3)))
