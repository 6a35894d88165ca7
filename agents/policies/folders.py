"""A training's output folder as an agent: ``duel run --red runs/br --blue pg_option``.

Registered in the ``duel.folders`` entry-point group: given a folder, the plug-in that flies the checkpoint it
holds and the checkpoint to give it, or None for a folder that holds none. The first of :data:`DESCRIPTIONS`
there is read through the one reader (:mod:`duel.io.checkpoint`), and its network (and a SAC actor's task)
names the plug-in, as the table of :mod:`duel_agents.policies.policy_file` says; the plug-in checks the rest.
"""

from __future__ import annotations

from pathlib import Path

from duel_agents.options import FLAT
from duel_agents.policies.policy_file import PolicyCheckpoint
from duel_agents.policies.selector import SelectorCheckpoint

from duel.io.checkpoint import described
from duel.io.read import DESCRIPTION, read_json

DESCRIPTIONS = ("selector.json", "hierarchy/selector.json", "selector/selector.json", "policy.json", "best.json")
FLOWN_BY = {"logits": "pg_option", "q_values": "egreedy_option", "ppo": "flat_ppo"}


def agent_for(folder: Path) -> tuple[str, Path] | None:
    """(the registered agent that flies ``folder``, its checkpoint), or None."""
    path = next((folder / name for name in DESCRIPTIONS if (folder / name).is_file()), None)
    if path is None:
        return None
    data = read_json(path, DESCRIPTION)
    selector = isinstance(data, dict) and data.get("kind") == "selector"
    meta = described(data, SelectorCheckpoint if selector else PolicyCheckpoint, path)
    flown = FLOWN_BY.get(meta.network) or ("flat_sac" if meta.task == FLAT.name else f"option-{meta.task}")
    return flown, path.parent
