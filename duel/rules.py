"""Threat zones, capture timers and outcomes: paper eq. 5 and SPEC §4.

Every outcome rule of the game lives here, written once for both backends
(see :mod:`duel.backend`). After each step the rules are checked in this order:
collision, ground, capture, timeout.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum
from types import SimpleNamespace

from duel.backend import ARRAY
from duel.physics import DT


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
# Plain-int codes for judge(): np.where is 2.5x slower on IntEnum members.
_CODES = SimpleNamespace(**{o.name: int(o) for o in Outcome})
OUTCOME_LABELS = tuple(o.label for o in Outcome if o is not Outcome.NONE)
RED_WINS = (Outcome.RED_CAPTURE, Outcome.BLUE_GROUND)
BLUE_WINS = (Outcome.BLUE_CAPTURE, Outcome.RED_GROUND)


@dataclass(frozen=True)
class Rules:
    """The threat-zone parameters of eq. 5 and the switches of SPEC §4.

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


def in_zone(q, d, rules: Rules, xp=ARRAY):
    """Eq. 5 without the timer: the opponent is in our zone (q is our q_m)."""
    return (q < rules.q_max) & (d > rules.d_min) & (d < rules.d_max)


def tick_timer(timer, inside):
    """Count consecutive in-zone steps; any step outside resets the count to 0."""
    return (timer + 1) * inside


def judge(d, red_y, blue_y, red_timer, blue_timer, steps, max_steps, rules: Rules, xp=ARRAY):
    """The outcome after a step (an :class:`Outcome` code), SPEC §4 in order."""
    collision = d < rules.d_min
    red_down = (red_y <= 0.0) & rules.ground
    blue_down = (blue_y <= 0.0) & rules.ground
    red_caught = red_timer >= rules.capture_steps
    blue_caught = blue_timer >= rules.capture_steps
    w, o = xp.where, _CODES
    return w(collision, o.COLLISION,
           w(red_down & blue_down, o.DOUBLE_GROUND,
           w(red_down, o.RED_GROUND,
           w(blue_down, o.BLUE_GROUND,
           w(red_caught & blue_caught, o.MUTUAL_CAPTURE,
           w(red_caught, o.RED_CAPTURE,
           w(blue_caught, o.BLUE_CAPTURE,
           w(steps >= max_steps, o.TIMEOUT, o.NONE))))))))  # fmt: skip

