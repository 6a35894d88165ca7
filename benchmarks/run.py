"""Every speed figure the README quotes, measured in one run: `make bench`.

Prints medians over repeats (the machines are shared and noisy) and the ratios
against the targets. Not a test: nothing here fails. The last table runs the
batch step on 1 and 2 threads quiet, then beside a second process stepping on
the other core (see duel/threads.py).
"""

from __future__ import annotations

import argparse
import contextlib
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import batch_step
import league_speed
import numpy as np

import duel
from duel.arena.play import play_game
from duel.io.record import write_recording


def median_rate(run, count: int, repeats: int) -> float:
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        rates.append(count / (time.perf_counter() - start))
    return statistics.median(rates)


def parallel_env_rate(steps: int, repeats: int) -> float:
    env = duel.parallel_env("training")
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, (steps, 2, 3)).astype(np.float32)

    def run():
        for a in actions:
            env.step({"red": a[0], "blue": a[1]})
            if not env.agents:
                env.reset()

    return median_rate(run, steps, repeats)


def batch_env_rate(n: int, steps: int, repeats: int, threads: int = 1) -> float:
    env = duel.batch_env(n, "training", seed=0, threads=threads)
    env.reset()
    actions = np.random.default_rng(0).uniform(-1, 1, (8, n, 2, 3))

    def run():
        for k in range(steps):
            env.step(actions[k % 8])

    return median_rate(run, n * steps, repeats)


def single_env_rate(opponent: str, steps: int, repeats: int) -> float:
    """duel/Duel-v0, one game, our side flying random actions against ``opponent``."""
    env = duel.single_agent_env(opponent, "training")
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, (steps, 3)).astype(np.float32)

    def run():
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()

    return median_rate(run, steps, repeats)


def vector_env_rate(n: int, opponent: str, steps: int, repeats: int, threads: int = 1) -> float:
    """The vector face of duel/Duel-v0 at ``n`` games against ``opponent``."""
    envs = duel.vector_env(n, opponent, "training", threads=threads)
    envs.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, (8, n, 3)).astype(np.float32)

    def run():
        for k in range(steps):
            envs.step(actions[k % 8])

    return median_rate(run, n * steps, repeats)


def game_times(repeats: int) -> tuple[float, float, float, float, float, int]:
    """Median wall and CPU time of one 2,000-step game without and with recording (CPU time counts every
    thread, Rerun's encoders too, and is what the shared machine's noise disturbs least), and the first
    recording's wall time."""
    scenario = duel.load_scenario("active_capture")
    red, blue, seed = "hold", "scripted", 0
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "game.rrd"

        def recorded():
            result = play_game(red, blue, scenario, seed, record=True)
            write_recording(path, result.trace, scenario.game_rules(), "bench", result.outcome)
            return result

        start = time.perf_counter()
        steps = recorded().steps
        first = time.perf_counter() - start
        times = {"plain": ([], []), "recorded": ([], [])}
        for _ in range(repeats):  # interleaved, so that load on the machine hits both alike
            for name, run in (("plain", lambda: play_game(red, blue, scenario, seed)), ("recorded", recorded)):
                wall, cpu = time.perf_counter(), time.process_time()
                run()
                times[name][0].append(time.perf_counter() - wall)
                times[name][1].append(time.process_time() - cpu)
    (plain_wall, plain_cpu), (rec_wall, rec_cpu) = (
        (statistics.median(w), statistics.median(c)) for w, c in times.values()
    )
    return plain_wall, rec_wall, plain_cpu, rec_cpu, first, steps


class Load:
    """A second process stepping a batch env flat out on one thread: the other core busy, as beside a
    tournament's second worker or a trainer."""

    def __enter__(self):
        code = (
            "import duel, numpy as np\n"
            "e = duel.batch_env(1024, seed=1); e.reset(); a = np.zeros((1024, 2, 3))\n"
            "while True: e.step(a)\n"
        )
        self.process = subprocess.Popen([sys.executable, "-c", code])
        time.sleep(3.0)  # its imports and compilation done: it is stepping
        return self

    def __exit__(self, *exc):
        self.process.kill()
        self.process.wait()


def threads_table(repeats: int) -> None:
    """The batch step and the vector face against scripted at n = 1,024 on 1 and 2 threads, quiet and loaded."""
    for label, load in (("quiet", contextlib.nullcontext()), ("loaded", Load())):
        with load:
            for threads in (1, 2):
                step = batch_env_rate(1024, 300, repeats, threads)
                vector = vector_env_rate(1024, "scripted", 100, repeats, threads)
                print(
                    f"{label:<6} threads={threads}: batch_env n=1024 {step:,.0f} env-steps/s; "
                    f"vector vs scripted n=1024 {vector:,.0f} env-steps/s (target 2,000,000: {vector / 2e6:.2f}x)"
                )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    r = args.repeats
    pz = parallel_env_rate(20_000, r)
    print(f"ParallelEnv (PettingZoo API, random actions): {pz:,.0f} steps/s   target 50,000: {pz / 50_000:.2f}x")
    batch_step.compare(repeats=r)  # this tree's batch step against the one before its buffers, in fresh processes
    for opponent in ("pursuit", "scripted", "evade"):  # every shipped opponent has act_batch
        single = single_env_rate(opponent, 5_000, r)
        rates = [vector_env_rate(n, opponent, steps, r) for n, steps in ((64, 300), (1024, 30))]
        print(
            f"duel/Duel-v0 against {opponent}: single {single:,.0f} steps/s ({single / pz:.2f}x ParallelEnv); "
            f"vector n=64 {rates[0]:,.0f}, n=1024 {rates[1]:,.0f} env-steps/s"
        )
    plain, recorded, plain_cpu, recorded_cpu, first, steps = game_times(max(r, 15))
    print(
        f"{steps}-step game (hold vs scripted, active_capture): {plain * 1000:.0f} ms plain, "
        f"{recorded * 1000:.0f} ms recorded: +{(recorded / plain - 1):.1%}; CPU time {plain_cpu * 1000:.0f} ms, "
        f"{recorded_cpu * 1000:.0f} ms: +{(recorded_cpu / plain_cpu - 1):.1%}   target <= +10%"
    )
    print(f"  (the first recording in a process also pays rerun's one-off start-up: {first * 1000:.0f} ms)")
    threads_table(r)
    league_speed.table(repeats=min(r, 3))  # against a hierarchy: the league's games and duel exploit's


if __name__ == "__main__":
    main()
