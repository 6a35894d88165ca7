"""What `duel standings` costs on large tournaments: wall time and peak memory for 10⁴, 10⁵ and 10⁶ results.

    .venv/bin/python benchmarks/standings.py [--sizes 10000,100000,1000000] [--repeats 3] [--keep DIR]

For each size, a synthetic tournament folder: `tournament.json` and `results.jsonl` in the format a real
run writes (five agents, the three paper scenarios, colour-swapped pairs on shared seeded starts, outcomes
drawn from fixed strengths, a forfeit now and then), then `duel standings` on it in a fresh process
`--repeats` times: the median wall time and the median peak resident memory (the child's ru_maxrss,
from wait4). Writes benchmarks/results/standings.json.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from itertools import combinations
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results" / "standings.json"
AGENTS = ("option-QP", "pursuit", "scripted", "evade", "random")
STRENGTH = {"option-QP": 150.0, "pursuit": 650.0, "scripted": -200.0, "evade": -230.0, "random": -370.0}
SCENARIOS = ("training", "active_capture", "pursued")
ENDINGS = {
    "red": ("red_capture", "blue_ground"),
    "blue": ("blue_capture", "red_ground"),
    None: ("timeout", "timeout", "mutual_capture", "collision", "double_ground"),
}


def _print(name: str) -> str:
    """A stand-in for duel.arena.fingerprint's 16 hex digits."""
    return hashlib.blake2b(name.encode(), digest_size=8).hexdigest()


def write_tournament(out: Path, lines: int, seed: int = 0) -> None:
    """A tournament folder of ``lines`` results (rounded down to whole rounds of every pair, scenario and
    colour)."""
    rng = np.random.default_rng(seed)
    pairs = list(combinations(AGENTS, 2))
    games = max(lines // (2 * len(pairs) * len(SCENARIOS)), 1)
    out.mkdir(parents=True, exist_ok=True)
    (out / "tournament.json").write_text(
        json.dumps(
            {
                "agents": list(AGENTS),
                "scenarios": list(SCENARIOS),
                "games": games,
                "seed": seed,
                "time_limit_s": 1.0,
                "gauntlet": None,
            },
            indent=2,
        )
        + "\n"
    )
    starts = rng.integers(0, 2**32, size=(len(SCENARIOS), games))
    with (out / "results.jsonl").open("w") as results:
        for g in range(games):
            for s, scenario in enumerate(SCENARIOS):
                for a, b in pairs:
                    for red, blue in ((a, b), (b, a)):
                        gap = (STRENGTH[red] - STRENGTH[blue]) / 400.0
                        win = 1.0 / (1.0 + 10.0**-gap)
                        draw = 0.25 * min(win, 1.0 - win) * 2.0
                        u = rng.random()
                        winner = "red" if u < win - draw / 2 else "blue" if u < 1.0 - draw / 2 else None
                        line = {
                            "red": red,
                            "blue": blue,
                            "scenario": scenario,
                            "seed": int(starts[s, g]),
                            "outcome": str(rng.choice(ENDINGS[winner])),
                            "winner": winner,
                            "steps": int(rng.integers(50, 2000)),
                            "error": None,
                            "fingerprints": {"red": _print(red), "blue": _print(blue), "scenario": _print(scenario)},
                        }
                        if rng.random() < 1e-4:
                            loser = "blue" if winner == "red" else "red"
                            line.update(
                                outcome="forfeit",
                                winner="red" if loser == "blue" else "blue",
                                steps=None,
                                error=f"{line[loser]} ({loser}): act took longer than 1 s",
                            )
                        results.write(json.dumps(line) + "\n")


def measure(out: Path) -> tuple[float, float]:
    """(wall seconds, peak resident MiB) of one `duel standings out` in a fresh process."""
    started = time.perf_counter()
    proc = subprocess.Popen(
        [sys.executable, "-m", "duel.cli", "standings", str(out)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - started
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"duel standings {out} failed: {proc.stderr.read().decode()}")
    return wall, usage.ru_maxrss / 1024.0  # Linux: KiB


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="10000,100000,1000000")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--keep", type=Path, help="write the folders here and keep them")
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as scratch:
        root = args.keep or Path(scratch)
        for size in map(int, args.sizes.split(",")):
            out = root / f"standings_{size}"
            if not (out / "results.jsonl").is_file():
                write_tournament(out, size)
            lines = sum(1 for _ in (out / "results.jsonl").open("rb"))
            runs = [measure(out) for _ in range(args.repeats)]
            row = {
                "results": lines,
                "bytes": (out / "results.jsonl").stat().st_size,
                "wall_s": [round(w, 2) for w, _ in runs],
                "peak_rss_mib": [round(m, 1) for _, m in runs],
                "median_wall_s": round(statistics.median(w for w, _ in runs), 2),
                "median_peak_rss_mib": round(statistics.median(m for _, m in runs), 1),
            }
            rows.append(row)
            print(
                f"{lines:>9,} results: {row['median_wall_s']:.2f} s, {row['median_peak_rss_mib']:.0f} MiB peak "
                f"(runs {row['wall_s']})",
                flush=True,
            )
    RESULTS.write_text(
        json.dumps(
            {"command": f"python benchmarks/standings.py --sizes {args.sizes} --repeats {args.repeats}", "rows": rows},
            indent=2,
        )
        + "\n"
    )


if __name__ == "__main__":
    main()
