"""PPO's end-to-end speed on the batch core (rollout + updates), the issue's target >= 100k env steps/s.

    .venv/bin/python benchmarks/ppo.py [--steps 3000000] [--threads 1]

Trains the ``fast`` preset (1,024 games against scripted and pursuit on the
open and paper starts) for ``--steps`` env steps into a temporary folder and
prints the training speed, measured before the one evaluation at the end;
``--loaded`` runs it beside a second process stepping a batch env on the other
core. Not a test: nothing here fails.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from duel_agents.train.ppo import train
from run import Load  # the benchmarks share their load, found on the path above


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3_145_728)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--loaded", action="store_true")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as out, Load() if args.loaded else contextlib.nullcontext():
        record = train(
            "fast",
            0,
            Path(out) / "ppo",
            progress=False,
            steps=args.steps,
            eval_every=args.steps,
            eval_games=10,
            eval_scenarios="training",
            eval_opponents="pursuit",
            threads=args.threads,
        )
    speed = record["evaluations"][-1]["training_steps_per_s"]
    print(
        f"PPO flat, {args.steps:,} env steps, {args.threads} thread(s), {'loaded' if args.loaded else 'quiet'}: "
        f"{speed:,.0f} env steps/s end to end   target 100,000: {speed / 1e5:.2f}x"
    )


if __name__ == "__main__":
    main()
