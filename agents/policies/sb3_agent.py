"""``sb3``: any Stable-Baselines3 model trained on ``duel/Duel-v0``, as a plug-in.

``duel run --red "sb3[path=\\"runs/ppo.zip\\"]" --blue scripted``, and in tournaments
like any agent. The algorithm is read from the zip (PPO, A2C, SAC, TD3, DDPG;
``algo=`` to name it), and so is the normalisation: a model trained with
``duel.single_agent_env(normalize=True)`` sees an unbounded observation space,
one trained on raw observations the bounded one, and the plug-in feeds it the
same. A model made for another observation or action shape is refused in one line.

The zip is read as data, never unpickled: SB3's own ``load`` unpickles what a zip stores as
``":serialized:"`` (the policy class, the spaces, the schedules), so a crafted zip would run code. This plug-in
reads only the plain JSON of ``data`` (the policy class's module and name, the spaces' shape, bounds and dtype,
the policy's settings) and the weights ``policy.pth`` as data (:func:`duel.io.read.tensors`), and builds the
``MlpPolicy`` of the five algorithms on a flat extractor itself. Settings that SB3 pickles (A2C's optimizer, an
``activation_fn``) are decoded only when they are plain values and names from a closed list
(:func:`plain_pickle`); anything else, a custom policy or extractor included, is refused in one line. Every size
is checked before it is read: the zip (read once, through :mod:`duel.io.read`), its entries, from the zip's
directory (a zip64 archive, whose directory another record sizes, is refused: no model under :data:`ZIP_LIMIT` is
one), and the weights against the policy they must fit; an entry is inflated no further than its declared size,
so a header that understates it costs nothing. The ``data`` JSON and the VecNormalize statistics are bounded in
size and nesting, and every field used is typed and bounded by a schema before it is.
"""

from __future__ import annotations

import base64
import importlib
import io
import math
import pickletools
import re
import struct
import zipfile
import zlib
from pathlib import Path
from typing import Annotated, Any, Literal, NamedTuple

import numpy as np
from pydantic import AliasChoices, BaseModel, ConfigDict, Field, ValidationError

from duel.errors import PluginError
from duel.io.checkpoint import tensors_of, torch_zip_problem, weights_limit
from duel.io.read import SB3_DATA, VECNORMALIZE, Kind, first_problem, parse_json, read_bytes, read_json, tensors
from duel.sim.observation import V, normalize

ALGORITHMS = ("PPO", "A2C", "SAC", "TD3", "DDPG")
POLICIES = {  # (module, class) the zip's policy_class names -> the algorithms whose MlpPolicy it is
    ("stable_baselines3.common.policies", "ActorCriticPolicy"): ("PPO", "A2C"),
    ("stable_baselines3.sac.policies", "SACPolicy"): ("SAC",),
    ("stable_baselines3.td3.policies", "TD3Policy"): ("TD3", "DDPG"),  # DDPG saves TD3's policy: it flies alike
}
ZIP_LIMIT = 256 << 20
"""Bytes a model zip, and each entry in it once inflated, may have."""
MODEL = Kind("Stable-Baselines3 model (.zip)", ZIP_LIMIT)
ENTRIES_LIMIT = 64
DIRECTORY_LIMIT = 1 << 20
"""Bytes the zip's central directory may have (SB3 writes under 1 KiB)."""
RATIO_LIMIT = 100
"""Inflated over compressed size above which an entry of more than 1 MiB is refused: weights barely compress."""
PARAMETERS_LIMIT = 1 << 26
"""Parameters a policy may have (256 MB of float32), bounded before it is built."""


class SB3Agent:
    """A Stable-Baselines3 model trained on duel/Duel-v0 (sb3[path="model.zip"])."""

    def __init__(self, path: str, algo: str | None = None, deterministic: bool = True):
        source = Path(path)
        if not source.is_file():
            raise PluginError(f"sb3: {source}: no such model file")
        if algo is not None and (not isinstance(algo, str) or algo.upper() not in ALGORITHMS):
            raise PluginError(f"sb3: algo={algo!r}; known: {', '.join(ALGORITHMS)}")
        with _open(source, read_bytes(source, MODEL)) as archive:
            data = _read_data(source, archive)
            policy_class, self.algo = _policy_class(source, data, algo)
            observation = _box(source, data.observation_space, "observation_space")
            action = _box(source, data.action_space, "action_space")
            if observation.shape != (13,) or action.shape != (3,):
                raise PluginError(
                    f"sb3: {source}: made for observations {observation.shape} and actions "
                    f"{action.shape}; duel/Duel-v0 gives (13,) and (3,)"
                )
            if not (np.isfinite([action.low, action.high]).all() and (action.low < action.high).all()):
                raise PluginError(f"sb3: {source}: action_space bounds are not finite intervals")
            kwargs = _policy_kwargs(source, data, policy_class)
            self.policy = _build(source, archive, policy_class, observation, action, kwargs)
        self.normalized = bool(np.isinf(observation.low[V]))  # raw speeds are bounded to [40, 200] m/s
        self.deterministic = deterministic
        self.statistics = _vec_normalize(source)
        self.files = [str(source)] + ([str(self.statistics.path)] if self.statistics else [])

    def act_batch(self, obs, info):
        obs = np.asarray(obs, dtype=np.float32)
        if self.normalized:
            obs = normalize(obs)
        if self.statistics is not None:
            obs = self.statistics(obs)
        actions, _ = self.policy.predict(obs, deterministic=self.deterministic)
        return np.clip(np.asarray(actions, dtype=np.float64), -1.0, 1.0)

    def act(self, obs, info):
        return self.act_batch(np.asarray(obs)[None], info)[0]


class _ObservationStatistics(NamedTuple):
    """SB3 ``VecNormalize``'s observation statistics, as :func:`duel.envs.sb3.save_normalization` saves them."""

    path: Path
    mean: np.ndarray
    std: np.ndarray
    clip: float

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return np.clip((obs - self.mean) / self.std, -self.clip, self.clip).astype(np.float32)


def _vec_normalize(model: Path) -> _ObservationStatistics | None:
    """The statistics saved beside ``model``; None if there are none. A model with only a pickled
    ``VecNormalize`` beside it is refused: flown on raw observations it would fly blind, and the pickle is
    never loaded."""
    from duel.envs.sb3 import normalization_path  # SB3's face loads with a model, not with the plug-in's name

    path = normalization_path(model)
    if not path.is_file():
        pickled = sorted(p.name for p in model.parent.glob("*.pkl") if "normal" in p.name.lower())
        if pickled:
            raise _refuse(
                model,
                f"{pickled[0]} beside it looks like pickled VecNormalize statistics, which this "
                f"plug-in never loads; save them as data with duel.envs.sb3.save_normalization(venv, "
                f"{str(model)!r}) (writes {path.name}), or move the .pkl away if the model does not use it",
            )
        return None
    try:
        stats = _Statistics.model_validate(read_json(path, VECNORMALIZE))
    except ValidationError as err:
        raise _refuse(
            path,
            "VecNormalize statistics for 13 observations expected, as duel.envs.sb3.save_normalization "
            f"writes them: {first_problem(err)}",
        ) from None
    mean, var = np.asarray(stats.mean), np.asarray(stats.var)
    return _ObservationStatistics(
        path, mean.astype(np.float32), np.sqrt(var + stats.epsilon).astype(np.float32), stats.clip_obs
    )


Float32 = Annotated[float, Field(allow_inf_nan=False, ge=-3.4e38, le=3.4e38)]
"""A number that stays finite as the float32 the policy reads (at most about 3.4028e38)."""


class _Statistics(BaseModel):
    """What :func:`duel.envs.sb3.save_normalization` writes."""

    model_config = ConfigDict(strict=True, extra="forbid")
    format: Literal["duel-vecnormalize-1"]
    mean: list[Float32] = Field(min_length=13, max_length=13)
    var: list[Annotated[Float32, Field(ge=0)]] = Field(min_length=13, max_length=13)
    clip_obs: Annotated[Float32, Field(gt=0)]
    epsilon: Annotated[Float32, Field(gt=0)]


def _refuse(path: Path, fault: str) -> PluginError:
    return PluginError(f"sb3: {path}: {fault}")


def _open(path: Path, raw: bytes) -> zipfile.ZipFile:
    """The zip ``raw`` (``path``'s bytes, read once: the archive is these, whatever the file becomes), once its
    entry count, its directory's size and every entry's declared inflated size and compression are known to
    be bounded: nothing a zip64 record says is trusted, and no zip64 is opened."""
    tail = raw[-((1 << 16) + 22 + 20) :]  # the longest comment, and a zip64 locator before it
    at = tail.rfind(b"PK\x05\x06")  # the end record first: zipfile would parse a directory of any length
    if at < 0 or len(tail) - at < 22:
        raise _refuse(path, "not a Stable-Baselines3 model (.zip)")
    disk, first_disk, here, entries, directory, offset = struct.unpack("<4x4H2I", tail[at : at + 20])
    if (
        (at >= 20 and tail[at - 20 : at - 16] == b"PK\x06\x07")
        or 0xFFFF in (disk, first_disk, here, entries)
        or (0xFFFFFFFF in (directory, offset))
    ):  # zipfile would take the count and sizes from the zip64 record
        raise _refuse(path, f"a zip64 archive, which no SB3 model of at most {ZIP_LIMIT} bytes is")
    if entries > ENTRIES_LIMIT:
        raise _refuse(path, f"{entries} entries in the zip, more than an SB3 model has ({ENTRIES_LIMIT})")
    if directory > DIRECTORY_LIMIT:
        raise _refuse(
            path, f"its central directory has {directory} bytes, more than an SB3 model's ({DIRECTORY_LIMIT})"
        )
    try:
        archive = zipfile.ZipFile(io.BytesIO(raw))
    except (zipfile.BadZipFile, OSError, ValueError):
        raise _refuse(path, "not a Stable-Baselines3 model (.zip)") from None
    if len(archive.infolist()) > ENTRIES_LIMIT:
        archive.close()
        raise _refuse(
            path, f"{len(archive.infolist())} entries in the zip, more than an SB3 model has ({ENTRIES_LIMIT})"
        )
    for entry in archive.infolist():
        if entry.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):  # SB3 deflates
            archive.close()  # zipfile inflates bzip2 and lzma without bounding what one read gives
            raise _refuse(
                path,
                f"its entry {entry.filename!r} is compressed by method {entry.compress_type}, "
                "not stored or deflated as SB3 writes it",
            )
        bomb = entry.file_size > 1 << 20 and entry.file_size > RATIO_LIMIT * max(entry.compress_size, 1)
        if entry.file_size > ZIP_LIMIT or bomb:
            archive.close()
            raise _refuse(
                path,
                f"its entry {entry.filename!r} inflates to {entry.file_size} bytes from "
                f"{entry.compress_size}: not a model this plug-in reads",
            )
    return archive


_MISSING = {
    "data": "not a Stable-Baselines3 model (.zip): no data entry",
    "policy.pth": "no policy.pth (the policy's weights) in the zip",
}


def _entry(path: Path, archive: zipfile.ZipFile, name: str, limit: int, whose: str) -> bytes:
    """The entry ``name``, its declared size checked against ``limit`` before it is inflated, and inflated no
    further than that size and a byte: ``archive.read`` would inflate all the entry holds before cutting it to
    the size its header declares, which a crafted zip understates. Contents of another size or checksum are
    refused."""
    try:
        entry = archive.getinfo(name)
    except KeyError:
        raise _refuse(path, _MISSING[name]) from None
    if entry.file_size > limit:
        raise _refuse(
            path, f"its {name} entry inflates to {entry.file_size} bytes, more than {whose} (at most {limit})"
        )
    try:
        with archive.open(entry) as stream:
            content = stream.read(entry.file_size + 1)  # each inflation asks for no more (4 KiB at least)
    except (zipfile.BadZipFile, zlib.error, EOFError, OSError, RuntimeError, NotImplementedError, ValueError) as err:
        raise _refuse(
            path,
            f"its entry {name!r} does not inflate to the {entry.file_size} bytes its header declares "
            f"({type(err).__name__})",
        ) from None
    if len(content) != entry.file_size:
        raise _refuse(
            path, f"its entry {name!r} inflates to {len(content)} bytes, not the {entry.file_size} its header declares"
        )
    return content


class _Plain(BaseModel):
    """Fields of SB3's ``data``, typed; the many beside them, which nothing here reads, are let be."""

    model_config = ConfigDict(strict=True, extra="allow")


class _PolicyClass(_Plain):
    """The plain fields SB3 writes beside the pickled class: its module and the name its ``__init__`` has."""

    module: str = Field(alias="__module__", max_length=256)
    init: str = Field(alias="__init__", max_length=1024)


class _Space(_Plain):
    """The plain fields SB3 writes beside a pickled space; a Box's shape, bounds (as numpy prints them) and
    dtype."""

    type: Annotated[str, Field(max_length=256, pattern=r"spaces\.box\.Box")] = Field(alias=":type:")
    shape: list[Annotated[int, Field(ge=1, le=1 << 16)]] = Field(
        validation_alias=AliasChoices("_shape", "shape"), min_length=1, max_length=4
    )
    dtype: str = Field(max_length=32)
    low: str = Field(max_length=1 << 16)
    high: str = Field(max_length=1 << 16)


class _Data(_Plain):
    """What this plug-in reads of SB3's ``data``."""

    policy_class: _PolicyClass
    observation_space: _Space
    action_space: _Space
    policy_kwargs: dict[str, Any] = {}
    use_sde: bool | None = None


def _read_data(path: Path, archive: zipfile.ZipFile) -> _Data:
    """The JSON ``data`` entry, bounded (from its declared size, then its nesting) before it is parsed, and its
    fields typed before any is used."""
    content = _entry(path, archive, "data", SB3_DATA.max_bytes, "an SB3 model's")
    data = parse_json(content, f"sb3: {path}: its data entry", SB3_DATA)
    try:
        return _Data.model_validate(data)
    except ValidationError as err:
        raise _refuse(path, f"its data is not what SB3 writes: {first_problem(err)}") from None


_INIT = re.compile(r"<function (\w+)\.__init__ at ")


def _policy_class(path: Path, data: _Data, algo: str | None) -> tuple[type, str]:
    """The policy class (one of :data:`POLICIES`) and algorithm, from the plain fields SB3 writes beside
    the pickled class: its module and the name its ``__init__`` is defined under."""
    init = _INIT.match(data.policy_class.init)
    key = (data.policy_class.module, init[1] if init else None)
    if key not in POLICIES:
        raise _refuse(
            path,
            f"its policy class ({_shown(key[0])}, {key[1]!r}) is not the MlpPolicy of "
            f"{', '.join(ALGORITHMS)}: a custom policy, which only unpickling could build",
        )
    algorithms = POLICIES[key]
    if algo is not None and algo.upper() not in algorithms:
        raise _refuse(path, f"algo={algo!r}, but the zip holds a policy of {' or '.join(algorithms)}")
    return getattr(importlib.import_module(key[0]), key[1]), (algo.upper() if algo else algorithms[0])


class Box(NamedTuple):
    shape: tuple
    low: np.ndarray
    high: np.ndarray
    dtype: np.dtype


def _box(path: Path, stored: _Space, key: str) -> Box:
    """A Box space from the plain fields SB3 writes beside its pickle: shape, low, high and dtype."""
    shape = tuple(stored.shape)
    if shape not in ((13,), (3,)):  # refused by its caller, which names both shapes
        return Box(shape, np.zeros(0), np.zeros(0), np.dtype(np.float32))
    try:
        dtype = np.dtype(stored.dtype)
        low, high = (np.array([float(x) for x in end.strip("[]").split()]) for end in (stored.low, stored.high))
    except (TypeError, ValueError):
        raise _refuse(path, f"its {key} bounds or dtype are not numbers") from None
    if dtype.kind != "f" or low.shape != shape or high.shape != shape or np.isnan(low).any() or np.isnan(high).any():
        raise _refuse(path, f"its {key} bounds or dtype are not {math.prod(shape)} numbers")
    return Box(shape, low, high, dtype)


class Name(NamedTuple):
    """A class a pickle names (module, name): only ever looked up in a closed table, never imported."""

    module: str
    name: str


_PLAIN = {
    *("PROTO", "FRAME", "STOP", "MARK", "MEMOIZE", "BINPUT", "LONG_BINPUT", "BINGET", "LONG_BINGET"),
    *("EMPTY_DICT", "EMPTY_LIST", "EMPTY_TUPLE", "APPEND", "APPENDS", "SETITEM", "SETITEMS"),
    *("TUPLE", "TUPLE1", "TUPLE2", "TUPLE3", "STACK_GLOBAL"),
    *("NONE", "NEWTRUE", "NEWFALSE", "SHORT_BINUNICODE", "BINUNICODE", "BINUNICODE8"),
    *("BININT", "BININT1", "BININT2", "LONG1", "BINFLOAT"),
}
"""The opcodes :func:`plain_pickle` decodes: none of them calls, builds or imports anything."""
PICKLE_DEPTH = 16
"""Containers a pickled setting may nest (SB3's nest 3 deep): a deeper one would recurse in C once it is
hashed, compared or shown, past any stack."""
_KEYS = (str, int, float, bool, type(None))
"""What a decoded dict's key may be: hashing one is hashing a plain value, never a container's contents."""


def plain_pickle(raw: bytes) -> Any:
    """A pickle of plain values (dicts, lists, tuples, strings, numbers) and class names, decoded opcode by
    opcode without :mod:`pickle`: every opcode that calls, builds or imports anything is refused, and a
    class reference comes back as a :class:`Name`. ValueError for anything else, and for containers nested
    more than :data:`PICKLE_DEPTH` deep (refused before they are built), a dict key that is not a plain
    value, or a container that holds itself or is filled once it is inside another."""
    decoder = _Decoder()
    try:
        for op, arg, _ in pickletools.genops(raw):
            if op.name not in _PLAIN:
                raise ValueError(f"opcode {op.name}")
            if op.name == "STOP":
                if len(decoder.stack) != 1 or decoder.marks:
                    raise ValueError("unbalanced")
                return decoder.stack[0]
            decoder.step(op.name, arg)
    except (IndexError, KeyError, TypeError) as err:
        raise ValueError(type(err).__name__) from None
    raise ValueError("no STOP")


_EMPTY = {"EMPTY_DICT": dict, "EMPTY_LIST": list, "EMPTY_TUPLE": tuple}
_CONSTANTS = {"NONE": None, "NEWTRUE": True, "NEWFALSE": False}


class _Decoder:
    """One :func:`plain_pickle` decoding: pickle's stack, memo and marks, and how deep each container nests."""

    def __init__(self):
        self.stack: list = []
        self.memo: dict = {}
        self.marks: list[int] = []
        self.depths: dict[int, int] = {}  # id of each container built -> how deep it nests (1: it holds no container)
        self.placed: set[int] = set()  # containers inside another: never filled again, so the depth counted holds
        self.built: list = []  # every container, kept alive while its id keys depths and placed

    def step(self, code: str, arg) -> None:
        """One opcode of :data:`_PLAIN` but STOP."""
        stack = self.stack
        if code == "MARK":
            self.marks.append(len(stack))
        elif code in _EMPTY:
            stack.append(self.made(_EMPTY[code](), 1))
        elif code in _CONSTANTS:
            stack.append(_CONSTANTS[code])
        elif code in ("MEMOIZE", "BINPUT", "LONG_BINPUT"):
            self.memo[len(self.memo) if code == "MEMOIZE" else arg] = stack[-1]
        elif code in ("BINGET", "LONG_BINGET"):
            stack.append(self.memo[arg])
        elif code in ("APPEND", "APPENDS"):
            items = [stack.pop()] if code == "APPEND" else self.taken(self.marks.pop())
            self.fill(_of(stack[-1], list), items).extend(items)
        elif code == "SETITEM":
            value, key = stack.pop(), stack.pop()
            self.fill(_of(stack[-1], dict), _keyed([key, value])[1:])[key] = value
        elif code == "SETITEMS":
            items = _keyed(self.taken(self.marks.pop()))
            self.fill(_of(stack[-1], dict), items[1::2]).update(zip(items[::2], items[1::2], strict=True))
        elif code in ("TUPLE", "TUPLE1", "TUPLE2", "TUPLE3"):
            items = self.taken(self.marks.pop() if code == "TUPLE" else len(stack) - int(code[-1]))
            deepest = self.holding(items)
            stack.append(self.made(tuple(items), deepest))
        elif code == "STACK_GLOBAL":
            name, module = stack.pop(), stack.pop()
            if not isinstance(module, str) or not isinstance(name, str):
                raise ValueError("a class name that is not two strings")
            stack.append(Name(module, name))
        elif code not in ("PROTO", "FRAME"):
            stack.append(arg)

    def taken(self, start: int) -> list:
        """The stack's items from ``start`` on, taken off it."""
        if start < 0:
            raise ValueError("short stack")
        items = self.stack[start:]
        del self.stack[start:]
        return items

    def holding(self, items) -> int:
        """How deep a container of ``items`` would nest, refused past the cap before it is built; once it is
        not, ``items`` are placed in it."""
        deepest = 1 + max((self.depths.get(id(item), 0) for item in items), default=0)
        if deepest > PICKLE_DEPTH:
            raise ValueError(f"containers nested more than {PICKLE_DEPTH} deep")
        self.placed.update(id(item) for item in items if id(item) in self.depths)
        return deepest

    def made(self, container, deepest: int):
        self.depths[id(container)] = deepest
        self.built.append(container)
        return container

    def fill(self, target, items: list):
        """``target`` (a list or dict on the stack) about to take ``items`` (its values)."""
        if id(target) in self.placed or any(item is target for item in items):
            raise ValueError("a container filled once placed, or inside itself")
        self.depths[id(target)] = max(self.depths[id(target)], self.holding(items))
        return target


def _keyed(pairs: list) -> list:
    if not all(type(key) in _KEYS for key in pairs[::2]):
        raise ValueError("a dict key that is not a string, number, boolean or null")
    return pairs


def _of(value, kind: type):
    if type(value) is not kind:
        raise ValueError(f"not a {kind.__name__}")
    return value


def _activations() -> dict[Name, type]:
    from torch import nn

    return {
        Name("torch.nn.modules.activation", cls.__name__): cls
        for cls in (nn.ReLU, nn.Tanh, nn.ELU, nn.LeakyReLU, nn.GELU, nn.SiLU, nn.Sigmoid, nn.Softplus, nn.Mish)
    }


_FLAGS = (
    "use_sde",
    "full_std",
    "use_expln",
    "squash_output",
    "ortho_init",
    "share_features_extractor",
    "normalize_images",
)
_NUMBERS = ("log_std_init", "clip_mean")
_TRAINING_ONLY = ("optimizer_class", "optimizer_kwargs")  # what the optimiser was: nothing a policy flies with
_FLATTEN = Name("stable_baselines3.common.torch_layers", "FlattenExtractor")


def _policy_kwargs(path: Path, data: _Data, policy_class: type) -> dict:
    """The policy's settings, plain JSON or a plain pickle (:func:`plain_pickle`), each checked and bounded."""
    stored = data.policy_kwargs
    if isinstance(stored, dict) and ":serialized:" in stored:
        try:
            stored = plain_pickle(base64.b64decode(str(stored[":serialized:"]), validate=True))
        except ValueError as err:
            raise _refuse(
                path,
                f"its policy_kwargs are not plain settings ({err}): only unpickling, which "
                "runs what the zip holds, could read them",
            ) from None
    if not isinstance(stored, dict) or not all(isinstance(key, str) for key in stored):
        raise _refuse(path, "its policy_kwargs are not settings by name")
    kwargs: dict[str, Any] = {}
    for key, value in stored.items():
        if key in _TRAINING_ONLY:
            continue
        if key in _FLAGS:
            ok = type(value) is bool
        elif key in _NUMBERS:
            ok = type(value) in (int, float) and math.isfinite(value)
        elif key == "n_critics":
            ok = type(value) is int and 1 <= value <= 8
        elif key == "net_arch":
            ok = _widths(value) or (
                isinstance(value, dict) and set(value) <= {"pi", "vf", "qf"} and all(_widths(v) for v in value.values())
            )
        elif key == "activation_fn":
            ok = isinstance(value, Name) and value in _activations()
            value = _activations()[value] if ok else value
        elif key == "features_extractor_class":
            ok = value == _FLATTEN
            value = getattr(importlib.import_module(value.module), value.name) if ok else value
        elif key == "features_extractor_kwargs":
            ok = value in (None, {})
        else:
            raise _refuse(path, f"its policy_kwargs set {key!r}, which this plug-in does not build")
        if not ok:
            raise _refuse(path, f"its policy_kwargs.{key} is {_shown(value)}, not a setting this plug-in builds")
        kwargs[key] = value
    if "use_sde" not in kwargs and data.use_sde is not None and policy_class.__name__ == "ActorCriticPolicy":
        kwargs["use_sde"] = data.use_sde  # the on-policy algorithms hand it to the policy themselves
    default = {"ActorCriticPolicy": [64, 64], "TD3Policy": [400, 300]}.get(policy_class.__name__, [256, 256])
    parameters = _parameters(kwargs.get("net_arch", default)) * (2 + 2 * kwargs.get("n_critics", 2))
    if parameters > PARAMETERS_LIMIT:
        raise _refuse(
            path,
            f"its networks would have about {parameters} parameters, more than this plug-in "
            f"builds ({PARAMETERS_LIMIT})",
        )
    return kwargs


def _widths(value) -> bool:
    return isinstance(value, list) and len(value) <= 8 and all(type(w) is int and 1 <= w <= 4096 for w in value)


def _parameters(arch) -> int:
    """The weights of the largest of ``arch``'s networks, from 13 inputs to 3 outputs (an upper bound)."""
    layouts = list(arch.values()) if isinstance(arch, dict) else [arch]
    return max(sum(a * b for a, b in zip([13, *widths], [*widths, 3])) for widths in layouts or [[]])


def _shown(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _build(path: Path, archive: zipfile.ZipFile, policy_class: type, observation: Box, action: Box, kwargs: dict):
    """The policy, with the weights of ``policy.pth`` once their size fits it: names, shapes and dtypes exact."""
    # torch loads only once a model's file has passed its checks: a bad file is refused without it.
    import gymnasium as gym

    spaces = [
        gym.spaces.Box(box.low.astype(box.dtype), box.high.astype(box.dtype), box.shape, box.dtype)
        for box in (observation, action)
    ]
    try:
        policy = policy_class(*spaces, lambda _: 0.0, **kwargs)
    except (TypeError, ValueError, AssertionError) as err:
        raise _refuse(
            path, f"its policy_kwargs do not build a {policy_class.__name__} ({type(err).__name__})"
        ) from None
    expected = tensors_of(policy.state_dict())
    limit = weights_limit(expected)
    raw = io.BytesIO(_entry(path, archive, "policy.pth", limit, "its policy's weights take"))
    problem = torch_zip_problem(raw, limit)
    try:
        if problem:
            raise ValueError(problem)
        loaded = tensors(raw.getvalue())
    except Exception as err:  # noqa: BLE001 - refused, damaged or a legacy format: all unusable weights
        raise _refuse(path, f"its policy.pth is not weights torch reads as data ({type(err).__name__})") from None
    if tensors_of(loaded) != expected:
        raise _refuse(
            path,
            f"its policy.pth does not hold the weights of its {policy_class.__name__} (other tensors, shapes or types)",
        )
    policy.load_state_dict(loaded)
    policy.set_training_mode(False)
    return policy
