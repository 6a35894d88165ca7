"""Aircraft kinematics: paper eq. 4 with the Table 2 limits (SPEC §2).

State of one aircraft: position (x, y, z) in metres (X north, Y up, Z east),
speed v in m/s, pitch theta and heading phi in radians. An action
(a_v, a_theta, a_phi) in [-1, 1]^3 changes v, theta and phi by at most
:data:`DV`, :data:`DTHETA`, :data:`DPHI` per step of :data:`DT` seconds.
"""

from __future__ import annotations

import math

from duel.backend import ARRAY

DT = 0.1
"""Seconds per step (paper §4, Table 2)."""
DV = 10.0
"""Largest speed change per step, m/s (Table 2)."""
DTHETA = math.radians(4.0)
"""Largest pitch change per step (Table 2)."""
DPHI = math.radians(10.0)
"""Largest heading change per step (Table 2)."""
V_MIN = 40.0
"""Stall floor, m/s (testbed choice, SPEC §2; the paper gives none)."""
V_MAX = 200.0
"""Speed cap, m/s (Table 2)."""
THETA_MAX_DEG = 60.0
"""Pitch limit, both ways, in degrees (testbed choice, SPEC §2)."""
THETA_MAX = math.radians(THETA_MAX_DEG)


def wrap_angle(phi):
    """Wrap any angle to (-pi, pi]; pi itself stays pi."""
    return math.pi - (math.pi - phi) % (2.0 * math.pi)


def _wrap_once(phi, xp=ARRAY):
    """wrap_angle for phi in (-2 pi, 2 pi], all a step can reach; a third of the cost of a modulo."""
    phi = xp.where(phi > math.pi, phi - 2.0 * math.pi, phi)
    return xp.where(phi <= -math.pi, phi + 2.0 * math.pi, phi)


def direction(theta, phi, xp=ARRAY):
    """Unit velocity vector for pitch theta and heading phi (the factors of eq. 4)."""
    sin_theta = xp.sin(theta)
    # |theta| <= THETA_MAX < 90 deg keeps cos(theta) > 0; a sqrt costs a fifth of a cos here.
    cos_theta = xp.sqrt(1.0 - sin_theta * sin_theta)
    return cos_theta * xp.cos(phi), sin_theta, cos_theta * xp.sin(phi)


def advance(x, y, z, v, theta, phi, a_v, a_theta, a_phi, xp=ARRAY):
    """One step of eq. 4: the new state (x, y, z, v, theta, phi) and its unit velocity (ux, uy, uz).

    Semi-implicit, as eq. 4 writes it: the controls change v, theta, phi first
    (clipped to Table 2's limits, heading wrapped), and the position moves with
    the new values. Actions are clipped to [-1, 1]; they must be finite.
    Works elementwise, so one call can advance both sides of many games.
    """
    v = xp.clip(v + DV * xp.clip(a_v, -1.0, 1.0), V_MIN, V_MAX)
    theta = xp.clip(theta + DTHETA * xp.clip(a_theta, -1.0, 1.0), -THETA_MAX, THETA_MAX)
    phi = _wrap_once(phi + DPHI * xp.clip(a_phi, -1.0, 1.0), xp)
    ux, uy, uz = direction(theta, phi, xp)
    step = v * DT
    return (x + step * ux, y + step * uy, z + step * uz, v, theta, phi), (ux, uy, uz)
