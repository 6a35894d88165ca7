"""What an action is, checked in one place: three finite numbers per side (rules §2).

The speed, pitch and heading rates, each in [-1, 1] (the physics clips a larger one). Every face
(``parallel_env``, ``batch_env``, ``vector_env``) and every plug-in adapter (:class:`duel.plugins.Player`,
:class:`duel.plugins.BatchPlayer`) checks what it is given with these two functions and names the
culprit its own way: a side, a game, a plug-in and its step.
"""

from __future__ import annotations

import math

import numpy as np

from duel.sim.physics import jit

ACTION_SIZE = 3
"""Numbers in one side's action: (a_v, a_theta, a_phi)."""


def numbers(values) -> np.ndarray | None:
    """``values`` as a float64 array if they are integers or floats, else None: numpy would also turn
    ``"0.5"`` and ``True`` into floats, and an action of strings or booleans is a caller's mistake."""
    try:
        array = np.asarray(values)
    except (TypeError, ValueError):  # ragged nesting
        return None
    return array.astype(np.float64, copy=False) if array.dtype.kind in "iuf" else None


def first_not_finite(actions: np.ndarray) -> int:
    """The first action (a row of the last axis, counted over the leading axes in order) holding a NaN or an
    infinity, or -1 when every number is finite."""
    return _first_not_finite(np.ascontiguousarray(actions, dtype=np.float64).reshape(-1, ACTION_SIZE))


@jit
def _first_not_finite(rows):
    for i in range(rows.shape[0]):
        for k in range(rows.shape[1]):
            if not math.isfinite(rows[i, k]):
                return i
    return -1
