"""The README's preset comparison: `paper` and `fast` on the same env-step budget, for every option.

    .venv/bin/python benchmarks/presets.py [--steps 15000] [--eval-every 5000] [--out runs/presets]

Runs ``duel train option X --preset P`` for the four options and both presets,
two at a time with one thread each (this machine has two cores), so every run
meets the same CPU conditions; then prints, per option and preset, the task
success at each evaluation (100 episodes) and the wall time, and writes them
to benchmarks/results/presets.json.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

NAMES = ("AG", "QE", "SC", "QP")
PRESETS = ("paper", "fast")
RESULTS = Path(__file__).resolve().parent / "results" / "presets.json"


def run(option: str, preset: str, args) -> dict:
    out = Path(args.out) / f"{preset}_{option}"
    command = [sys.executable, "-m", "duel.cli", "train", "option", option, "--preset", preset, "--seed", "0",
               "--out", str(out), "--steps", str(args.steps), "--eval-every", str(args.eval_every)]
    subprocess.run(command, check=True, env={**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"},
                   stdout=subprocess.DEVNULL)
    return json.loads((out / "provenance.json").read_text())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=15_000)
    parser.add_argument("--eval-every", type=int, default=5_000)
    parser.add_argument("--out", default="runs/presets")
    args = parser.parse_args()
    jobs = [(option, preset) for preset in PRESETS for option in NAMES]  # paper runs pair up, then fast ones
    with ThreadPoolExecutor(2) as pool:
        provenances = dict(zip(jobs, pool.map(lambda job: run(*job, args), jobs)))
    results = {}
    print("| option | preset | task success at " + " / ".join(f"{s:,}" for s in range(args.eval_every, args.steps + 1,
                                                                                        args.eval_every))
          + " env steps | wall time |")
    print("|---|---|---|---|")
    for option in NAMES:
        for preset in PRESETS:
            p = provenances[option, preset]
            results[f"{preset}_{option}"] = {key: p[key] for key in ("command", "git_commit", "env_steps",
                                                                     "gradient_steps", "wall_time_s", "evaluations")}
            scores = " / ".join(f"{e['success_rate']:.0%}" for e in p["evaluations"])
            print(f"| {option} | {preset} | {scores} | {p['wall_time_s']:.0f} s |", flush=True)
    RESULTS.write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
