"""Can red capture `scripted` in the training scene at all? Counts the steps where red holds
blue in its threat zone while blue does not hold red.

    .venv/bin/python benchmarks/training_scene.py [--games 20] [--reds pursuit,random,...]
        [--blues "scripted,scripted[engage_range=inf]"]

If there are none, red's capture timer can never run ahead of blue's, and the
best red can reach by capturing is a mutual capture. Also prints blue's
largest off-nose angle to red while red is within capture range.
"""

from __future__ import annotations

import argparse
import itertools

import numpy as np

import duel
from duel.arena.play import play_game
from duel.plugins import split_agents
from duel.sim.rules import zone_mask


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--games", type=int, default=20)
    parser.add_argument("--reds", default="pursuit,random,evade,option-QP,rule_option")
    parser.add_argument(
        "--blues",
        default="scripted,scripted[engage_range=inf]",
        help="blue plug-ins, split on the commas outside [...]",
    )
    args = parser.parse_args()
    rules = duel.load_scenario("training").game_rules()
    print("| blue | red | games | steps | red-only zone steps | red captures | blue's largest q_m in range (deg) |")
    print("|---|---|---|---|---|---|---|")
    for blue, red in itertools.product(split_agents(args.blues), args.reds.split(",")):
        steps = only_red = captures = 0
        worst = 0.0
        for seed in range(args.games):
            result = play_game(red, blue, "training", seed, record=True)
            captures += result.outcome == "red_capture"
            game = result.trace.arrays()
            d, q = game["d"][1:], game["q"][1:]  # after each step; row 0 is the start
            in_range = (rules.d_min < d) & (d < rules.d_max)
            red_zone, blue_zone = zone_mask(q[:, 0], d, rules), zone_mask(q[:, 1], d, rules)
            steps += len(d)
            only_red += int((red_zone & ~blue_zone).sum())
            worst = max(worst, float(np.degrees(q[in_range, 1]).max(initial=0.0)))
        print(f"| {blue} | {red} | {args.games} | {steps} | {only_red} | {captures} | {worst:.1f} |", flush=True)


if __name__ == "__main__":
    main()
