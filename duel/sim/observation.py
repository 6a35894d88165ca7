"""What each side sees and is: the eq. 8 observation and the rules §2 state, laid out once.

:data:`OBS` is the observation's one table: the kernel's indices, the spaces' bounds and the normalisation
come from it. Light on purpose (no numba): :mod:`duel.steer` and the agents index observations with these
names, ``obs[..., D]``, wherever they run.
"""

from __future__ import annotations

import itertools
import math
from typing import NamedTuple

import numpy as np

from duel.sim.physics import THETA_MAX, V_MAX, V_MIN

SIDES = ("red", "blue")
STATE_FIELDS = ("x", "y", "z", "v", "theta", "phi")


class Field(NamedTuple):
    """One number of the observation: it lies in [low, high]; ``(value - centre) / scale`` is of order one."""

    name: str
    low: float
    high: float
    centre: float
    scale: float
    doc: str


OBS = (
    Field("x_m", -math.inf, math.inf, 0.0, 10_000.0, "our X (north), m"),
    Field("y_m", -math.inf, math.inf, 5000.0, 5000.0, "our Y (up), m"),
    Field("z_m", -math.inf, math.inf, 0.0, 10_000.0, "our Z (east), m"),
    Field("x_t", -math.inf, math.inf, 0.0, 10_000.0, "the opponent's X, m"),
    Field("y_t", -math.inf, math.inf, 5000.0, 5000.0, "the opponent's Y, m"),
    Field("z_t", -math.inf, math.inf, 0.0, 10_000.0, "the opponent's Z, m"),
    Field("v", V_MIN, V_MAX, 120.0, 80.0, "our speed, m/s"),
    Field("v_t", V_MIN, V_MAX, 120.0, 80.0, "the opponent's speed, m/s"),
    Field("theta", -THETA_MAX, THETA_MAX, 0.0, math.pi / 3, "our pitch, rad"),
    Field("phi", -math.pi, math.pi, 0.0, math.pi, "our heading, rad, 0 north, pi/2 east"),
    Field("d", 0.0, math.inf, 3000.0, 3000.0, "the distance between us, m"),
    Field("q_m", 0.0, math.pi, math.pi / 2, math.pi / 2, "the opponent's angle off our nose (eq. 2), rad"),
    Field("q_t", 0.0, math.pi, math.pi / 2, math.pi / 2, "our angle off the opponent's nose (eq. 3), rad"),
)
"""The eq. 8 observation from one side, rules §5 order; SI units."""
OBS_FIELDS = tuple(field.name for field in OBS)
OBS_SIZE = len(OBS)
X_M, Y_M, Z_M, X_T, Y_T, Z_T, V, V_T, THETA, PHI, D, Q_M, Q_T = range(OBS_SIZE)
"""Where each field of :data:`OBS` sits, its name in capitals: ``obs[..., D]`` is the distance. numba freezes
them into the cached kernels of :mod:`duel.sim.core`, whose cache a change here does not invalidate."""
META_STATE_INDEX = (X_M, Y_M, Z_M, V, THETA, PHI, D, Q_M, Q_T)
"""Where the eq. 6 meta-policy 9-vector sits inside the 13-vector."""

_COLUMNS = np.array([(field.low, field.high, field.centre, field.scale) for field in OBS], np.float32).T.copy()
_COLUMNS.flags.writeable = False  # shared by every env and agent
OBS_LOW, OBS_HIGH, NORMALIZE_CENTER, NORMALIZE_SCALE = _COLUMNS


def normalize(obs: np.ndarray) -> np.ndarray:
    """``normalize=True``'s fixed affine map, float32 in and out: no running statistics, so a policy keeps it."""
    return (obs - NORMALIZE_CENTER) / NORMALIZE_SCALE


SNAPSHOT = {"state": 2 * len(STATE_FIELDS), "d": 1, "q": 2, "timers": 2}
"""The recorder's row of game 0, its columns' widths: red's then blue's state, d, both q_m, both timers."""
SNAP_STATE, SNAP_D, SNAP_Q, SNAP_TIMERS, SNAPSHOT_SIZE = itertools.accumulate(SNAPSHOT.values(), initial=0)
