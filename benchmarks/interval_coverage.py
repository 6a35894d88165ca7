"""How often the 95% Elo intervals cover the true Elo difference: the pair model's (duel.arena.paired.summary) and the
Bradley–Terry bootstrap's (duel.arena.standings), on simulated two-agent matches.

    .venv/bin/python benchmarks/interval_coverage.py [--matches 10000] [--seed 0]

A match is N colour-swapped pairs (6, 20 and 100) of games between A and B, every game independent with
A winning w, drawing d, losing l, at four true differences: 0 and 100 Elo (d = 0.2), 400 (d = 0.1) and a
near-sweep, 800 Elo (A never loses: d = 2 (1 - s)). The true difference is the logistic Elo of A's expected
score s = w + d / 2; the pair model's interval is for it, the Bradley–Terry one for A's rating, half of it
(two agents, ratings centred). Each row: the fraction of the matches whose interval holds the true value,
the fraction that were sweeps (every game won), and the interval's median width.

Writes benchmarks/results/interval_coverage.json.
"""

from __future__ import annotations

import argparse
import functools
import json
import time
from pathlib import Path

import numpy as np

from duel.arena.paired import elo_of_score, summary
from duel.arena.standings import Games, bootstrap_elo

RESULTS = Path(__file__).resolve().parent / "results" / "interval_coverage.json"
PAIRS = (6, 20, 100)


def cases() -> list[tuple[float, float]]:
    """(true Elo difference, draw rate)."""
    sweep = 1.0 / (1.0 + 10.0 ** (-800.0 / 400.0))
    return [(0.0, 0.2), (100.0, 0.2), (400.0, 0.1), (800.0, 2.0 * (1.0 - sweep))]


def probabilities(elo: float, draws: float) -> np.ndarray:
    """A's (loss, draw, win) probabilities in one game."""
    score = 1.0 / (1.0 + 10.0 ** (-elo / 400.0))
    win = score - draws / 2.0
    return np.array([max(1.0 - win - draws, 0.0), draws, win])


@functools.cache
def pair_interval(record: tuple[int, ...]) -> tuple[float, float]:
    stats = summary(dict(zip(("LL", "LD", "DD", "WL", "WD", "WW"), record)))
    low, high = stats["elo_ci95"]
    return (-np.inf if low is None else low), (np.inf if high is None else high)


def bt_interval(games: np.ndarray, rng: np.random.Generator) -> tuple[float, float]:
    """A's 95% interval from its games: games[c, g] = A's half-points in game g of the pairs where A is
    red (c = 0) or blue (c = 1)."""
    red = np.r_[np.zeros(games.shape[1], dtype=np.int64), np.ones(games.shape[1], dtype=np.int64)]
    points = np.r_[games[0], 2 - games[1]]  # red's half-points
    n = len(red)
    table = Games(
        ["A", "B"],
        ["s"],
        ["timeout"],
        n,
        red,
        1 - red,
        points.astype(np.int8),
        np.zeros(n, dtype=np.int64),
        np.zeros(n, dtype=np.int64),
        np.arange(n),
    )
    low, high = np.percentile(bootstrap_elo(table, rng)[:, 0], [2.5, 97.5])
    return float(low), float(high)


def simulate(
    pairs: int, elo: float, draws: float, matches: int, rng: np.random.Generator, bradley_terry: bool = True
) -> dict:
    p = probabilities(elo, draws)
    # A's half-points (0, 1, 2) in each of its two games of each pair, red then blue
    games = rng.choice(3, size=(matches, 2, pairs), p=p)
    code = np.array([[0, 1, 3], [1, 2, 4], [3, 4, 5]])[games[:, 0], games[:, 1]]  # LL LD DD WL WD WW
    records = np.stack([(code == c).sum(axis=1) for c in range(6)], axis=1)
    truth = elo_of_score(p @ np.array([0.0, 0.5, 1.0]))
    bounds = np.array([pair_interval(tuple(int(v) for v in r)) for r in records])
    row = {
        "pairs": pairs,
        "elo": elo,
        "draws": round(draws, 4),
        "matches": matches,
        "sweeps": float((records[:, 5] == pairs).mean()),
        "pair_coverage": float(((bounds[:, 0] <= truth) & (truth <= bounds[:, 1])).mean()),
        "pair_median_width": float(np.median(bounds[:, 1] - bounds[:, 0])),
    }
    if bradley_terry:
        bt = np.array([bt_interval(g, rng) for g in games])
        row["bt_coverage"] = float(((bt[:, 0] <= truth / 2) & (truth / 2 <= bt[:, 1])).mean())
        row["bt_median_width"] = float(np.median(bt[:, 1] - bt[:, 0]))
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--matches", type=int, default=10000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    rows = []
    print(
        "| pairs | true Elo | sweeps | pair model covers | its median width | Bradley–Terry covers "
        "| its median width (A's rating) |\n|---|---|---|---|---|---|---|"
    )
    for pairs in PAIRS:
        for elo, draws in cases():
            started = time.perf_counter()
            row = simulate(pairs, elo, draws, args.matches, rng)
            row["wall_time_s"] = round(time.perf_counter() - started, 1)
            rows.append(row)
            print(
                f"| {pairs} | {elo:+.0f} | {row['sweeps']:.1%} | {row['pair_coverage']:.1%} | "
                f"{row['pair_median_width']:.0f} | {row['bt_coverage']:.1%} | {row['bt_median_width']:.0f} |",
                flush=True,
            )
    RESULTS.write_text(
        json.dumps(
            {
                "command": f"python benchmarks/interval_coverage.py --matches {args.matches} --seed {args.seed}",
                "rows": rows,
            },
            indent=2,
        )
        + "\n"
    )


if __name__ == "__main__":
    main()
