"""The batch step of this tree against an older commit's, in one run: `python benchmarks/batch_step.py`.

The older tree is taken from git (``git archive``) into a temporary folder and timed in a fresh
process beside a fresh process of this tree, alternately, so that the machine's load hits both alike.
Each timing is the median over repeats of ``steps`` steps of ``duel.batch_env(n)`` flying random
actions, its games ending and restarting as they do in training. The default baseline is the last
commit whose step made new arrays every step (issue 23). Writes benchmarks/results/batch_step.json.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "batch_step.json"
BASELINE = "ac6c454"
"""The last commit of the allocating step."""
SIZES = ((1, 5_000), (64, 2_000), (1024, 300))

TIMING = """
import json, statistics, sys, time
import numpy as np
import duel

n, steps, repeats = (int(a) for a in sys.argv[1:4])
env = duel.batch_env(n, "training", seed=0)
env.reset()
actions = np.random.default_rng(0).uniform(-1, 1, (8, n, 2, 3))
for k in range(50):  # compiled and warm
    env.step(actions[k % 8])
rates = []
for _ in range(repeats):
    start = time.perf_counter()
    for k in range(steps):
        env.step(actions[k % 8])
    rates.append(n * steps / (time.perf_counter() - start))
print(json.dumps(statistics.median(rates)))
"""


def rate(tree: Path, n: int, steps: int, repeats: int) -> float:
    """Median env-steps/s of ``duel.batch_env(n)`` as the sources in ``tree`` step it."""
    out = subprocess.run(
        [sys.executable, "-c", TIMING, str(n), str(steps), str(repeats)],
        cwd=tree,
        env={"PYTHONPATH": str(tree), "PATH": "/usr/bin:/bin", "DUEL_THREADS": "1"},
        capture_output=True,
        text=True,
        check=True,
    )
    return float(out.stdout.strip().splitlines()[-1])


def checkout(revision: str, into: Path) -> None:
    """The sources of ``revision`` (duel/ and what it reads) unpacked into ``into``."""
    archive = subprocess.run(["git", "archive", revision, "duel"], cwd=ROOT, capture_output=True, check=True)
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive.stdout, check=True)


def compare(baseline: str = BASELINE, repeats: int = 7, rounds: int = 3) -> list[dict] | None:
    """Old and new rates at each size, printed as they come; None (and a line saying why) without git."""
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        old_tree = Path(tmp)
        try:
            checkout(baseline, old_tree)
        except (OSError, subprocess.CalledProcessError):
            print(f"(no git history with commit {baseline} here: the old batch step is not measured)")
            return None
        for n, steps in SIZES:
            old, new = [], []
            for _ in range(rounds):
                old.append(rate(old_tree, n, steps, repeats))
                new.append(rate(ROOT, n, steps, repeats))
            row = {"n": n, "old": statistics.median(old), "new": statistics.median(new)}
            row["speedup"] = row["new"] / row["old"]
            rows.append(row)
            target = f"   target 5,000,000: {row['new'] / 5e6:.2f}x" if n == 1024 else ""
            target = "   target 1.30x" if n == 64 else target
            print(
                f"batch_env n={n:<5}: {row['old']:>10,.0f} before its buffers ({baseline}), "
                f"{row['new']:>10,.0f} now env-steps/s: {row['speedup']:.2f}x{target}"
            )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", default=BASELINE, help=f"the older commit (default {BASELINE})")
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--rounds", type=int, default=3, help="old and new timed alternately this many times")
    args = parser.parse_args()
    rows = compare(args.baseline, args.repeats, args.rounds)
    if rows is not None:
        record = {"baseline": args.baseline, "repeats": args.repeats, "rounds": args.rounds, "rows": rows}
        RESULTS.write_text(json.dumps(record, indent=2) + "\n")
        print(f"wrote {RESULTS.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
