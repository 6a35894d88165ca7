"""Two controllers against a pool of opponents that are not pursuit, paired on the same starts.

    .venv/bin/python benchmarks/versus_flat.py [--a pg_option] [--b flat_ppo] [--games 100] [--results FILE]

Head to head, two corrections to pure pursuit draw, so "ahead" is measured against the pool: ``scripted``,
``evade``, ``random``, ``hold`` and the example opponent ``Weave`` (examples/weave.py). A and B each play every
opponent from the same ``--games`` starts per scene (seed 2030), as red and as blue. Per scene: each one's mean
score over the pool (wins + draws / 2) and McNemar's exact test on the paired wins (the games one of the two won
and the other did not: under "no difference" each is the first's with probability 1/2). Writes
benchmarks/results/versus_flat.json (or ``--results``).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from scipy.stats import binomtest

from duel.arena.evaluate import play_batch
from duel.sim.seeds import game_seeds

RESULTS = Path(__file__).resolve().parent / "results"
ROOT = Path(__file__).resolve().parents[1]
POOL = ("scripted", "evade", "random", "hold", f"{ROOT / 'examples' / 'weave.py'}:Weave")
SCENES = ("training", "active_capture", "pursued", "open")
SEED = 2030


def points(agent: str, opponent: str, scene: str, games: int) -> np.ndarray:
    """The agent's points in each game, as red then as blue, from the same starts: (2 games,)."""
    seeds, won = game_seeds(SEED, games), []
    for colour, red, blue in (("red", agent, opponent), ("blue", opponent, agent)):
        for result in play_batch(red, blue, scene, seeds, parallel=games):
            won.append(1.0 if result.winner == colour else 0.5 if result.winner is None else 0.0)
    return np.array(won)


def compare(a: str, b: str, games: int) -> dict:
    scenes = {}
    for scene in SCENES:
        started = time.perf_counter()
        ours = np.concatenate([points(a, o, scene, games) for o in POOL])
        theirs = np.concatenate([points(b, o, scene, games) for o in POOL])
        only_a, only_b = int(((ours == 1) & (theirs < 1)).sum()), int(((theirs == 1) & (ours < 1)).sum())
        p = binomtest(only_a, only_a + only_b).pvalue if only_a + only_b else 1.0
        scenes[scene] = {
            "games": len(ours),
            a: float(ours.mean()),
            b: float(theirs.mean()),
            "won_by_a_only": only_a,
            "won_by_b_only": only_b,
            "mcnemar_p": float(p),
            "per_opponent": {
                o: {a: float(x.mean()), b: float(y.mean())}
                for o, x, y in zip(POOL, np.split(ours, len(POOL)), np.split(theirs, len(POOL)))
            },
        }
        print(
            f"{scene}: {a} {ours.mean():.3f}, {b} {theirs.mean():.3f} over {len(ours)} games; won by {a} only "
            f"{only_a}, by {b} only {only_b}, McNemar exact p = {p:.2g} ({time.perf_counter() - started:.0f} s)",
            flush=True,
        )
    return scenes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--a", default="pg_option")
    parser.add_argument("--b", default="flat_ppo")
    parser.add_argument("--games", type=int, default=100, help="starts per scene and opponent (default: 100)")
    parser.add_argument("--results")
    args = parser.parse_args()
    started = time.perf_counter()
    scenes = compare(args.a, args.b, args.games)
    result = {
        "a": args.a,
        "b": args.b,
        "pool": list(POOL),
        "seed": SEED,
        "starts": args.games,
        "scenes": scenes,
        "pool_mean": {name: float(np.mean([cell[name] for cell in scenes.values()])) for name in (args.a, args.b)},
        "wall_time_s": round(time.perf_counter() - started, 1),
    }
    print(f"mean over the pool and scenes: {json.dumps(result['pool_mean'])} ({result['wall_time_s']} s)")
    Path(args.results or RESULTS / "versus_flat.json").write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
