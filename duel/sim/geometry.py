"""Relative geometry of the two aircraft: paper eq. 1–3 and Figure 4 (rules §3).

For "own" aircraft m and opponent t, D = R_t - R_m (eq. 1) and d = |D| (eq. 3).
q_m (eq. 2) is the angle between our velocity and D: how far the opponent is off
our nose, in [0, pi]. q_t is the same angle seen from the opponent, i.e. the
opponent's own q_m, so one call gives both sides' angles.
"""

from __future__ import annotations

import math

from duel.sim.physics import clip, jit

_TINY = 1e-9  # keeps the division finite at d = 0; d < D_min is a collision anyway


@jit
def relate(rx, ry, rz, rux, ruy, ruz, bx, by, bz, bux, buy, buz):
    """Distance and both off-nose angles: ``(d, q_red, q_blue)``.

    ``r*``/``b*`` are red's and blue's positions, ``*u*`` their unit velocities
    (:func:`duel.sim.physics.direction`). q_red is red's q_m (blue off red's nose);
    q_blue is blue's q_m, which is red's q_t. The acos argument is clamped to [-1, 1].
    """
    dx, dy, dz = bx - rx, by - ry, bz - rz
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    inv_d = 1.0 / max(d, _TINY)
    q_red = math.acos(clip((dx * rux + dy * ruy + dz * ruz) * inv_d, -1.0, 1.0))
    q_blue = math.acos(clip(-(dx * bux + dy * buy + dz * buz) * inv_d, -1.0, 1.0))
    return d, q_red, q_blue
