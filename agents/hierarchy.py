"""Options flown one at a time, as the PG-option upper layer flies them (SPEC §7–§8).

:class:`Hierarchy` runs one option until it succeeds, fails or has run 500
steps, checked every step (the paper's "delay selection"), and only then asks
its chooser for the next one. The chooser sees the eq. 8 13-vector. The
``rule_option`` plug-in is the hierarchy with the expert rules as chooser: the
option whose situation we are in (SPEC §6).
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from agents.option_agent import OptionPolicy, default_checkpoint, load_policy
from agents.options import NAMES, OPTION_STEPS, OPTIONS, side_index, situation

Chooser = Callable[[np.ndarray], int]
"""The eq. 8 13-vector -> the index (into NAMES) of the option to run next."""


class Hierarchy:
    """One option at a time; the agent's ``option`` names the one running (for the recorder)."""

    def __init__(self, choose: Chooser, checkpoints: dict[str, str] | None = None):
        checkpoints = checkpoints or {}
        self.choose = choose
        self.policies: list[OptionPolicy] = [load_policy(str(checkpoints.get(n) or default_checkpoint(n))) for n in NAMES]
        self.reset(None, None)

    def reset(self, side, seed) -> None:
        self.running: int | None = None
        self.steps = 0
        self.side = side_index(side)

    @property
    def option(self) -> str | None:
        return None if self.running is None else NAMES[self.running]

    def ended(self, obs: np.ndarray) -> bool:
        """Whether the running option has terminated (SPEC §7) at this observation."""
        if self.running is None or self.steps >= OPTION_STEPS:
            return True
        option, batch = OPTIONS[NAMES[self.running]], obs[None]
        return bool(option.success(batch, np.zeros(1, dtype=bool))[0] or option.failure(batch)[0])

    def act(self, obs, info):
        obs = np.asarray(obs)
        if self.ended(obs):
            self.running, self.steps = int(self.choose(obs)), 0
        self.steps += 1
        return self.policies[self.running](obs[None], info, self.side)[0]


class RuleOption(Hierarchy):
    """The expert rules alone: each new option is the one whose situation we are in (SPEC §6)."""

    def __init__(self, **checkpoints: str):
        super().__init__(lambda obs: int(situation(obs)), checkpoints)
