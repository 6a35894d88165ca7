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
| checkpoint | a folder: ``selector.json`` and ``selector.pt``, in the one format (:mod:`duel.io.checkpoint`, kind ``selector``) |

``selector.json`` names the option checkpoints the selector was trained with (``options``: each
description's path, relative to the selector's folder or absolute, and its SHA-256, in the order of its
outputs), so that a selector is never flown on options it did not learn to choose between.

Plug-ins: ``pg_option`` flies the selector of ``duel train pg-option --preset league5``
(``agents/checkpoints/league/selector``) over five fixed options (the four and FLAT, all PPO, trained in a
league); ``pg_option_joint`` the hierarchy of ``--preset league`` (``agents/checkpoints/joint/hierarchy``): the
four options and the selector trained together on the outcome; ``pg_option_paper`` the paper preset's
(``agents/checkpoints/selector``, REINFORCE against ``scripted``) over the four SAC options;
``pg_option[checkpoint=DIR]`` another selector folder, with the options it names.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Annotated, ClassVar, Literal

import numpy as np
from duel_agents.options import NAMES, OBS_SIZE, OPTION_SETS, STATES, WITH_FLAT, option_names
from duel_agents.policies.features import OptionFeatures
from duel_agents.policies.hierarchy import Hierarchy
from duel_agents.policies.option_agent import CHECKPOINTS
from duel_agents.policies.policy_file import UPGRADE, check_policy_file
from duel_agents.torch_threads import torch
from pydantic import AfterValidator, model_validator
from torch import nn

from duel.arena.fingerprint import file_sha256
from duel.errors import PluginError
from duel.io.checkpoint import (
    Checkpoint,
    Sha256,
    Strict,
    files,
    load_weights,
    read_description,
    read_weights,
    write_checkpoint,
)
from duel.io.read import DESCRIPTION, read_bytes, shown

DEFAULT_SELECTOR = CHECKPOINTS / "league" / "selector"
"""``pg_option``: the selector of ``duel train pg-option --preset league5``, over its five fixed options."""
JOINT_SELECTOR = CHECKPOINTS / "joint" / "hierarchy"
"""``pg_option_joint``: the hierarchy of ``duel train pg-option --preset league``, options and selector trained
together."""
PAPER_SELECTOR = CHECKPOINTS / "selector"
"""The paper preset's selector (REINFORCE against scripted, over the SAC options): ``pg_option_paper``."""
NETWORKS = {"policy": "logits", "q_values": "q_values"}
"""What a selector's outputs are, by the name its trainer and loader give them."""
HOLDS = {"logits": "a policy-gradient selector (train selector)", "q_values": "an option Q-network (train egreedy)"}


class SelectorNet(nn.Module):
    """Option observation (k, 15) -> logits (k, 4) (or ``outputs`` numbers: 1 for a value baseline)."""

    def __init__(
        self,
        hidden: tuple[int, ...] = (64, 64),
        state: str = "heading",
        outputs: int = len(NAMES),
        without: tuple[str, ...] = (),
    ):
        super().__init__()
        from duel_agents.envs.option_env import observation_space  # the env's module imports the policies' own

        self.features = OptionFeatures(observation_space(), state)
        layers, width = [], self.features.features_dim
        for size in hidden:
            layers += [nn.Linear(width, size), nn.Tanh()]
            width = size
        layers.append(nn.Linear(width, outputs))
        self.body = nn.Sequential(*layers)
        self.hidden, self.state, self.without = tuple(hidden), state, tuple(without)
        # Not a weight: the file's "without" sets it, so an ablated selector's weights load as any other's.
        removed = [name in without for name in option_names(outputs)] if without else [False] * outputs
        self.register_buffer("removed", torch.tensor(removed), persistent=False)

    def forward(self, seen: torch.Tensor) -> torch.Tensor:
        """Logits; an option the selector is trained ``without`` gets -1e9 (never chosen, no NaN in entropies)."""
        return self.body(self.features(seen)).masked_fill(self.removed, -1e9)


def save_selector(
    net: SelectorNet, folder: str | Path, option_paths: list[str], extra: dict | None = None, kind: str = "policy"
) -> None:
    """Write ``selector.json`` and ``selector.pt`` into ``folder`` (``kind``: ``policy``, the PG selector's
    logits, or ``q_values``; ``extra``: what the trainer notes in its provenance).

    ``option_paths`` are stored relative to ``folder`` when they lie beside it,
    so a folder of options and selector can be moved as a whole.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    options = {}
    for name, path in zip(option_names(len(option_paths)), option_paths):
        path = Path(path).resolve()
        try:
            shown_path = os.path.relpath(path, folder.resolve())
        except ValueError:
            shown_path = str(path)
        options[name] = {"path": shown_path, "sha256": file_sha256(path)}
    fields = {
        "kind": "selector",
        "network": NETWORKS[kind],
        "features": net.state,
        "sizes": {"observation": OBS_SIZE, "action": net.body[-1].out_features, "hidden": list(net.hidden)},
        "options": options,
        **({"without": list(net.without)} if net.without else {}),
    }
    write_checkpoint(folder / "selector.json", SelectorCheckpoint, fields, net.state_dict(), extra)


def load_selector(folder: str | Path, kind: str = "policy") -> tuple[SelectorNet, list[str]]:
    """(the network, the paths of its options), or one line naming the file and what does not fit.

    ``kind``: ``policy`` (logits of the PG selector) or ``q_values`` (the ε-greedy baseline's option values);
    a folder of the other kind is refused. Every field is checked, and so are the options' own descriptions
    and weights files, before any network is built or any weights read.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise PluginError(f"{folder}: no such selector folder")
    described = folder / "selector.json"
    if not described.is_file():
        raise PluginError(f"{folder}: no selector.json (not a selector folder)")
    meta = read_description(described, SelectorCheckpoint)
    if meta.network != NETWORKS[kind]:
        raise PluginError(f"{described}: holds {HOLDS[meta.network]}, not {HOLDS[NETWORKS[kind]]}")
    paths = []
    for name, entry in meta.options.items():
        path = Path(entry.path) if Path(entry.path).is_absolute() else folder / entry.path
        if not path.is_file():
            raise PluginError(f"{described}: its option {name} ({path}) is missing")
        check_policy_file(path)
        if hashlib.sha256(read_bytes(path, DESCRIPTION)).hexdigest() != entry.sha256:
            raise PluginError(
                f"{described}: option {name} at {path} is not the one the selector was trained with "
                "(its SHA-256 differs); retrain the selector on these options"
            )
        paths.append(str(path))
    raw = read_weights(described, meta, _net)
    return load_weights(_net(meta), raw, described.with_name(meta.weights.file), described), paths


def selector_files(folder: str | Path) -> list[Path]:
    """A selector folder's own files (its options are the hierarchy's), for :mod:`duel.arena.fingerprint`."""
    described = Path(folder) / "selector.json"
    return files(described, read_description(described, SelectorCheckpoint))


def _net(meta: SelectorCheckpoint) -> SelectorNet:
    return SelectorNet(tuple(meta.sizes.hidden), meta.features, outputs=meta.sizes.action, without=tuple(meta.without))


def _path(path: str) -> str:
    """A path an option's description may lie at: one the file system can be asked about."""
    if not 0 < len(path) <= 4096 or not path.isprintable() or any(len(part) > 255 for part in path.split("/")):
        raise ValueError("is not a path")
    return path


class OptionEntry(Strict):
    path: Annotated[str, AfterValidator(_path)]
    sha256: Sha256


class SelectorCheckpoint(Checkpoint):
    """A selector's ``selector.json``: its options, in the order of its outputs."""

    upgrade: ClassVar[str] = UPGRADE
    kind: Literal["selector"]
    network: Literal[tuple(HOLDS)]
    features: Literal[STATES]
    options: dict[str, OptionEntry]
    without: list[Literal[tuple(WITH_FLAT)]] = []
    """Options the selector was trained never to choose (an ablation): it never does."""

    @model_validator(mode="after")
    def _fits(self):
        if not set(self.without) < set(self.options):
            raise ValueError(
                f"without {shown(self.without)}: it must leave one of its options {shown(list(self.options))}"
            )
        if tuple(self.options) not in OPTION_SETS:
            raise ValueError(
                f"the selector chooses between {shown(list(self.options))}, this version's options are "
                f"{' or '.join(str(list(names)) for names in OPTION_SETS)}"
            )
        if self.sizes.observation != OBS_SIZE or self.sizes.action != len(self.options):
            raise ValueError(
                f"sizes {self.sizes.observation} -> {self.sizes.action}: this version feeds a selector the "
                f"option observation ({OBS_SIZE}) and it chooses one of its {len(self.options)} options"
            )
        return self


class OptionChooser:
    """Play: the option with the highest output (the selector's most probable, or the highest Q-value); or, to play
    as trained (``sample``), each new option drawn from the selector's softmax, from a generator seeded at reset."""

    def __init__(self, net: SelectorNet, sample: bool = False):
        self.net = net
        self.rng = np.random.default_rng() if sample else None

    def __call__(self, seen: np.ndarray, info: dict) -> np.ndarray:
        with torch.no_grad():
            outputs = self.net(torch.as_tensor(seen))
            if self.rng is None:
                return outputs.argmax(dim=-1).numpy()
            probs = torch.softmax(outputs, dim=-1).double().numpy()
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
        super().__init__(OptionChooser(net, self.play == "sample"), dict(zip(option_names(len(paths)), paths)))
        self.files += selector_files(checkpoint or DEFAULT_SELECTOR)
        self.selector = net

    def reset(self, side, seed) -> None:
        super().reset(side, seed)
        if self.choose.rng is not None:
            self.choose.rng = np.random.default_rng(seed)


class PGOptionJoint(PGOption):
    """The four options and the selector trained together on the outcome: ahead on scripted, exploitable (0.87)."""

    def __init__(self, checkpoint: str | None = None, play: str = "greedy"):
        super().__init__(checkpoint or JOINT_SELECTOR, play)


class PGOptionPaper(PGOption):
    """PG-option as the paper trains it: REINFORCE against scripted over the four SAC options (the paper's row)."""

    def __init__(self, checkpoint: str | None = None, play: str = "greedy"):
        super().__init__(checkpoint or PAPER_SELECTOR, play)


DEFAULT_EGREEDY = CHECKPOINTS / "egreedy"


class EGreedyOption(Hierarchy):
    """The traditional option method: SMDP Q-learning over the four options, the highest value chosen."""

    def __init__(self, checkpoint: str | None = None):
        net, paths = load_selector(checkpoint or DEFAULT_EGREEDY, kind="q_values")
        super().__init__(OptionChooser(net), dict(zip(option_names(len(paths)), paths)))
        self.files += selector_files(checkpoint or DEFAULT_EGREEDY)
        self.q_values = net
