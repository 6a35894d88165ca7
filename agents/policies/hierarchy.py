"""Options flown one at a time per game, as the PG-option upper layer flies them (paper §3.2, Table 1).

:class:`Hierarchy` plays any number of games at once. Each game runs one
option until it succeeds, fails or has run 500 steps, checked every step (the
paper's "delay selection", :func:`duel_agents.options.option_ends`), and only then
asks its chooser for the next one. Its per-game state is two arrays,
``running`` (the option's index, -1 before the first choice) and ``steps``
(how long it has run), so one game restarting never touches another's.

A chooser is any function ``(seen (k, 15), info) -> (k,)`` option indices: it
gets the option observation of the k games that must choose now (the eq. 8
13-vector, then the opponent's pitch and heading, built once per step and
handed to the options too) and their rows of the info. Three ship:

| plug-in | chooser |
|---|---|
| ``rule_option`` | the expert rules: the option whose situation we are in |
| ``pg_option`` | the policy-gradient selector (:mod:`duel_agents.policies.selector`) |
| ``egreedy_option`` | SMDP Q-learning over options, greedy at play time |
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from duel_agents.options import (
    NAMES,
    OBS_SIZE,
    OPTION_STEPS,
    RULES,
    WITH_FLAT,
    option_ends,
    option_observation,
    side_index,
    situation,
)
from duel_agents.policies.option_agent import OptionPolicy, default_checkpoint, load_policy

from duel.envs.batch import rows_info
from duel.sim.rules import Rules

Chooser = Callable[[np.ndarray, dict], np.ndarray]
"""(option observations (k, 15), the info of those k games) -> option indices (k,) into NAMES."""


class OptionSet:
    """The four trained options as one batched controller: every game flies the option it runs."""

    def __init__(self, checkpoints: dict[str, str] | None = None, names: tuple[str, ...] = NAMES):
        checkpoints = checkpoints or {}
        self.names = names
        self.paths = [str(checkpoints.get(n) or default_checkpoint(n)) for n in names]
        self.policies: list[OptionPolicy] = [load_policy(path) for path in self.paths]
        self.files = [file for policy in self.policies for file in policy.files]

    def fly(self, running: np.ndarray, seen: np.ndarray, obs: np.ndarray, info: dict) -> np.ndarray:
        """Actions (k, 3): game i flies option ``running[i]`` on its option observation ``seen[i]``."""
        actions = np.empty((len(running), 3))
        for index, policy in enumerate(self.policies):
            rows = np.flatnonzero(running == index)
            if rows.size:
                actions[rows] = policy.fly(seen[rows], obs[rows], rows_info(info, rows))
        return actions


class Hierarchy:
    """One option at a time per game; ``option`` names game 0's running option (for the recorder).

    After each :meth:`act_batch`, ``seen`` holds the option observations it
    built and ``decided`` the games that chose an option on that call (what the
    selector's training records).
    """

    def __init__(self, choose: Chooser, checkpoints: dict[str, str] | None = None, options: OptionSet | None = None):
        self.choose = choose
        self.options = options or OptionSet(checkpoints, WITH_FLAT if "FLAT" in (checkpoints or {}) else NAMES)
        self.files = list(self.options.files)
        """The data files it flies (:mod:`duel.arena.fingerprint`); a selector adds its own."""
        self.reset(None, None)

    def reset(self, side, seed) -> None:
        self.side = side_index(side)
        self.running = np.full(0, -1)
        self.steps = np.zeros(0, dtype=np.int64)
        self.decided = np.zeros(0, dtype=np.int64)
        self.seen = np.zeros((0, OBS_SIZE), dtype=np.float32)

    def reset_games(self, games: np.ndarray, seeds) -> None:
        """Games ``games`` restart: they choose afresh at their next step."""
        if len(self.running):
            self.running[games] = -1
            self.steps[games] = 0

    @property
    def option(self) -> str | None:
        return None if not len(self.running) or self.running[0] < 0 else self.options.names[self.running[0]]

    def ended(self, seen: np.ndarray, rules: Rules = RULES) -> np.ndarray:
        """Whether each game's running option has terminated at these observations (Table 1), judged under
        the game's ``rules``."""
        success, failure = option_ends(self.running, seen, np.zeros(len(seen), dtype=bool), rules)
        return (self.running < 0) | success | failure | (self.steps >= OPTION_STEPS)

    def act_batch(self, obs: np.ndarray, info: dict) -> np.ndarray:
        obs = np.asarray(obs)
        if len(self.running) != len(obs):  # the first step of a new batch of games
            self.running, self.steps = np.full(len(obs), -1), np.zeros(len(obs), dtype=np.int64)
        self.seen = seen = option_observation(obs, info, self.side)
        self.decided = np.flatnonzero(self.ended(seen, info.get("rules") or RULES))
        if self.decided.size:
            self.running[self.decided] = self.choose(seen[self.decided], rows_info(info, self.decided))
            self.steps[self.decided] = 0
        self.steps += 1
        return self.options.fly(self.running, seen, obs, info)

    def act(self, obs, info):
        return self.act_batch(np.asarray(obs)[None], info)[0]


def rule_chooser(seen: np.ndarray, info: dict) -> np.ndarray:
    """The expert rules: the option whose situation each game is in (paper §3.1), under the game's zone."""
    return situation(seen, info.get("rules") or RULES)


class RuleOption(Hierarchy):
    """The expert rules alone: each new option is the one whose situation we are in."""

    def __init__(self, **checkpoints: str):
        super().__init__(rule_chooser, checkpoints)
