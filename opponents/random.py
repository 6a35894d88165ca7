"""random: uniform random controls, a fresh draw every step."""

import numpy as np


class Random:
    """Uniform random action in [-1, 1]^3 every step."""

    def __init__(self, seed: int | None = None):
        self.rng = np.random.default_rng(seed)

    def reset(self, side, seed):
        self.rng = np.random.default_rng(seed)

    def act(self, obs, info):
        return self.rng.uniform(-1.0, 1.0, 3)

    def act_batch(self, obs, info):  # many games at once, for duel.batch_env
        return self.rng.uniform(-1.0, 1.0, (len(obs), 3))
