"""Can red capture `scripted` in the training scene at all? Counts the steps where red holds
blue in its threat zone while blue does not hold red.

    .venv/bin/python benchmarks/training_scene.py [--games 20] [--reds pursuit,random,...]

If there are none, red's capture timer can never run ahead of blue's, and the
best red can reach by capturing is a mutual capture. Also prints blue's
largest off-nose angle to red while red is within capture range.
"""

from __future__ import annotations

import argparse
import math

import duel
from duel.play import agent_seed
from duel.plugins import Player

D, Q_M = 10, 11


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--games", type=int, default=20)
    parser.add_argument("--reds", default="pursuit,random,evade,option-QP,rule_option")
    args = parser.parse_args()
    rules = duel.load_scenario("training").game_rules()
    print("| red | games | steps | red-only zone steps | blue's largest q_m in range (deg) |")
    print("|---|---|---|---|---|")
    for red in args.reds.split(","):
        env = duel.parallel_env("training")
        steps = only_red = 0
        worst = 0.0
        for seed in range(args.games):
            players = (Player(red, "red"), Player("scripted", "blue"))
            for player in players:
                player.reset(agent_seed(seed, player.side))
            obs, infos = env.reset(seed=seed)
            step = 0
            while env.agents:
                step += 1
                obs, _, _, _, infos = env.step({p.side: p.act(obs[p.side], infos[p.side], step) for p in players})
                in_range = rules.d_min < obs["red"][D] < rules.d_max
                red_zone = in_range and obs["red"][Q_M] < rules.q_max
                blue_zone = in_range and obs["blue"][Q_M] < rules.q_max
                steps += 1
                only_red += red_zone and not blue_zone
                if in_range:
                    worst = max(worst, math.degrees(obs["blue"][Q_M]))
        print(f"| {red} | {args.games} | {steps} | {only_red} | {worst:.1f} |", flush=True)


if __name__ == "__main__":
    main()
