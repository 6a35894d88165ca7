"""The policy selector of PG-option (paper §3.2, eq. 8-15) and the ``pg_option`` plug-in.

The selector is a small torch network: the option observation (the eq. 8
13-vector and the opponent's pitch and heading, as the options read it) goes
through the options' own feature layer (:mod:`duel_agents.policies.features`) and two hidden
layers to one logit per option, a softmax over AG, QE, SC, QP (and FLAT, a
whole-game policy, when the selector has a fifth option). It is asked only
when the running option has terminated (:class:`duel_agents.policies.hierarchy.Hierarchy`).

| | |
|---|---|
| input | option observation (15,), physical units; features of order one inside the network |
| output | logits (4,) over :data:`duel_agents.options.NAMES` (or 5, over :data:`duel_agents.options.WITH_FLAT`); training samples, play takes the most probable (``greedy``, the default) or samples too (``sample``) |
| checkpoint | a folder: ``selector.pt`` (the weights, a plain tensor dict) and ``selector.json`` (layout, options) |

``selector.json`` names the option checkpoints the selector was trained
with and their SHA-256, so that a selector is never flown on options it did not
learn to choose between.

Plug-ins: ``pg_option`` flies the selector of ``duel train pg-option --preset
league`` (``agents/checkpoints/league/selector``) over its five options (the
four and FLAT, all PPO, trained in a league); ``pg_option_paper`` the paper
preset's (``agents/checkpoints/selector``, REINFORCE against ``scripted``) over
the four SAC options; ``pg_option[checkpoint=DIR]`` another selector folder,
with the options it names.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Annotated, ClassVar

import numpy as np
from duel_agents.options import NAMES, OBS_SIZE, OPTION_SETS, STATES, option_names
from duel_agents.policies.features import OptionFeatures
from duel_agents.policies.hierarchy import Hierarchy
from duel_agents.policies.option_agent import CHECKPOINTS, check_option_file
from duel_agents.policies.policy_file import (
    SHA256,
    Fields,
    among,
    expected_tensors,
    fields_problem,
    load_weights,
    read_weights,
    said,
    widths_rule,
)
from duel_agents.torch_threads import torch
from pydantic import ValidationInfo, field_validator, model_validator
from torch import nn

from duel.arena.fingerprint import file_sha256
from duel.errors import PluginError
from duel.io.files import replacing_path, write_json
from duel.io.read import DESCRIPTION, SELECTOR, read_bytes, read_json

DEFAULT_SELECTOR = CHECKPOINTS / "league" / "selector"
"""``pg_option``: the selector of ``duel train pg-option --preset league``, over its five options."""
PAPER_SELECTOR = CHECKPOINTS / "selector"
"""The paper preset's selector (REINFORCE against scripted, over the SAC options): ``pg_option_paper``."""
LAYOUT = "option observation: eq. 8 13-vector, opponent pitch, opponent heading"
"""What a selector reads; a checkpoint that says otherwise is refused."""


class SelectorNet(nn.Module):
    """Option observation (k, 15) -> logits (k, 4) (or ``outputs`` numbers: 1 for a value baseline)."""

    def __init__(self, hidden: tuple[int, ...] = (64, 64), state: str = "heading", outputs: int = len(NAMES)):
        super().__init__()
        from duel_agents.envs.option_env import observation_space  # the env's module imports the policies' own

        self.features = OptionFeatures(observation_space(), state)
        layers, width = [], self.features.features_dim
        for size in hidden:
            layers += [nn.Linear(width, size), nn.Tanh()]
            width = size
        layers.append(nn.Linear(width, outputs))
        self.body = nn.Sequential(*layers)
        self.hidden, self.state = tuple(hidden), state

    def forward(self, seen: torch.Tensor) -> torch.Tensor:
        return self.body(self.features(seen))


def save_selector(
    net: SelectorNet, folder: str | Path, option_paths: list[str], extra: dict | None = None, kind: str = "policy"
) -> None:
    """Write ``selector.pt`` and ``selector.json`` into ``folder``, each through a temporary name.

    ``option_paths`` are stored relative to ``folder`` when they lie beside it,
    so a folder of options and selector can be moved as a whole.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    options = {}
    names = option_names(len(option_paths))
    for name, path in zip(names, option_paths):
        path = Path(path).resolve()
        try:
            shown = os.path.relpath(path, folder.resolve())
        except ValueError:
            shown = str(path)
        options[name] = {"path": shown, "sha256": file_sha256(path)}
    meta = {
        "kind": kind,
        "layout": LAYOUT,
        "obs_size": OBS_SIZE,
        "names": list(names),
        "state": net.state,
        "hidden": list(net.hidden),
        "options": options,
        **(extra or {}),
    }
    with replacing_path(folder / "selector.pt") as p:
        torch.save(net.state_dict(), p)
    write_json(folder / "selector.json", meta)


KINDS = {
    "policy": "a policy-gradient selector (duel train selector)",
    "q_values": "an option Q-network (duel train egreedy)",
}


def load_selector(folder: str | Path, kind: str = "policy") -> tuple[SelectorNet, list[str]]:
    """(the network, the paths of its four options), or one line naming the file and what does not fit.

    ``kind``: ``policy`` (logits of the PG selector) or ``q_values`` (the
    ε-greedy baseline's option values); a folder of the other kind is refused.
    Every field is checked, and so are the four options' own descriptions and
    weights files (:func:`duel_agents.policies.policy_file.check_policy_file`), before any
    network is built or any weights read.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise PluginError(f"{folder}: no such selector folder")
    described = folder / "selector.json"
    if not described.is_file():
        raise PluginError(f"{folder}: no selector.json (not a selector folder)")
    meta = read_json(described, SELECTOR)
    problem = fields_problem(SelectorDescription, meta, kind=kind)
    if problem:
        raise PluginError(f"{described}: {problem}")
    paths = []
    for name in meta["names"]:
        entry = meta["options"][name]
        path = Path(entry["path"]) if Path(entry["path"]).is_absolute() else folder / entry["path"]
        if not path.is_file():
            raise PluginError(f"{described}: its option {name} ({path}) is missing")
        check_option_file(path)
        if hashlib.sha256(read_bytes(path, DESCRIPTION)).hexdigest() != entry["sha256"]:
            raise PluginError(
                f"{described}: option {name} at {path} is not the one the selector was trained with "
                "(its SHA-256 differs); retrain the selector on these options"
            )
        paths.append(str(path))
    weights = folder / "selector.pt"
    if not weights.is_file():
        raise PluginError(f"{folder}: no selector.pt")
    raw = read_weights(weights, expected_tensors(_net, meta), described)
    return load_weights(_net(meta), raw, weights, described), paths


def selector_files(folder: str | Path) -> list[Path]:
    """A selector folder's own files (its options are the hierarchy's), for :mod:`duel.arena.fingerprint`."""
    return [Path(folder) / "selector.json", Path(folder) / "selector.pt"]


def _net(meta: dict) -> SelectorNet:
    return SelectorNet(tuple(meta["hidden"]), meta["state"], outputs=len(meta["names"]))


def _path(path) -> str | None:
    """Why ``path`` is no path an option's description may lie at (one the file system can be asked about)."""
    if (
        not isinstance(path, str)
        or not 0 < len(path) <= 4096
        or not path.isprintable()
        or any(len(part) > 255 for part in path.split("/"))
    ):
        return "is not a path"
    return None


class OptionEntry(Fields):
    """An option a selector chooses: its description's path (relative to the selector's folder, or absolute)
    and SHA-256."""

    path: str
    sha256: str


class SelectorDescription(Fields):
    """A selector's ``selector.json``; validated with ``kind`` in its context, the kind the caller flies."""

    not_an_object: ClassVar[str] = "not a selector description (not a JSON object)"
    layout: str
    obs_size: int
    kind: str
    names: list[str]
    state: Annotated[str, among("state", STATES)]
    hidden: Annotated[list[int], widths_rule("hidden")]
    options: dict[str, OptionEntry]

    @model_validator(mode="before")
    @classmethod
    def _reads(cls, data):
        if isinstance(data, dict) and (
            data.get("layout") != LAYOUT or type(data.get("obs_size")) is not int or data.get("obs_size") != OBS_SIZE
        ):
            raise ValueError(
                f"the selector reads {said(data.get('layout'))} of size {said(data.get('obs_size'))}, "
                f"this version feeds {LAYOUT!r}"
            )
        return data

    @field_validator("kind", mode="before")
    @classmethod
    def _kind(cls, held, info: ValidationInfo):
        wanted = info.context["kind"]
        if held != wanted:
            named = KINDS.get(held) if isinstance(held, str) else None
            raise ValueError(f"holds {named or said(held)}, not {KINDS[wanted]}")
        return held

    @field_validator("names", mode="before")
    @classmethod
    def _names(cls, names):
        if names not in [list(known) for known in OPTION_SETS]:
            raise ValueError(
                f"the selector chooses between {said(names)}, this version's options are "
                f"{' or '.join(str(list(names)) for names in OPTION_SETS)}"
            )
        return names

    @field_validator("options", mode="before")
    @classmethod
    def _options(cls, options, info: ValidationInfo):
        if not isinstance(options, dict):
            raise ValueError("options is not the four options' paths and SHA-256")  # noqa: TRY004 - the field's fault
        for name in info.data.get("names", ()):
            entry = options.get(name)
            problem = _path(entry.get("path")) if isinstance(entry, dict) else "is not a path"
            if problem:
                raise ValueError(f"options.{name}.path {problem}")
            if not isinstance(entry.get("sha256"), str) or not SHA256.fullmatch(entry["sha256"]):
                raise ValueError(f"options.{name}.sha256 is not a SHA-256")
        return options


class GreedyChooser:
    """Play: the option with the highest output (the selector's most probable, or the highest Q-value)."""

    def __init__(self, net: SelectorNet):
        self.net = net

    def __call__(self, seen: np.ndarray, info: dict) -> np.ndarray:
        with torch.no_grad():
            return self.net(torch.as_tensor(seen)).argmax(dim=-1).numpy()


class SamplingChooser:
    """Play as trained: each new option drawn from the selector's softmax, from a generator seeded at reset."""

    def __init__(self, net: SelectorNet, seed=None):
        self.net = net
        self.rng = np.random.default_rng(seed)

    def __call__(self, seen: np.ndarray, info: dict) -> np.ndarray:
        with torch.no_grad():
            probs = torch.softmax(self.net(torch.as_tensor(seen)), dim=-1).double().numpy()
        drawn = self.rng.random(len(probs))
        return np.minimum((probs.cumsum(axis=1) < drawn[:, None]).sum(axis=1), probs.shape[1] - 1)


PLAY_MODES = ("sample", "greedy")


class PGOption(Hierarchy):
    """PG-option: the policy-gradient selector choosing between learned options, trained in a league.

    ``play``: ``greedy`` (the default, as the trainers evaluate) takes the most probable option;
    ``sample`` draws each from the selector's softmax, with a generator seeded at reset (one game per
    seed; a batch of games shares one generator).
    """

    def __init__(self, checkpoint: str | None = None, play: str = "greedy"):
        net, paths = load_selector(checkpoint or DEFAULT_SELECTOR)
        self.play = play
        if self.play not in PLAY_MODES:
            raise PluginError(f"pg_option: play={self.play!r}; choose {' or '.join(PLAY_MODES)}")
        chooser = SamplingChooser(net) if self.play == "sample" else GreedyChooser(net)
        super().__init__(chooser, dict(zip(option_names(len(paths)), paths)))
        self.files += selector_files(checkpoint or DEFAULT_SELECTOR)
        self.selector = net

    def reset(self, side, seed) -> None:
        super().reset(side, seed)
        if isinstance(self.choose, SamplingChooser):
            self.choose.rng = np.random.default_rng(seed)


class PGOptionPaper(PGOption):
    """PG-option as the paper trains it: REINFORCE against scripted over the four SAC options (the paper's row)."""

    def __init__(self, checkpoint: str | None = None, play: str = "greedy"):
        super().__init__(checkpoint or PAPER_SELECTOR, play)


DEFAULT_EGREEDY = CHECKPOINTS / "egreedy"


class EGreedyOption(Hierarchy):
    """The traditional option method: SMDP Q-learning over the four options, the highest value chosen."""

    def __init__(self, checkpoint: str | None = None):
        net, paths = load_selector(checkpoint or DEFAULT_EGREEDY, kind="q_values")
        super().__init__(GreedyChooser(net), dict(zip(option_names(len(paths)), paths)))
        self.files += selector_files(checkpoint or DEFAULT_EGREEDY)
        self.q_values = net
