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
| ``state`` | the features it reads (:mod:`agents.features`) |
| ``net_arch`` | hidden widths of the actor (ReLU between) |
| ``prior`` | the plug-in whose actions it corrects, or null |
| ``weights`` | the weights file, beside it, and its SHA-256 |

The network is the SAC actor's deterministic path: features, the hidden
layers, the mean, tanh.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from agents.config import atomic_write
from agents.features import OptionFeatures
from agents.options import OBS_SIZE, STATES, TASKS
from duel.errors import PluginError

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
    weights = {k: v for k, v in actor.state_dict().items() if k.split(".")[0] in ("features_extractor", "latent_pi", "mu")}
    return write_description(path, weights, {
        "format": FORMAT, "version": VERSION, "task": task, "observation_size": observation_size,
        "state": features.state, "net_arch": net_arch, "prior": getattr(model, "option_prior", None)})


def write_description(path: Path, weights: dict, meta: dict) -> Path:
    """``weights`` (tensors) as the .pt beside ``path``, then ``meta`` with the file's name and SHA-256 as
    ``path`` (JSON): what :func:`read_description` reads back."""
    weights_path = path.with_suffix(".pt")
    atomic_write(weights_path, lambda p: torch.save(weights, p))
    meta = {**meta, "weights": {"file": weights_path.name, "sha256": _digest(weights_path)}}
    atomic_write(path, lambda p: p.write_text(json.dumps(meta, indent=2) + "\n"))
    return path


def load_policy_file(path: str | Path) -> tuple[OptionActor, dict]:
    """(the actor, its description) from a ``best.json``, or one line naming the file and the fault."""
    path = Path(path)
    if path.is_dir():
        path = path / "best.json"
    if path.suffix == ".zip":
        raise PluginError(f"{path}: an SB3 training checkpoint, which unpickles (it can run code) and is "
                          "not loaded as a policy; use the best.json written beside it, or convert a zip you "
                          "trust with: duel train export-policy ZIP TASK")
    meta, weights = read_description(path, _check)
    return load_weights(OptionActor(meta["observation_size"], meta["state"], meta["net_arch"]), weights, path), meta


def read_description(path: Path, check: Callable[[Any], str | None]) -> tuple[dict, Path]:
    """A policy description (JSON) that ``check`` accepts, and its weights file beside it, which must match
    the SHA-256 it records; or one line naming the file and the fault."""
    if not path.is_file():
        raise PluginError(f"{path}: no such policy file")
    try:
        meta = json.loads(path.read_bytes())
    except ValueError as err:
        raise PluginError(f"{path}: not a policy description (not JSON: {type(err).__name__})") from None
    problem = check(meta) or _check_weights(meta)
    if problem:
        raise PluginError(f"{path}: not a policy this version loads ({problem})")
    weights = path.with_name(meta["weights"]["file"])
    if not weights.is_file():
        raise PluginError(f"{path}: its weights file {weights.name} is missing")
    if _digest(weights) != meta["weights"]["sha256"]:
        raise PluginError(f"{weights}: does not match the SHA-256 in {path.name} (changed or damaged)")
    return meta, weights


def load_weights(net: nn.Module, weights: Path, described_by: Path) -> nn.Module:
    """``net`` with the tensors of ``weights`` (read as data only), in eval mode."""
    try:
        net.load_state_dict(torch.load(weights, weights_only=True, map_location="cpu"))
    except Exception as err:  # noqa: BLE001 - unpickling refused, wrong keys or shapes: all an unusable file
        raise PluginError(f"{weights}: not the weights {described_by.name} describes ({type(err).__name__})") from None
    return net.eval()


def _check_weights(meta: dict) -> str | None:
    weights = meta.get("weights")
    if not isinstance(weights, dict) or not isinstance(weights.get("file"), str) or not isinstance(
            weights.get("sha256"), str):
        return "no weights file and SHA-256"
    if Path(weights["file"]).name != weights["file"]:
        return "the weights file must lie beside it"
    return None


def _check(meta) -> str | None:
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        return f"format is not {FORMAT!r}"
    if meta.get("version") != VERSION:
        return f"version {meta.get('version')!r}, expected {VERSION}"
    if meta.get("task") not in TASKS:
        return f"task {meta.get('task')!r} is none of {', '.join(TASKS)}"
    if meta.get("observation_size") not in OBSERVATION_SIZES:
        return f"observation size {meta.get('observation_size')!r}, expected one of {OBSERVATION_SIZES}"
    if meta.get("state") not in STATES or (meta["state"] == "heading" and meta["observation_size"] != OBS_SIZE):
        return f"state {meta.get('state')!r}"
    arch = meta.get("net_arch")
    if not isinstance(arch, list) or not 1 <= len(arch) <= 8 or not all(type(w) is int and 1 <= w <= 4096 for w in arch):
        return "net_arch is not 1 to 8 widths of 1 to 4096"
    if meta.get("prior") is not None and not isinstance(meta["prior"], str):
        return "prior is not a plug-in name"
    return None


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


__all__ = ["OptionActor", "export_policy", "load_policy_file", "load_weights", "read_description",
           "write_description"]
