"""The README's "Options" table: every shipped option against its baselines, on the same starts.

    .venv/bin/python benchmarks/options.py [--episodes 200] [--opponent scripted]

For each option: its task success from its own situations (duel_agents.train.scores.task_score,
seeded starts and opponents shared by every policy), against random actions and the best
scripted opponent for that task (pursuit for QP and SC, evade for QE and AG); and the
ceiling no policy can pass: the share of episodes not lost within 0.5 s of the start by
all three and by every constant bang-bang control (each of the 27 with every control at
-1, 0 or 1). Then option-QP against pursuit as red in whole training-scenario games
against scripted. Writes benchmarks/results/options.json.
"""

from __future__ import annotations

import argparse
import itertools
import json
from pathlib import Path

import numpy as np
from duel_agents.envs.option_env import OptionGames
from duel_agents.options import NAMES, OPTIONS
from duel_agents.policies.option_agent import default_checkpoint
from duel_agents.train.scores import EVAL_SEED, QUICK_STEPS, task_score

import duel
from duel.arena.evaluate import evaluate

RESULTS = Path(__file__).resolve().parent / "results" / "options.json"
BEST_SCRIPTED = {"QP": "pursuit", "SC": "pursuit", "QE": "evade", "AG": "evade"}


def lost_under_every_bang_bang_control(name: str, episodes: int, opponent: str) -> set[int]:
    """The episodes (of task_score's starts) that fail within QUICK_STEPS whichever constant
    control red holds, each of the 27 with every control at -1, 0 or 1."""
    lost = np.ones(episodes, dtype=bool)
    for control in itertools.product((-1.0, 0.0, 1.0), repeat=3):
        games = OptionGames(name, episodes, opponent, "paper", seed=EVAL_SEED)
        games.reset()
        failed, over = np.zeros(episodes, dtype=bool), np.zeros(episodes, dtype=bool)
        for _ in range(QUICK_STEPS):
            _, _, terminated, truncated, ends = games.step(np.tile(control, (episodes, 1)))
            failed |= ends["failure"] & ~over
            over |= terminated | truncated
        lost &= failed
    return set(np.flatnonzero(lost).tolist())


def cell(score: dict) -> str:
    low, high = score["ci95"]
    return f"{score['success_rate']:.1%} [{low:.1%}, {high:.1%}]"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--games", type=int, default=200, help="whole games for option-QP vs pursuit (0: none)")
    parser.add_argument("--opponent", default="scripted", help="blue in every task episode")
    parser.add_argument("--results", default=RESULTS.name, help="file name in benchmarks/results/")
    args = parser.parse_args()
    results = {}
    print(
        f"| option | task | option | random | {'/'.join(sorted(set(BEST_SCRIPTED.values())))} | "
        "ceiling (1 - lost in 0.5 s by all three and every bang-bang control) |"
    )
    print("|---|---|---|---|---|---|")
    for name in NAMES:
        if not default_checkpoint(name).is_file():
            print(f"| {name} | {OPTIONS[name].task} | (no checkpoint) | | | |")
            continue
        agent = duel.load_agent(f"option-{name}")
        scores = {
            policy: task_score(name, flyer, args.episodes, opponent=args.opponent)
            for policy, flyer in (
                ("option", agent.act_batch),
                ("random", "random"),
                (BEST_SCRIPTED[name], BEST_SCRIPTED[name]),
            )
        }
        # Episodes every policy and every constant control failed within 0.5 s were lost at the start.
        forced = set.intersection(
            *(set(score["quick_failures"]) for score in scores.values()),
            lost_under_every_bang_bang_control(name, args.episodes, args.opponent),
        )
        scores["ceiling"] = 1.0 - len(forced) / args.episodes
        results[name] = scores
        print(
            f"| {name} | {OPTIONS[name].task} | {cell(scores['option'])} | {cell(scores['random'])} | "
            f"{BEST_SCRIPTED[name]} {cell(scores[BEST_SCRIPTED[name]])} | {scores['ceiling']:.1%} |",
            flush=True,
        )
    if default_checkpoint("QP").is_file() and args.games:
        for red in ("option-QP", "pursuit"):
            result = evaluate(red, "scripted", "training", episodes=args.games, seed=0, workers=2)
            results[f"{red} vs scripted"] = result.as_dict()
            low, high = result.ci95
            print(
                f"{red} (red) vs scripted, training, {args.games} games: captures {result.success_rate:.1%} "
                f"[{low:.1%}, {high:.1%}]  { {k: v for k, v in result.outcomes.items() if v} }"
            )
    (RESULTS.parent / args.results).write_text(json.dumps(results, indent=1) + "\n")


if __name__ == "__main__":
    main()
