"""The options' per-step rewards of paper §3.1 (rules §6), and the shaping sets built on them.

Every reward term is read from one side's observation (eq. 8; angles turned into degrees):

- R_mq1 = −q_m/180, R_mq2 = 1 if q_m < q_max else 0 (we point at it);
- R_tq1 = −q_t/180, R_tq2 = 1 if q_t < q_max else 0 (it points at us);
- R_d1 = 1 if D_min < d < D_max else 0, R_d2 = −3 outside that range, R_d3 = d / D_max.

``PAPER`` holds the four options' rewards as the paper prints them, ``CORRECTED`` with their sign quirks
fixed (docs/rules.md §6 says which and why). :data:`SHAPING` names the corrected ones for
``step_reward=`` of every env: ``duel.parallel_env(step_reward="pursuit")``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from duel.sim.observation import Q_M, Q_T, D
from duel.sim.rules import DEFAULT_RULES, Rules


def terms(obs: np.ndarray, rules: Rules = DEFAULT_RULES) -> dict[str, np.ndarray]:
    """The reward terms of rules §6 from observations (..., 13), under the game's ``rules`` (the zone)."""
    d = obs[..., D].astype(np.float64)
    q_m, q_t = np.degrees(obs[..., Q_M]), np.degrees(obs[..., Q_T])
    in_range = (rules.d_min < d) & (d < rules.d_max)
    return {
        "R_mq1": -q_m / 180.0,
        "R_mq2": (q_m < rules.q_max_deg).astype(np.float64),
        "R_tq1": -q_t / 180.0,
        "R_tq2": (q_t < rules.q_max_deg).astype(np.float64),
        "R_d1": in_range.astype(np.float64),
        "R_d2": np.where(in_range, 0.0, -3.0),
        "R_d3": d / rules.d_max,
    }


Terms = dict[str, np.ndarray]

PAPER: dict[str, Callable[[Terms], np.ndarray]] = {
    "AG": lambda t: (
        0.4 * (t["R_mq1"] + t["R_mq2"])
        - 0.4 * (t["R_tq1"] + t["R_tq2"])
        + 0.2 * (t["R_d1"] + t["R_d2"] + t["R_d3"] / 5)
    ),
    "QE": lambda t: 0.5 * (t["R_tq1"] + t["R_tq2"]) - 0.5 * (t["R_d1"] + t["R_d3"] / 5),
    "SC": lambda t: 0.4 * (t["R_mq1"] + t["R_mq2"]) - 0.2 * (t["R_tq1"] + t["R_tq2"]) + 0.4 * t["R_d3"],
    "QP": lambda t: 0.5 * (t["R_mq1"] + t["R_mq2"]) + 0.5 * (t["R_d1"] + t["R_d2"] / 5),
}
"""Rules §6's table, verbatim."""

CORRECTED: dict[str, Callable[[Terms], np.ndarray]] = {
    # AG's paper form already rewards raising q_t; its R_d3/5 term paid for drifting away, now capped at
    # D_max so the option keeps the opponent close while it slips off its nose.
    "AG": lambda t: (
        0.4 * (t["R_mq1"] + t["R_mq2"])
        - 0.4 * (t["R_tq1"] + t["R_tq2"])
        + 0.2 * (t["R_d1"] + t["R_d2"] + np.minimum(t["R_d3"], 1.0) / 5)
    ),
    # Escaping means raising q_t and leaving the zone's range: both QE terms flip sign.
    "QE": lambda t: -0.5 * (t["R_tq1"] + t["R_tq2"]) - 0.5 * t["R_d1"] + 0.1 * np.minimum(t["R_d3"], 2.0),
    # The distance term is capped: past D_max running away no longer pays.
    "SC": lambda t: (
        0.4 * (t["R_mq1"] + t["R_mq2"]) - 0.2 * (t["R_tq1"] + t["R_tq2"]) + 0.4 * np.minimum(t["R_d3"], 1.0)
    ),
    # Pursuit must not fly into the opponent's cone on the way: its cone costs what ours pays.
    "QP": lambda t: 0.5 * (t["R_mq1"] + t["R_mq2"]) + 0.5 * (t["R_d1"] + t["R_d2"] / 5) - 0.5 * t["R_tq2"],
}
"""The same with the paper's sign quirks fixed (the options' default reward set)."""

SCALE = 0.01
"""A named set's default weight: over a 2000-step game its sum stays within about ±20, so the ±1 of the
outcome still counts."""

SHAPING = {"pursuit": "QP", "escape": "QE", "advantage": "AG", "turnaround": "SC"}
"""Shaping names for ``step_reward=`` -> the option whose corrected per-step reward they are."""


class Shaping:
    """A named shaping set as a ``step_reward``: ``scale`` × the option's corrected reward of rules §6."""

    def __init__(self, name: str, scale: float = SCALE, rules: Rules = DEFAULT_RULES):
        self.name, self.scale, self.rules = name, float(scale), rules
        self.reward = CORRECTED[SHAPING[name]]

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self.scale * self.reward(terms(obs, self.rules))

    def __repr__(self) -> str:
        return f"Shaping({self.name!r}, scale={self.scale:g})"
