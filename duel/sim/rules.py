"""Threat zones, capture timers and outcomes: paper eq. 5 and rules §4.

Every outcome rule of the game lives here. After each step they are checked in
this order: collision, ground, capture, timeout (:func:`judge`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

from duel.sim.physics import DT, jit


class Outcome(IntEnum):
    """How a game ended. ``NONE`` while it is still being played."""

    NONE = 0
    RED_CAPTURE = 1
    BLUE_CAPTURE = 2
    MUTUAL_CAPTURE = 3
    COLLISION = 4
    RED_GROUND = 5
    BLUE_GROUND = 6
    DOUBLE_GROUND = 7
    TIMEOUT = 8

    @property
    def label(self) -> str | None:
        """The name used in infos and JSON (``"red_capture"``...), None while playing."""
        return None if self is Outcome.NONE else self.name.lower()

    @property
    def winner(self) -> str | None:
        """``"red"``, ``"blue"`` or None (draws and games in play)."""
        return _WINNERS.get(self)


_WINNERS = {
    Outcome.RED_CAPTURE: "red",
    Outcome.BLUE_GROUND: "red",
    Outcome.BLUE_CAPTURE: "blue",
    Outcome.RED_GROUND: "blue",
}
OUTCOME_LABELS = tuple(o.label for o in Outcome if o is not Outcome.NONE)


@dataclass(frozen=True)
class Rules:
    """The threat-zone parameters of eq. 5 and the switches of rules §4.

    A scenario's ``[rules]`` table overrides these defaults.
    """

    d_min: float = 1000.0
    """Below this distance both aircraft collide (m)."""
    d_max: float = 3000.0
    """Outer edge of the threat zone (m)."""
    q_max_deg: float = 20.0
    """Half-angle of the threat cone (degrees)."""
    t_max: float = 2.0
    """Time the opponent must stay in the zone; capture when exceeded (s)."""
    ground: bool = True
    """Whether an aircraft at Y <= 0 is lost."""

    @property
    def q_max(self) -> float:
        return math.radians(self.q_max_deg)

    @property
    def capture_steps(self) -> int:
        """Consecutive in-zone steps that capture: the first k with k * DT > t_max (21)."""
        return math.floor(self.t_max / DT + 1e-9) + 1

    def compiled(self) -> tuple[float, float, float, int, bool]:
        """The parameters as the compiled core takes them: (d_min, d_max, q_max, capture_steps, ground)."""
        return (float(self.d_min), float(self.d_max), self.q_max, self.capture_steps, bool(self.ground))


DEFAULT_RULES = Rules()


@jit
def in_zone(q, d, d_min, d_max, q_max):
    """Eq. 5 without the timer: the opponent is in our zone (``q`` is our q_m)."""
    return q < q_max and d_min < d < d_max


def zone_mask(q, d, rules: Rules | None = None):
    """:func:`in_zone` on arrays of any shape: ``q`` our q_m (rad), ``d`` the distance (m)."""
    rules = rules or DEFAULT_RULES
    return (q < rules.q_max) & (rules.d_min < d) & (d < rules.d_max)


@jit
def judge(d, red_y, blue_y, red_timer, blue_timer, steps, max_steps, d_min, capture_steps, ground):
    """The :class:`Outcome` code after a step, rules §4 in order.

    ``*_timer`` count the consecutive steps each side has held the other in its
    zone; a side captures when its count reaches ``capture_steps``.
    """
    if d < d_min:
        return Outcome.COLLISION
    red_down = ground and red_y <= 0.0
    blue_down = ground and blue_y <= 0.0
    if red_down and blue_down:
        return Outcome.DOUBLE_GROUND
    if red_down:
        return Outcome.RED_GROUND
    if blue_down:
        return Outcome.BLUE_GROUND
    red_caught, blue_caught = red_timer >= capture_steps, blue_timer >= capture_steps
    if red_caught and blue_caught:
        return Outcome.MUTUAL_CAPTURE
    if red_caught:
        return Outcome.RED_CAPTURE
    if blue_caught:
        return Outcome.BLUE_CAPTURE
    if steps >= max_steps:
        return Outcome.TIMEOUT
    return Outcome.NONE
