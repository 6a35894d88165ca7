"""What an agent or a scenario is, as hashes of what it loads: a results folder keeps them, so that games
played by an older model, plug-in file or scenario are never counted for a newer one.

An agent's fingerprint maps each thing it was built from to a hash:

| key | for | value |
|---|---|---|
| ``package NAME`` | a registered name (an entry point), or a ``module:attr`` of an installed distribution | the distribution's version |
| ``code PATH`` | a ``file.py:attr`` plug-in, or the ``.py`` files of a module's package when it lives outside ``site-packages`` (an editable install, a checkout), named from the package down | SHA-256 |
| ``data PATH`` | every file the agent says it loaded (its ``files`` attribute, a list of paths), or, without that attribute, every file (or folder's files) a parameter names | SHA-256 |

Data files are compared by their contents, not their names: the same checkpoint reached from another
working folder is the same agent. A scenario's fingerprint is the SHA-256 of its validated contents, so
that editing its file, or naming another file of the same stem, is seen.

Hashes are kept per process by each file's (size, modification time, inode), so that a worker checking
what it flies before every game reads a file again only when it changed.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
from functools import lru_cache
from importlib.metadata import entry_points, packages_distributions, version
from pathlib import Path
from typing import Any

from duel.errors import PluginError
from duel.io.read import printable
from duel.plugins import ENTRY_POINT_GROUP, PASS_THROUGH, AgentSpec, _folder_agent, describe_fault, parse_spec
from duel.sim.scenario import load_scenario

MAX_CODE_FILES = 1000
"""A package with more ``.py`` files than this is named by its version instead of hashed."""
MAX_FOLDER_FILES = 100
"""A folder named by a parameter: at most this many of its files are hashed (sorted by name)."""


def agent_fingerprint(spec: str | AgentSpec, agent: Any = None) -> dict[str, str]:
    """The fingerprint of the agent ``spec`` names; ``agent``, its loaded instance, tells the data files it read."""
    spec = parse_spec(spec) if isinstance(spec, str) else spec
    fingerprint: dict[str, str] = {}
    flown_by, params = _flown(spec)
    target = _registered().get(flown_by, flown_by)
    module, _, _ = target.rpartition(":")
    if module.endswith(".py"):
        fingerprint[f"code {module}"] = file_sha256(module)
    elif module:
        top = module.split(".")[0]
        for dist, number in _versions(top):
            fingerprint[f"package {dist}"] = number
        for name, path in _package_sources(top):
            fingerprint[f"code {name}"] = file_sha256(path)
    for path in _data_files(str(spec), params, agent):
        fingerprint[f"data {_shown(path)}"] = file_sha256(path)
    return fingerprint


def _flown(spec: AgentSpec) -> tuple[str, dict[str, Any]]:
    """The plug-in that flies ``spec``, and its parameters, as :func:`duel.plugins.load_agent` resolves them:
    a training's folder is flown by the agent its ``duel.folders`` plug-in names, given ``checkpoint=`` the
    folder, so that its fingerprint holds that agent's code as the same agent named by its plug-in does."""
    if ":" in spec.target or spec.target in _registered() or not Path(spec.target).is_dir():
        return spec.target, spec.params
    name, checkpoint = _folder_agent(Path(spec.target))
    return name, {"checkpoint": str(checkpoint), **spec.params}


def scenario_fingerprint(scenario: str) -> str:
    contents = load_scenario(scenario).model_dump(mode="json")
    return hashlib.sha256(json.dumps(contents, sort_keys=True).encode()).hexdigest()


def short(fingerprint: dict[str, str] | str) -> str:
    """Sixteen hex digits standing for a whole fingerprint (data files by contents only), for each results line."""
    if isinstance(fingerprint, dict):
        named, data = _split(fingerprint)
        fingerprint = json.dumps([named, sorted(data.values())], sort_keys=True)
    return hashlib.sha256(fingerprint.encode()).hexdigest()[:16]


def changes(before: dict[str, str], now: dict[str, str]) -> list[str]:
    """What differs between two agent fingerprints, one phrase each (``agents/x.py changed``)."""
    moved = set(_split(before)[1].values()) & set(_split(now)[1].values())  # the same contents under another name
    before, now = ({k: v for k, v in f.items() if v not in moved or not k.startswith("data ")} for f in (before, now))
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


def _split(fingerprint: dict[str, str]) -> tuple[dict[str, str], dict[str, str]]:
    """(the code and package entries, the data entries) of a fingerprint."""
    data = {k: v for k, v in fingerprint.items() if k.startswith("data ")}
    return {k: v for k, v in fingerprint.items() if k not in data}, data


@lru_cache(maxsize=1)
def _registered() -> dict[str, str]:
    return {entry.name: entry.value for entry in entry_points(group=ENTRY_POINT_GROUP)}


@lru_cache(maxsize=64)
def _versions(top: str) -> tuple[tuple[str, str], ...]:
    """(distribution, version) of each installed distribution that provides the top-level package ``top``."""
    return tuple((dist, version(dist)) for dist in sorted(set(packages_distributions().get(top, []))))


@lru_cache(maxsize=64)
def _package_sources(top: str) -> tuple[tuple[str, Path], ...]:
    """The ``.py`` files of the top-level package ``top``, unless it is an installed distribution's, each
    named from the package down (so that a folder copied to another checkout still matches)."""
    try:
        spec = importlib.util.find_spec(top)
    except (ImportError, ValueError):
        return ()
    if spec is None:
        return ()
    roots = list(spec.submodule_search_locations or [])
    files = [Path(spec.origin)] if not roots and spec.origin and spec.origin.endswith(".py") else []
    if any("site-packages" in Path(root).parts for root in roots + [str(f) for f in files]):
        return ()  # installed: its version says what it is
    named = [(f.name, f) for f in files]
    for root in map(Path, roots):
        named.extend(
            (str(p.relative_to(root.parent)), p) for p in sorted(root.rglob("*.py")) if "__pycache__" not in p.parts
        )
        if len(named) > MAX_CODE_FILES:
            return ()
    return tuple(named)


def _data_files(who: str, params: dict[str, Any], agent: Any) -> list[Path]:
    """The files the agent says it loaded; if it says nothing, the files and folders its parameters name."""
    listed = _listed(who, agent)
    if listed is not None:
        return listed
    named = []
    for value in params.values():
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


def _listed(who: str, agent: Any) -> list[Path] | None:
    """The existing files of the agent's ``files`` attribute (a path, or a list, tuple or set of them), None
    without one. The attribute is the plug-in's code (a property may raise) and its value the plug-in's
    word: anything it raises, or a value of another type, is one line naming the agent."""
    try:
        listed = getattr(agent, "files", None)
        if listed is None:
            return None
        if isinstance(listed, (str, bytes, os.PathLike)):
            listed = [listed]  # one path, not a string of characters
        if not isinstance(listed, (list, tuple, set, frozenset)):
            raise PluginError(
                printable(
                    f"{who}: its files attribute (of type {type(listed).__name__}) is not a path or a list of paths"
                )
            )
        for item in listed:
            if not isinstance(item, (str, bytes, os.PathLike)):
                raise PluginError(
                    printable(f"{who}: its files attribute lists an item of type {type(item).__name__}, not a path")
                )
        paths = [Path(os.fsdecode(item)) for item in listed]
        return sorted({path.resolve() for path in paths if path.is_file()})
    except (PluginError, *PASS_THROUGH):
        raise
    except BaseException as err:  # noqa: BLE001 - a plug-in's attribute is foreign code
        raise PluginError(printable(f"{who}: its files attribute raised {describe_fault(err)}")) from None


def _shown(path: Path) -> str:
    """Relative to the working folder where it lies below it, as a user names it."""
    try:
        return str(path.relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


_HASHES: dict[tuple, str] = {}


def file_sha256(path: str | Path) -> str:
    """The SHA-256 of a file, in hex, read in 1 MiB blocks (never whole); again only when the file changed."""
    path = Path(path)
    stat = path.stat()
    key = (str(path.resolve()), stat.st_size, stat.st_mtime_ns, stat.st_ino)
    if key not in _HASHES:
        digest = hashlib.sha256()
        with path.open("rb") as file:
            for block in iter(lambda: file.read(1 << 20), b""):
                digest.update(block)
        _HASHES[key] = digest.hexdigest()
    return _HASHES[key]


__all__ = ["agent_fingerprint", "changes", "file_sha256", "scenario_fingerprint", "short"]
