"""The "PG-option" results: the paper preset's pg_option (``pg_option_paper``) against its baselines, on seeds
no training used.

    .venv/bin/python benchmarks/pg_option.py [--games 500] [--reds ...] [--blues ...]

1. The table: red success (captures / games, Wilson 95%) for every red against
   every blue on the paper's three scenarios, the same seeded games for every red
   (the starts of ``duel eval --seed 2026``).
2. McNemar's exact test on the same 1,000 training-scene starts against
   ``scripted``: pg_option against the best of the other reds there.
3. A colour-swapped match of pg_option (``--match-agent``) against pursuit on each
   scenario: each start played with it red and then blue; its score (wins + draws/2).
4. The option sequence of one recorded game per scenario (seed 0), beside the
   paper's (Figures 9-11).

Writes benchmarks/results/pg_option.json; ``--only`` runs some parts.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from scipy.stats import binomtest

from duel.arena.evaluate import play_batch
from duel.arena.play import play_game
from duel.sim.rules import Outcome
from duel.sim.seeds import game_seeds

RESULTS = Path(__file__).resolve().parent / "results" / "pg_option.json"
SCENARIOS = ("training", "active_capture", "pursued")
PAPER = "pg_option_paper"
"""The paper preset's controller, which these results measure (``pg_option`` until the league retraining)."""
REDS = (PAPER, "rule_option", "egreedy_option", "flat_sac", "option-QP", "pursuit")
BLUES = ("scripted", "pursuit", "evade")
SEED = 2026
PAPER_SEQUENCES = {
    "training": "SC -> QP (~220), capture",
    "active_capture": "QP -> SC (~200) -> QP (~830), capture",
    "pursued": "SC -> AG (~220) -> QP (~1100), capture",
}


def wilson(successes: int, games: int) -> list[float]:
    interval = binomtest(successes, games).proportion_ci(0.95, method="wilson")
    return [float(interval.low), float(interval.high)]


def outcomes(red: str, blue: str, scenario: str, games: int, seed: int = SEED) -> list[str]:
    return [r.outcome for r in play_batch(red, blue, scenario, game_seeds(seed, games), parallel=100)]


def table(reds, blues, games: int, scenarios=SCENARIOS) -> list[dict]:
    rows = []
    for scenario in scenarios:
        for blue in blues:
            for red in reds:
                started = time.perf_counter()
                played = outcomes(red, blue, scenario, games)
                captures = played.count("red_capture")
                rows.append(
                    {
                        "red": red,
                        "blue": blue,
                        "scenario": scenario,
                        "games": games,
                        "success_rate": captures / games,
                        "ci95": wilson(captures, games),
                        "outcomes": {o: played.count(o) for o in sorted(set(played))},
                        "wall_time_s": round(time.perf_counter() - started, 1),
                    }
                )
                low, high = rows[-1]["ci95"]
                print(
                    f"| {scenario} | {blue} | {red} | {captures / games:.1%} [{low:.1%}, {high:.1%}] | "
                    f"{rows[-1]['outcomes']} |",
                    flush=True,
                )
    return rows


def mcnemar(reds, games: int = 1000) -> dict:
    captured = {
        red: np.array(outcomes(red, "scripted", "training", games, seed=SEED + 1)) == "red_capture" for red in reds
    }
    best = max((r for r in reds if r != PAPER), key=lambda r: captured[r].sum())
    ours, theirs = captured[PAPER], captured[best]
    only_ours, only_theirs = int((ours & ~theirs).sum()), int((~ours & theirs).sum())
    p = binomtest(only_ours, only_ours + only_theirs).pvalue if only_ours + only_theirs else 1.0
    result = {
        "games": games,
        "seed": SEED + 1,
        "best_baseline": best,
        "success": {r: float(captured[r].mean()) for r in reds},
        "pg_option_only": only_ours,
        "baseline_only": only_theirs,
        "p_value": float(p),
    }
    print(
        f"McNemar on {games} training starts vs scripted: pg_option {ours.mean():.1%}, {best} {theirs.mean():.1%}, "
        f"won by pg_option only {only_ours}, by {best} only {only_theirs}, exact p = {p:.2g}",
        flush=True,
    )
    return result


def colour_swapped(agent: str = PAPER, opponent: str = "pursuit", starts: int = 100) -> list[dict]:
    rows = []
    for scenario in SCENARIOS:
        as_red = outcomes(agent, opponent, scenario, starts, seed=SEED + 2)
        as_blue = outcomes(opponent, agent, scenario, starts, seed=SEED + 2)
        wins = sum(Outcome[o.upper()].winner == "red" for o in as_red) + sum(
            Outcome[o.upper()].winner == "blue" for o in as_blue
        )
        losses = sum(Outcome[o.upper()].winner == "blue" for o in as_red) + sum(
            Outcome[o.upper()].winner == "red" for o in as_blue
        )
        games = 2 * starts
        draws = games - wins - losses
        rows.append(
            {
                "agent": agent,
                "scenario": scenario,
                "opponent": opponent,
                "games": games,
                "wins": wins,
                "draws": draws,
                "losses": losses,
                "score": (wins + draws / 2) / games,
                "as_red": {o: as_red.count(o) for o in sorted(set(as_red))},
                "as_blue": {o: as_blue.count(o) for o in sorted(set(as_blue))},
            }
        )
        print(
            f"{agent} vs {opponent} on {scenario}, {games} games colour-swapped: {wins} W {draws} D {losses} L, "
            f"score {rows[-1]['score']:.1%}",
            flush=True,
        )
    return rows


def option_sequence(options: list) -> list[list]:
    """[option, first step] for each run of the same option."""
    runs = []
    for step, option in enumerate(options):
        if option is not None and (not runs or runs[-1][0] != option):
            runs.append([option, step])
    return runs


def sequences() -> list[dict]:
    rows = []
    for scenario in SCENARIOS:
        result = play_game(PAPER, "scripted", scenario, seed=0, record=True)
        runs = option_sequence(result.trace.options["red"])
        shown = " -> ".join(f"{o} ({s})" for o, s in runs[:12]) + (" ..." if len(runs) > 12 else "")
        rows.append(
            {
                "scenario": scenario,
                "outcome": result.outcome,
                "steps": result.steps,
                "switches": len(runs) - 1,
                "sequence": runs,
                "paper": PAPER_SEQUENCES[scenario],
            }
        )
        print(
            f"{scenario}: {result.outcome} at step {result.steps}, {len(runs) - 1} switches: {shown}; "
            f"paper: {PAPER_SEQUENCES[scenario]}",
            flush=True,
        )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--games", type=int, default=500, help="games per cell of the table")
    parser.add_argument("--reds", default=",".join(REDS))
    parser.add_argument("--blues", default=",".join(BLUES))
    parser.add_argument("--scenarios", default=",".join(SCENARIOS), help="the table's scenarios")
    parser.add_argument("--only", default="table,mcnemar,match,sequences")
    parser.add_argument("--match-agent", default=PAPER, help="who plays the colour-swapped match against pursuit")
    parser.add_argument("--results", default=RESULTS.name, help="file name in benchmarks/results/")
    args = parser.parse_args()
    reds, blues, parts = args.reds.split(","), args.blues.split(","), args.only.split(",")
    path = RESULTS.with_name(args.results)
    results = json.loads(path.read_text()) if path.is_file() else {}
    started = time.perf_counter()
    if "table" in parts:
        results["table"] = table(reds, blues, args.games, args.scenarios.split(","))
    if "mcnemar" in parts:
        results["mcnemar"] = mcnemar(reds)
    if "match" in parts:
        results["match"] = colour_swapped(args.match_agent)
    if "sequences" in parts:
        results["sequences"] = sequences()
    results["wall_time_s"] = round(time.perf_counter() - started, 1)
    results["command"] = "python benchmarks/pg_option.py " + " ".join(f"--{k} {v}" for k, v in vars(args).items())
    path.write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
