"""One checkpoint format: a description (JSON) and the weights it names beside it, one writer and one reader.

Every learned policy duel flies is two files: its weights, a state dict of tensors as ``torch.save`` writes
it, and a description, written by :func:`write_checkpoint` and read by :func:`read_description` (and
:func:`load_checkpoint`, which loads the weights too):

| key | what |
|---|---|
| ``format``, ``version`` | ``"duel-checkpoint"``, ``1`` |
| ``kind`` | what it flies as (``duel_agents``: ``option``, ``game`` or ``selector``) |
| ``network`` | what its weights build (``duel_agents``: ``sac_actor``, ``ppo``, ``logits`` or ``q_values``) |
| ``sizes`` | ``observation`` and ``action`` (the network's inputs and outputs) and ``hidden`` (its layers' widths) |
| ``weights`` | the weights file, beside it, and its SHA-256 |
| ``provenance`` | ``record``: the ``provenance.json`` of the training that wrote it (in its output folder: this one, or the one above a snapshot's); and what the trainer noted (its env steps, its episodes) |

A kind adds fields of its own: its schema, a subclass of :class:`Checkpoint`, is the plug-ins' (duel never
imports them). Reading is bounded as every file duel reads (:mod:`duel.io.read`): the description's size and
nesting, then its schema; then the weights' size against the tensors of the network described (built on
torch's meta device), the SHA-256 of the bytes read and torch's zip format with every record stored; and the
bytes read once are the bytes loaded, weights only (:func:`duel.io.read.tensors`), whatever the file becomes.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import math
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, StrictFloat, StrictInt, ValidationError

from duel.errors import PluginError
from duel.io.files import replacing_path, write_json
from duel.io.read import DESCRIPTION, WEIGHTS, first_problem, read_bytes, read_json, shown, tensors

FORMAT, VERSION = "duel-checkpoint", 1
PROVENANCE = "provenance.json"


def _beside(name: str) -> str:
    if not 0 < len(name) <= 255 or not name.isprintable() or name in (".", "..") or Path(name).name != name:
        raise ValueError("the weights file must lie beside it")
    return name


class Strict(BaseModel):
    model_config = ConfigDict(strict=True, extra="forbid")


Sha256 = Annotated[str, Field(pattern=r"^[0-9a-f]{64}$")]
Widths = Annotated[list[Annotated[int, Field(ge=1, le=4096)]], Field(min_length=1, max_length=8)]
"""Hidden layers: 1 to 8 widths of 1 to 4096."""


Note = StrictInt | StrictFloat | Annotated[str, Field(max_length=4096)] | None
"""What a trainer notes in a checkpoint's provenance: used by nothing that flies."""


class WeightsFile(Strict):
    file: Annotated[str, AfterValidator(_beside)]
    sha256: Sha256


class Sizes(Strict):
    observation: Annotated[int, Field(ge=1, le=4096)]
    action: Annotated[int, Field(ge=1, le=64)]
    hidden: Widths


class Checkpoint(Strict):
    """The fields every description has; a kind's schema narrows ``kind`` and ``network`` and adds its own."""

    upgrade: ClassVar[str] = ""
    """The command that rewrites a description an earlier version wrote: the refusal of one names it."""
    format: Literal[FORMAT]
    version: Annotated[int, Field(ge=VERSION, le=VERSION)]
    kind: str
    network: str
    sizes: Sizes
    weights: WeightsFile
    provenance: Annotated[dict[Annotated[str, Field(max_length=64)], Note], Field(max_length=64)] = {}


def described(data: Any, schema: type[Checkpoint], path: Path) -> Checkpoint:
    """``data`` (a parsed description of ``path``) checked by ``schema``, or one line naming the field."""
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        found = data.get("format") if isinstance(data, dict) else type(data).__name__
        later = f"; rewrite one an earlier version wrote with: {schema.upgrade}" if schema.upgrade else ""
        raise PluginError(f"{path}: not a {FORMAT} description (format {shown(found)}){later}")
    try:
        return schema.model_validate(data)
    except ValidationError as err:
        first = err.errors(include_url=False)[0]
        # a schema's own check across fields says which fields, in its own words
        problem = first["msg"].removeprefix("Value error, ") if not first["loc"] else first_problem(err)
        raise PluginError(f"{path}: not a checkpoint this version loads ({problem})") from None


def read_description(path: str | Path, schema: type[Checkpoint]) -> Checkpoint:
    """The description at ``path``, bounded before it is parsed and checked by ``schema``; nothing else read."""
    return described(read_json(path, DESCRIPTION), schema, Path(path))


def files(path: str | Path, meta: Checkpoint) -> list[Path]:
    """A checkpoint's files: its description and its weights (what a tournament fingerprints)."""
    return [Path(path), Path(path).with_name(meta.weights.file)]


def write_checkpoint(path: str | Path, schema: type[Checkpoint], fields: dict, state: dict, notes=None) -> Path:
    """``state`` (a state dict) as the ``.pt`` beside ``path``, then the description of ``fields`` (all but the
    format, the weights and the provenance) as ``path``; refused in one line, with nothing written, when
    ``schema`` would not read it back."""
    path = Path(path)
    weights = path.with_suffix(".pt")
    meta = {
        "format": FORMAT,
        "version": VERSION,
        **fields,
        "weights": {"file": weights.name, "sha256": "0" * 64},
        "provenance": {"record": PROVENANCE, **(notes or {})},
    }
    described(meta, schema, path)  # before anything is written
    import torch  # here: duel runs without torch; only the learned plug-ins and the trainers write weights

    with replacing_path(weights) as temporary:
        torch.save(state, temporary)
        meta["weights"]["sha256"] = hashlib.sha256(temporary.read_bytes()).hexdigest()
    return write_description(path, schema, meta)


def write_description(path: str | Path, schema: type[Checkpoint], meta: dict) -> Path:
    """``meta`` as the description ``path``, or one line, with nothing written, when ``schema`` would refuse it."""
    described(meta, schema, Path(path))
    return write_json(path, meta)


def read_weights(path: str | Path, meta: Checkpoint, build: Callable[[Any], Any]) -> bytes:
    """The bytes of the weights file the description at ``path`` names, read once, or one line refusing a file
    bigger than the tensors of ``build(meta)`` need, other than the SHA-256 recorded, or not in torch's zip
    format with every record stored. The size comes first, from the open file: nothing of it is read before."""
    path = Path(path)
    weights = path.with_name(meta.weights.file)
    if not weights.is_file():
        raise PluginError(f"{path}: its weights file {weights.name} is missing")
    import torch

    with torch.device("meta"):  # the network described, as shapes only: no memory
        net = build(meta)
    limit = weights_limit(tensors_of(net.state_dict()))
    kind = dataclasses.replace(
        WEIGHTS, name=f"weights file {path.name} describes", max_bytes=min(limit, WEIGHTS.max_bytes)
    )
    raw = read_bytes(weights, kind)
    if hashlib.sha256(raw).hexdigest() != meta.weights.sha256:
        raise PluginError(f"{weights}: does not match the SHA-256 in {path.name} (changed or damaged)")
    problem = torch_zip_problem(io.BytesIO(raw), limit)
    if problem:
        raise PluginError(f"{weights}: not a weights file as torch.save writes one ({problem})")
    return raw


def load_weights(net, raw: bytes, weights: Path, described_by: Path):
    """``net`` with the tensors ``raw`` holds (loaded as data only), which must be exactly its own in names,
    shapes and dtypes; in eval mode."""
    try:
        loaded = tensors(raw)
    except Exception as err:  # noqa: BLE001 - unpickling refused or a damaged zip: an unusable file
        raise PluginError(f"{weights}: not the weights {described_by.name} describes ({type(err).__name__})") from None
    if tensors_of(loaded) != tensors_of(net.state_dict()):
        raise PluginError(f"{weights}: not the weights {described_by.name} describes (other tensors, shapes or types)")
    net.load_state_dict(loaded)
    return net.eval()


def load_checkpoint(path: str | Path, schema: type[Checkpoint], build: Callable[[Any], Any]):
    """(the network ``build`` makes of the description at ``path``, with its weights; the description)."""
    path = Path(path)
    meta = read_description(path, schema)
    raw = read_weights(path, meta, build)
    return load_weights(build(meta), raw, path.with_name(meta.weights.file), path), meta


def tensors_of(state) -> dict | None:
    """The names, shapes and dtypes of ``state``, a state dict of tensors alone; None for anything else: weights
    are exactly a network's when ``tensors_of`` gives the same for both."""
    import torch

    if not isinstance(state, dict) or not all(isinstance(value, torch.Tensor) for value in state.values()):
        return None
    return {key: (tuple(value.shape), value.dtype) for key, value in state.items()}


def weights_limit(tensors: dict) -> int:
    """Bytes a ``torch.save`` of these tensors may take: their data and, generously, the zip around it
    (about 400 bytes a tensor and 3 KiB in all, measured on the shipped files)."""
    import torch

    data = sum(math.prod(shape) * torch.empty(0, dtype=dtype).element_size() for shape, dtype in tensors.values())
    return data + 16384 + 2048 * len(tensors)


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
