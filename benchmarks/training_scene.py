"""Can red capture `scripted` in the training scene at all? Counts the steps where red holds
blue in its threat zone while blue does not hold red.

    .venv/bin/python benchmarks/training_scene.py [--games 20] [--reds pursuit,random,...]

If there are none, red's capture timer can never run ahead of blue's, and the
best red can reach by capturing is a mutual capture. Also prints blue's
largest off-nose angle to red while red is within capture range.
"""

from __future__ import annotations

import argparse

import numpy as np

import duel
from duel.play import play_game


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--games", type=int, default=20)
    parser.add_argument("--reds", default="pursuit,random,evade,option-QP,rule_option")
    args = parser.parse_args()
    rules = duel.load_scenario("training").game_rules()
    print("| red | games | steps | red-only zone steps | blue's largest q_m in range (deg) |")
    print("|---|---|---|---|---|")
    for red in args.reds.split(","):
        steps = only_red = 0
        worst = 0.0
        for seed in range(args.games):
            game = play_game(red, "scripted", "training", seed, record=True).trace.arrays()
            d, q = game["d"][1:], game["q"][1:]  # after each step; row 0 is the start
            in_range = (rules.d_min < d) & (d < rules.d_max)
            red_zone, blue_zone = in_range & (q[:, 0] < rules.q_max), in_range & (q[:, 1] < rules.q_max)
            steps += len(d)
            only_red += int((red_zone & ~blue_zone).sum())
            worst = max(worst, float(np.degrees(q[in_range, 1]).max(initial=0.0)))
        print(f"| {red} | {args.games} | {steps} | {only_red} | {worst:.1f} |", flush=True)


if __name__ == "__main__":
    main()
