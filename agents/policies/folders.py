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

from agents.options import NAMES
from agents.policies.policy_file import read_json
from duel.errors import PluginError


def agent_for(folder: Path) -> tuple[str, Path] | None:
    """(the registered agent that flies ``folder``, its checkpoint), or None."""
    for selector in (folder, folder / "selector"):
        if (selector / "selector.json").is_file():
            kind = _field(selector / "selector.json", "kind")
            named = {"policy": "pg_option", "q_values": "egreedy_option"}.get(kind)
            if named is None:
                raise PluginError(f"{selector / 'selector.json'}: kind {kind!r} is no selector this version flies")
            return named, selector
    if (folder / "policy.json").is_file():
        return "flat_ppo", folder
    if (folder / "best.json").is_file():
        task = _field(folder / "best.json", "task")
        if task == "FLAT":
            return "flat_sac", folder
        if task in NAMES:
            return f"option-{task}", folder
        raise PluginError(f"{folder / 'best.json'}: task {task!r} is none of FLAT, {', '.join(NAMES)}")
    return None


def _field(path: Path, key: str):
    meta = read_json(path)
    return meta.get(key) if isinstance(meta, dict) else None


__all__ = ["agent_for"]
