"""Training settings: one dataclass per trainer on :class:`TrainConfig`, the fields every trainer shares, named
the same everywhere; a trainer's own dataclass adds only its own. Its fields build the command's flags, its
presets are instances, and the provenance records ``asdict`` (as CleanRL's ``Args``); what the command line
gives overrides the preset field by field.

A field's metadata: ``help``, its one-line doc; ``resume``, what a resume may do with it
(:data:`KEEP`, :data:`CHANGE`, :data:`PLUGIN`, applied by :func:`duel_agents.train.loop.configure`); ``was``, the
name older provenances recorded it under, which they are still read by.
"""

from __future__ import annotations

import argparse
import dataclasses
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Any

KEEP = "keep"
"""A resume goes on with the recorded value; giving another is refused (the network, the seed, the scenes...)."""
CHANGE = "change"
"""A resume may give another value: the run's length, its evaluation cadence, its threads."""
PLUGIN = "plugin"
"""Names plug-ins: a resume takes them from its command line again, or where duel ships them, by name."""
LEAGUE = "league"
"""The opponent that stands for the league."""


def setting(default: Any, help: str, resume: str = KEEP, was: str | None = None) -> Any:
    """A dataclass field with its one-line doc, its resume rule and the name older provenances gave it."""
    return dataclasses.field(default=default, metadata={"help": help, "resume": resume, "was": was})


@dataclass(frozen=True)
class TrainConfig:
    """What every trainer is set by. The selector and the ε-greedy baseline count episodes where the others
    count env steps (``steps``, ``eval_every``, ``league_snapshot_every``)."""

    steps: int = setting(1_000_000, "the run's length: env steps in all (the selector, egreedy: episodes)", CHANGE)
    games: int = setting(64, "games played at once")
    seed: int = setting(0, "the run's seed: the same seed trains the same weights")
    eval_every: int = setting(100_000, "env steps (the selector, egreedy: episodes) between evaluations", CHANGE)
    eval_games: int = setting(200, "games per opponent (and scenario) in each evaluation")
    hidden: tuple = setting((64, 64), "hidden layer widths, comma-separated")
    threads: int = setting(1, "threads for numba and torch (1 unless both cores are this run's alone)", CHANGE)
    opponent: str = setting(
        "scripted",
        "opponent plug-in(s), comma-separated, the games split among them; or league: the league's members and "
        "the learner's snapshots, drawn by PFSP",
        PLUGIN,
    )
    scenario: str = setting("training", "the scenario the games start from, or a comma-separated mix")
    league_members: str = setting(
        "scripted,pursuit,evade", "with --opponent league: its fixed members, comma-separated plug-in specs", PLUGIN
    )
    league_pfsp: str = setting(
        "hard",
        "with --opponent league: how members are drawn from the learner's recent "
        "score p against each: hard ((1-p)^2), var (p(1-p)) or uniform",
    )
    league_snapshot_every: int = setting(
        4_000_000,
        "with --opponent league: env steps (the selector, egreedy: episodes) "
        "between snapshots of the learner put into the pool (0: none)",
    )
    league_snapshots: int = setting(4, "with --opponent league: the newest snapshots in the pool")
    league_payoff_games: int = setting(
        16, "with --opponent league: games per member, scene and colour of the payoff table at each evaluation"
    )
    league_backend: str = setting(
        "batch",
        "with --opponent league: where the payoff table's games run: batch "
        "(this process, batched), local (the tournament's worker pool) or ray",
    )
    league_workers: int = setting(2, "with --league-backend local: worker processes")
    league_exploit_steps: int = setting(
        0,
        "with --opponent league: env steps of a best response (duel exploit's) trained against the learner at "
        "every evaluation, its score the run's exploitability curve (league.json, TensorBoard; 0: none)",
    )


def again(name: str, default: Any, help: str | None = None, was: str | None = None, of: type | None = None) -> Any:
    """A field of :class:`TrainConfig` (or of the settings class ``of``) with this trainer's own default (and doc,
    and older name)."""
    base = (of or TrainConfig).__dataclass_fields__[name].metadata
    return setting(default, help or base["help"], base["resume"], was or base["was"])


def rule(field: dataclasses.Field) -> str:
    return field.metadata.get("resume", KEEP)


def flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def _parse_tuple(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(part) for part in text.split(",") if part.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not comma-separated integers") from None


def _parse_bool(text: str) -> bool:
    if text.lower() in ("true", "1", "yes", "on"):
        return True
    if text.lower() in ("false", "0", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"{text!r} is not true or false")


def add_flags(parser: argparse.ArgumentParser, config_class: type, skip: tuple[str, ...] = ()) -> None:
    """One ``--field-name`` flag per field of ``config_class``, defaulting to None (= the preset's); a field's
    older name (``was``) is a hidden alias, so that the commands older provenances record still run."""
    for f in dataclasses.fields(config_class):
        if f.name in skip:
            continue
        kind, doc = type(f.default), f.metadata.get("help", "")
        parse = {tuple: _parse_tuple, bool: _parse_bool}.get(kind, kind)
        # a bool: --flag alone turns it on; --flag false (as the provenance spells it) too
        switch = dict(nargs="?", const=True, metavar="true|false") if kind is bool else dict(metavar=f.name.upper())
        parser.add_argument(flag(f.name), dest=f.name, type=parse, default=None, help=doc, **switch)
        if f.metadata.get("was"):
            parser.add_argument(
                flag(f.metadata["was"]), dest=f.name, type=parse, default=None, help=argparse.SUPPRESS, **switch
            )


def overrides(args: argparse.Namespace, config_class: type) -> dict[str, Any]:
    """The fields given on the command line (not None)."""
    return {
        f.name: getattr(args, f.name)
        for f in dataclasses.fields(config_class)
        if getattr(args, f.name, None) is not None
    }


def spelled(value: Any) -> str:
    """A setting's value as a flag takes it (and the provenance's command line spells it)."""
    if isinstance(value, (tuple, list)):
        return ",".join(map(str, value))
    return str(value).lower() if isinstance(value, bool) else str(value)


def as_flags(config: Any, only: set[str] | None = None) -> list[str]:
    """The fields of ``config`` (every one, or those named in ``only``) spelled as flags."""
    flags = []
    for f in dataclasses.fields(config):
        if only is None or f.name in only:
            flags += [flag(f.name), spelled(getattr(config, f.name))]
    return flags


def git_commit() -> str:
    """The commit the code runs at, for provenance ("unknown" outside a git checkout)."""
    try:
        return subprocess.run(
            ["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True, cwd=Path(__file__).parent
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
