"""How many games an SPRT match takes, against a fixed-size test of the same errors; and the pair model's
interval against the independent-games one.

    .venv/bin/python benchmarks/match.py [--workers 2] [--max-games 1000]

1. Two matches of `duel match` (elo0=0, elo1=20, alpha = beta = 0.05, fastchess's normalized model):
   `rule_option` against `option-QP` in the training scene (they differ), and `option-QP` against itself
   under a second spelling (they do not). For each: the games the SPRT took, and the games a fixed-size
   test would need for the same alpha and beta, n = ((z_alpha + z_beta) sigma / (s1 - s0))^2 pairs (in
   normalized Elo sigma cancels out of it).
2. On the sample tournament (`make demo`'s agents, 2 starts per pair and scenario, seed 0): for each pair,
   the 95% Elo interval from the colour-swapped pairs (pentanomial) beside the one from its games taken as
   independent (trinomial: wins, draws, losses).

Writes benchmarks/results/match.json.
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
import time
from pathlib import Path

from scipy.stats import norm

from duel.arena.match import play_match
from duel.arena.paired import SPRT, elo_of_score, game_points, moments, pentanomial, summary
from duel.arena.tournament import Tournament, run

RESULTS = Path(__file__).resolve().parent / "results" / "match.json"
SELF = 'option-QP[checkpoint="agents/checkpoints/QP/best.json"]'


def fixed_size_games(sprt: SPRT, counts: dict) -> int | None:
    """Games of a fixed-size one-sided test of elo0 against elo1 at the same alpha and beta:
    n = ((z_alpha + z_beta) sigma / (s1 - s0))^2 pairs. In normalized Elo the pair-score spread sigma
    cancels (s1 - s0 = (elo1 - elo0) sqrt(2) sigma ln 10 / 800); in logistic Elo it is the match's own
    (None where it is 0: every pair scored the same)."""
    z = norm.ppf(1 - sprt.alpha) + norm.ppf(1 - sprt.beta)
    if sprt.model == "normalized":
        return 2 * math.ceil((z * 800.0 / ((sprt.elo1 - sprt.elo0) * math.sqrt(2.0) * math.log(10.0))) ** 2)
    sigma = math.sqrt(moments(counts)[2])
    gap = 1.0 / (1.0 + 10.0 ** (-sprt.elo1 / 400.0)) - 1.0 / (1.0 + 10.0 ** (-sprt.elo0 / 400.0))
    return 2 * math.ceil((z * sigma / gap) ** 2) if sigma > 0 else None


def independent_interval(results: list[dict], a: str, b: str) -> list[float | None]:
    points = [game_points(r, a) for r in results if {r["red"], r["blue"]} == {a, b}]
    mean = sum(points) / len(points)
    se = math.sqrt(sum((p - mean) ** 2 for p in points) / len(points) / len(points))
    return [_finite(elo_of_score(mean - 1.959964 * se)), _finite(elo_of_score(mean + 1.959964 * se))]


def _finite(value: float) -> float | None:
    return round(value, 1) if math.isfinite(value) else None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--max-games", type=int, default=1000)
    args = parser.parse_args()
    out = {"sprt": "elo0=0,elo1=20,alpha=0.05,beta=0.05", "matches": [], "intervals": []}
    for (a, b), model in [
        (pair, model)
        for model in ("normalized", "logistic")
        for pair in (("rule_option", "option-QP"), ("option-QP", SELF))
    ]:
        sprt = SPRT(model=model)
        with tempfile.TemporaryDirectory() as folder:
            started = time.perf_counter()
            state = play_match(a, b, "training", sprt, args.max_games, folder, seed=0, workers=args.workers)
            counts = state.stats["pentanomial"]
            row = {
                "a": a,
                "b": b,
                "model": model,
                "scenario": "training",
                "decision": state.decision,
                "games": state.games,
                "llr": round(state.llr, 3),
                "elo": state.stats["elo"],
                "elo_ci95": state.stats["elo_ci95"],
                "pentanomial": counts,
                "fixed_size_games": fixed_size_games(sprt, counts),
                "wall_time_s": round(time.perf_counter() - started, 1),
            }
        out["matches"].append(row)
        print(
            f"{a} vs {b}, {model}: {row['decision']} after {row['games']} games (a fixed-size test: "
            f"{row['fixed_size_games']}), Elo {row['elo']}, {row['wall_time_s']} s",
            flush=True,
        )
    agents = ("option-QP", "pursuit", "scripted", "evade", "random")
    with tempfile.TemporaryDirectory() as folder:
        results = run(
            Tournament(agents, ("training", "active_capture", "pursued"), games=2, seed=0), folder, workers=args.workers
        )
    for i, a in enumerate(agents):
        for b in agents[i + 1 :]:
            paired = summary(pentanomial(results, a, b))
            row = {
                "a": a,
                "b": b,
                "pairs": paired["pairs"],
                "pentanomial": paired["pentanomial"],
                "sweep": paired["sweep"],
                "elo": paired["elo"],
                "pentanomial_ci95": paired["elo_ci95"],
                "independent_ci95": independent_interval(results, a, b),
            }
            out["intervals"].append(row)
            print(
                f"{a} vs {b}: Elo {row['elo']}, pairs {row['pentanomial_ci95']}, "
                f"independent games {row['independent_ci95']}",
                flush=True,
            )
    out["command"] = f"python benchmarks/match.py --workers {args.workers} --max-games {args.max_games}"
    RESULTS.write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
