"""The README's tournament figures: games/s with 1 and 2 workers, and the Ray backend's overhead.

    .venv/bin/python benchmarks/tournament.py [--games 4] [--repeats 3]

The same tournament (the scripted opponents on the paper's three scenarios) is
played into fresh folders with the local backend at 1 and 2 workers and with
Ray (a local instance, 2 CPUs); medians of ``repeats`` runs, all in one
process, after checking that every backend wrote the same results.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

from duel.arena.tournament import Tournament, run

AGENTS = ("pursuit", "scripted", "evade", "random")
SCENARIOS = ("training", "active_capture", "pursued")


def timed(tournament: Tournament, **how) -> tuple[float, list[dict]]:
    with tempfile.TemporaryDirectory() as out:
        started = time.perf_counter()
        results = run(tournament, Path(out), **how)
        return time.perf_counter() - started, results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--games", type=int, default=4)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    tournament = Tournament(AGENTS, SCENARIOS, args.games, seed=0)
    games = len(tournament.schedule())
    import ray

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    setups = {"local, 1 worker": {"workers": 1}, "local, 2 workers": {"workers": 2}, "ray, 2 CPUs": {"backend": "ray"}}
    times, reference = {name: [] for name in setups}, None
    for _ in range(args.repeats):
        for name, how in setups.items():
            seconds, results = timed(tournament, **how)
            times[name].append(seconds)
            lines = sorted(json.dumps(r, sort_keys=True) for r in results)
            assert reference is None or lines == reference, f"{name} gave other results"
            reference = lines
    median = {name: statistics.median(t) for name, t in times.items()}
    for name, seconds in median.items():
        print(
            f"{name:<17} {games / seconds:6.2f} games/s  ({games} games in {seconds:.1f} s, median of {args.repeats})"
        )
    print(
        f"2 workers / 1 worker: {median['local, 1 worker'] / median['local, 2 workers']:.2f}x   "
        f"ray / local (2 each): {median['ray, 2 CPUs'] / median['local, 2 workers']:.2f}x the time"
    )


if __name__ == "__main__":
    main()
