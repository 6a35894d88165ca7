"""Training settings as one dataclass per trainer (its fields build the command's flags and the provenance),
and the commit every trainer's provenance names.

A field's one-line doc is its ``help`` metadata; a preset is an instance. As
in CleanRL's ``Args``, what a run used is ``asdict(config)``, and what was
given on the command line overrides the preset field by field.
"""

from __future__ import annotations

import argparse
import dataclasses
import subprocess
from pathlib import Path
from typing import Any


def setting(default: Any, help: str) -> Any:
    """A dataclass field with its one-line doc."""
    return dataclasses.field(default=default, metadata={"help": help})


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
    """One ``--field-name`` flag per field of ``config_class``, defaulting to None (= the preset's)."""
    for f in dataclasses.fields(config_class):
        if f.name in skip:
            continue
        kind = type(f.default)
        flag, doc = "--" + f.name.replace("_", "-"), f.metadata.get("help", "")
        if kind is bool:  # --flag alone turns it on; --flag false (as the provenance spells it) too
            parser.add_argument(
                flag, dest=f.name, type=_parse_bool, nargs="?", const=True, default=None, metavar="true|false", help=doc
            )
            continue
        parse = {tuple: _parse_tuple}.get(kind, kind)
        parser.add_argument(flag, dest=f.name, type=parse, default=None, metavar=f.name.upper(), help=doc)


def overrides(args: argparse.Namespace, config_class: type) -> dict[str, Any]:
    """The fields given on the command line (not None)."""
    return {
        f.name: getattr(args, f.name)
        for f in dataclasses.fields(config_class)
        if getattr(args, f.name, None) is not None
    }


def as_flags(config: Any, skip: tuple[str, ...] = ()) -> list[str]:
    """Every field of ``config`` spelled as flags, for the provenance's command line."""
    flags = []
    for f in dataclasses.fields(config):
        if f.name in skip:
            continue
        value = getattr(config, f.name)
        text = (
            ",".join(map(str, value))
            if isinstance(value, tuple)
            else str(value).lower()
            if isinstance(value, bool)
            else str(value)
        )
        flags += ["--" + f.name.replace("_", "-"), text]
    return flags


def git_commit() -> str:
    """The commit the code runs at, for provenance ("unknown" outside a git checkout)."""
    try:
        return subprocess.run(
            ["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True, cwd=Path(__file__).parent
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
