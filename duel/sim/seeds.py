"""How one number seeds everything random in a game: each game of a run, and each side's agent in a game.

Every face and runner draws from here, so that a game played by ``duel run``, in a tournament, in a
batched evaluation or through ``duel/Duel-v0`` with the same seed is the same game.
"""

from __future__ import annotations

import numpy as np

from duel.sim.observation import SIDES


def game_seeds(seed: int, count: int) -> list[int]:
    """The seeds of games 0..count-1 of a run seeded ``seed`` (prefix-stable)."""
    return [int(np.random.SeedSequence([seed, i]).generate_state(1)[0]) for i in range(count)]


def agent_seed(game_seed: int, side: str) -> int:
    """The seed ``side``'s agent is reset with in the game seeded ``game_seed``."""
    return int(np.random.SeedSequence([game_seed, SIDES.index(side) + 1]).generate_state(1)[0])
