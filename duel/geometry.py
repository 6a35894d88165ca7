"""Relative geometry of the two aircraft: paper eq. 1–3 and Figure 4 (SPEC §3).

For "own" aircraft m and opponent t, D = R_t - R_m (eq. 1) and d = |D| (eq. 3).
q_m (eq. 2) is the angle between our velocity and D: how far the opponent is off
our nose, in [0, pi]. q_t is the same angle seen from the opponent, i.e. the
opponent's own q_m, so one call gives both sides' angles.
"""

from __future__ import annotations

from duel.backend import ARRAY

_TINY = 1e-9  # keeps d > 0 in the q division; d < D_min is a collision anyway


def relate(red, red_dir, blue, blue_dir, xp=ARRAY):
    """Distance and both off-nose angles of two aircraft.

    ``red`` and ``blue`` are states (x, y, z, ...) and ``*_dir`` their unit
    velocities (:func:`duel.physics.direction`), floats or arrays.
    Returns ``(d, q_red, q_blue)``: q_red is red's q_m (blue off red's nose),
    q_blue is blue's q_m, which is red's q_t.
    """
    dx, dy, dz = blue[0] - red[0], blue[1] - red[1], blue[2] - red[2]
    d = xp.sqrt(dx * dx + dy * dy + dz * dz)
    inv_d = 1.0 / xp.maximum(d, _TINY)
    rx, ry, rz = red_dir
    bx, by, bz = blue_dir
    q_red = xp.acos(xp.clip((dx * rx + dy * ry + dz * rz) * inv_d, -1.0, 1.0))
    q_blue = xp.acos(xp.clip(-(dx * bx + dy * by + dz * bz) * inv_d, -1.0, 1.0))
    return d, q_red, q_blue
