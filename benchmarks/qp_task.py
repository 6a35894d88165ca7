"""Where option-QP and pursuit each win QP's task: success by the start's geometry.

    .venv/bin/python benchmarks/qp_task.py [--episodes 1000] [--seeds 10000,20000] [--checkpoint PATH] [--results NAME]

The same seeded starts and opponents (scripted) for both, one set per seed
(10000 is the set duel_agents.train.scores.task_score and the README's table use).
Per set: success rates with 95% Wilson intervals, and the starts only one of
the two wins (the paired test of McNemar on them); then, over every set
together, success by how far red starts off blue's nose (q_t at the start:
below 30 degrees is head-on, above 90 a tail chase), leaving out the starts
both lose within 0.5 s, and how each one's later failures end.
Writes benchmarks/results/qp_task.json (or --results).
"""

from __future__ import annotations

import argparse
import json
from itertools import pairwise
from pathlib import Path

import numpy as np
from duel_agents.options import Q_T
from duel_agents.policies.option_agent import default_checkpoint, load_policy
from duel_agents.train.scores import QUICK_STEPS, play_task
from scipy.stats import binomtest

from duel.sim.rules import Outcome

RESULTS = Path(__file__).resolve().parent / "results" / "qp_task.json"
ASPECT_BINS = (0, 30, 60, 90, 180)  # q_t at the start, degrees


def rate(success: np.ndarray) -> dict:
    ci = binomtest(int(success.sum()), len(success)).proportion_ci(0.95, method="wilson")
    return {
        "success_rate": float(success.mean()),
        "ci95": [float(ci.low), float(ci.high)],
        "successes": int(success.sum()),
        "episodes": len(success),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--seeds", default="10000,20000")
    parser.add_argument("--checkpoint", default=str(default_checkpoint("QP")))
    parser.add_argument("--results", default=RESULTS.name, help="file name in benchmarks/results/")
    args = parser.parse_args()
    option = load_policy(args.checkpoint)
    runs: dict[str, list[dict]] = {"option-QP": [], "pursuit": []}
    results: dict = {"checkpoint": args.checkpoint, "episodes": args.episodes, "sets": {}}
    for seed in map(int, args.seeds.split(",")):
        played = {
            name: play_task("QP", policy, args.episodes, seed)
            for name, policy in (("option-QP", option), ("pursuit", "pursuit"))
        }
        results["sets"][seed] = {name: rate(run["success"]) for name, run in played.items()}
        # Paired on the same starts: only the starts one wins and the other loses tell them apart (McNemar).
        only_option = int((played["option-QP"]["success"] & ~played["pursuit"]["success"]).sum())
        only_pursuit = int((played["pursuit"]["success"] & ~played["option-QP"]["success"]).sum())
        p_value = binomtest(only_option, only_option + only_pursuit).pvalue if only_option + only_pursuit else 1.0
        results["sets"][seed]["won_by_one_only"] = {
            "option-QP": only_option,
            "pursuit": only_pursuit,
            "mcnemar_p": float(p_value),
        }
        for name, run in played.items():
            runs[name].append(run)
            score = results["sets"][seed][name]
            print(
                f"seed {seed}: {name:9s} {score['success_rate']:.1%} [{score['ci95'][0]:.1%}, {score['ci95'][1]:.1%}]"
            )
        print(
            f"seed {seed}: won by option-QP only {only_option}, by pursuit only {only_pursuit} "
            f"(McNemar p = {p_value:.3f})"
        )
    merged = {name: {key: np.concatenate([run[key] for run in sets]) for key in sets[0]} for name, sets in runs.items()}
    lost_at_once = np.logical_and.reduce([~run["success"] & (run["steps"] <= QUICK_STEPS) for run in merged.values()])
    start_q_t = np.degrees(merged["pursuit"]["start_obs"][:, Q_T])
    print(f"\nboth lost within 0.5 s: {lost_at_once.sum()} of {len(lost_at_once)}")
    print("| q_t at the start | starts | option-QP | pursuit |\n|---|---|---|---|")
    results["by_start_q_t"] = []
    for low, high in pairwise(ASPECT_BINS):
        chosen = (start_q_t >= low) & (start_q_t < high) & ~lost_at_once
        row = {
            "q_t_deg": [low, high],
            "starts": int(chosen.sum()),
            **{name: float(run["success"][chosen].mean()) for name, run in merged.items()},
        }
        results["by_start_q_t"].append(row)
        print(f"| {low}-{high} deg | {row['starts']} | {row['option-QP']:.1%} | {row['pursuit']:.1%} |")
    results["later_failures"] = {}
    for name, run in merged.items():
        later = ~run["success"] & ~lost_at_once
        ends = {
            Outcome(code).label if code else "entered its zone": int(count)
            for code, count in zip(*np.unique(run["outcome"][later], return_counts=True))
        }
        results["later_failures"][name] = ends
        print(f"{name} later failures: {ends}")
    (RESULTS.parent / args.results).write_text(json.dumps(results, indent=1) + "\n")


if __name__ == "__main__":
    main()
