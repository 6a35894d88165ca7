"""The four PG-option meta-policies as data: situation, rewards and termination (paper §3.1, Table 1; rules §6–7).

Everything here works on arrays of the eq. 8 observation (..., 13) from the
learning side's view, so the same definitions serve one game or thousands.
Angles are radians in the observation and degrees inside the reward terms, as
the paper writes them.

Situations (rules §6). "In our zone": the opponent is inside our threat cone
(q_m < q_max and D_min < d < D_max); "in its zone": we are inside the
opponent's (q_t < q_max, same distances). We have the advantage when q_m < q_t.

| option | situation | task (its score) | success | failure | prior |
|---|---|---|---|---|---|
| AG advantage game | both in each other's zone | leave the mutual zone | out of its zone with d <= D_max + 1 km | still in its zone after 500 steps | none |
| QE quick escape | in its zone, it not in ours | escape | out of its zone | 500 steps | none |
| SC situation change | neither in a zone, it has the advantage | reach an advantage | the situation is QP's | we enter its zone; 500 steps | none |
| QP quick pursuit | not in its zone, we have the advantage (or it is in ours) | capture | capture | we enter its zone; 500 steps | none |

Prior: twice the policy's action is added to a scripted controller's
(``pursuit``) and the sum clipped to [-1, 1], so SAC learns a correction to
pure pursuit rather than flying from nothing (residual RL). Twice, so that a
correction can undo a full-rate turn of the prior and turn the other way at
full rate: pursuit's turns are mostly saturated, and a correction of reach 1
could only ever slow them. No shipped option uses one (``--prior pursuit``
to train one that does): on QP, SAC from scratch reading the opponent's
heading learned to come round to the opponent's tail and beat pure pursuit,
where every correction to pursuit stayed at pursuit's level (README, "Options").

Reward sets, per step (swappable by name, :data:`REWARD_SETS`):

- ``paper``: the paper's formulas verbatim, sign quirks included (QE rewards
  R_tq terms positively although escaping means raising q_t; SC's R_d3 grows
  without bound with distance).
- ``corrected``: the same terms with the signs the tasks need, the distance
  reward capped, and terminal values that make reaching the goal pay more than
  any way of flying on, and failing (or losing the game) cost more
  (:meth:`Option.terminal_values`). The per-step terms alone are positive near
  the goal, so without them a policy learns to hover there.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from duel_agents.option_names import NAMES, REWARD_SETS, STATES  # noqa: F401 - their home; importers find them here too

from duel.errors import PluginError
from duel.sim.core import SIDES
from duel.sim.observation import OBS_FIELDS, Q_M, Q_T, D
from duel.sim.rewards import CORRECTED, PAPER, terms
from duel.sim.rules import Rules, zone_mask

RULES = Rules()
Q_MAX_DEG = RULES.q_max_deg
D_MIN, D_MAX = RULES.d_min, RULES.d_max
OPTION_STEPS = 500
"""Steps after which an option fails (Table 1) and its training episode is truncated."""
OBS_SIZE = 15
"""What an option policy is given: the eq. 8 13-vector, then the opponent's pitch and heading.

The two angles come from the per-side info (rules §5: the full state of both
sides, as a ground command centre sees it). The eq. 8 vector gives how far we
are off the opponent's nose (q_t) but not which way it is flying, so without
them no policy can tell which side of the opponent to come round.
"""


def side_index(side: str | None) -> int:
    """0 for red (and before any reset), 1 for blue: an agent's ``reset(side, ...)`` as an index."""
    return SIDES.index(side) if side else 0


def opponent_attitude(info: dict, side: int) -> np.ndarray:
    """The opponent's (pitch, heading) (k, 2), from a batch info (``state``) or one game's info."""
    if "state" in info:
        return info["state"][:, 1 - side, 4:6]
    other = info[SIDES[1 - side]]
    return np.array([[other["theta"], other["phi"]]])


def option_observation(obs: np.ndarray, info: dict, side: int = 0) -> np.ndarray:
    """Observations (k, 13) and the info of their games -> what an option policy reads (k, 15)."""
    return np.concatenate([obs, opponent_attitude(info, side)], axis=-1).astype(np.float32)


def zones(obs: np.ndarray, rules: Rules = RULES) -> tuple[np.ndarray, np.ndarray]:
    """(opponent in our zone, we in its zone), eq. 5 without the timers, under the game's ``rules``."""
    return zone_mask(obs[..., Q_M], obs[..., D], rules), zone_mask(obs[..., Q_T], obs[..., D], rules)


def situation(obs: np.ndarray, rules: Rules = RULES) -> np.ndarray:
    """Which option's situation each observation is in: an index into :data:`NAMES`."""
    ours, theirs = zones(obs, rules)
    its_advantage = obs[..., Q_T] < obs[..., Q_M]  # a tie is nobody's: it goes to QP
    return np.select([ours & theirs, theirs, ~ours & its_advantage], [0, 1, 2], default=3)


GAMMA = 0.99
"""The paper's discount (Table 3); a preset may train with another (``Preset.gamma``)."""
TERMINAL_MARGIN = 5.0


def reward_bounds(per_step: Callable[[dict], np.ndarray]) -> tuple[float, float]:
    """(lowest, highest) per-step reward over every observation.

    The terms are monotone in q_m, q_t and d between the zone's edges, so the
    extremes lie on a grid of those edges and the ends of each range.
    """
    eps = 1e-6
    q = np.radians([0.0, Q_MAX_DEG - eps, Q_MAX_DEG, 180.0])
    d = np.array([0.0, D_MIN, D_MIN + eps, D_MAX - eps, D_MAX, 2 * D_MAX, 1e9])
    grid = np.zeros((len(q), len(q), len(d), len(OBS_FIELDS)))
    grid[..., Q_M], grid[..., Q_T], grid[..., D] = np.meshgrid(q, q, d, indexing="ij")
    values = per_step(terms(grid))
    return float(values.min()), float(values.max())


@dataclass(frozen=True)
class Option:
    """One meta-policy: when it applies, what it is paid, and when it ends."""

    name: str
    title: str
    task: str
    rewards: dict[str, Callable[[dict], np.ndarray]]
    success: Callable[[np.ndarray, np.ndarray], np.ndarray]
    """(obs after the step, red captured on this step) -> bool array."""
    failure: Callable[[np.ndarray], np.ndarray]
    """obs after the step -> bool array. Every option also ends after 500 steps (OPTION_STEPS)."""
    prior: str | None = None
    """The controller (one of :data:`PRIORS`) whose action the policy's is added to, or None."""
    whole_game: bool = False
    """Episodes are whole games from the paper's three scenarios' starts, not starts in a situation."""

    @property
    def index(self) -> int:
        return NAMES.index(self.name)

    def terminal_values(self, reward_set: str, gamma: float = GAMMA) -> tuple[float, float]:
        """corrected: what ending pays, (on failure, on success).

        Success pays more than flying on at the best per-step reward for ever
        (r_max / (1 - gamma)), failure less than the worst for ever: otherwise a
        policy earns more by hovering near its goal than by reaching it (or by
        crashing early than by flying on).
        """
        low, high = reward_bounds(self.rewards[reward_set])
        return low / (1 - gamma) - TERMINAL_MARGIN, high / (1 - gamma) + TERMINAL_MARGIN

    def reward(
        self,
        reward_set: str,
        obs: np.ndarray,
        success: np.ndarray,
        failure: np.ndarray,
        gamma: float = GAMMA,
        rules: Rules = RULES,
    ) -> np.ndarray:
        """The per-step reward of ``reward_set``.

        ``success`` includes winning the game, ``failure`` losing it; the
        ``corrected`` set adds :meth:`terminal_values` (for the discount
        ``gamma`` the policy is trained with) on those steps.
        """
        reward = self.rewards[reward_set](terms(obs, rules))
        if reward_set == "corrected":
            on_failure, on_success = self.terminal_values(reward_set, gamma)
            reward = reward + np.where(success, on_success, np.where(failure, on_failure, 0.0))
        return reward

    def applies(self, obs: np.ndarray, rules: Rules = RULES) -> np.ndarray:
        """Whether each observation is in this option's situation."""
        return situation(obs, rules) == self.index


def _rewards(name: str) -> dict[str, Callable[[dict], np.ndarray]]:
    return {"paper": PAPER[name], "corrected": CORRECTED[name]}


def _captures(obs, captured, rules=RULES):
    return captured


def _out_of_its_zone(obs, _captured, rules=RULES):
    return ~zones(obs, rules)[1]


def _in_its_zone(obs, rules=RULES):
    return zones(obs, rules)[1]


def _never(obs, rules=RULES):
    return np.zeros(obs.shape[:-1], dtype=bool)


AG = Option(
    "AG",
    "advantage game",
    "leaves the mutual threat zone",
    _rewards("AG"),
    success=lambda obs, _captured, rules=RULES: ~zones(obs, rules)[1] & (obs[..., D] <= rules.d_max + 1000.0),
    failure=_never,
)
QE = Option(
    "QE", "quick escape", "escapes the opponent's zone", _rewards("QE"), success=_out_of_its_zone, failure=_never
)
SC = Option(
    "SC",
    "situation change",
    "reaches an advantage (QP's situation)",
    _rewards("SC"),
    success=lambda obs, _captured, rules=RULES: situation(obs, rules) == 3,
    failure=_in_its_zone,
)
QP = Option("QP", "quick pursuit", "captures", _rewards("QP"), success=_captures, failure=_in_its_zone)

OPTIONS: dict[str, Option] = {o.name: o for o in (AG, QE, SC, QP)}

FLAT = Option(
    "FLAT",
    "whole game",
    "captures, from the starts of the paper's three scenarios",
    _rewards("QP"),
    success=_captures,
    failure=_never,
    whole_game=True,
)
"""Not an option: the ``flat_sac`` baseline's task, one SAC policy for the whole game, trained like an
option on the outcome (capture, or losing the game) with QP's per-step rewards as shaping."""
TASKS: dict[str, Option] = {**OPTIONS, FLAT.name: FLAT}
WITH_FLAT = (*NAMES, FLAT.name)
"""A hierarchy's options with a fifth, ``FLAT``: a whole-game policy, which no situation calls for and which
ends only after 500 steps (or with the game), then the selector chooses again."""
OPTION_SETS = (NAMES, WITH_FLAT)


def option_names(count: int) -> tuple[str, ...]:
    """The options of a hierarchy of ``count``: the four, or the four and FLAT."""
    for names in OPTION_SETS:
        if len(names) == count:
            return names
    raise ValueError(f"a hierarchy has {' or '.join(str(len(n)) for n in OPTION_SETS)} options, not {count}")


def option_ends(
    running: np.ndarray, obs: np.ndarray, captured: np.ndarray, rules: Rules = RULES
) -> tuple[np.ndarray, np.ndarray]:
    """Table 1 (rules §7) for games that each run their own option: (success, failure), bool (k,).

    ``running`` (k,) is each game's option (an index into :data:`NAMES`; -1 for
    none, which neither succeeds nor fails), ``obs`` (k, 13 or more) the
    observation after the step, ``captured`` (k,) whether we captured on it, ``rules``
    the game's (its zone: a scenario may widen the cone).
    A success on the same step as a failure counts as a success. The 500-step
    limit (:data:`OPTION_STEPS`) is the caller's: a truncation for an option's
    training, a failure for the hierarchy. The hierarchy, the selector's
    training and the option envs all end options here.
    """
    running = np.asarray(running)
    success = np.zeros(running.shape, dtype=bool)
    failure = np.zeros(running.shape, dtype=bool)
    for index, option in enumerate(OPTIONS.values()):
        rows = running == index
        if rows.any():
            success[rows] = option.success(obs[rows], captured[rows], rules)
            failure[rows] = option.failure(obs[rows], rules)
    return success, failure & ~success


Controller = Callable[[np.ndarray, dict], np.ndarray]
"""A batched controller: (observations (n, 13), batch info) -> actions (n, 3)."""


PRIORS = {
    "pursuit": "duel_opponents.pursuit:Pursuit",
    "evade": "duel_opponents.evade:Evade",
    "hold": "duel_opponents.hold:Hold",
}
"""The controllers a policy may correct, by name: the shipped ones whose action depends on the observation
alone. A prior is never reset (scripted's clock and noise, random's draws would run on from game to game, and a
policy would not fly the same from a seed), and its name is read from checkpoints, which are data: it names one
of these, never a plug-in to import."""


def prior_problem(name) -> str | None:
    """Why ``name`` (a checkpoint's or a command's) is no prior, or None for a prior or none (None)."""
    if name is None or (isinstance(name, str) and name in PRIORS):
        return None
    return f"prior {name!r} is none of {', '.join(sorted(PRIORS))} (or none)"


def load_prior(name: str | None) -> Controller | None:
    """The ``act_batch`` of the prior ``name`` (one of :data:`PRIORS`; None for none)."""
    problem = prior_problem(name)
    if problem:
        raise PluginError(problem)
    if name is None:
        return None
    module, _, attr = PRIORS[name].partition(":")
    return getattr(importlib.import_module(module), attr)().act_batch


PRIOR_REACH = 2.0
"""A correction in [-1, 1] moves the prior's action by up to this much (see the module docstring)."""


def with_prior(prior: Controller | None, obs: np.ndarray, info: dict, actions: np.ndarray) -> np.ndarray:
    """The actions flown: the policy's ``actions`` times PRIOR_REACH added to the prior's, clipped to [-1, 1]."""
    if prior is None:
        return actions
    return np.clip(prior(obs, info) + PRIOR_REACH * actions, -1.0, 1.0)


def get_option(name: str) -> Option:
    """An option, or the flat baseline's task (``FLAT``), by name."""
    try:
        return TASKS[name.upper()]
    except KeyError:
        raise ValueError(f"unknown option {name!r}; known: {', '.join(TASKS)}") from None
