"""``duel train ...``: the training commands, plugged into the duel CLI through the
``duel.commands`` entry-point group (duel/ itself never imports agents/)."""

from __future__ import annotations

import argparse
import json
import sys

from duel_agents.option_names import NAMES, REWARD_SETS, STATES

# Each command imports its trainer inside its function: the trainers import torch (and SB3), and `duel --help`
# must start without them.


class LazyFlags(argparse.ArgumentParser):
    """A training command's parser, whose flags (one per field of its settings dataclass) are added when it
    is used: the dataclasses live beside the trainers, which import torch, and ``duel --help`` must not."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._flags: tuple | None = None

    def flags_from(self, module: str, config: str, skip: str | tuple[str, ...] = (), presets: bool = False) -> None:
        """Add the flags of ``module.config`` on first use; ``skip``: fields not offered (or the name of the
        module's tuple of them); ``presets``: first a ``--preset`` naming the module's ``PRESETS``."""
        self._flags = (module, config, skip, presets)

    def _add_flags(self) -> None:
        if self._flags is None:
            return
        import importlib

        from duel_agents.train.config import add_flags

        module_name, config, skip, presets = self._flags
        self._flags = None
        module = importlib.import_module(module_name)
        if presets:
            self.add_argument(
                "--preset",
                help=f"{', '.join(module.PRESETS)} (default: fast); every setting below defaults to the preset's",
            )
        add_flags(self, getattr(module, config), skip=getattr(module, skip) if isinstance(skip, str) else skip)

    def parse_known_args(self, args=None, namespace=None):
        self._add_flags()
        return super().parse_known_args(args, namespace)

    def format_help(self) -> str:
        self._add_flags()
        return super().format_help()


def register(subparsers, common: argparse.ArgumentParser) -> None:
    exploit = subparsers.add_parser(
        "exploit",
        parents=[common],
        help="how beatable an agent is: train a fresh "
        "best response against it (PPO, flat policy) and measure what it wins",
    )
    exploit.add_argument(
        "agent", help="the agent to exploit: any plug-in spec (pg_option, sb3[path=...], file.py:Class)"
    )
    exploit.add_argument("--steps", type=int, default=20_000_000, help="env steps of training (default: 20,000,000)")
    exploit.add_argument("--seed", type=int, default=0)
    exploit.add_argument(
        "--out",
        required=True,
        help="a new folder: the best response (flat_ppo[checkpoint=OUT]), "
        "its provenance, TensorBoard logs and exploit.json",
    )
    exploit.add_argument(
        "--games",
        type=int,
        default=512,
        help="games of the final measure, over both colours "
        "and the four scenes, on starts training never saw (default: 512)",
    )
    exploit.add_argument("--train-games", type=int, help="games played at once in training (default: 1,024)")
    exploit.add_argument("--rollout", type=int, help="steps of every game between updates (default: 64)")
    exploit.add_argument(
        "--prior",
        help="what the best response corrects: pursuit (the default, flat_ppo's "
        "recipe), evade, hold, or none (a policy from nothing)",
    )
    exploit.add_argument("--json", action="store_true", help="end with one JSON object on stdout")
    exploit.set_defaults(func=cmd_exploit)

    train = subparsers.add_parser("train", parents=[common], help="train the learned controllers")
    what = train.add_subparsers(dest="what", required=True, parser_class=LazyFlags)
    option = what.add_parser("option", parents=[common], help="one option policy with SAC")
    option.add_argument(
        "option",
        type=str.upper,
        choices=(*NAMES, "FLAT"),
        help="an option, or FLAT: the flat_sac baseline, one policy for the whole game",
    )
    option.add_argument("--preset", help="paper (Table 3) or fast (default)")
    option.add_argument("--seed", type=int, default=0)
    option.add_argument("--out", required=True, help="folder for checkpoints, provenance and TensorBoard logs")
    option.add_argument("--reward-set", choices=REWARD_SETS, help="corrected (default) or paper")
    option.add_argument("--opponent", help="blue plug-in to train against (default: scripted)")
    option.add_argument("--steps", type=int, help="env steps in all (default: the preset's)")
    option.add_argument("--eval-every", type=int, help="env steps between evaluations and checkpoints")
    option.add_argument(
        "--state", choices=STATES, help="what the policy reads: heading (default), relative, or eq6 (the paper's)"
    )
    option.add_argument(
        "--prior",
        help="the shipped controller whose actions the policy corrects: pursuit, evade, hold, or none (the default)",
    )
    option.add_argument(
        "--demo-steps",
        type=int,
        help="env steps flown by the demonstrator into SAC's replay buffer before training (default 0)",
    )
    option.add_argument("--demonstrator", help="plug-in that flies the demonstrations (default: pursuit)")
    option.add_argument(
        "--resume",
        action="store_true",
        help="go on from OUT/last_state.pt; its --opponent, where not duel's own, given again",
    )
    option.flags_from("duel_agents.train.sac_option", "Preset", skip="FLAGGED")
    option.set_defaults(func=cmd_train_option)

    selector = what.add_parser(
        "selector", parents=[common], help="the PG-option selector by policy gradient (over trained options)"
    )
    selector.add_argument("--seed", type=int, default=0)
    selector.add_argument("--out", required=True, help="folder for the selector, provenance, curve and TensorBoard")
    selector.add_argument(
        "--options", help="folder holding AG/best.json ... QP/best.json (default: the shipped options)"
    )
    selector.add_argument("--init", help="selector folder whose weights training starts from (same options)")
    selector.add_argument(
        "--resume",
        action="store_true",
        help="go on from OUT/last, with its own settings; its plug-ins, where not duel's own, given again",
    )
    selector.flags_from("duel_agents.train.selector", "SelectorConfig", presets=True)
    selector.set_defaults(func=cmd_train_selector)

    egreedy = what.add_parser(
        "egreedy", parents=[common], help="the epsilon-greedy option baseline (SMDP Q-learning over trained options)"
    )
    egreedy.add_argument("--preset", help="fast (the default); every setting below defaults to the preset's")
    egreedy.add_argument("--seed", type=int, default=0)
    egreedy.add_argument("--out", required=True, help="folder for the Q-network, provenance and TensorBoard")
    egreedy.add_argument(
        "--options", help="folder holding AG/best.json ... QP/best.json (default: the shipped options)"
    )
    egreedy.flags_from("duel_agents.train.egreedy", "EGreedyConfig")
    egreedy.set_defaults(func=cmd_train_egreedy)

    ppo = what.add_parser("ppo", parents=[common], help="a flat policy with PPO on the batch core (flat_ppo)")
    ppo.add_argument("--seed", type=int, default=0)
    ppo.add_argument("--out", required=True, help="folder for the policy, provenance and TensorBoard")
    ppo.add_argument(
        "--resume",
        action="store_true",
        help="go on from OUT/last.pt, with its own settings; its plug-ins, where not duel's own, given again",
    )
    ppo.flags_from(
        "duel_agents.train.ppo", "PPOConfig", skip=("threads",), presets=True
    )  # --threads: the duel command's own
    ppo.set_defaults(func=cmd_train_ppo)

    pipeline = what.add_parser(
        "pg-option",
        parents=[common],
        help="the whole PG-option pipeline from nothing: "
        "the four options (SAC, or PPO with --preset league), then the selector",
    )
    pipeline.add_argument(
        "--preset",
        default="fast",
        help="fast (default), paper, or league (the options by "
        "PPO, then the selector, each against a league of the fixed opponents and its own "
        "snapshots)",
    )
    pipeline.add_argument("--seed", type=int, default=0)
    pipeline.add_argument("--out", required=True, help="folder: OUT/AG ... OUT/QP, then the selector in OUT/selector")
    pipeline.add_argument("--resume", action="store_true", help="go on with the run in OUT")
    pipeline.set_defaults(func=cmd_train_pg_option)

    export = what.add_parser(
        "export-policy",
        parents=[common],
        help="an SB3 option zip you trust -> the policy "
        "as data (best.json + best.pt beside it), which the plug-ins load",
    )
    export.add_argument("zip", help="the SB3 SAC zip (it unpickles: only a file you trust)")
    export.add_argument("task", type=str.upper, choices=(*NAMES, "FLAT"), help="the option it was trained for")
    export.add_argument("--out", help="the .json to write (default: beside the zip, with its name)")
    export.set_defaults(func=cmd_export_policy)


def cmd_exploit(args) -> int:
    from duel_agents.train.exploit import exploit

    from duel.threads import threads

    sizes = {
        k: v
        for k, v in (("games", args.train_games), ("rollout", args.rollout), ("prior", args.prior))
        if v is not None
    }
    result = exploit(
        args.agent, args.steps, args.seed, args.out, args.games, progress=not args.json, threads=threads(), **sizes
    )
    if args.json:
        print(
            json.dumps(
                {
                    key: result[key]
                    for key in ("agent", "score", "ci95", "games", "outcomes", "steps", "seed", "wall_time_s", "curve")
                }
            )
        )
    else:
        low, high = result["ci95"]
        print(
            f"best response to {result['agent']} after {result['steps']:,} env steps: score {result['score']:.3f} "
            f"(95% CI {low:.3f}-{high:.3f}) over {result['games']} games on unseen starts "
            f"({result['outcomes']['wins']} won, {result['outcomes']['draws']} drawn, "
            f"{result['outcomes']['losses']} lost); {result['wall_time_s']:.0f} s"
        )
        print(
            f"watch it: duel run --red 'flat_ppo[checkpoint=\"{args.out}\"]' --blue '{result['agent']}' "
            "--out exploit.rrd"
        )
    return 0


def cmd_train_option(args) -> int:
    from duel_agents.train.config import overrides
    from duel_agents.train.sac_option import FLAGGED, Preset, train

    provenance = train(
        args.option,
        args.preset,
        args.seed,
        args.out,
        resume=args.resume,
        reward_set=args.reward_set,
        opponent=args.opponent,
        total_steps=args.steps,
        eval_every=args.eval_every,
        state=args.state,
        prior=args.prior,
        demo_steps=args.demo_steps,
        demonstrator=args.demonstrator,
        **{k: v for k, v in overrides(args, Preset).items() if k not in FLAGGED},
    )
    best = provenance["best"]
    print(
        json.dumps(
            {
                "option": args.option,
                "env_steps": provenance["env_steps"],
                "wall_time_s": provenance["wall_time_s"],
                "best_task_success": best["success_rate"],
                "best_at_env_steps": best["env_steps"],
            }
        )
    )
    return 0


def cmd_train_selector(args) -> int:
    from duel_agents.train.config import overrides
    from duel_agents.train.selector import SelectorConfig, train

    provenance = train(
        args.preset,
        args.seed,
        args.out,
        resume=args.resume,
        options=args.options,
        init=args.init,
        **overrides(args, SelectorConfig),
    )
    return _print_chooser_summary(provenance)


def cmd_train_ppo(args) -> int:
    from duel_agents.train.config import overrides
    from duel_agents.train.ppo import PPOConfig, train

    from duel.threads import threads

    settings = overrides(args, PPOConfig)  # --threads is the duel command's own flag, read here too
    settings.setdefault("threads", threads())  # else DUEL_THREADS, else 1
    record = train(args.preset, args.seed, args.out, resume=args.resume, **settings)
    best = record["best"]
    print(
        json.dumps(
            {
                "env_steps": record["env_steps"],
                "wall_time_s": record["wall_time_s"],
                "env_steps_per_s": record["env_steps_per_s"],
                "best_score": best["score"],
                "best_at_env_steps": best["env_steps"],
                "worst_cell": best["worst"],
                "worst_score": best["worst_score"],
            }
        )
    )
    return 0


def cmd_train_egreedy(args) -> int:
    from duel_agents.train.config import overrides
    from duel_agents.train.egreedy import EGreedyConfig, train

    provenance = train(args.preset, args.seed, args.out, options=args.options, **overrides(args, EGreedyConfig))
    return _print_chooser_summary(provenance)


def _print_chooser_summary(provenance: dict) -> int:
    """One JSON line: how long a chooser trained and its best greedy evaluation."""
    best = provenance["best"]
    print(
        json.dumps(
            {
                "episodes": provenance["episodes"],
                "env_steps": provenance["env_steps"],
                "wall_time_s": provenance["wall_time_s"],
                "best_success": best["success_rate"],
                "best_at_episodes": best["episodes"],
            }
        )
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


def cmd_train_pg_option(args) -> int:
    from duel_agents.train.pipeline import run_pipeline

    print(json.dumps(run_pipeline(args.preset, args.seed, args.out, resume=args.resume)))
    return 0


if __name__ == "__main__":
    sys.exit("use: duel train option ...")
