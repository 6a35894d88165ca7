"""``duel train ...`` and ``duel exploit``: the training commands, plugged into the duel CLI through the
``duel.commands`` entry-point group (duel/ itself never imports agents/).

Every command is a row of :data:`COMMANDS`. A trainer's flags are its settings dataclass's fields
(:func:`duel_agents.train.config.add_flags`), added when its command is used: the dataclasses live beside the
trainers, which import torch, and ``duel --help`` must start without them.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from duel_agents.option_names import NAMES


@dataclass(frozen=True)
class Command:
    """One command: its help; a trainer's module (whose ``train``, ``PRESETS`` and settings dataclass ``config``
    run it), or the function ``run`` that does; its own arguments, each ``(flag or name, argparse keywords)``."""

    help: str
    module: str = ""
    config: str = ""
    args: tuple = ()
    run: Callable | None = None
    resume: bool = True


def arg(name: str, help: str | None = None, **keywords) -> tuple[str, dict]:
    """An argument of a command: its flag or name, and argparse's keywords."""
    return name, {"help": help, **keywords}


TASK = {"type": str.upper, "choices": (*NAMES, "FLAT")}


def cmd_exploit(args) -> int:
    """One best response (``--seed``, ``--prior``), or with ``--seeds`` (or several priors) a population."""
    from duel_agents.train.exploit import exploit

    from duel.threads import threads

    sizes = {k: v for k, v in (("games", args.train_games), ("rollout", args.rollout), ("prior", args.prior)) if v}
    if args.seeds is not None or "," in (args.prior or ""):
        return _population(args, {**sizes, "threads": threads()})
    result = exploit(
        args.agent, args.steps, args.seed, args.out, args.games, progress=not args.json, threads=threads(), **sizes
    )
    if args.json:
        keys = ("agent", "score", "ci95", "games", "outcomes", "steps", "seed", "wall_time_s", "curve")
        print(json.dumps({key: result[key] for key in keys}))
        return 0
    (low, high), outcomes = result["ci95"], result["outcomes"]
    print(
        f"best response to {result['agent']} after {result['steps']:,} env steps: score {result['score']:.3f} "
        f"(95% CI {low:.3f}-{high:.3f}) over {result['games']} games on unseen starts "
        f"({outcomes['wins']} won, {outcomes['draws']} drawn, {outcomes['losses']} lost); "
        f"{result['wall_time_s']:.0f} s"
    )
    print(
        f"watch it: duel run --red 'flat_ppo[checkpoint=\"{args.out}\"]' --blue '{result['agent']}' --out exploit.rrd"
    )
    return 0


def _population(args, settings: dict) -> int:
    """``duel exploit --seeds K --prior A,B``: a table of the runs, then the maximum (or one JSON object)."""
    from duel_agents.train.exploit import population

    settings.update(priors=settings.pop("prior", "pursuit"), seed=args.seed, out=args.out, measured=args.games)
    settings.update(progress=not args.json, workers=args.workers, backend=args.backend, address=args.address)
    result = population(args.agent, args.steps, 1 if args.seeds is None else args.seeds, **settings)
    if args.json:
        print(json.dumps({key: value for key, value in result.items() if key != "command"}))
        return 0
    print(f"best responses to {result['agent']}, {result['steps']:,} env steps each, {result['games']} games each:")
    print(f"{'run':<16} {'score':>6}  95% CI       won/drawn/lost")
    for run in result["runs"]:
        name = f"{run['prior']}-{run['seed']}"
        if "error" in run:
            print(f"{name:<16} failed: {run['error']}")
            continue
        (low, high), outcomes = run["ci95"], run["outcomes"]
        counts = f"{outcomes['wins']}/{outcomes['draws']}/{outcomes['losses']}"
        print(f"{name:<16} {run['score']:>6.3f}  {low:.3f}-{high:.3f}  {counts}")
    (low, high), failed = result["ci95"], result["failed"]
    over = f"of the {result['finished']} that finished, {failed} failed" if failed else f"of {result['finished']}"
    print(
        f"exploitability {result['score']:.3f} (the best run, {Path(result['best']).name}, {over}; "
        f"95% CI {low:.3f}-{high:.3f}, Bonferroni: each run at {result['confidence']:.2%}); "
        f"{result['wall_time_s']:.0f} s"
    )
    return 0


def cmd_export_policy(args) -> int:
    from pathlib import Path

    from duel_agents.policies.option_agent import load_checkpoint
    from duel_agents.policies.policy_file import export_policy

    source = Path(args.zip)
    path = export_policy(
        load_checkpoint(source), Path(args.out) if args.out else source.with_suffix(".json"), args.task
    )
    print(json.dumps({"policy": str(path), "weights": str(path.with_suffix(".pt"))}))
    return 0


def cmd_pg_option(args) -> int:
    from duel_agents.train.pipeline import run_pipeline

    print(json.dumps(run_pipeline(args.preset, args.seed, args.out, resume=args.resume)))
    return 0


def cmd_train(command: Command, args) -> int:
    """Run a trainer with the settings given; one JSON line: how long it trained and its best evaluation."""
    from duel_agents.train.config import overrides

    from duel.threads import threads

    module = importlib.import_module(command.module)
    settings = overrides(args, getattr(module, command.config))
    settings.setdefault("threads", threads())  # --threads is the duel command's own flag: else DUEL_THREADS, else 1
    resume = {"resume": args.resume} if command.resume else {}
    positional = [getattr(args, name) for name, _ in command.args if not name.startswith("-")]
    record = module.train(*positional, preset=args.preset, out=args.out, **resume, **settings)
    counts = {k: record[k] for k in ("episodes", "env_steps", "wall_time_s", "env_steps_per_s") if k in record}
    best = {k: v for k, v in (record["best"] or {}).items() if not isinstance(v, (dict, list))}
    print(json.dumps({**counts, "best": best}))
    return 0


COMMANDS = {
    "exploit": Command(
        "how beatable an agent is: train a fresh best response against it (PPO, flat policy) and measure what it wins",
        run=cmd_exploit,
        args=(
            arg("agent", "the agent to exploit: any plug-in spec (pg_option, sb3[path=...], file.py:Class)"),
            arg("--steps", "env steps of training (default: 20,000,000)", type=int, default=20_000_000),
            arg("--seed", "the best response's seed; with --seeds, the first of them (default: 0)", type=int,
                default=0),
            arg("--seeds", "train a population: K best responses for each --prior (seeds --seed to --seed + K - 1), "
                "and report the best one's score as the exploitability", type=int, metavar="K"),
            arg("--out", "a new folder: the best response (flat_ppo[checkpoint=OUT]), its provenance, TensorBoard "
                "logs and exploit.json; a population's: one such folder per run, OUT/PRIOR-SEED, and the "
                "population's exploit.json", required=True),
            arg("--games", "games of the final measure, over both colours and the four scenes, on starts training "
                "never saw (default: 512)", type=int, default=512),
            arg("--train-games", "games played at once in training (default: 1,024)", type=int),
            arg("--rollout", "steps of every game between updates (default: 64)", type=int),
            arg("--prior", "what the best response corrects: pursuit (the default, flat_ppo's recipe), evade, hold, "
                "or none (a policy from nothing); comma-separated, a population's priors"),
            arg("--workers", "a population's runs at once, each on a core (default: the cores)", type=int),
            arg("--backend", "a population's runs in local workers (default) or as Ray tasks (ray)",
                default="local"),
            arg("--address", "with --backend ray: the Ray cluster's address (default: start a local Ray)"),
            arg("--json", "end with one JSON object on stdout", action="store_true"),
        ),
    ),
    "option": Command(
        "one option policy with SAC",
        "duel_agents.train.sac_option",
        "OptionConfig",
        (arg("option", "an option, or FLAT: the flat_sac baseline, one policy for the whole game", **TASK),),
    ),
    "selector": Command(
        "the PG-option selector by policy gradient (over trained options)",
        "duel_agents.train.selector",
        "SelectorConfig",
    ),
    "egreedy": Command(
        "the epsilon-greedy option baseline (SMDP Q-learning over trained options)",
        "duel_agents.train.egreedy",
        "EGreedyConfig",
        resume=False,
    ),
    "ppo": Command("a flat policy with PPO on the batch core (flat_ppo)", "duel_agents.train.ppo", "PPOConfig"),
    "hierarchy": Command(
        "the options and the selector together, on the game's outcome (PPO over options, option-critic style)",
        "duel_agents.train.hierarchy",
        "HierarchyConfig",
    ),
    "pg-option": Command(
        "the whole PG-option pipeline from nothing: the four options (SAC, or PPO with --preset league), "
        "then the selector (league: the options and the selector together, on the outcome)",
        run=cmd_pg_option,
        args=(
            arg("--preset", "fast (default), paper, league5 (a whole-game option, the four by PPO in a league, then "
                "the selector over the five: the shipped pg_option) or league (a whole-game policy, then the four "
                "options as copies of it and the selector trained together on the outcome: pg_option_joint)",
                default="fast"),
            arg("--seed", type=int, default=0),
            arg("--out", "folder: OUT/AG ... OUT/QP, then the selector in OUT/selector (league: the hierarchy in "
                "OUT/hierarchy)", required=True),
            arg("--resume", "go on with the run in OUT", action="store_true"),
        ),
    ),
    "export-policy": Command(
        "an SB3 option zip you trust -> the policy as data (best.json + best.pt beside it), which the plug-ins load",
        run=cmd_export_policy,
        args=(
            arg("zip", "the SB3 SAC zip (it unpickles: only a file you trust)"),
            arg("task", "the option it was trained for", **TASK),
            arg("--out", "the .json to write (default: beside the zip, with its name)"),
        ),
    ),
    "upgrade-checkpoint": Command(
        "rewrite checkpoints an earlier version wrote in this version's format (their weights untouched)",
        run=lambda args: importlib.import_module("duel_agents.policies.upgrade").command(args),
        args=(arg("paths", "descriptions, or folders: every one under them", nargs="+", metavar="PATH"),),
    ),
}  # fmt: skip
"""Every command; all but ``exploit`` under ``duel train``."""


class LazyFlags(argparse.ArgumentParser):
    """A command's parser, whose trainer's flags (``--preset``, then one per field of its settings dataclass)
    are added when it is used."""

    command: Command | None = None

    def _add_flags(self) -> None:
        if self.command is None or not self.command.config:
            return
        from duel_agents.train.config import add_flags

        command, self.command = self.command, None
        module = importlib.import_module(command.module)
        self.add_argument(
            "--preset",
            help=f"{', '.join(module.PRESETS)} (default: fast); every setting below defaults to the preset's",
        )
        config = getattr(module, command.config)
        add_flags(self, config, skip=("threads", *getattr(config, "UNUSED", ())))  # --threads: the duel command's own

    def parse_known_args(self, args=None, namespace=None):
        self._add_flags()
        return super().parse_known_args(args, namespace)

    def format_help(self) -> str:
        self._add_flags()
        return super().format_help()


def _add(subparsers, name: str, command: Command, common: argparse.ArgumentParser) -> None:
    parser = subparsers.add_parser(name, parents=[common], help=command.help)
    for flag, keywords in command.args:
        parser.add_argument(flag, **keywords)
    if command.config:
        parser.add_argument("--out", required=True, help="folder for the checkpoints, provenance and TensorBoard logs")
        if command.resume:
            parser.add_argument(
                "--resume",
                action="store_true",
                help="go on with the run in OUT: its recorded settings, of which only those a resume may change "
                "(--steps, --eval-every, --threads) may differ; its plug-ins, where not duel's own, given again",
            )
        parser.command = command
    parser.set_defaults(func=command.run or (lambda args: cmd_train(command, args)))


def register(subparsers, common: argparse.ArgumentParser) -> None:
    _add(subparsers, "exploit", COMMANDS["exploit"], common)
    train = subparsers.add_parser("train", parents=[common], help="train the learned controllers")
    what = train.add_subparsers(dest="what", required=True, parser_class=LazyFlags)
    for name, command in COMMANDS.items():
        if name != "exploit":
            _add(what, name, command, common)


if __name__ == "__main__":
    sys.exit("use: duel train option ...")
