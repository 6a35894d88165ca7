"""``duel train upgrade-checkpoint PATH...``: checkpoints an earlier version wrote, rewritten in the one format.

Each description at or under the paths (:data:`FILES`, and the options a selector names) that an earlier version
wrote (``duel-option-policy`` or ``duel-ppo-policy`` 1, a selector without a format) is rewritten in place
(:mod:`duel.io.checkpoint`), its weights untouched: it flies as before, bit for bit. A policy's weights must
match their recorded SHA-256; a selector's, which it never recorded, must load as its network; its options'
SHA-256 follow their rewriting where they matched before. Descriptions already in the format are left be.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from duel_agents.options import NAMES, OBS_SIZE
from duel_agents.policies.policy_file import PolicyCheckpoint, network, policy_fields
from duel_agents.policies.selector import NETWORKS, SelectorCheckpoint, _net

from duel.errors import DuelError
from duel.io import read
from duel.io.checkpoint import FORMAT, PROVENANCE, described, load_weights, read_weights, write_description
from duel.io.read import DESCRIPTION, read_json, shown

FILES = ("best.json", "policy.json", "last_policy.json", "selector.json")
OLD = {  # the fields of each earlier description that the format names otherwise; the others are noted
    "duel-option-policy": ("format", "version", "task", "observation_size", "state", "net_arch", "prior", "weights"),
    "duel-ppo-policy": ("format", "version", "hidden", "prior", "weights"),
    None: ("kind", "layout", "obs_size", "names", "state", "hidden", "options"),  # a selector's
}


def upgrade(paths: list[str | Path]) -> list[Path]:
    """Rewrite the descriptions of an earlier version at or under ``paths``; the list of those rewritten. All are
    converted and checked (their weights loaded) before any is written."""
    found: list[Path] = []
    for given in map(Path, paths):
        if not given.exists():
            raise DuelError(f"{given}: no such file or folder")
        found += [p for name in FILES for p in sorted(given.rglob(name))] if given.is_dir() else [given]
    old = {path.resolve(): read_json(path, DESCRIPTION) for path in found}
    for path, data in list(old.items()):  # a selector's options are rewritten with it
        for option in _fields(path, lambda d=data, p=path: [_option(p, e) for e in _options(d).values()]):
            old.setdefault(option, read_json(option, DESCRIPTION))
    before = {path: _sha(path) for path in old}
    plans = {}
    for path in sorted(old, key=lambda p: bool(_options(old[p]))):  # the policies first, then the selectors
        if _format(old[path]) != FORMAT:
            meta, schema, build = _fields(path, lambda p=path: _converted(p, old[p], before))
            checked = described(meta, schema, path)
            load_weights(build(checked), read_weights(path, checked, build), path.with_name(checked.weights.file), path)
            plans[path] = meta, schema
    for path, (meta, schema) in plans.items():
        for entry in meta.get("options", {}).values():  # each option is rewritten by now
            entry["sha256"] = _sha(_option(path, entry))
        write_description(path, schema, meta)
    return list(plans)


def _format(data):
    return data.get("format") if isinstance(data, dict) else type(data).__name__


def _options(data) -> dict:
    """The options an earlier selector names (none for anything else)."""
    return data.get("options") or {} if _format(data) is None else {}


def _fields(path: Path, read):
    """``read()``, or one line where a field it reads is missing or of another type."""
    try:
        return read()
    except (KeyError, TypeError, AttributeError) as err:
        raise DuelError(f"{path}: not a description this upgrades ({type(err).__name__}: {shown(err)})") from None


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else "0" * 64


def _option(selector: Path, entry: dict) -> Path:
    return (selector.parent / entry["path"]).resolve()  # an absolute path stays itself


def _converted(path: Path, data: dict, before: dict) -> tuple[dict, type, object]:
    """(the description in the one format, its schema, what builds its network)."""
    form = _format(data)
    if form not in OLD or data.get("version", 1) != 1:
        raise DuelError(f"{path}: format {shown(form)}, version {shown(data.get('version'))}: not one to upgrade")
    if form is None:
        names, options = data["names"], data["options"]
        for name in names:
            if before.get(_option(path, options[name])) != options[name]["sha256"]:
                raise DuelError(
                    f"{path}: option {name} at {_option(path, options[name])} is not the one the selector was "
                    "trained with (its SHA-256 differs); not upgraded (upgrade it with its options, as they were)"
                )
        fields = {
            "kind": "selector",
            "network": NETWORKS[data["kind"]],
            "features": data["state"],
            "sizes": {"observation": data["obs_size"], "action": len(names), "hidden": data["hidden"]},
            "options": {name: dict(options[name]) for name in names},
            "weights": {"file": "selector.pt", "sha256": _sha(path.with_name("selector.pt"))},
        }
        schema, build = SelectorCheckpoint, _net
    else:
        sac = form == "duel-option-policy"
        task = data["task"] if sac else _ppo_task(path)
        fields = policy_fields(
            "sac_actor" if sac else "ppo",
            task,
            data["state"] if sac else "heading",
            data["prior"],
            data["observation_size"] if sac else OBS_SIZE,
            data["net_arch"] if sac else data["hidden"],
        ) | {"weights": data["weights"]}
        schema, build = PolicyCheckpoint, network
    notes = {key: value for key, value in data.items() if key not in OLD[form]}
    return {"format": FORMAT, "version": 1, **fields, "provenance": {"record": PROVENANCE, **notes}}, schema, build


def _ppo_task(path: Path) -> str:
    """The task a PPO policy was trained for, as the provenance of its training says (FLAT: the whole game)."""
    records = [folder / PROVENANCE for folder in list(path.parents)[:3] if (folder / PROVENANCE).is_file()]
    record = read_json(records[0], read.PROVENANCE) if records else {}  # its folder's, or a snapshot's training's
    task = record.get("config", {}).get("task") if isinstance(record, dict) else None
    return task if task in NAMES else "FLAT"


def command(args) -> int:
    """``duel train upgrade-checkpoint``: one JSON line, the descriptions rewritten."""
    print(json.dumps({"rewritten": [str(path) for path in upgrade(args.paths)]}))
    return 0
