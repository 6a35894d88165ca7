"""A trained option policy as data: ``best.json`` (what the network is) and ``best.pt`` (its weights).

SB3 saves a model as a zip that unpickles on load, so a crafted file runs its
payload on whoever loads it. The plug-ins therefore never load that zip: each
training writes the actor beside it as plain data, which
torch reads weights-only (:func:`duel.io.read.tensors`) without running anything, and the
SB3 zip (``last.zip``) is kept for ``duel train export-policy`` of a zip one trusts.

``best.json``:

| key | what |
|---|---|
| ``format`` | ``"duel-option-policy"``, version ``1`` |
| ``task`` | the option (AG, QE, SC, QP) or FLAT |
| ``observation_size`` | 15, or 13 for a policy that reads the eq. 8 vector alone |
| ``state`` | the features it reads (:mod:`duel_agents.policies.features`) |
| ``net_arch`` | hidden widths of the actor (ReLU between) |
| ``prior`` | the controller whose actions it corrects (one of :data:`duel_agents.options.PRIORS`), or null |
| ``weights`` | the weights file, beside it, and its SHA-256 |

The network is the SAC actor's deterministic path: features, the hidden
layers, the mean, tanh.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import math
import re
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, ClassVar

import gymnasium as gym
import numpy as np
from duel_agents.options import OBS_SIZE, STATES, TASKS, prior_problem
from duel_agents.policies.features import OptionFeatures
from duel_agents.torch_threads import torch
from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)
from torch import nn

from duel.arena.fingerprint import file_sha256
from duel.errors import PluginError
from duel.io.files import replacing_path, write_json
from duel.io.read import DESCRIPTION, WEIGHTS, first_problem, read_bytes, read_json, tensors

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
    problem = fields_problem(OptionLayout, meta)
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
    meta, weights = read_description(path, OptionDescription, _actor)
    return load_weights(_actor(meta), weights, path.with_name(meta["weights"]["file"]), path), meta


def check_policy_file(path: Path) -> dict:
    """The description of an option's ``best.json``, with its weights file checked as
    :func:`load_policy_file` checks it, and nothing built or loaded."""
    return read_description(path, OptionDescription, _actor)[0]


def _actor(meta: dict) -> OptionActor:
    return OptionActor(meta["observation_size"], meta["state"], meta["net_arch"])


def said(value: Any) -> str:
    """``value`` as a one-line error quotes it: its ``repr``, which escapes controls, cut to 100 characters."""
    text = repr(value)
    return text if len(text) <= 100 else text[:97] + "..."


def rule(problem: Callable[[Any], str | None]) -> BeforeValidator:
    """A field that ``problem`` (why a value is none the field takes, or None) checks before pydantic types
    it: the error line then says what the field must be, in the words of the description's table."""

    def check(value):
        fault = problem(value)
        if fault:
            raise ValueError(fault)
        return value

    return BeforeValidator(check)


class Fields(BaseModel):
    """A description's fields, each checked by its rule, then typed. A field left out reads as null, which
    its rule names; fields beside them (what a training notes: its steps, its episodes) are used by nothing
    that flies, and kept as they are."""

    model_config = ConfigDict(strict=True, extra="allow")
    not_an_object: ClassVar[str] = "not a JSON object"

    @model_validator(mode="before")
    @classmethod
    def _absent_is_null(cls, data):
        if not isinstance(data, dict):
            raise ValueError(cls.not_an_object)  # noqa: TRY004 - pydantic reports a ValueError as the field's fault
        return {**dict.fromkeys(cls.model_fields), **data}


def fields_problem(schema: type[Fields], meta: Any, **context) -> str | None:
    """Why ``meta`` is no ``schema`` (``context``: what its rules compare with), in a few words naming the
    first wrong field, or None."""
    try:
        schema.model_validate(meta, context=context)
    except ValidationError as err:
        first = err.errors(include_url=False)[0]
        if first["type"] == "value_error":  # a rule's own words, which name the field
            return first["msg"].removeprefix("Value error, ")
        return first_problem(err)
    return None


SHA256 = re.compile(r"[0-9a-f]{64}")


def sha256_rule(field: str) -> BeforeValidator:
    """A SHA-256 in hex, as :func:`duel.arena.fingerprint.file_sha256` writes it."""
    return rule(
        lambda value: None if isinstance(value, str) and SHA256.fullmatch(value) else f"{field} is not a SHA-256"
    )


def _beside(name) -> str | None:
    if (
        not isinstance(name, str)
        or not 0 < len(name) <= 255
        or not name.isprintable()
        or name in (".", "..")
        or Path(name).name != name
    ):
        return "the weights file must lie beside it"
    return None


class WeightsFile(Fields):
    file: Annotated[str, rule(_beside)]
    sha256: Annotated[str, sha256_rule("weights.sha256")]


Weights = Annotated[
    WeightsFile,
    rule(lambda w: None if isinstance(w, dict) and {"file", "sha256"} <= set(w) else "no weights file and SHA-256"),
]
"""A description's ``weights``: the file beside it and its SHA-256."""


def widths_rule(field: str) -> BeforeValidator:
    return rule(lambda widths: widths_problem(field, widths))


def among(field: str, choices) -> BeforeValidator:
    """One of ``choices`` (strings)."""
    return rule(
        lambda value: (
            None
            if isinstance(value, str) and value in choices
            else f"{field} {said(value)} is none of {', '.join(choices)}"
        )
    )


def equal(field: str, expected) -> BeforeValidator:
    """Exactly ``expected`` (a version: an int, never a float or true)."""
    return rule(
        lambda value: None if type(value) is type(expected) and value == expected else f"{field} is not {expected!r}"
    )


def version_rule(version: int) -> BeforeValidator:
    return rule(
        lambda value: None if type(value) is int and value == version else f"version {said(value)}, expected {version}"
    )


def _observation_size(size) -> str | None:
    if type(size) is int and size in OBSERVATION_SIZES:
        return None
    return f"observation size {said(size)}, expected one of {OBSERVATION_SIZES}"


class OptionLayout(Fields):
    """What an option's network is: the fields of its ``best.json`` but the weights."""

    not_an_object: ClassVar[str] = f"format is not {FORMAT!r}"
    format: Annotated[str, equal("format", FORMAT)]
    version: Annotated[int, version_rule(VERSION)]
    task: Annotated[str, among("task", TASKS)]
    observation_size: Annotated[int, rule(_observation_size)]
    state: str
    net_arch: Annotated[list[int], widths_rule("net_arch")]
    prior: Annotated[str | None, rule(prior_problem)]

    @field_validator("state", mode="before")
    @classmethod
    def _state(cls, state, info: ValidationInfo):
        if (
            not isinstance(state, str)
            or state not in STATES
            or (state == "heading" and info.data.get("observation_size") != OBS_SIZE)
        ):  # the heading features read the opponent's pitch and heading, which 13 observations lack
            raise ValueError(f"state {said(state)}")
        return state


class OptionDescription(OptionLayout):
    """An option's ``best.json``."""

    weights: Weights


def read_description(path: Path, schema: type[Fields], build: Callable[[dict], nn.Module]) -> tuple[dict, bytes]:
    """A policy description (JSON) that ``schema`` accepts, and the bytes of its weights file beside it, which
    must be no bigger than the tensors of ``build(description)`` need and match the SHA-256 the description
    records; or one line naming the file and the fault. Nothing is read from the weights before their size
    is checked, and the bytes checked are the bytes returned: the file is not opened again."""
    meta = read_json(path, DESCRIPTION)
    problem = fields_problem(schema, meta)
    if problem:
        raise PluginError(f"{path}: not a policy this version loads ({problem})")
    weights = path.with_name(meta["weights"]["file"])
    if not weights.is_file():
        raise PluginError(f"{path}: its weights file {weights.name} is missing")
    return meta, read_weights(weights, expected_tensors(build, meta), path, meta["weights"]["sha256"])


class _Beside(Fields):
    weights: Weights


def policy_files(path: str | Path, name: str) -> list[Path]:
    """A loaded policy's description (``path``, or ``path/name`` for a folder) and its weights file: what a
    tournament fingerprints (:mod:`duel.arena.fingerprint`), so that a retrained policy never inherits old games."""
    path = Path(path)
    path = path / name if path.is_dir() else path
    meta = read_json(path, DESCRIPTION)
    problem = fields_problem(_Beside, meta)
    if problem:
        raise PluginError(f"{path}: not a policy this version loads ({problem})")
    return [path, path.with_name(meta["weights"]["file"])]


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


def read_weights(weights: Path, tensors: Tensors, described_by: Path, sha256: str | None = None) -> bytes:
    """The bytes of ``weights``, read once, or one line refusing a file bigger than ``tensors`` need, other
    than the ``sha256`` recorded, or not in torch's zip format with every record stored as it is: a record's
    size is then what torch allocates for it, and no legacy (non-zip) file, whose pickle names the sizes to
    allocate, reaches ``torch.load``. The size comes first, from the open file: nothing of it is read before.
    :func:`load_weights` loads these bytes, so what was checked is what flies, whatever the file becomes."""
    limit = weights_limit(tensors)
    kind = dataclasses.replace(
        WEIGHTS, name=f"weights file {described_by.name} describes", max_bytes=min(limit, WEIGHTS.max_bytes)
    )
    raw = read_bytes(weights, kind)
    if sha256 is not None and hashlib.sha256(raw).hexdigest() != sha256:
        raise PluginError(f"{weights}: does not match the SHA-256 in {described_by.name} (changed or damaged)")
    problem = torch_zip_problem(io.BytesIO(raw), limit)
    if problem:
        raise PluginError(f"{weights}: not a weights file as torch.save writes one ({problem})")
    return raw


def torch_zip_problem(source, limit: int) -> str | None:
    """Why ``source`` (a binary file) is not a torch zip of stored records of ``limit`` bytes in all, or None."""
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


def load_weights(net: nn.Module, raw: bytes, weights: Path, described_by: Path) -> nn.Module:
    """``net`` with the tensors ``raw`` holds (the bytes :func:`read_weights` read from ``weights`` and passed,
    loaded as data only), which must be exactly its own in names, shapes and dtypes; in eval mode."""
    try:
        loaded = tensors(raw)
    except Exception as err:  # noqa: BLE001 - unpickling refused or a damaged zip: an unusable file
        raise PluginError(f"{weights}: not the weights {described_by.name} describes ({type(err).__name__})") from None
    if tensors_of(loaded) != tensors_of(net.state_dict()):
        raise PluginError(f"{weights}: not the weights {described_by.name} describes (other tensors, shapes or types)")
    net.load_state_dict(loaded)
    return net.eval()


def widths_problem(name: str, widths) -> str | None:
    """Why ``widths`` are no hidden layers (1 to 8 widths of 1 to 4096), or None."""
    if (
        not isinstance(widths, list)
        or not 1 <= len(widths) <= 8
        or not all(type(w) is int and 1 <= w <= 4096 for w in widths)
    ):
        return f"{name} is not 1 to 8 widths of 1 to 4096"
    return None


__all__ = [
    "OBSERVATION_SIZES",
    "SHA256",
    "Fields",
    "OptionActor",
    "OptionDescription",
    "OptionLayout",
    "Tensors",
    "Weights",
    "among",
    "check_policy_file",
    "equal",
    "expected_tensors",
    "export_policy",
    "fields_problem",
    "load_policy_file",
    "load_weights",
    "policy_files",
    "read_description",
    "read_weights",
    "rule",
    "said",
    "sha256_rule",
    "tensors_of",
    "torch_zip_problem",
    "version_rule",
    "weights_limit",
    "widths_problem",
    "widths_rule",
    "write_description",
]
