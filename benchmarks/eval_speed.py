"""How fast `duel eval --batch 100` plays 500 games of each learned plug-in: `python benchmarks/eval_speed.py`.

Each plug-in as red against scripted on the training scenario, 500 seeded games, 100 at once, in a fresh
process as the command runs (its imports and checkpoint loading counted). The target (issue 22): pg_option
in 60 s. Then the profile of pg_option's evaluation, top functions by own time. Writes
benchmarks/results/eval_speed.json.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import pstats
import subprocess
import sys
import time
from pathlib import Path

RESULTS = Path(__file__).parent / "results" / "eval_speed.json"
LEARNED = ("pg_option", "pg_option_paper", "egreedy_option", "rule_option", "option-QP", "flat_sac", "flat_ppo")
DUEL = str(Path(sys.executable).with_name("duel"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=500)
    args = parser.parse_args()
    rows = []
    for agent in LEARNED:
        started = time.perf_counter()
        out = subprocess.run(
            [
                DUEL,
                "eval",
                "--red",
                agent,
                "--blue",
                "scripted",
                "--episodes",
                str(args.episodes),
                "--batch",
                "100",
                "--json",
            ],
            capture_output=True,
            text=True,
            check=True,
        ).stdout
        wall = time.perf_counter() - started
        result = json.loads(out)
        rows.append(
            {
                "agent": agent,
                "episodes": args.episodes,
                "wall_s": round(wall, 1),
                "games_per_s": round(args.episodes / wall, 1),
                "success_rate": result["success_rate"],
                "mean_steps": result["mean_steps"],
            }
        )
        print(
            f"{agent:<16} {wall:6.1f} s  {args.episodes / wall:6.1f} games/s  success {result['success_rate']:.1%}",
            flush=True,
        )
    from duel.arena.evaluate import evaluate

    profile = cProfile.Profile()
    profile.enable()
    evaluate("pg_option", "scripted", "training", args.episodes, 0, 1, batch=100)
    profile.disable()
    text = io.StringIO()
    pstats.Stats(profile, stream=text).sort_stats("tottime").print_stats(12)
    top = text.getvalue()
    print(top)
    RESULTS.write_text(json.dumps({"rows": rows, "pg_option_profile_top": top.splitlines()[-20:]}, indent=2) + "\n")


if __name__ == "__main__":
    main()
