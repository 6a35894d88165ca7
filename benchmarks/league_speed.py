"""The league's speed and ``duel exploit``'s against a hierarchy, in env steps/s: `python benchmarks/league_speed.py`.

1. The games alone: ``--games`` games of ``training``, red flown by ``pursuit`` (standing in for the
   learner), blue by the league of the shipped members (as ``--opponent league`` flies it: each game's
   member drawn by PFSP when it starts), by ``pg_option`` (what ``duel exploit pg_option`` trains
   against) or by ``pursuit``; games restart as they end, as in training.
2. End to end: PPO by ``duel exploit``'s recipe (1,024 games, either colour) for ``--updates`` updates
   against each, rollout and updates, timed before its one evaluation.

Prints medians over ``--repeats``; the machine is shared, so its load shows in them. Not a test.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from pathlib import Path

import numpy as np
from duel_agents.train import exploit, ppo
from duel_agents.train.league import LeagueOpponents, Pool

import duel
from duel.plugins import BatchPlayer, split_agents

sys.path.insert(0, str(Path(__file__).resolve().parent))
from run import median_rate  # the benchmarks share their timing, found on the path above

MEMBERS = "scripted,pursuit,evade,rule_option,pg_option,egreedy_option,flat_ppo"
"""Seven shipped members, three of them hierarchies."""
OPPONENTS = ("league", "pg_option", "pursuit")


def games_rate(opponent: str, n: int, steps: int, repeats: int) -> float:
    env = duel.batch_env(n, "training", seed=0)
    obs, info = env.reset()
    red = BatchPlayer("pursuit", "red", n)
    if opponent == "league":
        blue = LeagueOpponents(Pool(split_agents(MEMBERS), "hard", 4, 0), "blue", n)
    else:
        blue = BatchPlayer(opponent, "blue", n)
    red.reset(list(range(n)))
    blue.reset(list(range(n)))
    actions = np.zeros((n, 2, 3))

    def run():
        nonlocal obs, info
        for _ in range(steps):
            actions[:, 0], actions[:, 1] = red.act(obs[:, 0], info), blue.act(obs[:, 1], info)
            obs, _, _, _, info = env.step(actions)
            ended = np.flatnonzero(info["outcome"])
            if ended.size:
                if isinstance(blue, LeagueOpponents):
                    blue.finished(ended, np.full(ended.size, 0.5))
                blue.reset([int(g) for g in ended], games=ended)

    run()  # compiled, loaded and warm
    return median_rate(run, n * steps, repeats)


def training_rate(opponent: str, updates: int) -> float:
    """PPO's env steps/s by ``duel exploit``'s recipe against ``opponent`` (or the league), before evaluating."""
    steps = updates * 1024 * 64
    settings = {**exploit.LEARNER, "eval_games": 2, "eval_scenarios": "training", "eval_opponents": "pursuit"}
    if opponent == "league":
        settings.update(league_members=MEMBERS, league_payoff_games=1)
    with tempfile.TemporaryDirectory() as out:
        at = Path(out) / "br"
        record = ppo.train("fast", 0, at, progress=False, steps=steps, eval_every=steps, opponent=opponent, **settings)
    return record["evaluations"][-1]["training_steps_per_s"]


def table(n: int = 1024, steps: int = 64, updates: int = 4, repeats: int = 3, opponents=OPPONENTS) -> None:
    for opponent in opponents:
        line = (
            f"against {opponent:<9}: the games alone (n={n}) {games_rate(opponent, n, steps, repeats):,.0f} env steps/s"
        )
        if updates:
            trained = statistics.median(training_rate(opponent, updates) for _ in range(repeats))
            line += f"; PPO by duel exploit's recipe {trained:,.0f} env steps/s end to end"
        print(line, flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--games", type=int, default=1024)
    parser.add_argument("--steps", type=int, default=64)
    parser.add_argument("--updates", type=int, default=4, help="0: the games alone")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--only", choices=OPPONENTS)
    args = parser.parse_args()
    table(args.games, args.steps, args.updates, args.repeats, (args.only,) if args.only else OPPONENTS)


if __name__ == "__main__":
    main()
