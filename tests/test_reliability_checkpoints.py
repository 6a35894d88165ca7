"""Checkpoints read through the one bounded reader: a crafted pickle never crashes the decoder, every field of
a description is typed, the bytes checked are the bytes loaded, and no mutation of a real file gives more
than one line."""

import base64
import builtins
import functools
import io
import json
import os
import pickle
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch
from duel_agents.options import NAMES
from duel_agents.policies.option_agent import default_checkpoint
from duel_agents.policies.policy_file import load_policy_file
from duel_agents.policies.ppo_agent import load_policy as load_ppo_policy
from duel_agents.policies.sb3_agent import SB3Agent
from duel_agents.policies.selector import load_selector
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

import duel
from duel.errors import DuelError, PluginError
from duel.io import checkpoint
from duel.io.read import DESCRIPTION
from tests.test_checkpoints import CHECKPOINTS, ROOT, _copy, _crafted, _edit

FUZZ = settings(
    max_examples=60,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


@functools.cache
def _sb3_model() -> bytes:
    """A real model's zip, as SB3 saves it."""
    from stable_baselines3 import PPO as SB3PPO

    buffer = io.BytesIO()
    SB3PPO("MlpPolicy", duel.single_agent_env("scripted"), n_steps=64, batch_size=64, seed=0, device="cpu").save(buffer)
    return buffer.getvalue()


@pytest.fixture(scope="module")
def ppo_zip(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("sb3") / "ppo.zip"
    path.write_bytes(_sb3_model())
    return path


def _one_line(err: DuelError, where: Path) -> None:
    assert "\n" not in str(err) and str(where) in str(err), str(err)


def _kwargs_zip(source: Path, path: Path, pickled: bytes) -> Path:
    """``source`` with its policy_kwargs replaced by ``pickled``, as SB3 stores settings it pickles."""
    serialized = {":type:": "<class 'dict'>", ":serialized:": base64.b64encode(pickled).decode()}
    return _crafted(source, path, lambda data: data.update(policy_kwargs=serialized))


# --- 1. the pickle decoder nests no deeper than its cap, and hashes no container ----------------------------


def _deep_tuple_key(depth: int) -> bytes:
    """A pickle of ``{((...(0,)...),): 1}``, the key a tuple ``depth`` deep: hashing it recurses in C."""
    return b"\x80\x04}" + b"K\x00" + b"\x85" * depth + b"K\x01" + b"s."


def _deep_list(depth: int) -> bytes:
    """A pickle of ``{"net_arch": [[...[]...]]}``, the lists ``depth`` deep: showing one recurses."""
    return b"\x80\x04}\x8c\x08net_arch" + b"]" * depth + b"a" * (depth - 1) + b"s."


def test_a_dict_key_nested_300000_deep_is_one_line_not_a_crash(ppo_zip, tmp_path):
    crafted = _kwargs_zip(ppo_zip, tmp_path / "key.zip", _deep_tuple_key(300_000))
    proc = subprocess.run(  # apart: the crash this guards against kills the process, pytest with it
        [sys.executable, "-m", "duel.cli", "run", "--red", f'sb3[path="{crafted}"]', "--blue", "hold"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
        check=False,
    )
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, (proc.returncode, proc.stderr[-500:])
    assert proc.stderr.startswith("duel: error: ") and (
        f"sb3: {crafted}: its policy_kwargs are not plain settings (containers nested more than 16 deep)" in proc.stderr
    ), proc.stderr


def test_containers_deeper_than_the_cap_are_refused_before_they_are_built(ppo_zip, tmp_path):
    from duel_agents.policies.sb3_agent import PICKLE_DEPTH, plain_pickle

    def in_a_dict(depth: int) -> bytes:  # {"x": ((...(0,)...),)}, the tuples depth deep, the dict one more
        return b"\x80\x04}\x8c\x01xK\x00" + b"\x85" * depth + b"s."

    with pytest.raises(ValueError, match=f"containers nested more than {PICKLE_DEPTH} deep"):
        plain_pickle(in_a_dict(PICKLE_DEPTH))
    assert plain_pickle(in_a_dict(PICKLE_DEPTH - 1)) == {"x": _nested_tuple(PICKLE_DEPTH - 1)}
    crafted = _kwargs_zip(ppo_zip, tmp_path / "lists.zip", _deep_list(100_000))
    with pytest.raises(PluginError, match=r"policy_kwargs are not plain settings \(containers nested more than"):
        duel.load_agent(f'sb3[path="{crafted}"]')


def _nested_tuple(depth: int):
    value = 0
    for _ in range(depth):
        value = (value,)
    return value


@pytest.mark.parametrize(
    "raw",
    [
        pickle.dumps({(1, 2): 3}, protocol=4),
        pickle.dumps({torch.nn.ReLU: 3}, protocol=4),  # a class name: a tuple underneath
        b"\x80\x04}]K\x01s.",  # {[]: 1}: unhashable in Python, but a pickle may ask for it
    ],
    ids=["tuple", "class", "list"],
)
def test_a_dict_key_is_a_plain_value_or_refused(raw):
    from duel_agents.policies.sb3_agent import plain_pickle

    with pytest.raises(ValueError, match="a dict key that is not a string, number, boolean or null"):
        plain_pickle(raw)
    plain = {"a": 1, 2: [3.0], 1.5: None, True: 0, None: "b"}
    assert plain_pickle(pickle.dumps(plain, protocol=4)) == plain


def test_a_container_filled_once_placed_or_holding_itself_is_refused():
    from duel_agents.policies.sb3_agent import plain_pickle

    looped = []
    looped.append(looped)
    with pytest.raises(ValueError, match="inside itself"):
        plain_pickle(pickle.dumps(looped, protocol=4))
    # [B] with B = [], then through the memo a list appended to B, then B again: [[[]], [[]]], had B not
    # been placed already, and a placed container that grows deepens what holds it, past any count
    raw = b"\x80\x04]\x94]\x94a" + b"h\x01]a" + b"a."
    with pytest.raises(ValueError, match="filled once placed"):
        plain_pickle(raw)
    shared = [1]
    assert plain_pickle(pickle.dumps({"a": shared, "b": shared}, protocol=4)) == {"a": [1], "b": [1]}


# --- 2. SB3's data and the VecNormalize statistics, bounded and typed ---------------------------------------


@functools.cache
def _written_statistics() -> dict:
    """VecNormalize statistics as the project writes them, of a few observations."""
    from stable_baselines3.common.vec_env import VecNormalize

    from duel.envs.sb3 import save_normalization

    venv = VecNormalize(duel.sb3_vec_env(1), norm_reward=False)
    venv.obs_rms.update(np.random.default_rng(0).normal(100, 30, (64, 13)))
    with tempfile.TemporaryDirectory() as folder:
        return json.loads(save_normalization(venv, Path(folder) / "model.zip").read_text())


@pytest.fixture
def statistics() -> dict:
    return _written_statistics()


def _beside(model: Path, text: bytes | str) -> Path:
    from duel.envs.sb3 import normalization_path

    path = normalization_path(model)
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return path


def test_saved_statistics_fly(ppo_zip, tmp_path, statistics):
    model = tmp_path / "ppo.zip"
    model.write_bytes(ppo_zip.read_bytes())
    _beside(model, json.dumps(statistics))
    agent = duel.load_agent(f'sb3[path="{model}"]')
    assert np.allclose(agent.statistics.mean, statistics["mean"], rtol=1e-6)
    assert agent.statistics.clip == statistics["clip_obs"]


def test_huge_statistics_are_refused_by_their_size_before_a_byte_is_read(ppo_zip, tmp_path, monkeypatch):
    model = tmp_path / "ppo.zip"
    model.write_bytes(ppo_zip.read_bytes())
    path = _beside(model, "")
    with path.open("r+b") as file:  # sparse: 1 GiB on paper
        file.truncate(1 << 30)
    original_io, original_builtin = io.open, builtins.open

    def guarded(original):
        def open_(file, *args, **kwargs):
            if isinstance(file, str | os.PathLike) and Path(file) == path:
                pytest.fail(f"{file} was read")
            return original(file, *args, **kwargs)

        return open_

    monkeypatch.setattr(io, "open", guarded(original_io))
    monkeypatch.setattr(builtins, "open", guarded(original_builtin))
    with pytest.raises(DuelError, match=r"vecnormalize.json: 1,073,741,824 bytes"):
        duel.load_agent(f'sb3[path="{model}"]')


@pytest.mark.parametrize(
    "change, field",
    [
        ({"clip_obs": "10"}, "clip_obs: Input should be a valid number"),
        ({"mean": [True] * 13}, "mean.0: Input should be a valid number"),
        ({"mean": [1e39] * 13}, "mean.0: Input should be less than or equal to 34" + "0" * 37),
        ({"var": [1.0] * 12 + [-1e-9]}, "var.12: Input should be greater than or equal to 0"),
        ({"epsilon": 0}, "epsilon: Input should be greater than 0"),
        ({"count": 5}, "count is not a field it has"),
    ],
)
def test_every_field_of_the_statistics_is_typed_and_bounded(ppo_zip, tmp_path, statistics, change, field):
    model = tmp_path / "ppo.zip"
    model.write_bytes(ppo_zip.read_bytes())
    path = _beside(model, json.dumps({**statistics, **change}))
    with pytest.raises(PluginError) as caught:
        duel.load_agent(f'sb3[path="{model}"]')
    assert str(caught.value).startswith(
        f"sb3: {path}: VecNormalize statistics for 13 observations expected, as "
        f"duel.envs.sb3.save_normalization writes them: {field}"
    ), str(caught.value)


@pytest.mark.parametrize(
    "change, field",
    [
        (lambda d: d["observation_space"].update(dtype=["float32"]), "observation_space.dtype: Input should be"),
        (lambda d: d["action_space"].update(low=[-1.0, -1.0, -1.0]), "action_space.low: Input should be a valid"),
        (lambda d: d.update(use_sde=0), "use_sde: Input should be a valid boolean"),
        (lambda d: d["policy_class"].update(__init__=None), "policy_class.__init__: Input should be a valid"),
        (lambda d: d.update(policy_kwargs=[]), "policy_kwargs: Input should be a valid dictionary"),
        (
            lambda d: d["observation_space"].update({":type:": "<class 'gymnasium.spaces.discrete.Discrete'>"}),
            "observation_space.:type:: String should match pattern",
        ),
    ],
)
def test_every_field_of_sb3_data_used_is_typed(ppo_zip, tmp_path, change, field):
    crafted = _crafted(ppo_zip, tmp_path / "typed.zip", change)
    with pytest.raises(PluginError) as caught:
        duel.load_agent(f'sb3[path="{crafted}"]')
    assert str(caught.value).startswith(f"sb3: {crafted}: its data is not what SB3 writes: {field}"), str(caught.value)


def test_sb3_data_nested_past_its_cap_is_refused_before_it_is_parsed(ppo_zip, tmp_path):
    deep = b'{"pad": ' + b"[" * 40 + b"]" * 40 + b"}"
    crafted = _crafted(ppo_zip, tmp_path / "deep.zip", entries={"data": deep})
    with pytest.raises(DuelError, match=r"its data entry: nested too deeply"):
        duel.load_agent(f'sb3[path="{crafted}"]')


# --- 3. descriptions: every mistyped field one line naming the file and the field ---------------------------


def _options(tmp_path: Path) -> None:
    for name in NAMES:
        if not (tmp_path / name).exists():
            _copy(default_checkpoint(name).parent, tmp_path / name)


def test_a_selector_whose_kind_is_not_a_string_is_one_line_naming_it(tmp_path):
    _options(tmp_path)
    folder = _copy(CHECKPOINTS / "selector", tmp_path / "selector")
    _edit(folder / "selector.json", kind=["policy"])
    with pytest.raises(DuelError) as caught:
        duel.load_agent(str(folder))  # the folder face reads the kind to choose the plug-in
    assert str(caught.value) == (
        f"{folder}/selector.json: not a checkpoint this version loads (kind: Input should be 'option' or 'game' "
        "(got ['policy']))"
    )


@pytest.mark.parametrize(
    "change, field",
    [
        ({"weights": {"file": "", "sha256": "0" * 64}}, "weights.file: the weights file must lie beside it"),
        ({"weights": {"file": "best.pt", "sha256": 5}}, "weights.sha256: Input should be a valid string"),
        ({"weights": {"file": "best.pt", "sha256": "0" * 63 + "G"}}, "weights.sha256: String should match pattern"),
        ({"weights": {"file": "best.pt"}}, "weights.sha256 is missing"),
        ({"version": True}, "version: Input should be a valid integer"),
        ({"prior": ["pursuit"]}, "prior: Input should be 'pursuit', 'evade' or 'hold'"),
        ({"provenance": {"env_steps": [1]}}, "provenance.env_steps"),
    ],
)
def test_every_field_of_an_option_description_is_typed(tmp_path, change, field):
    policy = _copy(default_checkpoint("QP").parent, tmp_path / "QP")
    _edit(policy / "best.json", **change)
    with pytest.raises(PluginError) as caught:
        load_policy_file(policy)
    assert str(caught.value).startswith(f"{policy}/best.json: not a checkpoint this version loads ({field}")


@pytest.mark.parametrize(
    "change, field",
    [
        ({"version": 1.0}, "version: Input should be a valid integer"),
        (
            {"sizes": {"observation": 15, "action": 3, "hidden": [64, True]}},
            "sizes.hidden.1: Input should be a valid integer",
        ),
        ({"weights": {"file": "..", "sha256": "0" * 64}}, "weights.file: the weights file must lie beside it"),
        ({"network": "sac_actor"}, "network: Input should be 'ppo'"),  # flat_ppo flies a PPO network alone
    ],
)
def test_every_field_of_a_ppo_description_is_typed(tmp_path, change, field):
    policy = _copy(CHECKPOINTS / "PPO", tmp_path / "PPO")
    _edit(policy / "policy.json", **change)
    with pytest.raises(PluginError) as caught:
        load_ppo_policy(policy)
    assert str(caught.value).startswith(f"{policy}/policy.json: not a checkpoint this version loads ({field}")


@pytest.mark.parametrize(
    "path, fault",
    [
        ("x" * 300 + "/best.json", "is not a path"),
        ("a" * 5000, "is not a path"),
        ("best\u202ejson", "is not a path"),
        (7, "Input should be a valid string"),
    ],
)
def test_an_option_path_the_file_system_cannot_take_is_one_line(tmp_path, path, fault):
    _options(tmp_path)
    folder = _copy(CHECKPOINTS / "selector", tmp_path / "selector")
    options = {name: {"path": f"../{name}/best.json", "sha256": "0" * 64} for name in NAMES}
    _edit(folder / "selector.json", options={**options, "AG": {"path": path, "sha256": "0" * 64}})
    with pytest.raises(PluginError) as caught:
        load_selector(folder)
    assert str(caught.value).startswith(
        f"{folder}/selector.json: not a checkpoint this version loads (options.AG.path: {fault}"
    )


# --- 4. checked once, loaded from the same bytes ------------------------------------------------------------


def _opens(monkeypatch, path: Path) -> list:
    """Every open of ``path`` from now on, by name (os, io and builtins: pathlib, zipfile, torch and the
    hashes all come through one of them)."""
    seen, target = [], path.resolve()

    def counting(module):
        original = module.open

        def open_(file, *args, **kwargs):
            if isinstance(file, str | os.PathLike) and Path(file).resolve() == target:
                seen.append(module.__name__)
            return original(file, *args, **kwargs)

        monkeypatch.setattr(module, "open", open_)

    for module in (os, io, builtins):
        counting(module)
    return seen


def _ppo(tmp_path: Path) -> Path:
    return _copy(CHECKPOINTS / "PPO", tmp_path / "PPO")


def _selector(tmp_path: Path) -> Path:
    _options(tmp_path)
    return _copy(CHECKPOINTS / "selector", tmp_path / "selector")


FLOWN = {  # what loads it, the weights file, one tensor of them and where it lies once loaded
    "option": (lambda f: load_policy_file(f)[0], "best.pt", "mu.weight", lambda net: net.mu.weight),
    "ppo": (lambda f: load_ppo_policy(f)[0], "policy.pt", "log_std", lambda net: net.log_std),
    "selector": (lambda f: load_selector(f)[0], "selector.pt", "body.0.weight", lambda net: net.body[0].weight),
}
FOLDERS = {"option": lambda t: _copy(default_checkpoint("QP").parent, t / "QP"), "ppo": _ppo, "selector": _selector}


@pytest.mark.parametrize("which", FLOWN)
def test_the_weights_checked_are_the_weights_flown_whatever_the_file_becomes(tmp_path, monkeypatch, which):
    load, name, tensor, of = FLOWN[which]
    folder = FOLDERS[which](tmp_path)
    weights = folder / name
    raw = weights.read_bytes()
    checked = torch.load(weights, weights_only=True)
    check = checkpoint.torch_zip_problem

    def swapped(source, limit):  # the file replaced, with weights of the same shapes, once its hash passed
        if source == weights or (isinstance(source, io.BytesIO) and source.getvalue() == raw):
            torch.save({key: torch.zeros_like(value) for key, value in checked.items()}, weights)
        return check(source, limit)

    monkeypatch.setattr(checkpoint, "torch_zip_problem", swapped)
    net = load(folder)
    assert torch.equal(of(net).detach(), checked[tensor]) and checked[tensor].abs().sum() > 0
    assert torch.load(weights, weights_only=True)[tensor].abs().sum() == 0  # the swap did happen


@pytest.mark.parametrize("which", FLOWN)
def test_a_weights_file_is_opened_once(tmp_path, monkeypatch, which):
    load, name, _, _ = FLOWN[which]
    folder = FOLDERS[which](tmp_path)
    seen = _opens(monkeypatch, folder / name)
    load(folder)
    assert seen == ["os"]  # by duel.io.read.read_bytes, and only it


def test_an_sb3_zip_is_opened_once(ppo_zip, tmp_path, monkeypatch):
    model = tmp_path / "ppo.zip"
    model.write_bytes(ppo_zip.read_bytes())
    seen = _opens(monkeypatch, model)
    agent = duel.load_agent(f'sb3[path="{model}"]')
    assert seen == ["os"] and agent.act(np.zeros(13), {}).shape == (3,)


# --- 5. every mutation of a real file: a clean load, or one DuelError line ----------------------------------


def _paths(value, at=()):
    """Every place in a JSON document: a tuple of keys and indices."""
    yield at
    if isinstance(value, dict):
        for key, inner in value.items():
            yield from _paths(inner, (*at, key))
    elif isinstance(value, list):
        for index, inner in enumerate(value):
            yield from _paths(inner, (*at, index))


_JSON = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**70), 2**70) | st.floats(allow_nan=False) | st.text(max_size=12),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner, max_size=3),
    max_leaves=8,
)
_TOKENS = ["NaN", "Infinity", "-Infinity", "1e999", "-1e999", "9" * 5000, "-0", "1.5", "4097", "0", "-1"]
_HOLE = "\u0000hole"


def _placed(doc, at, value):
    """``doc`` with the value at ``at`` replaced by ``value`` (the whole of it for the empty path)."""
    doc = json.loads(json.dumps(doc))
    if not at:
        return value
    inner = doc
    for step in at[:-1]:
        inner = inner[step]
    inner[at[-1]] = value
    return doc


def _without(doc, at):
    doc = json.loads(json.dumps(doc))
    inner = doc
    for step in at[:-1]:
        inner = inner[step]
    del inner[at[-1]]
    return doc


def mutated(doc, limit: int) -> st.SearchStrategy[bytes]:
    """A real ``doc`` (JSON) mutated: cut short, a field deleted or given another value of any type, a number
    out of range or not one JSON allows, a value nested deeply, or the file past ``limit`` bytes."""
    text = json.dumps(doc, indent=2).encode()
    places = list(_paths(doc))
    inner = [at for at in places if at]

    def holed(at, filling: bytes) -> bytes:
        return json.dumps(_placed(doc, at, _HOLE)).encode().replace(json.dumps(_HOLE).encode(), filling)

    return st.one_of(
        st.integers(0, len(text) - 1).map(lambda n: text[:n]),
        st.sampled_from(inner).map(lambda at: json.dumps(_without(doc, at)).encode()),
        st.tuples(st.sampled_from(places), _JSON).map(lambda p: json.dumps(_placed(doc, *p)).encode()),
        st.tuples(st.sampled_from(inner), st.sampled_from(_TOKENS)).map(lambda p: holed(p[0], p[1].encode())),
        st.tuples(st.sampled_from(places), st.integers(1, 50_000)).map(
            lambda p: holed(p[0], b"[" * p[1] + b"1" + b"]" * p[1])
        ),
        st.sampled_from(places).map(lambda at: holed(at, b'"' + b"x" * limit + b'"')),
    )


def _survives(load, where: Path) -> None:
    """``load`` (the plug-in's own loader, not :func:`duel.load_agent`, which makes any exception one line)
    loads, or raises one line that names ``where``."""
    try:
        load()
    except DuelError as err:
        _one_line(err, where)


def _doc(path: Path):
    return json.loads(path.read_text())


@pytest.fixture(scope="module")
def option_folder(tmp_path_factory) -> Path:
    return _copy(default_checkpoint("QP").parent, tmp_path_factory.mktemp("fuzz") / "QP")


@pytest.fixture(scope="module")
def ppo_folder(tmp_path_factory) -> Path:
    return _ppo(tmp_path_factory.mktemp("fuzz"))


@pytest.fixture(scope="module")
def selector_folder(tmp_path_factory) -> Path:
    return _selector(tmp_path_factory.mktemp("fuzz"))


BEST = _doc(default_checkpoint("QP"))
PPO = _doc(CHECKPOINTS / "PPO" / "policy.json")
SELECTOR = _doc(CHECKPOINTS / "selector" / "selector.json")


@FUZZ
@given(raw=mutated(BEST, DESCRIPTION.max_bytes))
@example(raw=json.dumps({**BEST, "weights": {"file": "", "sha256": "0" * 64}}).encode())
def test_a_mutated_best_json_loads_or_is_one_line(option_folder, raw):
    (option_folder / "best.json").write_bytes(raw)
    _survives(lambda: load_policy_file(option_folder), option_folder)
    _survives(lambda: duel.load_agent(str(option_folder)), option_folder)


@FUZZ
@given(raw=mutated(PPO, DESCRIPTION.max_bytes))
@example(raw=json.dumps({**PPO, "weights": {"file": "", "sha256": "0" * 64}}).encode())
def test_a_mutated_policy_json_loads_or_is_one_line(ppo_folder, raw):
    (ppo_folder / "policy.json").write_bytes(raw)
    _survives(lambda: load_ppo_policy(ppo_folder), ppo_folder)


@FUZZ
@given(raw=mutated(SELECTOR, DESCRIPTION.max_bytes))
@example(raw=json.dumps({**SELECTOR, "kind": ["policy"]}).encode())
@example(raw=json.dumps(_placed(SELECTOR, ("options", "QP", "path"), "x" * 300 + "/best.json")).encode())
def test_a_mutated_selector_json_loads_or_is_one_line(selector_folder, raw):
    (selector_folder / "selector.json").write_bytes(raw)
    _survives(lambda: load_selector(selector_folder), selector_folder)
    _survives(lambda: duel.load_agent(str(selector_folder)), selector_folder)


@pytest.fixture(scope="module")
def sb3_folder(ppo_zip) -> Path:
    return ppo_zip.parent


@FUZZ
@given(raw=st.deferred(lambda: mutated(_written_statistics(), 16 << 20)))
@example(raw=b'{"format": "duel-vecnormalize-1", "mean": ' + b"[" * 50_000)
def test_mutated_statistics_load_or_are_one_line(sb3_folder, raw):
    from duel.envs.sb3 import normalization_path

    model = sb3_folder / "ppo.zip"
    normalization_path(model).write_bytes(raw)
    _survives(lambda: SB3Agent(str(model)), model.parent)


def _a2c_kwargs() -> bytes:
    """The settings A2C pickles (its optimiser, an activation), as cloudpickle writes them: plain values."""
    import cloudpickle

    return cloudpickle.dumps(
        {
            "optimizer_class": torch.optim.RMSprop,
            "optimizer_kwargs": {"alpha": 0.99, "eps": 1e-5, "weight_decay": 0},
            "activation_fn": torch.nn.ReLU,
            "net_arch": {"pi": [32], "vf": [16]},
        }
    )


def _flipped(raw: bytes) -> st.SearchStrategy[bytes]:
    """``raw`` cut short, or with bytes changed or inserted."""
    return st.one_of(
        st.integers(0, len(raw) - 1).map(lambda n: raw[:n]),
        st.lists(st.tuples(st.integers(0, len(raw) - 1), st.integers(0, 255)), min_size=1, max_size=4).map(
            lambda changes: bytes(dict(changes).get(i, b) for i, b in enumerate(raw))
        ),
        st.tuples(st.integers(0, len(raw)), st.binary(min_size=1, max_size=8)).map(
            lambda p: raw[: p[0]] + p[1] + raw[p[0] :]
        ),
    )


def _sb3_data() -> dict:
    with zipfile.ZipFile(io.BytesIO(_sb3_model())) as archive:
        return json.loads(archive.read("data"))


def _data_with_kwargs(pickled: bytes) -> bytes:
    serialized = {":type:": "<class 'dict'>", ":serialized:": base64.b64encode(pickled).decode()}
    return json.dumps({**_sb3_data(), "policy_kwargs": serialized}).encode()


_PLAIN_DATA = {  # the plain fields the plug-in reads of SB3's data, as SB3 writes them for duel/Duel-v0
    "policy_class": {
        "__module__": "stable_baselines3.common.policies",
        "__init__": "<function ActorCriticPolicy.__init__ at 0x7f0000000000>",
    },
    "observation_space": {
        ":type:": "<class 'gymnasium.spaces.box.Box'>",
        "dtype": "float32",
        "_shape": [13],
        "low": "[" + " ".join(["-inf"] * 13) + "]",
        "high": "[" + " ".join(["inf"] * 13) + "]",
    },
    "action_space": {
        ":type:": "<class 'gymnasium.spaces.box.Box'>",
        "dtype": "float32",
        "_shape": [3],
        "low": "[-1. -1. -1.]",
        "high": "[1. 1. 1.]",
    },
}


@FUZZ
@given(raw=st.deferred(lambda: mutated(_sb3_data(), 16 << 20) | _flipped(_a2c_kwargs()).map(_data_with_kwargs)))
@example(  # settings whose pickle nests lists 100,000 deep: decoded, then shown, they recursed past the stack
    raw=json.dumps(
        {
            **_PLAIN_DATA,
            "policy_kwargs": {
                ":type:": "<class 'dict'>",
                ":serialized:": base64.b64encode(_deep_list(100_000)).decode(),
            },
        }
    ).encode()
)
def test_mutated_sb3_data_loads_or_is_one_line(ppo_zip, tmp_path, raw):
    model = _crafted(ppo_zip, tmp_path / "data.zip", entries={"data": raw})
    _survives(lambda: SB3Agent(str(model)), model)
