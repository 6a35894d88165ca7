"""A training's output folder as an agent: ``duel run --red runs/br --blue pg_option``.

Registered in the ``duel.folders`` entry-point group: given a folder, the
plug-in that flies what it holds and the checkpoint to give it, read from the
descriptions' JSON (data, never code), or None for a folder that holds none.

| the folder holds | flown by |
|---|---|
| ``policy.json`` (``duel train ppo``, ``duel exploit``) | ``flat_ppo[checkpoint=FOLDER]`` |
| ``selector.json`` (``duel train selector``, ``egreedy``) | ``pg_option`` / ``egreedy_option`` |
| ``selector/selector.json`` (``duel train pg-option``) | ``pg_option[checkpoint=FOLDER/selector]`` |
| ``best.json`` (``duel train option``) | ``option-XX`` by its task, ``flat_sac`` for FLAT |
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

from duel_agents.options import NAMES
from pydantic import BaseModel, ConfigDict, Field

from duel.errors import PluginError
from duel.io.read import DESCRIPTION, SELECTOR, read_model


def agent_for(folder: Path) -> tuple[str, Path] | None:
    """(the registered agent that flies ``folder``, its checkpoint), or None."""
    for selector in (folder, folder / "selector"):
        if (selector / "selector.json").is_file():
            kind = read_model(selector / "selector.json", _Says, SELECTOR).kind
            named = {"policy": "pg_option", "q_values": "egreedy_option"}.get(kind)
            if named is None:
                raise PluginError(f"{selector / 'selector.json'}: kind {kind!r} is no selector this version flies")
            return named, selector
    if (folder / "policy.json").is_file():
        return "flat_ppo", folder
    if (folder / "best.json").is_file():
        task = read_model(folder / "best.json", _Says, DESCRIPTION).task
        if task == "FLAT":
            return "flat_sac", folder
        if task in NAMES:
            return f"option-{task}", folder
        raise PluginError(f"{folder / 'best.json'}: task {task!r} is none of FLAT, {', '.join(NAMES)}")
    return None


class _Says(BaseModel):
    """The field of a description that names what flies it: the plug-in then checks every other."""

    model_config = ConfigDict(strict=True, extra="allow")
    kind: Annotated[str, Field(max_length=64)] | None = None
    task: Annotated[str, Field(max_length=64)] | None = None


__all__ = ["agent_for"]
