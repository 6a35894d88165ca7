"""How trainers measure what they learnt, on starts training never meets (seeded from :data:`EVAL_SEED`): an
option's task success (:func:`task_score`), a chooser's greedy games (:func:`greedy_score`), and the summary of
a table of cells (:func:`summary`)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from duel_agents.envs.option_env import OptionGames
from duel_agents.options import NAMES, Controller
from duel_agents.policies.option_agent import default_checkpoint, option_file

from duel.arena.evaluate import evaluate, wilson
from duel.errors import DuelError
from duel.plugins import BatchPlayer

EVAL_SEED = 10_000
"""Evaluation starts are never training starts (training seeds are small, or drawn)."""
QUICK_STEPS = 5


def plugin_policy(spec: str, n: int, seed: int) -> Controller:
    player = BatchPlayer(spec, "red", n)
    player.reset([seed + i for i in range(n)])
    return player.act


def play_task(
    option: str, policy: Controller | str, episodes: int = 200, seed: int = EVAL_SEED, opponent: str = "scripted"
) -> dict[str, np.ndarray]:
    """Fly ``episodes`` seeded starts of the option's task once each; per episode, how it went.

    ``policy`` is a batched controller (an :class:`~duel_agents.policies.option_agent.OptionPolicy`)
    or a plug-in name (the baselines): either flies the actions it returns. Every
    policy played with the same seed meets the same starts and opponents.
    Returns arrays over the episodes: ``start_obs`` (the option observation at
    the start), ``success``, ``failure``, ``steps`` (when it ended) and the
    game's ``outcome`` code on that step.
    """
    games = OptionGames(option, episodes, opponent, "paper", seed=seed)
    if isinstance(policy, str):
        policy = plugin_policy(policy, episodes, seed)
    start_obs = games.reset()
    done = np.zeros(episodes, dtype=bool)
    played = {
        "success": np.zeros(episodes, dtype=bool),
        "failure": np.zeros(episodes, dtype=bool),
        "steps": np.zeros(episodes, dtype=int),
        "outcome": np.zeros(episodes, dtype=int),
    }
    step = 0
    while not done.all():
        _, _, terminated, truncated, ends = games.step(policy(games.obs[:, 0], games.info))
        step += 1
        first = (terminated | truncated) & ~done
        for key in ("success", "failure", "outcome"):
            played[key][first] = ends[key][first]
        played["steps"][first] = step
        done |= first
    return {"start_obs": start_obs, **played}


def task_score(
    option: str, policy: Controller | str, episodes: int = 200, seed: int = EVAL_SEED, opponent: str = "scripted"
) -> dict:
    """The option's task success over ``episodes`` seeded starts in its own situation (:func:`play_task`).

    Returns ``success_rate``, ``ci95`` (Wilson), ``episodes``, ``successes``,
    and ``quick_failures``: the episodes (indices) that failed within
    :data:`QUICK_STEPS` steps, too soon for any policy to have changed them
    (an opponent turns its nose 10 degrees a step).
    """
    played = play_task(option, policy, episodes, seed, opponent)
    success = played["success"]
    quick = played["failure"] & (played["steps"] <= QUICK_STEPS)
    return {
        "success_rate": float(success.mean()),
        "ci95": list(wilson(int(success.sum()), episodes)),
        "episodes": episodes,
        "successes": int(success.sum()),
        "quick_failures": np.flatnonzero(quick).tolist(),
    }


def summary(cells: dict[str, dict]) -> dict:
    """A table of cells, each with its ``score``: their mean ``score``, the ``worst`` cell and its score, and
    ``worst_then_mean`` (the worst, ties broken by the mean: a controller is as good as its worst opponent)."""
    worst = min(cells, key=lambda k: cells[k]["score"])
    mean = float(np.mean([c["score"] for c in cells.values()]))
    return {
        "score": mean,
        "worst": worst,
        "worst_score": cells[worst]["score"],
        "worst_then_mean": cells[worst]["score"] + 1e-3 * mean,
        "cells": cells,
    }


def option_paths(options: str | Path | None) -> list[str]:
    """The four option checkpoints a chooser chooses among: ``options/XX/best.json`` (or ``policy.json``) for a
    folder, the shipped ones by default."""
    if not options:
        return [str(default_checkpoint(name)) for name in NAMES]
    paths = [option_file(Path(options) / name) for name in NAMES]
    missing = [str(p) for p in paths if not p.is_file()]
    if missing:
        raise DuelError(f"{options}: no option checkpoints at {', '.join(missing)}")
    return [str(p) for p in paths]


def greedy_score(
    folder: Path, opponents: list[str], scenario: str, games: int, plugin: str = "pg_option", held: tuple[str, ...] = ()
) -> dict:
    """The chooser in ``folder`` flown greedily by ``plugin``: red's success over ``games`` seeded games per
    opponent and scenario (of a comma-separated mix), and their means.

    ``success_rate`` counts captures, except against the ``held`` opponents (those no red can beat), where a
    draw counts half: there the best reachable is holding them.
    """
    me, per_opponent = f"{plugin}[checkpoint={json.dumps(str(folder))}]", {}
    for spec in opponents:
        for name in scenario.split(","):
            result = evaluate(me, spec, name, games, seed=EVAL_SEED, batch=min(games, 100))
            key = spec if "," not in scenario else f"{spec} on {name}"
            score = result.score("red")
            per_opponent[key] = {
                "success_rate": score if spec in held else result.success_rate,
                "score": score,
                "outcomes": result.outcomes,
            }
    return {
        "success_rate": float(np.mean([v["success_rate"] for v in per_opponent.values()])),
        "score": float(np.mean([v["score"] for v in per_opponent.values()])),
        "per_opponent": per_opponent,
        "games": games,
        "seed": EVAL_SEED,
    }
