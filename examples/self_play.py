"""Self-play by parameter sharing: one PPO policy flies red and blue at once, then meets the field.

    .venv/bin/python examples/self_play.py --steps 200000 --out runs/self_play

Both sides of every game are envs of one SB3 vector env (duel.parallel_env through SuperSuit,
duel_agents.envs.supersuit_vec), so the policy learns against itself as it improves.
"""

import argparse
import subprocess
import sys

from duel_agents.envs.supersuit_vec import sb3_vec_env
from stable_baselines3 import PPO

from duel.threads import set_threads, threads

# torch and numba on one thread unless DUEL_THREADS says more: a thread that shares a busy core waits on it at
# every step (docs/env.md, "Threads").
set_threads(threads())

parser = argparse.ArgumentParser()
parser.add_argument("--steps", type=int, default=200_000)
parser.add_argument("--out", default="runs/self_play")
args = parser.parse_args()

venv = sb3_vec_env(copies=8, scenario="training")  # 16 envs: 8 games, both sides
venv.seed(0)
model = PPO("MlpPolicy", venv, n_steps=256, batch_size=512, seed=0, device="cpu", verbose=0)
model.learn(total_timesteps=args.steps)
model.save(f"{args.out}/self_play.zip")

me = f'sb3[path="{args.out}/self_play.zip"]'
subprocess.run(
    [
        sys.executable,
        "-m",
        "duel.cli",
        "tournament",
        "--agents",
        f"{me},pursuit,scripted",
        "--scenarios",
        "training",
        "--games",
        "2",
        "--out",
        f"{args.out}/tournament",
    ],
    check=True,
)
