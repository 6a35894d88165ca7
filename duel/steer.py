"""Small helpers for writing agents: turn an aim into controls in [-1, 1].

Controls are per-step rates (rules §2), so "fly heading h" is a proportional command on the heading error, saturated at
one step's worth of turn. ``heading_control``, ``pitch_control``, ``speed_control`` and ``aim_at`` take one observation
(13,) or a batch (n, 13) alike: index it as ``obs[..., X_T]`` and an agent's ``act`` can serve as its ``act_batch``.
``turn_to``, ``pitch_to``, ``speed_to`` and ``aim`` are the same controls compiled for one game's numbers, to call from
a numba loop over the games (as the shipped opponents do).
"""

from __future__ import annotations

import math

import numpy as np

# Re-exported: an agent indexes its observation as obs[..., X_T] with names from here.
from duel.sim.observation import PHI, Q_M, Q_T, THETA, V_T, X_M, X_T, Y_M, Y_T, Z_M, Z_T, D, V  # noqa: F401
from duel.sim.physics import DPHI, DTHETA, DV, THETA_MAX, clip, jit, wrap_angle


def _clip(x, low: float, high: float):
    if isinstance(x, np.ndarray):
        return np.clip(x, low, high)
    return low if x < low else high if x > high else x


def _wrap(angle):
    return math.pi - (math.pi - angle) % (2.0 * math.pi)


def heading_control(phi, target_phi):
    """a_phi that turns from heading phi towards target_phi, the short way round."""
    return _clip(_wrap(target_phi - phi) / DPHI, -1.0, 1.0)


def pitch_control(theta, target_theta):
    """a_theta that brings pitch theta to target_theta (held inside the pitch limits)."""
    return _clip((_clip(target_theta, -THETA_MAX, THETA_MAX) - theta) / DTHETA, -1.0, 1.0)


def speed_control(v, target_v):
    """a_v that brings speed v to target_v."""
    return _clip((target_v - v) / DV, -1.0, 1.0)


def aim_at(obs, x, y, z):
    """(a_theta, a_phi) that point our velocity at the point (x, y, z)."""
    dx, dy, dz = x - obs[..., X_M], y - obs[..., Y_M], z - obs[..., Z_M]
    if isinstance(dx, np.ndarray):
        heading, elevation = np.arctan2(dz, dx), np.arctan2(dy, np.hypot(dx, dz))
    else:
        heading, elevation = math.atan2(dz, dx), math.atan2(dy, math.hypot(dx, dz))
    return pitch_control(obs[..., THETA], elevation), heading_control(obs[..., PHI], heading)


# The same controls for one game's float64 numbers, compiled, so that a batched agent's numba loop over its
# games calls exactly the lines its single-game act calls (see opponents/scripted.py).


@jit
def turn_to(phi, target_phi):
    """Compiled :func:`heading_control` of one game."""
    return clip(wrap_angle(target_phi - phi) / DPHI, -1.0, 1.0)


@jit
def pitch_to(theta, target_theta):
    """Compiled :func:`pitch_control` of one game."""
    return clip((clip(target_theta, -THETA_MAX, THETA_MAX) - theta) / DTHETA, -1.0, 1.0)


@jit
def speed_to(v, target_v):
    """Compiled :func:`speed_control` of one game."""
    return clip((target_v - v) / DV, -1.0, 1.0)


@jit
def aim(obs, x, y, z):
    """Compiled :func:`aim_at` of one game's observation (13,): (a_theta, a_phi) towards (x, y, z)."""
    dx, dy, dz = x - float(obs[X_M]), y - float(obs[Y_M]), z - float(obs[Z_M])
    heading, elevation = math.atan2(dz, dx), math.atan2(dy, math.hypot(dx, dz))
    return pitch_to(float(obs[THETA]), elevation), turn_to(float(obs[PHI]), heading)
