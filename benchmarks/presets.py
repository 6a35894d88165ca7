"""The README's preset comparison: `paper` and `fast` on the same env-step budget, for every option.

    .venv/bin/python benchmarks/presets.py [--steps 15000] [--eval-every 5000] [--out runs/presets]
        [--options AG,QE,SC,QP] [--seeds 0] [--fast-steps N] [--results presets.json]

Runs ``duel train option X --preset P`` for the four options and both presets,
two at a time with one thread each (this machine has two cores), so every run
meets the same CPU conditions; then prints, per option and preset, the task
success at each evaluation (100 episodes) and the wall time, and writes them
to benchmarks/results/presets.json. ``--fast-steps`` gives the fast preset
another budget (e.g. the env steps it runs in the paper preset's wall time).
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
RESULTS = Path(__file__).resolve().parent / "results"


def run(option: str, preset: str, seed: int, args) -> dict:
    out = Path(args.out) / f"{preset}_{option}_seed{seed}"
    steps = args.fast_steps if preset == "fast" and args.fast_steps else args.steps
    command = [
        sys.executable,
        "-m",
        "duel.cli",
        "train",
        "option",
        option,
        "--preset",
        preset,
        "--seed",
        str(seed),
        "--out",
        str(out),
        "--steps",
        str(steps),
        "--eval-every",
        str(args.eval_every),
    ]
    subprocess.run(
        command,
        check=True,
        env={**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"},
        stdout=subprocess.DEVNULL,
    )
    return json.loads((out / "provenance.json").read_text())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=15_000)
    parser.add_argument("--eval-every", type=int, default=5_000)
    parser.add_argument("--out", default="runs/presets")
    parser.add_argument("--options", default=",".join(NAMES))
    parser.add_argument("--seeds", default="0", help="comma-separated training seeds")
    parser.add_argument("--fast-steps", type=int, help="env steps for the fast preset (default: --steps)")
    parser.add_argument("--results", default="presets.json", help="file name under benchmarks/results")
    args = parser.parse_args()
    options, seeds = args.options.split(","), [int(s) for s in args.seeds.split(",")]
    # paper runs pair up, then fast ones
    jobs = [(option, preset, seed) for preset in PRESETS for seed in seeds for option in options]
    with ThreadPoolExecutor(2) as pool:
        provenances = dict(zip(jobs, pool.map(lambda job: run(*job, args), jobs)))
    results = {}
    print("| option | preset | seed | task success at each evaluation (env steps) | gradient steps | wall time |")
    print("|---|---|---|---|---|---|")
    for option in options:
        for preset in PRESETS:
            for seed in seeds:
                p = provenances[option, preset, seed]
                results[f"{preset}_{option}_seed{seed}"] = {
                    key: p[key]
                    for key in ("command", "git_commit", "env_steps", "gradient_steps", "wall_time_s", "evaluations")
                }
                scores = " / ".join(f"{e['success_rate']:.0%} ({e['env_steps']:,})" for e in p["evaluations"])
                print(
                    f"| {option} | {preset} | {seed} | {scores} | {p['gradient_steps']:,} | {p['wall_time_s']:.0f} s |",
                    flush=True,
                )
    (RESULTS / args.results).write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
