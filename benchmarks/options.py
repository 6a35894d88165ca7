"""The README's "Options" table: every shipped option against its baselines, on the same starts.

    .venv/bin/python benchmarks/options.py [--episodes 200]

For each option: its task success from its own situations (agents.train_options.task_score,
seeded starts and opponents shared by every policy), against random actions and the best
scripted opponent for that task (pursuit for QP and SC, evade for QE and AG); and the
ceiling no policy can pass: the share of episodes not lost by all three within
0.5 s of the start. Then option-QP against pursuit as red in whole
training-scenario games against scripted. Writes benchmarks/results/options.json.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import duel
from agents.option_agent import default_checkpoint
from agents.options import NAMES, OPTIONS
from agents.train_options import task_score
from duel.play import evaluate

RESULTS = Path(__file__).resolve().parent / "results" / "options.json"
BEST_SCRIPTED = {"QP": "pursuit", "SC": "pursuit", "QE": "evade", "AG": "evade"}


def cell(score: dict) -> str:
    low, high = score["ci95"]
    return f"{score['success_rate']:.1%} [{low:.1%}, {high:.1%}]"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--games", type=int, default=200, help="whole games for option-QP vs pursuit")
    args = parser.parse_args()
    results = {}
    print(f"| option | task | option | random | {'/'.join(sorted(set(BEST_SCRIPTED.values())))} | "
          "ceiling (1 - lost in 0.5 s by all three) |")
    print("|---|---|---|---|---|---|")
    for name in NAMES:
        if not default_checkpoint(name).is_file():
            print(f"| {name} | {OPTIONS[name].task} | (no checkpoint) | | | |")
            continue
        agent = duel.load_agent(f"option-{name}")
        scores = {"option": task_score(name, agent.act_batch, args.episodes),
                  "random": task_score(name, "random", args.episodes),
                  BEST_SCRIPTED[name]: task_score(name, BEST_SCRIPTED[name], args.episodes)}
        # Episodes every policy failed within 0.5 s were lost at the start: no policy reaches them.
        forced = set.intersection(*(set(score["quick_failures"]) for score in scores.values()))
        scores["ceiling"] = 1.0 - len(forced) / args.episodes
        results[name] = scores
        print(f"| {name} | {OPTIONS[name].task} | {cell(scores['option'])} | {cell(scores['random'])} | "
              f"{BEST_SCRIPTED[name]} {cell(scores[BEST_SCRIPTED[name]])} | {scores['ceiling']:.1%} |", flush=True)
    if default_checkpoint("QP").is_file():
        for red in ("option-QP", "pursuit"):
            result = evaluate(red, "scripted", "training", episodes=args.games, seed=0, workers=2)
            results[f"{red} vs scripted"] = result.as_dict()
            low, high = result.ci95
            print(f"{red} (red) vs scripted, training, {args.games} games: captures {result.success_rate:.1%} "
                  f"[{low:.1%}, {high:.1%}]  {dict((k, v) for k, v in result.outcomes.items() if v)}")
    RESULTS.write_text(json.dumps(results, indent=1) + "\n")


if __name__ == "__main__":
    main()
