"""hold: fly straight on; every control at zero."""

import numpy as np


class Hold:
    """Zero action: keeps speed, pitch and heading."""

    def act(self, obs, info):
        return np.zeros(3)
