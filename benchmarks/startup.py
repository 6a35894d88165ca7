"""How long the commands that play no game take to start and finish: `python benchmarks/startup.py`.

Medians over repeats, each a fresh `duel` process, quiet and then beside a process that keeps the
other core busy. The target (issue 22): 0.5 s for each. Writes benchmarks/results/startup.json.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RESULTS = Path(__file__).parent / "results" / "startup.json"
COMMANDS = (["--help"], ["scenarios"], ["agents"], ["standings", "OUT"], ["train", "ppo", "--help"])
TARGETED = 4
"""The first four have the target; a trainer's help lists its settings, which live beside torch."""


DUEL = str(Path(sys.executable).with_name("duel"))  # this environment's command


def seconds(argv: list[str], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        subprocess.run([DUEL, *argv], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    out = Path(tempfile.mkdtemp())
    subprocess.run(
        [DUEL, "tournament", "--agents", "hold,random", "--games", "5", "--out", str(out)],
        stdout=subprocess.DEVNULL,
        check=True,
    )  # a results folder for `standings`
    rows = []
    for loaded in (False, True):
        busy = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if loaded else None
        try:
            for command in COMMANDS:
                argv = [str(out) if word == "OUT" else word for word in command]
                shown = "duel " + " ".join("DIR" if word == "OUT" else word for word in command)
                rows.append({"command": shown, "loaded": loaded, "median_s": round(seconds(argv, args.repeats), 3)})
                target = "target 0.5 s" if COMMANDS.index(command) < TARGETED else "imports torch: no target"
                print(
                    f"{shown:<28} {'loaded' if loaded else 'quiet':<7} {rows[-1]['median_s']:.2f} s ({target})",
                    flush=True,
                )
        finally:
            if busy is not None:
                busy.kill()
    RESULTS.write_text(json.dumps({"repeats": args.repeats, "rows": rows}, indent=2) + "\n")


if __name__ == "__main__":
    main()
