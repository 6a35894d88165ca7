"""Small helpers for writing agents: turn an aim into controls in [-1, 1].

Controls are per-step rates (SPEC §2), so "fly heading h" is a proportional
command on the heading error, saturated at one step's worth of turn.
"""

from __future__ import annotations

import math

from duel.physics import DPHI, DTHETA, DV, THETA_MAX, wrap_angle

X_M, Y_M, Z_M, X_T, Y_T, Z_T, V, V_T, THETA, PHI, D, Q_M, Q_T = range(13)
"""Indices into the eq. 8 observation (SPEC §5)."""


def _unit(x: float) -> float:
    return -1.0 if x < -1.0 else 1.0 if x > 1.0 else x


def heading_control(phi: float, target_phi: float) -> float:
    """a_phi that turns from heading phi towards target_phi, the short way round."""
    return _unit(wrap_angle(target_phi - phi) / DPHI)


def pitch_control(theta: float, target_theta: float) -> float:
    """a_theta that brings pitch theta to target_theta (held inside the pitch limits)."""
    target = max(-THETA_MAX, min(THETA_MAX, target_theta))
    return _unit((target - theta) / DTHETA)


def speed_control(v: float, target_v: float) -> float:
    """a_v that brings speed v to target_v."""
    return _unit((target_v - v) / DV)


def aim_at(obs, x: float, y: float, z: float) -> tuple[float, float]:
    """(a_theta, a_phi) that point our velocity at the point (x, y, z)."""
    dx, dy, dz = x - obs[X_M], y - obs[Y_M], z - obs[Z_M]
    heading = math.atan2(dz, dx)
    elevation = math.atan2(dy, math.hypot(dx, dz))
    return pitch_control(obs[THETA], elevation), heading_control(obs[PHI], heading)
