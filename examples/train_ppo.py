"""Train your own agent: Stable-Baselines3 PPO against scripted, then measure it and enter it in a tournament.

    .venv/bin/python examples/train_ppo.py --out runs/my-ppo

At the default size it captures most of scripted's games in the training scene after a few minutes on two
cores (docs/training.md, "Your own agent", has the measured figures). What makes that possible:

- 64 games at once on the batch core (duel.sb3_vec_env), so the env is never what PPO waits for;
- step_reward="pursuit": quick pursuit's per-step reward of rules §6 (docs/env.md, "Shaping"), which pays
  for pointing at the opponent and closing to the zone's range long before the first capture;
- normalize=True: observations of order one.
"""

import argparse
import subprocess
import sys
import time
from pathlib import Path

from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecMonitor

import duel
from duel.threads import set_threads, threads

# torch and numba on one thread unless DUEL_THREADS says more: a thread that shares a busy core waits on it at
# every step (docs/env.md, "Threads").
set_threads(threads())

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--steps", type=int, default=1_000_000, help="env steps of training (default: 1,000,000)")
parser.add_argument("--opponent", default="scripted", help="the plug-in to train against (default: scripted)")
parser.add_argument("--shaping", default="pursuit", help="the step_reward shaping set (default: pursuit)")
parser.add_argument("--seed", type=int, default=0)
parser.add_argument("--out", default=time.strftime("runs/ppo-%Y%m%d-%H%M%S"), help="a new folder for this run")
parser.add_argument("--games", type=int, default=500, help="seeded games of the final measure (default: 500)")
args = parser.parse_args()
out = Path(args.out)
if out.exists() and any(out.iterdir()):
    # A second run into the same folder would overwrite the model while its old tournament games stand.
    print(f"train_ppo.py: error: --out {out}: already holds a run; give each run its own folder", file=sys.stderr)
    sys.exit(2)

games = duel.sb3_vec_env(64, opponent=args.opponent, scenario="training", step_reward=args.shaping, normalize=True)
settings = {"n_steps": 64, "batch_size": 1024, "n_epochs": 5, "gamma": 0.995, "learning_rate": 3e-4}
model = PPO("MlpPolicy", VecMonitor(games), seed=args.seed, device="cpu", **settings)
started = time.perf_counter()
model.learn(total_timesteps=args.steps, progress_bar=False)
print(f"trained {args.steps:,} steps in {time.perf_counter() - started:.0f} s", flush=True)
out.mkdir(parents=True, exist_ok=True)
model.save(out / "ppo.zip")


def run_duel(*words: str) -> None:
    """The duel command of this Python."""
    subprocess.run([sys.executable, "-m", "duel.cli", *words], check=True)


me = f'sb3[path="{out}/ppo.zip"]'
run_duel(
    "eval", "--red", me, "--blue", args.opponent, "--episodes", str(args.games), "--seed", "2026", "--batch", "100"
)
tournament = ["--agents", f"ppo={me},pursuit,scripted", "--scenarios", "training", "--games", "2"]
run_duel("tournament", *tournament, "--out", str(out / "tournament"))
