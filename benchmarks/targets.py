"""A controller against the targets of a shipped pg_option, on seeds no training used.

    .venv/bin/python benchmarks/targets.py AGENT [AGENT ...] [--games 500] [--starts 100] [--results FILE]
    .venv/bin/python benchmarks/targets.py AGENT [AGENT ...] --shares-only [--results FILE]

For each AGENT (any plug-in spec):
1. red against ``scripted``: captures over ``--games`` seeded games in each of
   training, active_capture, pursued and open (the starts of ``duel eval --seed
   2026``), with Wilson 95% intervals; target >= 99% in each paper scene and
   >= 97% on open;
2. red against ``evade`` on open: captures over ``--games`` games (the same starts); target >= 95%;
3. colour-swapped against ``pursuit``: each of ``--starts`` starts per paper
   scene played with AGENT red, then blue (seed 2028); its wins, draws, losses
   and score; target <= 1% losses;
4. for a hierarchy, the share of the steps each option flew in 100 games per scene (AGENT red; seed 2026)
   against each of ``scripted``, ``pursuit`` and ``evade`` (``--shares-only``: this alone, into
   benchmarks/results/option_shares.json).

The exploitability and the matches have their own commands (``benchmarks/exploit.py``, ``duel match``).
Writes benchmarks/results/targets.json (or ``--results``).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from pg_option import wilson

from duel.arena.evaluate import play_batch
from duel.sim.seeds import game_seeds

RESULTS = Path(__file__).resolve().parent / "results"
SCENES = ("training", "active_capture", "pursued", "open")
PAPER = ("training", "active_capture", "pursued")
SCRIPTED_SEED, PURSUIT_SEED = 2026, 2028


def against_scripted(agent: str, games: int, opponent: str = "scripted", scenes=SCENES) -> dict:
    cells = {}
    for scene in scenes:
        played = [
            r.outcome
            for r in play_batch(agent, opponent, scene, game_seeds(SCRIPTED_SEED, games), parallel=min(games, 500))
        ]
        captures = played.count("red_capture")
        cells[scene] = {
            "captures": captures,
            "games": games,
            "rate": captures / games,
            "ci95": wilson(captures, games),
            "outcomes": {o: played.count(o) for o in sorted(set(played))},
        }
    return cells


def against_pursuit(agent: str, starts: int) -> dict:
    cells = {}
    for scene in PAPER:
        seeds = game_seeds(PURSUIT_SEED, starts)
        won = drawn = lost = 0
        for colour, red, blue in (("red", agent, "pursuit"), ("blue", "pursuit", agent)):
            for result in play_batch(red, blue, scene, seeds, parallel=starts):
                won += result.winner == colour
                drawn += result.winner is None
                lost += result.winner not in (None, colour)
        cells[scene] = {
            "won": won,
            "drawn": drawn,
            "lost": lost,
            "games": 2 * starts,
            "score": (won + drawn / 2) / (2 * starts),
        }
    return cells


SHARES_AGAINST = ("scripted", "pursuit", "evade")


def option_shares(agent: str, opponent: str = "scripted", games: int = 100) -> dict | None:
    """For a hierarchy, the share of steps each option flew in ``games`` games per scene against ``opponent``
    (AGENT red); None for any other agent."""
    import numpy as np

    import duel
    from duel.plugins import BatchPlayer, load_agent

    if not hasattr(load_agent(agent), "running"):
        return None
    shares = {}
    for scene in SCENES:
        env = duel.batch_env(games, scene, seed=SCRIPTED_SEED)
        obs, info = env.reset()
        red, blue = load_agent(agent), BatchPlayer(opponent, "blue", games)
        red.reset("red", 0)
        blue.reset(list(range(games)))
        playing, flown = np.ones(games, dtype=bool), []
        while playing.any():
            actions = np.stack([red.act_batch(obs[:, 0], info), blue.act(obs[:, 1], info)], axis=1)
            flown.append(red.running[playing].copy())
            obs, _, _, _, info = env.step(actions)
            playing &= info["outcome"] == 0
        counts = np.bincount(np.concatenate(flown), minlength=len(red.options.names))
        shares[scene] = {name: round(float(c / counts.sum()), 3) for name, c in zip(red.options.names, counts)}
    return shares


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("agents", nargs="+")
    parser.add_argument("--games", type=int, default=500)
    parser.add_argument("--starts", type=int, default=100)
    parser.add_argument("--results")
    parser.add_argument("--shares-only", action="store_true", help="only the options' shares of the steps")
    args = parser.parse_args()
    if args.shares_only:
        shares = {agent: {o: option_shares(agent, o) for o in SHARES_AGAINST} for agent in args.agents}
        for agent, against in shares.items():
            for opponent, scenes in against.items():
                print(f"{agent} vs {opponent}: {json.dumps(scenes)}", flush=True)
        Path(args.results or RESULTS / "option_shares.json").write_text(json.dumps(shares, indent=2) + "\n")
        return
    results = {}
    for agent in args.agents:
        started = time.perf_counter()
        results[agent] = {
            "scripted": against_scripted(agent, args.games),
            "evade": against_scripted(agent, args.games, "evade", ("open",)),
            "pursuit": against_pursuit(agent, args.starts),
        }
        results[agent]["option_shares"] = {o: option_shares(agent, o) for o in SHARES_AGAINST}
        results[agent]["wall_time_s"] = round(time.perf_counter() - started, 1)
        scripted = ", ".join(f"{s} {c['rate']:.1%}" for s, c in results[agent]["scripted"].items())
        pursuit = ", ".join(f"{s} {c['won']}W {c['drawn']}D {c['lost']}L" for s, c in results[agent]["pursuit"].items())
        evade = results[agent]["evade"]["open"]["rate"]
        print(
            f"{agent}: scripted captured {scripted}; evade on open {evade:.1%}; pursuit {pursuit} "
            f"({results[agent]['wall_time_s']} s)",
            flush=True,
        )
    Path(args.results or RESULTS / "targets.json").write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
