"""Train PPO on duel/Duel-v0 against scripted, save it, measure it, enter it in a tournament.

    .venv/bin/python examples/train_ppo.py --steps 200000 --out runs/ppo
"""

import argparse
import subprocess
import sys
import time
from pathlib import Path

import gymnasium
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env

import duel  # noqa: F401 - registers duel/Duel-v0
from duel.threads import set_threads, threads

# torch and numba on one thread unless DUEL_THREADS says more: a thread that shares a busy core waits on it at
# every step (docs/env.md, "Threads").
set_threads(threads())

parser = argparse.ArgumentParser()
parser.add_argument("--steps", type=int, default=200_000)
parser.add_argument("--out", default=time.strftime("runs/ppo-%Y%m%d-%H%M%S"), help="a new folder for this run")
parser.add_argument("--games", type=int, default=200)
args = parser.parse_args()
if Path(args.out).exists() and any(Path(args.out).iterdir()):
    # A second run into the same folder would overwrite the model while its old tournament games stand.
    print(f"train_ppo.py: error: --out {args.out}: already holds a run; give each run its own folder", file=sys.stderr)
    sys.exit(2)

env = make_vec_env(lambda: gymnasium.make("duel/Duel-v0", opponent="scripted", normalize=True), n_envs=8, seed=0)
model = PPO("MlpPolicy", env, n_steps=256, batch_size=512, seed=0, device="cpu", verbose=0)
model.learn(total_timesteps=args.steps, progress_bar=False)
model.save(f"{args.out}/ppo.zip")

me = f'sb3[path="{args.out}/ppo.zip"]'
duel_cli = [sys.executable, "-m", "duel.cli"]  # the duel command of this Python
subprocess.run([*duel_cli, "eval", "--red", me, "--blue", "scripted", "--episodes", str(args.games),
                "--seed", "2026", "--batch", "100"], check=True)
subprocess.run([*duel_cli, "tournament", "--agents", f"{me},pursuit,scripted", "--scenarios", "training",
                "--games", "2", "--out", f"{args.out}/tournament"], check=True)
