"""Agents as plug-ins: the protocol, loading by name, and the checks at the edge.

An agent is any object with

- ``act(obs, info) -> action``: ``obs`` is the side's eq. 8 13-vector (:data:`duel.sim.observation.OBS_FIELDS`),
  ``info`` the side's info dict of :class:`duel.envs.env.DuelEnv`; ``action`` is three numbers in [-1, 1];
- optionally ``reset(side, seed)``, called before every game with ``"red"`` or ``"blue"`` and an integer seed for the
  agent's own randomness;
- optionally ``act_batch(obs (k, 13), info) -> (k, 3)``, for faces that play many games at once on
  :func:`duel.batch_env` (see :class:`BatchPlayer`, which loops agents without it), and with it
  ``reset_games(games, seeds)``, called with each game's own seed when the games start and when some of them restart
  (an agent that keeps state per game, such as the running option of a hierarchy or ``scripted``'s clock and noise,
  resets those games' rows);
- optionally an ``option`` attribute (a string, or None), which recordings show as the agent's decision timeline;
- optionally a ``files`` attribute, the data files it loaded (checkpoints), which tournaments fingerprint
  (:mod:`duel.arena.fingerprint`).

Agents are named as

- a registered name: an entry point in the group ``duel.agents`` (the shipped opponents register themselves this way,
  exactly as a third-party package would);
- ``package.module:attr``;
- ``path/to/file.py:attr``;
- a training's output folder (``runs/br``): the agent that flies what it holds, as a ``duel.folders`` entry point says
  (``flat_ppo``, ``pg_option``...), given ``checkpoint=`` that folder.

``attr`` is a class or factory called with the keyword parameters, or a ready instance. Parameters can be given inline,
``scripted[noise=0.3,turn_deg=25]``, their values read as TOML literals (numbers, booleans, ``"strings"``, ``[lists]``).
"""

from __future__ import annotations

import difflib
import importlib
import importlib.util
import inspect
import json
import os
import re
import sys
import tomllib
from dataclasses import dataclass, field
from functools import lru_cache
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from duel.actions import ACTION_SIZE, first_not_finite, numbers
from duel.errors import DecisionOverTime, DuelError, PluginError, UserInterrupt

ENTRY_POINT_GROUP = "duel.agents"
FOLDER_GROUP = "duel.folders"
"""Entry points that say which agent flies a training's output folder (``duel run --red runs/br``)."""


@runtime_checkable
class Agent(Protocol):
    def act(self, obs: np.ndarray, info: dict) -> np.ndarray: ...


@dataclass(frozen=True)
class AgentSpec:
    """What names an agent: ``target`` (name, module:attr or file.py:attr) and parameters."""

    target: str
    params: dict[str, Any] = field(default_factory=dict)

    def __str__(self) -> str:
        if not self.params:
            return self.target
        inner = ",".join(f"{k}={_toml_value(v)}" for k, v in self.params.items())
        return f"{self.target}[{inner}]"


_SPEC = re.compile(r"^(?P<target>[^\[\]]+?)(?:\[(?P<params>.*)\])?$", re.DOTALL)


def split_agents(text: str, quotes: str = "") -> list[str]:
    """A comma-separated list of agents (or scenarios) as its items: the commas inside an agent's
    [parameters] do not split, nor, with ``quotes``, those inside a string quoted with one of them."""
    items, depth, quote, start, escaped = [], 0, None, 0, False
    for i, char in enumerate(text):
        if quote:
            if char == quote and not escaped:
                quote = None
            escaped = quote == '"' and char == "\\" and not escaped  # a basic string's \" does not close it
        elif char in quotes:
            quote = char
        elif char in "[]":
            depth += 1 if char == "[" else -1
        elif char == "," and depth == 0:
            items.append(text[start:i])
            start = i + 1
    items.append(text[start:])
    return [item for item in (i.strip() for i in items) if item]


def parse_spec(text: str) -> AgentSpec:
    """``"scripted[noise=0.3]"`` -> ``AgentSpec("scripted", {"noise": 0.3})``."""
    match = _SPEC.match(text.strip())
    if not match:
        raise PluginError(
            f"{text!r}: not an agent name (expected NAME, module:attr or file.py:attr, "
            "optionally followed by [key=value,...])"
        )
    params: dict[str, Any] = {}
    for item in split_agents(match["params"] or "", quotes="\"'"):
        key, sep, value = item.partition("=")
        if not sep or not key.strip().isidentifier():
            raise PluginError(f"{text!r}: parameter {item!r} is not key=value")
        params[key.strip()] = _parse_value(value.strip())
    return AgentSpec(match["target"].strip(), params)


def _parse_value(text: str) -> Any:
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text  # a bare word is a string


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):  # a TOML basic string is a JSON string, but for DEL, which TOML wants escaped
        return json.dumps(value, ensure_ascii=False).replace("\x7f", "\\u007f")
    if isinstance(value, (list, tuple)):
        return "[" + ",".join(_toml_value(v) for v in value) + "]"
    return repr(value)


_SHORT_NAME = re.compile(r"^[A-Za-z0-9_.-]+$")


def split_name(entry: str, what: str = "--agents") -> tuple[str | None, str]:
    """``"ppo=sb3[path=\"m.zip\"]"`` -> ``("ppo", 'sb3[path="m.zip"]')``: an agent entry with the short name
    it goes by in tables and results; ``(None, entry)`` without one. The name is what comes before an ``=``
    that precedes any ``[`` (a parameter's ``=`` sits inside the brackets)."""
    head, sep, spec = entry.strip().partition("=")
    if not sep or "[" in head:
        return None, entry.strip()
    name = head.strip()
    if not _SHORT_NAME.match(name):
        raise PluginError(f"{what} {entry}: the short name {name!r} may hold only letters, digits and _ . -")
    if "=" in spec.partition("[")[0]:
        raise PluginError(f"{what} {entry}: one short name per agent (NAME=SPEC)")
    if not spec.strip():
        raise PluginError(f"{what} {entry}: no agent after the short name {name!r}")
    return name, spec.strip()


def registered() -> dict[str, str]:
    """Registered agent names -> their ``module:attr``."""
    return {ep.name: ep.value for ep in entry_points(group=ENTRY_POINT_GROUP)}


def about(name: str, names: dict[str, str] | None = None) -> tuple[str, str]:
    """A registered agent's first docstring line and its parameters with their defaults (for ``duel agents``),
    ``("Timed manoeuvre...", "noise=0.1, engage_deg=30.0")``; ``names``: :func:`registered`, when the caller has it."""
    try:
        doc, params = _listing(name, registered() if names is None else names)
    except PluginError as err:
        return f"(cannot load: {err})", ""
    shown = []
    for parameter, default in params:
        if parameter == "seed":
            continue
        unset = "=shipped" if parameter == "checkpoint" else "=unset"  # a learned agent's own weights
        shown.append(
            parameter + ("" if default is _NO_DEFAULT else unset if default is None else f"={_toml_value(default)}")
        )
    return (doc.splitlines()[0] if doc else ""), ", ".join(shown)


_NO_DEFAULT = object()


def _listing(name: str, names: dict[str, str]) -> tuple[str, list[tuple[str, Any]]]:
    """An agent's docstring and keyword parameters, read from its source without importing it where the source says them
    plainly (``duel agents`` must not start torch for every learned plug-in); imported otherwise."""
    target = names.get(name, name)
    module_name, _, attr = target.rpartition(":")
    try:
        found = _static_listing(module_name, attr)
    except Exception:  # noqa: BLE001 - whatever the source hides, importing it tells (or names the fault)
        found = None
    if found is not None:
        return found
    target = _resolve(name)
    try:
        signature = inspect.signature(target)
    except (TypeError, ValueError):
        return inspect.getdoc(target) or "", []
    params = [
        (p.name, _NO_DEFAULT if p.default is p.empty else p.default)
        for p in signature.parameters.values()
        if p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
    ]
    return inspect.getdoc(target) or "", params


@lru_cache(maxsize=64)
def _parsed(path: str):
    import ast

    return ast.parse(Path(path).read_text(encoding="utf-8"))


def _static_listing(module_name: str, attr: str, depth: int = 0):
    """``(docstring, [(parameter, default)])`` of a class or function from its module's source, or None
    where only importing can tell (a decorator, a computed default, a base class from elsewhere)."""
    import ast

    if depth > 8 or module_name.endswith(".py"):
        return None
    spec = importlib.util.find_spec(module_name)
    if spec is None or not spec.origin or not spec.origin.endswith(".py"):
        return None
    tree = _parsed(spec.origin)
    top = {node.name: node for node in tree.body if isinstance(node, (ast.ClassDef, ast.FunctionDef))}
    constants = {
        t.id: node.value
        for node in tree.body
        if isinstance(node, ast.Assign)
        for t in node.targets
        if isinstance(t, ast.Name)
    }
    imported = {
        (alias.asname or alias.name): (node.module, alias.name)
        for node in tree.body
        if isinstance(node, ast.ImportFrom) and node.module and not node.level
        for alias in node.names
    }

    def follow(name: str):  # a name the module defines, or imports from an absolute module
        if name in top:
            return _static_listing(module_name, name, depth + 1)
        return _static_listing(*imported[name], depth + 1) if name in imported else None

    node = top.get(attr)
    if node is None:
        return follow(attr)
    if node.decorator_list:
        return None
    doc = ast.get_docstring(node) or ""
    if isinstance(node, ast.FunctionDef):
        return doc, _static_signature(node, constants, skip_first=False)
    init = next((n for n in node.body if isinstance(n, ast.FunctionDef) and n.name == "__init__"), None)
    if init is not None:
        return doc, _static_signature(init, constants, skip_first=True)
    if not node.bases:
        return doc, []
    base = node.bases[0]
    if len(node.bases) > 1 or not isinstance(base, ast.Name):
        return None
    inherited = follow(base.id)
    return None if inherited is None else (doc or inherited[0], inherited[1])


def _static_signature(function, constants: dict, skip_first: bool) -> list[tuple[str, Any]]:
    """A function's parameters and defaults from its source: literals, or names of the module's constants."""
    import ast

    def value(node):
        return ast.literal_eval(constants.get(node.id, node) if isinstance(node, ast.Name) else node)

    args = function.args
    positional = [*args.posonlyargs, *args.args][1 if skip_first else 0 :]
    defaults = [_NO_DEFAULT] * (len(positional) - len(args.defaults)) + [value(d) for d in args.defaults]
    keyword = [(a.arg, _NO_DEFAULT if d is None else value(d)) for a, d in zip(args.kwonlyargs, args.kw_defaults)]
    return [(a.arg, d) for a, d in zip(positional, defaults)] + keyword


def load_agent(spec: str | AgentSpec, **params: Any) -> Agent:
    """A fresh agent instance from a spec (see the module docstring)."""
    if isinstance(spec, str):
        spec = parse_spec(spec)
    merged = {**spec.params, **params}
    name = spec.target
    if ":" not in name and name not in registered() and Path(name).is_dir():
        name, checkpoint = _folder_agent(Path(name))
        merged = {"checkpoint": str(checkpoint), **merged}
    target = _resolve(name)
    if isinstance(target, type) or (callable(target) and not hasattr(target, "act")):
        try:
            agent = target(**merged)
        except TypeError as err:
            raise PluginError(f"{spec.target}: bad parameters {merged}: {err}{_takes(target, merged)}") from None
        except (DuelError, *PASS_THROUGH):  # a checkpoint that fails its checks is the run's error, as a bad spec is
            raise
        except BaseException as err:  # noqa: BLE001 - a plug-in's constructor is foreign code
            raise PluginFault(f"{spec.target}: constructor raised {describe_fault(err)}") from None
    else:
        if merged:
            raise PluginError(f"{spec.target}: is an instance, it takes no parameters (got {merged})")
        agent = target
    if not callable(getattr(agent, "act", None)):
        raise PluginError(f"{spec.target}: has no act(obs, info) method")
    return agent


def _takes(target: Any, given: dict) -> str:
    """What a line refusing ``given`` adds: the parameters ``target`` takes, and the nearest to one it does not."""
    try:
        parameters = inspect.signature(target).parameters.values()
    except (TypeError, ValueError):  # a builtin or a C extension may show none
        return ""
    names = [p.name for p in parameters if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]
    shown = [p.name if p.default is p.empty else f"{p.name}={_brief(p.default)}" for p in parameters if p.name in names]
    strangers = [key for key in given if key not in names]
    near = difflib.get_close_matches(strangers[0], names, n=1) if strangers else []
    return f"; it takes {', '.join(shown) or 'no parameters'}" + (f" (did you mean {near[0]!r}?)" if near else "")


def _brief(value: Any) -> str:
    shown = repr(value)
    return shown if len(shown) <= 24 else "..."  # a default table is not the point of a one-line refusal


def _folder_agent(folder: Path) -> tuple[str, Path]:
    """The registered agent that flies a training's output folder, and its checkpoint: asked of every
    ``duel.folders`` entry point (a function folder -> (name, checkpoint) or None), in name order."""
    for point in sorted(entry_points(group=FOLDER_GROUP), key=lambda p: p.name):
        claims = point.load()(folder)
        if claims is not None:
            return claims
    raise PluginError(f"{folder}: a folder no plug-in flies (no policy.json, selector.json or best.json in it)")


def _resolve(target: str) -> Any:
    names = registered()
    if target in names:
        target = names[target]
    module_name, sep, attr = target.rpartition(":")
    if not sep:
        if Path(target).is_file():
            raise PluginError(f"{target}: a file; name the agent in it as {target}:ClassName")
        if "/" in target or target.startswith("."):  # a path, by its look: a training's output folder
            raise PluginError(f"{target}: no such folder (an agent is a folder, a name, module:attr or file.py:attr)")
        near = difflib.get_close_matches(target, names, n=1)
        guess = f" (did you mean {near[0]!r}?)" if near else ""
        known = ", ".join(sorted(names)) or "none"
        raise PluginError(
            f"unknown agent {target!r}{guess}; registered: {known}; or name one as module:attr or path/to/file.py:attr"
        )
    if module_name.endswith(".py"):
        module = _import_file(Path(module_name))
    else:
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as err:
            raise PluginError(f"{target}: no module named {err.name!r}") from None
        except PASS_THROUGH:
            raise
        except BaseException as err:  # noqa: BLE001
            raise PluginFault(f"{target}: importing {module_name} raised {describe_fault(err)}") from None
    try:
        return getattr(module, attr)
    except AttributeError:
        raise PluginError(f"{target}: module {module_name} has no attribute {attr!r}") from None


def _import_file(path: Path):
    if not path.is_file():
        raise PluginError(f"{path}: no such file")
    name = f"duel_plugin_{path.stem}_{abs(hash(str(path.resolve())))}"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except BaseException as err:
        del sys.modules[name]
        if isinstance(err, PASS_THROUGH):
            raise
        raise PluginFault(f"{path}: importing it raised {describe_fault(err)}") from None
    return module


class PluginFault(PluginError):
    """A plug-in's own code that failed: it raised (loading, deciding, anything duel read from it), or returned
    what is not an action. The side's fault, so a forfeit under a referee; a name that finds no plug-in is
    a plain :class:`PluginError`, the run's to report."""


class Player:
    """One side of a game: an agent, its name, and the checks on what it returns.

    Every call into the agent's code is guarded (anything it raises is one :class:`PluginFault` line naming
    the side): its loading, ``reset``, ``act`` and the conversion of what ``act`` returns, ``option``, ``files``.
    """

    def __init__(self, spec: str | AgentSpec, side: str):
        self.spec = parse_spec(spec) if isinstance(spec, str) else spec
        self.name = str(self.spec)
        self.side = side
        self.who = f"{self.name} ({side})"
        self.agent = _load(self.spec)

    def reset(self, seed: int) -> None:
        _guarded(self.who, "reset", _call_optional, self.agent, "reset", self.side, seed)

    @property
    def exposes_option(self) -> bool:
        """Whether the agent has an ``option``; one whose reading raises has one, shown as none."""
        try:
            return hasattr(self.agent, "option")
        except PASS_THROUGH:
            raise
        except BaseException:  # noqa: BLE001 - a property is the plug-in's code
            return True

    @property
    def option(self) -> str | None:
        """The option the agent runs now, for a recording's timeline. Only shown, never counted: one that cannot
        be read (its property or its ``str`` raises) shows as none rather than change the game, so that a game
        recorded (``--record``, a highlight replayed) ends as the same game unrecorded."""
        try:
            option = getattr(self.agent, "option", None)
            return None if option is None else str(option)
        except PASS_THROUGH:
            raise
        except BaseException:  # noqa: BLE001 - a property is the plug-in's code
            return None

    def files(self) -> list[str] | None:
        """The data files the agent says it loaded (its ``files``: a path or a list of them) as plain strings,
        copied out under the guard (a property, a path's ``__fspath__`` are its code), or None without one."""
        return _guarded(self.who, "files", _files_of, self.agent)

    def decide(self, obs: np.ndarray, info: dict, step: int) -> tuple[Any, np.ndarray | None]:
        """What ``act`` returns, and it as numbers (None when it holds something else). The conversion is
        guarded as the call is: an action's ``__array__`` or ``__len__`` is the plug-in's code too."""
        return _decided(self.who, f"act at step {step}", lambda: self.agent.act(obs, info))

    def act(self, obs: np.ndarray, info: dict, step: int) -> np.ndarray:
        action = _checked(f"{self.who} at step {step}", "act", *self.decide(obs, info, step), (ACTION_SIZE,))
        if first_not_finite(action) >= 0:
            raise PluginFault(f"{self.who} at step {step}: act returned a non-finite action {action.tolist()}")
        return action


def _load(spec: AgentSpec) -> Agent:
    """:func:`load_agent`, with whatever else the plug-in's code raises on the way (a module's ``__getattr__``,
    an ``act`` property) one :class:`PluginFault` line too."""
    try:
        return load_agent(spec)
    except (PluginError, *PASS_THROUGH):
        raise
    except BaseException as err:  # noqa: BLE001 - a plug-in's code is foreign
        raise PluginFault(f"{spec}: loading it raised {describe_fault(err)}") from None


def _call_optional(agent, method: str, *args) -> None:
    """``agent.method(*args)``, where the agent has that method."""
    found = getattr(agent, method, None)
    if found is not None:
        found(*args)


def _files_of(agent) -> list[str] | None:
    listed = getattr(agent, "files", None)
    if listed is None:
        return None
    if isinstance(listed, (str, bytes, os.PathLike)):
        listed = [listed]  # one path, not a string of characters
    return [os.fsdecode(item) for item in listed]


def _decided(who: str, what: str, call) -> tuple[Any, np.ndarray | None]:
    """What ``call`` (the plug-in's ``what``) returns, and it as numbers or None, both under the guard."""
    returned = _guarded(who, what, call)
    return returned, _guarded(who, f"converting what its {what} returned", numbers, returned)


def _checked(who: str, what: str, returned, values: np.ndarray | None, shape: tuple) -> np.ndarray:
    """``values``, what ``what`` returned as numbers, or one PluginFault line: not numbers, or not of ``shape``."""
    if values is None:
        raise PluginFault(f"{who}: {what} returned {type(returned).__name__}, not numbers")
    if values.shape != shape:
        raise PluginFault(f"{who}: {what} returned shape {values.shape}, expected {shape}")
    return values


def _guarded(who: str, what: str, fn, *args):
    """Call a plug-in's ``fn``; anything it raises becomes one PluginFault line naming ``who``.

    Anything means any BaseException (SystemExit, KeyboardInterrupt...): a plug-in's code is foreign. Only
    the user's Ctrl-C and the referee's alarm pass through.
    """
    try:
        return fn(*args)
    except PASS_THROUGH:
        raise
    except BaseException as err:
        raise PluginFault(f"{who}: {what} raised {describe_fault(err)}") from err


PASS_THROUGH = (UserInterrupt, DecisionOverTime)
"""What a plug-in's call lets through unchanged: the user's Ctrl-C and the referee's time limit."""


def describe_fault(err: BaseException) -> str:
    """``"ValueError: the message"``, even for an exception whose ``__str__`` raises, its control characters
    escaped: the name and the message are the plug-in's text, bound for a terminal."""
    from duel.io.read import printable  # here: naming agents must not import the file reader's pydantic

    try:
        message = str(err)
    except BaseException:  # noqa: BLE001 - a hostile __str__
        message = "(its message cannot be shown: str() raised)"
    return printable(f"{type(err).__name__}: {message}" if message else type(err).__name__)


class BatchPlayer:
    """One side of k games at once (for :func:`duel.batch_env`): the adapter that loops a plug-in without ``act_batch``
    over one instance per game.

    An agent with ``act_batch(obs (k, 13), info) -> (k, 3)`` gets one instance for all k games, reset with
    ``reset(side, seed)`` (seeds[0]) when they all start and, if it has ``reset_games(games, seeds)``, given each
    game's seed then and whenever a game restarts (one game's end never resets the others), so that an agent with state
    or randomness per game plays each game as one instance would with that seed; ``info`` holds the batch env's
    ``state`` (k, 2, 6), ``capture_timer`` (k, 2) and ``step`` (k,). Any other agent gets one instance per game, each
    reset with its own seed when its game starts, and the per-game info of :class:`duel.envs.env.DuelEnv`.
    """

    def __init__(self, spec: str | AgentSpec, side: str, k: int):
        self.spec = parse_spec(spec) if isinstance(spec, str) else spec
        self.name, self.side, self.k = str(self.spec), side, k
        self.who = f"{self.name} ({side})"
        first = _load(self.spec)
        self.batched = _guarded(self.who, "act_batch", lambda: callable(getattr(first, "act_batch", None)))
        self.agents = [first] if self.batched else [first] + [_load(self.spec) for _ in range(k - 1)]

    def reset(self, seeds: list[int], games=None) -> None:
        """Reset games ``games`` (default: all) with ``seeds``, as the class says."""
        if self.batched:
            first = self.agents[0]
            if games is None:
                _guarded(self.who, "reset", _call_optional, first, "reset", self.side, int(seeds[0]))
            games = np.arange(self.k) if games is None else np.asarray(games, dtype=np.int64)
            _guarded(self.who, "reset_games", _call_optional, first, "reset_games", games, [int(s) for s in seeds])
            return
        games = range(self.k) if games is None else games
        for g, seed in zip(games, seeds):
            _guarded(self.who, "reset", _call_optional, self.agents[g], "reset", self.side, int(seed))

    def act(self, obs: np.ndarray, info: dict) -> np.ndarray:
        """Actions (k, 3) for this side; ``obs`` (k, 13) and ``info`` as the batch env gives them."""
        if self.batched:
            returned, actions = _decided(self.who, "act_batch", lambda: self.agents[0].act_batch(obs, info))
        else:
            returned = actions = np.array([self._act_one(g, obs[g], info) for g in range(self.k)], dtype=np.float64)
        actions = _checked(self.who, "act_batch", returned, actions, (self.k, ACTION_SIZE))
        game = first_not_finite(actions)
        if game >= 0:
            raise PluginFault(f"{self.who}: non-finite action in game {game}")
        return actions

    def _act_one(self, g: int, obs: np.ndarray, info: dict) -> np.ndarray:
        from duel.envs.env import game_info  # here: listing or naming agents must not start the simulation's imports

        one = game_info(info["state"][g], info["capture_timer"][g], int(info["step"][g]), rules=info.get("rules"))
        who = f"{self.who} in game {g}"
        return _checked(who, "act", *_decided(who, "act", lambda: self.agents[g].act(obs, one)), (ACTION_SIZE,))
