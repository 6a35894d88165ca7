"""hold: fly straight on; every control at zero."""

import numpy as np


class Hold:
    """Zero action: keeps speed, pitch and heading."""

    def act(self, obs, info):
        return np.zeros(3)

    def act_batch(self, obs, info):  # many games at once, for duel.batch_env
        return np.zeros((len(obs), 3))
