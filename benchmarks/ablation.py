"""Does each option earn its keep? The selector retrained with each option removed in turn, scored on the same games.

    .venv/bin/python benchmarks/ablation.py [--options agents/checkpoints/joint/hierarchy] [--games 100]
        [--workers 2] [--results FILE]

For the hierarchy's options (held fixed), five selectors are trained with one recipe and seed
(``duel train selector --preset fast --options DIR --scenario training,active_capture,pursued,open
--eval-every 1600 --eval-games 100``: REINFORCE, 6,400 episodes against ``scripted``, ``pursuit`` and ``evade``): one over all
four (the control) and one ``--without`` each option. Each is then scored on the same games: against the pool of
benchmarks/versus_flat.py (``scripted``, ``evade``, ``random``, ``hold``, ``Weave``) from the same starts per scene,
as red and as blue, and colour-swapped against ``pursuit`` in the paper scenes. A removed option that costs nothing
leaves the score where the control's is. Runs go in runs/ablation/NAME (kept when done: remove one to retrain it),
two at a time, one core each. Writes benchmarks/results/ablation.json.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
from duel_agents.options import NAMES
from versus_flat import POOL, SCENES, points

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "ablation.json"
RUNS = ROOT / "runs" / "ablation"
RECIPE = ["--preset", "fast", "--seed", "0", "--scenario", "training,active_capture,pursued,open"]
RECIPE += ["--eval-every", "1600", "--eval-games", "100"]


def retrain(name: str, options: str) -> float:
    """Train the selector ``name`` (``all``, or without the option ``name``) unless done; its wall time."""
    out = RUNS / name
    if (out / "selector.json").is_file() and (out / "provenance.json").is_file():
        return json.loads((out / "provenance.json").read_text())["wall_time_s"]
    without = [] if name == "all" else ["--without", name]
    duel = Path(sys.executable).with_name("duel")  # the venv's command beside its python
    command = [str(duel), "--threads", "1", "train", "selector", *RECIPE, "--options", options]
    subprocess.run([*command, *without, "--out", str(out)], check=True, cwd=ROOT, stdout=subprocess.DEVNULL)
    return json.loads((out / "provenance.json").read_text())["wall_time_s"]


def scored(name: str, games: int) -> dict:
    agent = f'pg_option[checkpoint="{RUNS / name}"]'
    pool = {scene: float(np.concatenate([points(agent, o, scene, games) for o in POOL]).mean()) for scene in SCENES}
    held = {scene: float(points(agent, "pursuit", scene, games).mean()) for scene in SCENES[:3]}
    return {"pool": pool, "pool_mean": float(np.mean(list(pool.values()))), "pursuit": held}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--options", default=str(ROOT / "agents" / "checkpoints" / "joint" / "hierarchy"))
    parser.add_argument("--games", type=int, default=100)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--results")
    args = parser.parse_args()
    names = ["all", *NAMES]
    with ThreadPoolExecutor(args.workers) as pool:
        walls = dict(zip(names, pool.map(lambda n: retrain(n, args.options), names)))
    rows = {}
    for name in names:
        started = time.perf_counter()
        rows[name] = {"train_wall_time_s": walls[name], **scored(name, args.games)}
        print(
            f"{'without ' + name if name != 'all' else 'all four':<11} pool {rows[name]['pool_mean']:.3f} "
            f"({', '.join(f'{s} {v:.3f}' for s, v in rows[name]['pool'].items())}); pursuit "
            f"{', '.join(f'{s} {v:.3f}' for s, v in rows[name]['pursuit'].items())} "
            f"({time.perf_counter() - started:.0f} s)",
            flush=True,
        )
    result = {"options": args.options, "recipe": RECIPE, "starts": args.games, "pool": list(POOL), "runs": rows}
    Path(args.results or RESULTS).write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
