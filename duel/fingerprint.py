"""What an agent or a scenario is, as hashes of what it loads: a results folder keeps them, so that games
played by an older model, plug-in file or scenario are never counted for a newer one.

An agent's fingerprint maps each thing it was built from to a hash:

| key | for | value |
|---|---|---|
| ``package NAME`` | a registered name (an entry point) | the distribution's version |
| ``code PATH`` | a ``file.py:attr`` plug-in, or the ``.py`` files of a module's package when it lives outside ``site-packages`` (an editable install, a checkout) | SHA-256 |
| ``data PATH`` | every file the agent says it loaded (its ``files`` attribute, an iterable of paths), or, without that attribute, every file (or folder's files) a parameter names | SHA-256 |

A scenario's fingerprint is the SHA-256 of its validated contents, so that editing its file, or naming
another file of the same stem, is seen.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

from duel.plugins import ENTRY_POINT_GROUP, AgentSpec, parse_spec
from duel.scenario import load_scenario

MAX_CODE_FILES = 1000
"""A package with more ``.py`` files than this is named by its version instead of hashed."""
MAX_FOLDER_FILES = 100
"""A folder named by a parameter: at most this many of its files are hashed (sorted by name)."""


def agent_fingerprint(spec: str | AgentSpec, agent: Any = None) -> dict[str, str]:
    """The fingerprint of the agent ``spec`` names; ``agent``, its loaded instance, tells the data files it read."""
    spec = parse_spec(spec) if isinstance(spec, str) else spec
    fingerprint: dict[str, str] = {}
    target = spec.target
    for entry in entry_points(group=ENTRY_POINT_GROUP):
        if entry.name == target:
            dist = entry.dist
            fingerprint[f"package {dist.name if dist else '?'}"] = dist.version if dist else "?"
            target = entry.value
            break
    module, _, _ = target.rpartition(":")
    if module.endswith(".py"):
        fingerprint[f"code {module}"] = _sha256(Path(module))
    elif module:
        for name, path in _package_sources(module):
            fingerprint[f"code {name}"] = _sha256(path)
    for path in _data_files(spec, agent):
        fingerprint[f"data {_shown(path)}"] = _sha256(path)
    return fingerprint


def scenario_fingerprint(scenario: str) -> str:
    contents = load_scenario(scenario).model_dump(mode="json")
    return hashlib.sha256(json.dumps(contents, sort_keys=True).encode()).hexdigest()


def short(fingerprint: dict[str, str] | str) -> str:
    """Sixteen hex digits standing for a whole fingerprint, for each results line."""
    text = fingerprint if isinstance(fingerprint, str) else json.dumps(fingerprint, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def changes(before: dict[str, str], now: dict[str, str]) -> list[str]:
    """What differs between two agent fingerprints, one phrase each (``agents/x.py changed``)."""
    said = []
    for key in sorted(set(before) | set(now)):
        kind, _, what = key.partition(" ")
        if key not in now:
            said.append(f"{what} no longer used")
        elif key not in before:
            said.append(f"{what} now used")
        elif before[key] != now[key]:
            said.append(f"{what} {before[key]} -> {now[key]}" if kind == "package" else f"{what} changed")
    return said


def _package_sources(module: str) -> list[tuple[str, Path]]:
    """The ``.py`` files of ``module``'s top-level package, unless it is an installed distribution's, each
    named from the package down (so that a folder copied to another checkout still matches)."""
    try:
        spec = importlib.util.find_spec(module.split(".")[0])
    except (ImportError, ValueError):
        return []
    if spec is None:
        return []
    roots = list(spec.submodule_search_locations or [])
    files = [Path(spec.origin)] if not roots and spec.origin and spec.origin.endswith(".py") else []
    if any("site-packages" in Path(root).parts for root in roots + [str(f) for f in files]):
        return []  # installed: its version says what it is
    named = [(f.name, f) for f in files]
    for root in map(Path, roots):
        named.extend((str(p.relative_to(root.parent)), p)
                     for p in sorted(root.rglob("*.py")) if "__pycache__" not in p.parts)
        if len(named) > MAX_CODE_FILES:
            return []
    return named


def _data_files(spec: AgentSpec, agent: Any) -> list[Path]:
    """The files the agent says it loaded; if it says nothing, the files and folders its parameters name."""
    if getattr(agent, "files", None) is not None:
        return sorted({Path(p).resolve() for p in agent.files if Path(p).is_file()})
    named = []
    for value in spec.params.values():
        if isinstance(value, str) and value and len(value) < 4096:
            path = Path(value)
            try:
                if path.is_file():
                    named.append(path)
                elif path.is_dir():
                    named.extend(sorted(p for p in path.iterdir() if p.is_file())[:MAX_FOLDER_FILES])
            except OSError:  # a name too long, or unreadable: the agent's own loading reports it
                continue
    return sorted({p.resolve() for p in named if p.is_file()})


def _shown(path: Path) -> str:
    """Relative to the working folder where it lies below it, as a user names it."""
    try:
        return str(path.relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with Path(path).open("rb") as file:
        for block in iter(lambda: file.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


__all__ = ["agent_fingerprint", "changes", "scenario_fingerprint", "short"]
