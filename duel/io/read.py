"""The one door through which duel reads a file from disk: bounded before it is read, checked before it is used.

Every kind of file duel reads (results lines, ``tournament.json``, ``standings.json``, a league's
``league.json``, ``provenance.json``, checkpoint descriptions (:mod:`duel.io.checkpoint`), VecNormalize statistics,
SB3's ``data``, scenario TOML, recordings) is a :class:`Kind`: a size cap, checked from the open file's own
``fstat`` before a byte is read (then no more than the cap is read, should the file grow meanwhile), and a
nesting cap, checked by one pass over the bytes before the parser (which recurses) sees them. A schema
(pydantic) then types and bounds every field before any value is used.

A file that fails is one :class:`FileFault` line naming the file and what is wrong with it (the field, for
a schema); nothing read is ever imported, unpickled or executed.

The bytes a check saw are the bytes used: :func:`read_bytes` returns them, and a caller that loads weights
hashes and loads that same buffer rather than opening the file again by name.
"""

from __future__ import annotations

import io
import json
import os
import re
import stat
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO, TypeVar

import numpy as np
from pydantic import TypeAdapter, ValidationError

from duel.errors import DuelError


class FileFault(DuelError, ValueError):
    """A file that cannot be used: too big, nested too deeply, not the format, a field out of bounds."""


@dataclass(frozen=True)
class Kind:
    """One kind of file duel reads: its name (as the error line says it) and its caps."""

    name: str
    max_bytes: int
    max_depth: int = 16
    """Arrays and objects (or TOML tables) inside each other; every file duel writes stays under 8."""


KiB, MiB = 1 << 10, 1 << 20
RESULTS_LINE = Kind("results line", 64 * KiB)
RESULTS_FILE = Kind("results file", 64 << 30)  # read a line at a time: the cap only refuses what no run wrote
TOURNAMENT = Kind("tournament description", 16 * MiB)
STANDINGS = Kind("standings file", 16 * MiB)
LEAGUE = Kind("league file", 16 * MiB)
PROVENANCE = Kind("provenance file", 16 * MiB)
DESCRIPTION = Kind("checkpoint description", 1 * MiB)
VECNORMALIZE = Kind("VecNormalize statistics", 16 * MiB)
SB3_DATA = Kind("SB3 model description", 16 * MiB, max_depth=32)
SCENARIO = Kind("scenario file", 1_000_000)  # a few hundred bytes; over a megabyte is not one
RECORDING = Kind("recording", 4096 * MiB)
WEIGHTS = Kind("weights file", 1024 * MiB)


def _open(path: Path, kind: Kind) -> int:
    """A descriptor on ``path`` once it is known to be a regular file within ``kind``'s size."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))  # a FIFO must not block the open
    except FileNotFoundError:
        raise FileFault(f"{path}: no such file") from None
    except OSError as err:
        raise FileFault(f"{path}: cannot read: {err.strerror}") from None
    try:
        status = os.fstat(fd)
        if not stat.S_ISREG(status.st_mode):
            raise FileFault(f"{path}: not a regular file, so not a {kind.name}")
        if status.st_size > kind.max_bytes:
            raise FileFault(f"{path}: {status.st_size:,} bytes, too big for a {kind.name} (at most {kind.max_bytes:,})")
    except BaseException:
        os.close(fd)
        raise
    return fd


def check_size(path: str | Path, kind: Kind) -> None:
    """``path`` is a regular file within ``kind``'s size, for a reader that must be given a name (Rerun's)."""
    os.close(_open(Path(path), kind))


def open_stream(path: str | Path, kind: Kind) -> BinaryIO:
    """``path`` open for reading, once it is known to be a regular file within ``kind``'s size, for a reader
    that takes it a block at a time (results lines): a FIFO or a link to a device is refused, not read for ever."""
    fd = _open(Path(path), kind)
    os.set_blocking(fd, True)
    return os.fdopen(fd, "rb")


def read_bytes(path: str | Path, kind: Kind) -> bytes:
    """The whole of ``path``, if it is a regular file of at most ``kind.max_bytes``; else one line."""
    path = Path(path)
    try:
        with open_stream(path, kind) as file:
            data = file.read(kind.max_bytes + 1)
    except OSError as err:
        raise FileFault(f"{path}: cannot read: {err.strerror}") from None
    if len(data) > kind.max_bytes:
        raise FileFault(f"{path}: grew while read, too big for a {kind.name} (at most {kind.max_bytes:,} bytes)")
    return data


_JSON_STRING = re.compile(rb'"[^"\\]*(?:\\.[^"\\]*)*"', re.DOTALL)
_OPENS = np.zeros(256, dtype=np.int8)
_OPENS[list(b"[{")] = 1
_OPENS[list(b"]}")] = -1


def nesting_depth(data: bytes) -> int:
    """How deeply JSON's arrays and objects (or TOML's) nest in ``data``, brackets inside strings not counted.

    One linear pass, no recursion: it runs before any parser that would recurse."""
    if b"[" not in data and b"{" not in data:
        return 0
    bare = _JSON_STRING.sub(b"", data) if b'"' in data else data
    steps = _OPENS[np.frombuffer(bare, dtype=np.uint8)]
    return int(np.cumsum(steps, dtype=np.int64).max(initial=0))


def _refuse_constant(name: str):
    raise ValueError(f"{name} is not a number JSON allows")


_DECODER = json.JSONDecoder()
_STRICT_DECODER = json.JSONDecoder(parse_constant=_refuse_constant)


def parse_json(data: bytes, where: str, kind: Kind, constants: bool = False) -> Any:
    """``data`` as JSON, or one line naming ``where``. ``constants``: admit NaN and ±Infinity, which Python
    writes for non-finite floats (the standings' open Elo bounds)."""
    if data.count(b"[") + data.count(b"{") > kind.max_depth:  # fewer opening brackets cannot nest deeper
        depth = nesting_depth(data)
        if depth > kind.max_depth:
            raise FileFault(
                f"{where}: nested too deeply for a {kind.name} ({depth:,} levels; at most {kind.max_depth})"
            )
    try:
        text = data.decode("utf-8")  # json.loads would guess UTF-16 or -32 from bytes; duel writes UTF-8
        return (_DECODER if constants else _STRICT_DECODER).decode(text)
    except UnicodeDecodeError:
        raise FileFault(f"{where}: not UTF-8 text, so not a {kind.name}") from None
    except RecursionError:
        raise FileFault(f"{where}: nested too deeply for a {kind.name}") from None
    except ValueError as err:  # JSONDecodeError, and integers past Python's digit limit
        raise FileFault(f"{where}: not a {kind.name} (not valid JSON: {_short(str(err))})") from None


def read_json(path: str | Path, kind: Kind, constants: bool = False) -> Any:
    """A JSON file of ``kind``, bounded (size, then nesting) before it is parsed."""
    return parse_json(read_bytes(path, kind), str(path), kind, constants)


def read_toml(path: str | Path, kind: Kind) -> dict:
    """A TOML file of ``kind``, bounded (size, then nesting) before it is parsed."""
    data = read_bytes(path, kind)
    depth = nesting_depth(data)
    if depth > kind.max_depth:
        raise FileFault(f"{path}: nested too deeply for a {kind.name} ({depth:,} levels; at most {kind.max_depth})")
    try:
        return tomllib.loads(data.decode("utf-8"))
    except UnicodeDecodeError:
        raise FileFault(f"{path}: not valid TOML: not UTF-8 text") from None
    except tomllib.TOMLDecodeError as err:
        raise FileFault(f"{path}: not valid TOML: {err}") from None
    except RecursionError:
        raise FileFault(f"{path}: nested too deeply for a {kind.name}") from None


def tensors(data: bytes) -> Any:
    """What ``torch.save`` wrote, from bytes already read (and checked) through this module: loaded as data only
    (``weights_only``: torch's unpickler that builds tensors and plain containers and nothing else), on the CPU."""
    import torch  # here: duel runs without torch; only the learned plug-ins and the trainers read tensors

    return torch.load(io.BytesIO(data), weights_only=True, map_location="cpu")


Model = TypeVar("Model")


def checked(data: Any, schema: type[Model] | TypeAdapter, where: str, kind: Kind) -> Model:
    """``data`` validated by ``schema`` (a pydantic model or TypeAdapter), or one line naming the field."""
    try:
        if isinstance(schema, TypeAdapter):
            return schema.validate_python(data, strict=None)
        return schema.model_validate(data)
    except ValidationError as err:
        raise FileFault(f"{where}: not a {kind.name}: {first_problem(err)}") from None


def read_model(path: str | Path, schema: type[Model] | TypeAdapter, kind: Kind, constants: bool = False) -> Model:
    """A JSON file of ``kind``, bounded, parsed and validated by ``schema``."""
    return checked(read_json(path, kind, constants), schema, str(path), kind)


def first_problem(err: ValidationError) -> str:
    """The first fault pydantic found, in a few words: the field's dotted path and what is wrong."""
    problem = err.errors(include_url=False)[0]
    where = printable(".".join(str(p) for p in problem["loc"])) or "the top level"
    if problem["type"] == "missing":
        return f"{where} is missing"
    if problem["type"] == "extra_forbidden":
        return f"{where} is not a field it has"
    message = problem["msg"].removeprefix("Value error, ")
    return f"{where}: {message} (got {_short(shown(problem.get('input')))})"


def shown(value: Any) -> str:
    """A value from a file or a plug-in as it may reach a terminal: ``repr``-escaped, never its raw controls."""
    try:
        text = value if isinstance(value, str) else repr(value)
    except BaseException:  # noqa: BLE001 - a plug-in's hostile __repr__
        text = f"<{type(value).__name__}>"
    return printable(text)


_CONTROL = re.compile(r"[\x00-\x1f\x7f-\x9f\u2028\u2029\u202a-\u202e\u2066-\u2069]")


def printable(text: str) -> str:
    """``text`` with every control character (ANSI escapes, carriage returns, bidi overrides) escaped."""
    return _CONTROL.sub(lambda m: m.group().encode("unicode_escape").decode("ascii"), text)


def _short(text: str, most: int = 80) -> str:
    return text if len(text) <= most else text[: most - 3] + "..."
