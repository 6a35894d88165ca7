"""The game loop shared by every face: physics -> geometry -> rules, then eq. 8.

A step is :func:`duel.physics.advance` for both aircraft, then :func:`settle`:
geometry, capture timers and the outcome, written once for both backends.
:class:`Core` runs it on numpy arrays for n games at once (the batch env,
training); :class:`Game` runs it on Python floats for one game (the PettingZoo
env), where numpy's per-call overhead would dominate.

An aircraft state is the 6-tuple (x, y, z, v, theta, phi) of SPEC §2; a start
is an array (k, 2, 6) of those, red first.
"""

from __future__ import annotations

import numpy as np

from duel.backend import ARRAY, SCALAR
from duel.geometry import relate
from duel.physics import advance, direction
from duel.rules import Outcome, Rules, in_zone, judge, tick_timer

SIDES = ("red", "blue")
STATE_FIELDS = ("x", "y", "z", "v", "theta", "phi")
OBS_FIELDS = ("x_m", "y_m", "z_m", "x_t", "y_t", "z_t", "v", "v_t", "theta", "phi", "d", "q_m", "q_t")
"""The eq. 8 observation, SPEC §5 order; SI units (m, m/s, rad)."""
OBS_SIZE = len(OBS_FIELDS)
META_STATE_INDEX = (0, 1, 2, 6, 8, 9, 10, 11, 12)
"""Where the eq. 6 meta-policy 9-vector sits inside the 13-vector."""


def settle(red, red_dir, blue, blue_dir, red_timer, blue_timer, steps, max_steps, rules: Rules, xp=ARRAY):
    """Everything after the physics of a step (SPEC §3–§4), for one game or many.

    Both aircraft have already moved (SPEC §1: both actions apply before any
    rule). Returns ``(d, q_red, q_blue, red_timer, blue_timer, steps, outcome)``.
    """
    d, q_red, q_blue = relate(red, red_dir, blue, blue_dir, xp)
    red_timer = tick_timer(red_timer, in_zone(q_red, d, rules, xp))
    blue_timer = tick_timer(blue_timer, in_zone(q_blue, d, rules, xp))
    steps = steps + 1
    outcome = judge(d, red[1], blue[1], red_timer, blue_timer, steps, max_steps, rules, xp)
    return d, q_red, q_blue, red_timer, blue_timer, steps, outcome


def observation(own, opp, d, q_own, q_opp):
    """The eq. 8 13-vector from ``own``'s point of view, as a tuple in SPEC §5 order."""
    return (own[0], own[1], own[2], opp[0], opp[1], opp[2], own[3], opp[3], own[4], own[5],
            d, q_own, q_opp)


class Core:
    """n games x 2 aircraft as numpy arrays; no randomness and no auto-reset.

    ``state`` has shape (6, 2, n): state field, side, game, so that one numpy
    call advances both sides of every game. Faces draw the starts
    (:meth:`duel.scenario.Scenario.sample_starts`) and decide what a finished
    game means for them.
    """

    def __init__(self, n: int, rules: Rules, max_steps: int):
        self.n = n
        self.rules = rules
        self.max_steps = max_steps
        self.state = np.zeros((6, 2, n))
        self.direction = np.zeros((3, 2, n))
        self.timers = np.zeros((2, n), dtype=np.int64)
        self.steps = np.zeros(n, dtype=np.int64)
        self.d = np.zeros(n)
        self.q = np.zeros((2, n))
        self._obs = np.empty((OBS_SIZE, 2, n))

    def reset(self, index, starts: np.ndarray) -> None:
        """Put games ``index`` at ``starts`` (k, 2, 6) with clocks and timers at 0."""
        state = starts.transpose(2, 1, 0)  # (6, 2, k)
        u = np.stack(direction(state[4], state[5]))
        self.state[:, :, index] = state
        self.direction[:, :, index] = u
        self.timers[:, index] = 0
        self.steps[index] = 0
        self.d[index], self.q[0, index], self.q[1, index] = relate(state[:, 0], u[:, 0], state[:, 1], u[:, 1])

    def step(self, actions: np.ndarray) -> np.ndarray:
        """Advance every game by one step; ``actions`` (n, 2, 3) float64. Returns outcome codes (n,)."""
        controls = np.ascontiguousarray(actions.transpose(2, 1, 0))  # (3, 2, n), the state's layout
        self.state[:], self.direction[:] = advance(*self.state, *controls)
        s, u = self.state, self.direction
        self.d[:], self.q[0], self.q[1], self.timers[0], self.timers[1], self.steps[:], outcome = settle(
            s[:, 0], u[:, 0], s[:, 1], u[:, 1], self.timers[0], self.timers[1], self.steps,
            self.max_steps, self.rules)
        return outcome

    def observe(self) -> np.ndarray:
        """Both sides' eq. 8 observations, (n, 2, 13) float32."""
        own, opp = self.state, self.state[:, ::-1]
        for i, value in enumerate(observation(own, opp, self.d, self.q, self.q[::-1])):
            self._obs[i] = value
        return self._obs.transpose(2, 1, 0).astype(np.float32)

    def kinematics(self) -> np.ndarray:
        """Full state of both sides, (n, 2, 6) float64 in STATE_FIELDS order."""
        return self.state.transpose(2, 1, 0).copy()


_OUTCOMES = tuple(Outcome)  # code -> member, faster than Outcome(code) in the per-step loop


class Game:
    """One game on Python floats: the same rules as :class:`Core`, at n = 1."""

    def __init__(self, rules: Rules, max_steps: int):
        self.rules = rules
        self.max_steps = max_steps

    def reset(self, start: np.ndarray) -> None:
        """Start from ``start`` (2, 6)."""
        self.red = tuple(start[0].tolist())
        self.blue = tuple(start[1].tolist())
        self.red_timer = self.blue_timer = self.steps = 0
        self.d, self.q_red, self.q_blue = relate(
            self.red, direction(self.red[4], self.red[5], SCALAR),
            self.blue, direction(self.blue[4], self.blue[5], SCALAR), SCALAR)
        self.outcome = Outcome.NONE

    def step(self, red_action, blue_action) -> Outcome:
        """Advance by one step; actions are sequences of 3 finite floats."""
        self.red, red_dir = advance(*self.red, *red_action, xp=SCALAR)
        self.blue, blue_dir = advance(*self.blue, *blue_action, xp=SCALAR)
        self.d, self.q_red, self.q_blue, self.red_timer, self.blue_timer, self.steps, outcome = settle(
            self.red, red_dir, self.blue, blue_dir, self.red_timer, self.blue_timer, self.steps,
            self.max_steps, self.rules, SCALAR)
        self.outcome = _OUTCOMES[outcome]
        return self.outcome

    def observations(self) -> tuple[tuple, tuple]:
        """(red's, blue's) eq. 8 observation tuples."""
        return (observation(self.red, self.blue, self.d, self.q_red, self.q_blue),
                observation(self.blue, self.red, self.d, self.q_blue, self.q_red))
