"""A trained option policy as data: ``best.json`` (what the network is) and ``best.pt`` (its weights).

SB3 saves a model as a zip that unpickles on load, so a crafted file runs its
payload on whoever loads it. The plug-ins therefore never load that zip: each
training writes the actor beside it as plain data, which
``torch.load(weights_only=True)`` reads without running anything, and the
SB3 zip (``last.zip``) serves ``--resume`` alone.

``best.json``:

| key | what |
|---|---|
| ``format`` | ``"duel-option-policy"``, version ``1`` |
| ``task`` | the option (AG, QE, SC, QP) or FLAT |
| ``observation_size`` | 15, or 13 for a policy that reads the eq. 8 vector alone |
| ``state`` | the features it reads (:mod:`agents.policies.features`) |
| ``net_arch`` | hidden widths of the actor (ReLU between) |
| ``prior`` | the controller whose actions it corrects (one of :data:`agents.options.PRIORS`), or null |
| ``weights`` | the weights file, beside it, and its SHA-256 |

The network is the SAC actor's deterministic path: features, the hidden
layers, the mean, tanh.
"""

from __future__ import annotations

import json
import math
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from torch import nn

from agents.options import OBS_SIZE, STATES, TASKS, prior_problem
from agents.policies.features import OptionFeatures
from agents.torch_threads import torch
from duel.arena.fingerprint import file_sha256
from duel.errors import PluginError
from duel.io.files import replacing_path, write_json

FORMAT, VERSION = "duel-option-policy", 1
OBSERVATION_SIZES = (OBS_SIZE, 13)
"""15: the eq. 8 vector and the opponent's pitch and heading; 13: the eq. 8 vector alone."""


class OptionActor(nn.Module):
    """The SAC actor's deterministic action: tanh(mu(hidden(features(obs))))."""

    def __init__(self, observation_size: int, state: str, net_arch: list[int]):
        super().__init__()
        space = gym.spaces.Box(-np.inf, np.inf, (observation_size,), np.float32)
        self.features_extractor = OptionFeatures(space, state)
        layers, width = [], self.features_extractor.features_dim
        for hidden in net_arch:
            layers += [nn.Linear(width, hidden), nn.ReLU()]
            width = hidden
        self.latent_pi = nn.Sequential(*layers)
        self.mu = nn.Linear(width, 3)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.mu(self.latent_pi(self.features_extractor(obs))))


def export_policy(model, path: str | Path, task: str) -> Path:
    """Write ``model``'s actor (an SB3 SAC model of an option task) as ``path`` (.json) and its .pt."""
    path = Path(path)
    actor = model.policy.actor
    features = actor.features_extractor
    observation_size = int(model.observation_space.shape[0])
    net_arch = [m.out_features for m in actor.latent_pi if isinstance(m, nn.Linear)]
    weights = {
        k: v for k, v in actor.state_dict().items() if k.split(".")[0] in ("features_extractor", "latent_pi", "mu")
    }
    meta = {
        "format": FORMAT,
        "version": VERSION,
        "task": task,
        "observation_size": observation_size,
        "state": features.state,
        "net_arch": net_arch,
        "prior": getattr(model, "option_prior", None),
    }
    problem = _check(meta)
    if problem:  # what is written is what the loaders accept
        raise PluginError(f"{path}: not written, the policy is none this version loads ({problem})")
    return write_description(path, weights, meta)


def write_description(path: Path, weights: dict, meta: dict) -> Path:
    """``weights`` (tensors) as the .pt beside ``path``, then ``meta`` with the file's name and SHA-256 as
    ``path`` (JSON): what :func:`read_description` reads back."""
    weights_path = path.with_suffix(".pt")
    with replacing_path(weights_path) as p:
        torch.save(weights, p)
    meta = {**meta, "weights": {"file": weights_path.name, "sha256": file_sha256(weights_path)}}
    write_json(path, meta)
    return path


def load_policy_file(path: str | Path) -> tuple[OptionActor, dict]:
    """(the actor, its description) from a ``best.json``, or one line naming the file and the fault."""
    path = Path(path)
    if path.is_dir():
        path = path / "best.json"
    if path.suffix == ".zip":
        raise PluginError(
            f"{path}: an SB3 training checkpoint, which unpickles (it can run code) and is "
            "not loaded as a policy; use the best.json written beside it, or convert a zip you "
            "trust with: duel train export-policy ZIP TASK"
        )
    meta, weights = read_description(path, _check, _actor)
    return load_weights(_actor(meta), weights, path), meta


def check_policy_file(path: Path) -> dict:
    """The description of an option's ``best.json``, with its weights file checked as
    :func:`load_policy_file` checks it, and nothing built or loaded."""
    return read_description(path, _check, _actor)[0]


def _actor(meta: dict) -> OptionActor:
    return OptionActor(meta["observation_size"], meta["state"], meta["net_arch"])


DESCRIPTION_LIMIT = 1 << 20
"""Bytes a description (JSON) may have: the shipped ones have under 1 KiB."""


def read_json(path: Path, what: str = "policy description") -> Any:
    """The JSON of a description file no larger than :data:`DESCRIPTION_LIMIT`, or one line naming the fault."""
    if not path.is_file():
        raise PluginError(f"{path}: no such {what}")
    size = path.stat().st_size
    if size > DESCRIPTION_LIMIT:
        raise PluginError(f"{path}: {size} bytes, too big for a {what} (at most {DESCRIPTION_LIMIT})")
    try:
        return json.loads(path.read_bytes())
    except (ValueError, RecursionError) as err:
        raise PluginError(f"{path}: not a {what} (not JSON: {type(err).__name__})") from None


def read_description(
    path: Path, check: Callable[[Any], str | None], build: Callable[[dict], nn.Module]
) -> tuple[dict, Path]:
    """A policy description (JSON) that ``check`` accepts, and its weights file beside it, which must be no
    bigger than the tensors of ``build(description)`` need and match the SHA-256 the description records; or
    one line naming the file and the fault. Nothing is read from the weights before their size is checked."""
    meta = read_json(path)
    problem = check(meta) or _check_weights(meta)
    if problem:
        raise PluginError(f"{path}: not a policy this version loads ({problem})")
    weights = path.with_name(meta["weights"]["file"])
    if not weights.is_file():
        raise PluginError(f"{path}: its weights file {weights.name} is missing")
    check_weights_file(weights, expected_tensors(build, meta), path, meta["weights"]["sha256"])
    return meta, weights


def policy_files(path: str | Path, name: str) -> list[Path]:
    """A loaded policy's description (``path``, or ``path/name`` for a folder) and its weights file: what a
    tournament fingerprints (:mod:`duel.arena.fingerprint`), so that a retrained policy never inherits old games."""
    path = Path(path)
    path = path / name if path.is_dir() else path
    return [path, path.with_name(read_json(path)["weights"]["file"])]


Tensors = dict[str, tuple[tuple[int, ...], torch.dtype]]
"""A state dict's names and their tensors' shapes and dtypes."""


def tensors_of(state) -> Tensors | None:
    """The names, shapes and dtypes of ``state``, a state dict of tensors alone; None for anything else (not a
    dict, or holding other values): weights are exactly a network's when ``tensors_of`` gives the same for
    both."""
    if not isinstance(state, dict) or not all(isinstance(value, torch.Tensor) for value in state.values()):
        return None
    return {key: (tuple(value.shape), value.dtype) for key, value in state.items()}


def expected_tensors(build: Callable[[dict], nn.Module], meta: dict) -> Tensors:
    """The state dict ``build(meta)`` has, built on torch's meta device: shapes only, no memory."""
    with torch.device("meta"):
        net = build(meta)
    return tensors_of(net.state_dict())


def weights_limit(tensors: Tensors) -> int:
    """Bytes a ``torch.save`` of these tensors may take: their data and, generously, the zip around it
    (about 400 bytes a tensor and 3 KiB in all, measured on the shipped files)."""
    data = sum(math.prod(shape) * torch.empty(0, dtype=dtype).element_size() for shape, dtype in tensors.values())
    return data + 16384 + 2048 * len(tensors)


def check_weights_file(weights: Path, tensors: Tensors, described_by: Path, sha256: str | None = None) -> None:
    """Refuse, in one line, a weights file bigger than ``tensors`` need, other than the ``sha256`` recorded,
    or not in torch's zip format with every record stored as it is: a record's size is then what torch
    allocates for it, and no legacy (non-zip) file, whose pickle names the sizes to allocate, reaches
    ``torch.load``. The size comes first: nothing of the file is read before it."""
    limit = weights_limit(tensors)
    size = weights.stat().st_size
    if size > limit:
        raise PluginError(
            f"{weights}: {size} bytes, more than the weights {described_by.name} describes take (at most {limit})"
        )
    if sha256 is not None and file_sha256(weights) != sha256:
        raise PluginError(f"{weights}: does not match the SHA-256 in {described_by.name} (changed or damaged)")
    problem = torch_zip_problem(weights, limit)
    if problem:
        raise PluginError(f"{weights}: not a weights file as torch.save writes one ({problem})")


def torch_zip_problem(source, limit: int) -> str | None:
    """Why ``source`` (a path or a binary file) is not a torch zip of stored records of ``limit`` bytes in
    all, or None."""
    try:
        with zipfile.ZipFile(source) as archive:
            records = archive.infolist()
    except (zipfile.BadZipFile, OSError, ValueError):
        return "not torch's zip format"
    if any(r.compress_type != zipfile.ZIP_STORED for r in records):
        return "compressed records"
    if sum(r.file_size for r in records) > limit:
        return f"records of more than {limit} bytes"
    return None


def load_weights(net: nn.Module, weights: Path, described_by: Path) -> nn.Module:
    """``net`` with the tensors of ``weights`` (read as data only, once :func:`check_weights_file` has passed
    them), which must be exactly its own in names, shapes and dtypes; in eval mode."""
    try:
        loaded = torch.load(weights, weights_only=True, map_location="cpu")
    except Exception as err:  # noqa: BLE001 - unpickling refused or a damaged zip: an unusable file
        raise PluginError(f"{weights}: not the weights {described_by.name} describes ({type(err).__name__})") from None
    if tensors_of(loaded) != tensors_of(net.state_dict()):
        raise PluginError(f"{weights}: not the weights {described_by.name} describes (other tensors, shapes or types)")
    net.load_state_dict(loaded)
    return net.eval()


def _check_weights(meta: dict) -> str | None:
    weights = meta.get("weights")
    if (
        not isinstance(weights, dict)
        or not isinstance(weights.get("file"), str)
        or not isinstance(weights.get("sha256"), str)
    ):
        return "no weights file and SHA-256"
    if Path(weights["file"]).name != weights["file"] or not weights["file"].isprintable():
        return "the weights file must lie beside it"
    return None


def widths_problem(name: str, widths) -> str | None:
    """Why ``widths`` are no hidden layers (1 to 8 widths of 1 to 4096), or None."""
    if (
        not isinstance(widths, list)
        or not 1 <= len(widths) <= 8
        or not all(type(w) is int and 1 <= w <= 4096 for w in widths)
    ):
        return f"{name} is not 1 to 8 widths of 1 to 4096"
    return None


def _check(meta) -> str | None:
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        return f"format is not {FORMAT!r}"
    if meta.get("version") != VERSION:
        return f"version {meta.get('version')!r}, expected {VERSION}"
    if not isinstance(meta.get("task"), str) or meta["task"] not in TASKS:
        return f"task {meta.get('task')!r} is none of {', '.join(TASKS)}"
    if type(meta.get("observation_size")) is not int or meta["observation_size"] not in OBSERVATION_SIZES:
        return f"observation size {meta.get('observation_size')!r}, expected one of {OBSERVATION_SIZES}"
    if (
        not isinstance(meta.get("state"), str)
        or meta["state"] not in STATES
        or (meta["state"] == "heading" and meta["observation_size"] != OBS_SIZE)
    ):
        return f"state {meta.get('state')!r}"
    return widths_problem("net_arch", meta.get("net_arch")) or prior_problem(meta.get("prior"))


__all__ = [
    "OBSERVATION_SIZES",
    "OptionActor",
    "Tensors",
    "check_policy_file",
    "check_weights_file",
    "expected_tensors",
    "export_policy",
    "load_policy_file",
    "load_weights",
    "policy_files",
    "read_description",
    "read_json",
    "tensors_of",
    "torch_zip_problem",
    "weights_limit",
    "widths_problem",
    "write_description",
]
