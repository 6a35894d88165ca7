"""The shipped scenarios, one TOML file each; :mod:`duel.sim.scenario` reads and checks them.

Listing them needs no more than this (``duel scenarios`` starts without the simulation's imports).
"""

from pathlib import Path

from duel.io.read import SCENARIO, read_toml

FOLDER = Path(__file__).resolve().parent


def names() -> list[str]:
    return sorted(p.stem for p in FOLDER.glob("*.toml"))


def description(name: str) -> str:
    """A shipped scenario's one-line description, as its file gives it."""
    return str(read_toml(FOLDER / f"{name}.toml", SCENARIO).get("description", ""))
