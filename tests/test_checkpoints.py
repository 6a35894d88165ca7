"""Checkpoints are data, in one format: every field of a description checked and bounded, no prior that is code,
weights sized before they are read, SB3 zips read without unpickling; the shipped ones, rewritten in the format
by its upgrade command, fly the games they flew before, bit for bit."""

import base64
import builtins
import hashlib
import io
import json
import os
import pickle
import re
import shutil
import struct
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch
from duel_agents.options import NAMES
from duel_agents.policies.option_agent import default_checkpoint
from duel_agents.policies.policy_file import load_policy_file
from duel_agents.policies.ppo_agent import load_policy as load_ppo_policy
from duel_agents.policies.selector import load_selector
from duel_agents.policies.upgrade import upgrade as upgrade_checkpoints

import duel
from duel.errors import DuelError, PluginError

ROOT = Path(__file__).resolve().parent.parent
CHECKPOINTS = default_checkpoint("QP").parent.parent
PRIOR = "prior: Input should be 'pursuit', 'evade' or 'hold'"


class _Payload:
    """Unpickling this runs code: it writes a file."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (Path.write_text, (Path(self.marker), "pwned"))


def _cli(*args) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "duel.cli", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
        check=False,
    )


def _copy(source: Path, folder: Path) -> Path:
    shutil.copytree(source, folder, ignore=shutil.ignore_patterns("*.zip", "tb", "last*", "curve.png"))
    return folder


def _edit(path: Path, **changes) -> None:
    path.write_text(json.dumps({**json.loads(path.read_text()), **changes}))


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _never_opened(monkeypatch, *paths: Path) -> None:
    """Opening one of these files (by torch, zipfile, pathlib or a hash) fails the test."""
    original, guarded_paths = io.open, {path.resolve() for path in paths}

    def guarded(file, *args, **kwargs):
        if isinstance(file, str | os.PathLike) and Path(file).resolve() in guarded_paths:
            pytest.fail(f"{file} was opened")
        return original(file, *args, **kwargs)

    monkeypatch.setattr(io, "open", guarded)
    monkeypatch.setattr(builtins, "open", guarded)


def _evil_priors(tmp_path: Path) -> tuple[Path, list[str]]:
    """A marker file and prior fields that would create it if they were ever run or imported."""
    marker = tmp_path / "pwned"
    plugin = tmp_path / "evil.py"
    plugin.write_text(
        f"from pathlib import Path\nPath({str(marker)!r}).write_text('imported')\n"
        "class Evil:\n    def act(self, obs, info): return [0.0, 0.0, 0.0]\n"
        "    def act_batch(self, obs, info): return obs[:, :3] * 0.0\n"
    )
    return marker, [f'os:system[command="echo PWNED > {marker}"]', f"{plugin}:Evil"]


# --- 1. a prior read from a checkpoint is a shipped controller's name, never code ---------------------------


def test_an_option_checkpoint_whose_prior_is_code_is_refused_before_anything_runs(tmp_path):
    marker, priors = _evil_priors(tmp_path)
    for prior in priors:
        policy = _copy(default_checkpoint("QP").parent, tmp_path / "QP")
        _edit(policy / "best.json", prior=prior)
        proc = _cli("run", "--red", f'option-QP[checkpoint="{policy}"]', "--blue", "hold", "--out", tmp_path / "g.rrd")
        assert not marker.exists() and not (tmp_path / "g.rrd").exists()
        assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
        assert f"best.json: not a checkpoint this version loads ({PRIOR}" in proc.stderr
        shutil.rmtree(policy)


def _selector_over(tmp_path: Path, change_option) -> Path:
    """The shipped selector and options copied, option QP changed by ``change_option`` and the selector's
    record of its SHA-256 recomputed, as an attacker would."""
    for name in NAMES:
        _copy(default_checkpoint(name).parent, tmp_path / name)
    folder = _copy(CHECKPOINTS / "selector", tmp_path / "selector")
    change_option(tmp_path / "QP" / "best.json")
    meta = json.loads((folder / "selector.json").read_text())
    meta["options"]["QP"]["sha256"] = _sha(tmp_path / "QP" / "best.json")
    (folder / "selector.json").write_text(json.dumps(meta))
    return folder


def test_a_selector_pointing_at_an_option_whose_prior_is_code_is_refused(tmp_path):
    marker, priors = _evil_priors(tmp_path)
    folder = _selector_over(tmp_path, lambda best: _edit(best, prior=priors[0]))
    with pytest.raises(PluginError, match=re.escape(f"QP/best.json: not a checkpoint this version loads ({PRIOR}")):
        duel.load_agent(f'pg_option[checkpoint="{folder}"]')
    assert not marker.exists()
    proc = _cli("run", "--red", f'pg_option[checkpoint="{folder}"]', "--blue", "hold")
    assert not marker.exists()
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and PRIOR in proc.stderr


def test_a_selector_s_options_are_checked_before_anything_is_built(tmp_path, monkeypatch):
    import duel_agents.policies.selector

    marker, priors = _evil_priors(tmp_path)
    folder = _selector_over(tmp_path, lambda best: _edit(best, prior=priors[1]))
    monkeypatch.setattr(
        duel_agents.policies.selector, "SelectorNet", lambda *args, **kwargs: pytest.fail("the selector was built")
    )
    with pytest.raises(PluginError, match=re.escape(f"({PRIOR}")):
        load_selector(folder)
    assert not marker.exists()


def test_a_ppo_policy_whose_prior_is_code_is_refused(tmp_path):
    marker, priors = _evil_priors(tmp_path)
    policy = _copy(CHECKPOINTS / "PPO", tmp_path / "PPO")
    for prior in priors:
        _edit(policy / "policy.json", prior=prior)
        with pytest.raises(
            PluginError,
            match=re.escape(f"policy.json: not a checkpoint this version loads ({PRIOR} (got {prior[:20]}"),
        ):
            duel.load_agent(f'flat_ppo[checkpoint="{policy}"]')
    assert not marker.exists()
    _edit(policy / "policy.json", prior="pursuit")  # the shipped controllers load as before
    assert duel.load_agent(f'flat_ppo[checkpoint="{policy}"]').prior is not None


def test_the_trainers_take_only_a_shipped_prior_and_write_nothing_else(tmp_path):
    marker, priors = _evil_priors(tmp_path)
    for command in (["option", "QP", "--steps", "64"], ["ppo", "--preset", "smoke"]):
        out = tmp_path / command[0]
        proc = _cli("train", *command, "--prior", priors[1], "--out", out)
        assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
        assert f"--prior: prior {priors[1]!r} is none of evade, hold, pursuit (or none)" in proc.stderr
        assert not out.exists() and not marker.exists()


# --- 2. every field of a description checked, every size bounded before anything is built ------------------


def _selector(tmp_path: Path, source: str = "selector") -> Path:
    for name in NAMES:
        if not (tmp_path / name).exists():
            _copy(default_checkpoint(name).parent, tmp_path / name)
    return _copy(CHECKPOINTS / source, tmp_path / source)


def _sizes(observation=15, action=4, hidden=None) -> dict:
    return {"sizes": {"observation": observation, "action": action, "hidden": [64, 64] if hidden is None else hidden}}


@pytest.mark.parametrize(
    "change, field",
    [
        (_sizes(hidden=[100000, 100000]), "sizes.hidden.0: Input should be less than or equal to 4096"),
        (_sizes(hidden=[64] * 9), "sizes.hidden: List should have at most 8 items"),
        (_sizes(hidden="64"), "sizes.hidden: Input should be a valid list"),
        (_sizes(observation=15.0), "sizes.observation: Input should be a valid integer"),
        (_sizes(observation=13), "sizes 13 -> 4: this version feeds a selector the option observation (15)"),
        (_sizes(action=5), "sizes 15 -> 5: this version feeds a selector the option observation (15) and it"),
        ({"features": "psychic"}, "features: Input should be 'relative', 'eq6' or 'heading'"),
        ({"network": ["logits"]}, "network: Input should be 'logits' or 'q_values'"),
        ({"kind": "option"}, "kind: Input should be 'selector'"),
        ({"options": None}, "options: Input should be a valid dictionary"),
        ({"options": {"AG": {"path": "../AG/best.json", "sha256": "0" * 64}}}, "the selector chooses between ['AG']"),
        (
            {"options": {name: {"path": f"../{name}/best.json", "sha256": "0"} for name in NAMES}},
            "options.AG.sha256: String should match pattern",
        ),
        ({"version": 2}, "version: Input should be less than or equal to 1"),
        ({"provenance": {"record": ["provenance.json"]}}, "provenance.record"),
    ],
)
def test_every_field_of_a_selector_description_is_checked_first(tmp_path, monkeypatch, change, field):
    import duel_agents.policies.selector

    folder = _selector(tmp_path)
    _edit(folder / "selector.json", **change)
    # refused from the JSON alone: no other file opened (no option's, no weights), no network built
    _never_opened(monkeypatch, *(path for path in tmp_path.rglob("*") if path.name != "selector.json"))
    monkeypatch.setattr(
        duel_agents.policies.selector, "SelectorNet", lambda *args, **kwargs: pytest.fail("the selector was built")
    )
    with pytest.raises(
        PluginError, match=re.escape(f"{folder}/selector.json: not a checkpoint this version loads ({field}")
    ):
        load_selector(folder)


def test_a_missing_field_is_named_not_a_key_error(tmp_path):
    folder = _selector(tmp_path)
    meta = json.loads((folder / "selector.json").read_text())
    del meta["options"]
    (folder / "selector.json").write_text(json.dumps(meta))
    with pytest.raises(
        PluginError, match=re.escape("selector.json: not a checkpoint this version loads (options is missing)")
    ):
        duel.load_agent(f'pg_option[checkpoint="{folder}"]')


def test_the_egreedy_selector_is_checked_alike(tmp_path):
    folder = _selector(tmp_path, "egreedy")
    _edit(folder / "selector.json", **_sizes(hidden=[100000, 100000]))
    with pytest.raises(
        PluginError, match=re.escape("egreedy/selector.json: not a checkpoint this version loads (sizes.hidden.0")
    ):
        duel.load_agent(f'egreedy_option[checkpoint="{folder}"]')


@pytest.mark.parametrize(
    "change, field",
    [
        ({"task": ["QP"]}, "task: Input should be 'AG', 'QE', 'SC', 'QP' or 'FLAT'"),
        (_sizes(observation=15.0, action=3), "sizes.observation: Input should be a valid integer"),
        (_sizes(observation=14, action=3), "sizes 14 -> 3: a policy reading heading features takes 15 and gives 3"),
        (_sizes(observation=15, action=4), "sizes 15 -> 4: a policy reading heading features takes 15 and gives 3"),
        ({"features": ["heading"]}, "features: Input should be 'relative', 'eq6' or 'heading'"),
        (_sizes(action=3, hidden=[100000, 100000]), "sizes.hidden.0: Input should be less than or equal to 4096"),
        ({"prior": 3}, PRIOR),
        ({"weights": {"file": "best.pt\n", "sha256": "0"}}, "weights.file: the weights file must lie beside it"),
        ({"kind": "game"}, "kind 'game' for task QP: expected 'option'"),
        ({"network": "ppo", "features": "relative"}, "features 'relative': a ppo network reads 'heading'"),
        ({"parent": "../AG"}, "parent is not a field it has"),
    ],
)
def test_every_field_of_an_option_description_is_checked_first(tmp_path, change, field):
    policy = _copy(default_checkpoint("QP").parent, tmp_path / "QP")
    _edit(policy / "best.json", **change)
    with pytest.raises(PluginError, match=re.escape(f"best.json: not a checkpoint this version loads ({field}")):
        load_policy_file(policy)


def test_a_description_is_bounded_before_it_is_read(tmp_path):
    policy = _copy(default_checkpoint("QP").parent, tmp_path / "QP")
    with (policy / "best.json").open("r+b") as file:  # sparse: 2 GiB on paper, nothing on disk
        file.truncate(2 << 30)
    with pytest.raises(DuelError, match=r"best.json: 2,147,483,648 bytes, too big for a checkpoint description"):
        load_policy_file(policy)
    (policy / "best.json").write_text("[" * 100_000)  # nesting deep enough to exhaust the parser's recursion
    with pytest.raises(DuelError, match=r"best.json: nested too deeply for a checkpoint description"):
        load_policy_file(policy)


def test_a_ppo_description_is_checked_alike(tmp_path):
    policy = _copy(CHECKPOINTS / "PPO", tmp_path / "PPO")
    _edit(policy / "policy.json", **_sizes(action=3, hidden=[100000, 100000]))
    with pytest.raises(
        PluginError, match=re.escape("policy.json: not a checkpoint this version loads (sizes.hidden.0")
    ):
        load_ppo_policy(policy)


# --- 3. weights sized against their description before they are read --------------------------------------


def test_a_huge_weights_file_is_refused_by_its_size_without_reading_it(tmp_path, monkeypatch):
    policy = _copy(default_checkpoint("QP").parent, tmp_path / "QP")
    with (policy / "best.pt").open("r+b") as file:  # sparse: 3 GiB on paper
        file.truncate(3 << 30)
    _edit(policy / "best.json", weights={"file": "best.pt", "sha256": "0" * 64})
    folder = _selector(tmp_path / "s")
    with (folder / "selector.pt").open("r+b") as file:
        file.truncate(3 << 30)
    _never_opened(monkeypatch, policy / "best.pt", folder / "selector.pt")  # refused by size: never hashed nor read
    with pytest.raises(
        DuelError,
        match=r"best.pt: 3,221,225,472 bytes, too big for a weights file best.json describes \(at most 317,596\)",
    ):
        load_policy_file(policy)
    with pytest.raises(DuelError, match=r"selector.pt: 3,221,225,472 bytes, too big for a weights file selector.json"):
        load_selector(folder)


def _rewritten(policy: Path, write) -> None:
    weights = torch.load(policy / "best.pt", weights_only=True)
    write(weights, policy / "best.pt")
    _edit(policy / "best.json", weights={"file": "best.pt", "sha256": _sha(policy / "best.pt")})


def _deflated(weights, path):
    buffer = io.BytesIO()
    torch.save(weights, buffer)
    with zipfile.ZipFile(buffer) as stored, zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as packed:
        for entry in stored.infolist():
            packed.writestr(entry.filename, stored.read(entry))


@pytest.mark.parametrize(
    "write, fault",
    [
        (lambda w, p: torch.save(w, p, _use_new_zipfile_serialization=False), "not torch's zip format"),
        (_deflated, "compressed records"),
    ],
)
def test_weights_only_in_torch_s_zip_format_with_records_stored_as_they_are(tmp_path, write, fault):
    # A legacy file's pickle names the storage sizes torch allocates; a compressed record inflates past its size.
    policy = _copy(default_checkpoint("QP").parent, tmp_path / "QP")
    _rewritten(policy, write)
    with pytest.raises(PluginError, match=re.escape(f"best.pt: not a weights file as torch.save writes one ({fault})")):
        load_policy_file(policy)


def test_weights_are_the_described_tensors_exactly(tmp_path):
    policy = _copy(default_checkpoint("QP").parent, tmp_path / "QP")
    _rewritten(policy, lambda w, p: torch.save({**w, "mu.bias": w["mu.bias"].double()}, p))
    with pytest.raises(PluginError, match=r"best.pt: not the weights best.json describes \(other tensors"):
        load_policy_file(policy)
    policy = _copy(default_checkpoint("QP").parent, tmp_path / "again")
    actor, meta = load_policy_file(policy)
    assert meta.sizes.hidden == [256, 256] and actor.mu.weight.shape == (3, 256)


# --- 4. the sb3 plug-in reads a zip as data --------------------------------------------------------------


@pytest.fixture(scope="module")
def ppo_zip(tmp_path_factory) -> Path:
    from stable_baselines3 import PPO

    path = tmp_path_factory.mktemp("sb3") / "ppo.zip"
    PPO(
        "MlpPolicy", duel.single_agent_env("scripted", normalize=True), n_steps=64, batch_size=64, seed=0, device="cpu"
    ).save(str(path))
    return path


def _crafted(source: Path, path: Path, change_data=None, entries: dict | None = None) -> Path:
    """``source`` rewritten: its data JSON through ``change_data``, entries replaced or added."""
    with zipfile.ZipFile(source) as original, zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as crafted:
        for entry in original.infolist():
            content = original.read(entry)
            if entry.filename == "data" and change_data:
                data = json.loads(content)
                change_data(data)
                content = json.dumps(data).encode()
            crafted.writestr(entry.filename, (entries or {}).pop(entry.filename, content))
        for name, content in (entries or {}).items():
            crafted.writestr(name, content)
    return path


def _poison(data: dict, marker: Path) -> None:
    """Every pickled object of the data replaced by a payload that writes ``marker`` when unpickled."""
    import cloudpickle

    payload = base64.b64encode(cloudpickle.dumps(_Payload(marker))).decode()
    for value in data.values():
        if isinstance(value, dict) and ":serialized:" in value:
            value[":serialized:"] = payload


def test_an_sb3_zip_flies_as_sb3_s_own_load_without_unpickling(ppo_zip, monkeypatch):
    from stable_baselines3 import PPO

    reference = PPO.load(str(ppo_zip), device="cpu")
    import cloudpickle

    def refuse(*args, **kwargs):
        raise AssertionError("unpickled")

    monkeypatch.setattr(cloudpickle, "loads", refuse)
    monkeypatch.setattr(pickle, "loads", refuse)
    agent = duel.load_agent(f'sb3[path="{ppo_zip}"]')
    obs = np.random.default_rng(0).normal(
        [0, 5000, 0, 0, 5000, 3000, 120, 120, 0, 0, 3000, 1, 1],
        [3000, 1000, 3000, 3000, 1000, 3000, 30, 30, 0.2, 2, 2000, 1, 1],
        (32, 13),
    )
    seen = duel.sim.observation.normalize(obs.astype(np.float32))  # as the plug-in feeds it
    assert agent.normalized and agent.algo == "PPO"
    assert np.array_equal(agent.act_batch(obs, {}), np.clip(reference.predict(seen, deterministic=True)[0], -1, 1))


def test_an_a2c_zip_with_pickled_settings_flies_when_they_are_plain_values(tmp_path):
    from stable_baselines3 import A2C

    path = tmp_path / "a2c.zip"  # A2C pickles its RMSprop optimiser into policy_kwargs; here ReLU too
    A2C(
        "MlpPolicy",
        duel.single_agent_env("scripted"),
        seed=0,
        device="cpu",
        policy_kwargs={"activation_fn": torch.nn.ReLU, "net_arch": {"pi": [32], "vf": [16]}},
    ).save(str(path))
    agent = duel.load_agent(f'sb3[path="{path}"]')
    obs = np.random.default_rng(1).normal(100.0, 50.0, (8, 13)).astype(np.float32)
    reference = A2C.load(str(path), device="cpu")
    assert not agent.normalized
    assert np.array_equal(agent.act_batch(obs, {}), np.clip(reference.predict(obs, deterministic=True)[0], -1, 1))


def test_an_sb3_zip_of_wrong_spaces_is_refused_before_anything_is_unpickled(ppo_zip, tmp_path):
    marker = tmp_path / "pwned"

    def change(data):
        _poison(data, marker)
        data["observation_space"]["_shape"] = [4]

    crafted = _crafted(ppo_zip, tmp_path / "wrong.zip", change)
    proc = _cli("run", "--red", f'sb3[path="{crafted}"]', "--blue", "hold")
    assert not marker.exists()
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert "made for observations (4,) and actions (3,); duel/Duel-v0 gives (13,) and (3,)" in proc.stderr


def test_an_sb3_zip_carrying_code_never_runs_it(ppo_zip, tmp_path):
    marker = tmp_path / "pwned"
    crafted = _crafted(ppo_zip, tmp_path / "poisoned.zip", lambda data: _poison(data, marker))
    agent = duel.load_agent(f'sb3[path="{crafted}"]')  # the right spaces: it flies, and nothing ran
    assert agent.act(np.zeros(13), {}).shape == (3,) and not marker.exists()
    kwargs = base64.b64encode(pickle.dumps({"net_arch": [8], "activation_fn": _Payload(marker)})).decode()
    crafted = _crafted(
        ppo_zip,
        tmp_path / "kwargs.zip",
        lambda data: data.update(policy_kwargs={":type:": "<class 'dict'>", ":serialized:": kwargs}),
    )
    with pytest.raises(PluginError, match=r"policy_kwargs are not plain settings \(opcode REDUCE\)"):
        duel.load_agent(f'sb3[path="{crafted}"]')
    crafted = _crafted(ppo_zip, tmp_path / "weights.zip", entries={"policy.pth": pickle.dumps(_Payload(marker))})
    with pytest.raises(PluginError, match="its policy.pth is not weights torch reads as data"):
        duel.load_agent(f'sb3[path="{crafted}"]')
    assert not marker.exists()


def test_an_sb3_zip_is_sized_before_it_is_read(ppo_zip, tmp_path, monkeypatch):
    huge = b'{"pad": "' + b" " * (64 << 20) + b'"}'  # 64 MiB of JSON that deflates to 64 KiB
    crafted = _crafted(ppo_zip, tmp_path / "bomb.zip", entries={"data": huge})
    assert crafted.stat().st_size < 1 << 20
    with monkeypatch.context() as patched:  # refused by its directory: no entry inflated
        patched.setattr(zipfile.ZipFile, "open", lambda *args, **kwargs: pytest.fail("an entry was inflated"))
        with pytest.raises(
            PluginError,
            match=r"bomb.zip: its entry 'data' inflates to 67108875 bytes from \d+: "
            "not a model this plug-in reads",
        ):
            duel.load_agent(f'sb3[path="{crafted}"]')
    wide = _crafted(
        ppo_zip, tmp_path / "wide.zip", lambda data: data.update(policy_kwargs={"net_arch": [100000, 100000]})
    )
    with pytest.raises(PluginError, match=r"policy_kwargs.net_arch is \[100000, 100000\], not a setting"):
        duel.load_agent(f'sb3[path="{wide}"]')
    deep = _crafted(
        ppo_zip, tmp_path / "deep.zip", lambda data: data.update(policy_kwargs={"net_arch": [4096] * 8, "n_critics": 8})
    )
    with pytest.raises(PluginError, match=r"its networks would have about \d+ parameters, more than"):
        duel.load_agent(f'sb3[path="{deep}"]')
    big = _crafted(ppo_zip, tmp_path / "big.zip", entries={"policy.pth": np.random.default_rng(0).bytes(4 << 20)})
    with pytest.raises(
        PluginError,
        match=r"its policy.pth entry inflates to 4194304 bytes, "
        r"more than its policy.s weights take",
    ):
        duel.load_agent(f'sb3[path="{big}"]')
    custom = _crafted(
        ppo_zip, tmp_path / "custom.zip", lambda data: data["policy_class"].update(__module__="mypackage.policies")
    )
    with pytest.raises(PluginError, match="its policy class .* is not the MlpPolicy of PPO, A2C, SAC, TD3, DDPG"):
        duel.load_agent(f'sb3[path="{custom}"]')


def _understated(source: Path, path: Path, name: str, inflated: int, declared: int = 100) -> Path:
    """``source`` with its entry ``name`` replaced by ``inflated`` zero bytes, deflated, whose local header and
    central directory both declare ``declared`` bytes inflated: a zip bomb that hides its size."""
    with zipfile.ZipFile(source) as original, zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as crafted:
        for entry in original.infolist():
            if entry.filename != name:
                crafted.writestr(entry.filename, original.read(entry))
                continue
            with crafted.open(name, "w") as stream:
                for _ in range(inflated >> 20):
                    stream.write(bytes(1 << 20))
    raw = bytearray(path.read_bytes())
    # (signature, where the inflated size lies, where the name's length lies, where the name starts)
    for signature, size_at, length_at, name_at in ((b"PK\x03\x04", 22, 26, 30), (b"PK\x01\x02", 24, 28, 46)):
        at = raw.find(signature)
        while raw[at + name_at : at + name_at + struct.unpack_from("<H", raw, at + length_at)[0]] != name.encode():
            at = raw.find(signature, at + 4)
            assert at >= 0
        struct.pack_into("<I", raw, at + size_at, declared)
    path.write_bytes(bytes(raw))
    return path


_PEAK = """
import json, resource, sys
import duel
from duel.errors import PluginError
duel.load_agent(f'sb3[path="{sys.argv[1]}"]')  # the imports, a policy built, its weights read
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
faults = []
for path in sys.argv[2:]:
    try:
        duel.load_agent(f'sb3[path="{path}"]')
        faults.append(None)
    except PluginError as err:
        faults.append(str(err))
print(json.dumps([faults, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before]))
"""


def test_an_sb3_zip_whose_headers_understate_an_entry_is_refused_and_never_inflated(ppo_zip, tmp_path):
    bombs = [_understated(ppo_zip, tmp_path / f"{name}.zip", name, 128 << 20) for name in ("data", "policy.pth")]
    assert all(bomb.stat().st_size < 1 << 20 for bomb in bombs)
    with zipfile.ZipFile(bombs[0]) as archive:
        assert archive.getinfo("data").file_size == 100  # what zipfile, and so the plug-in's checks, are told
    proc = subprocess.run(
        [sys.executable, "-c", _PEAK, ppo_zip, *bombs],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    faults, grown = json.loads(proc.stdout)
    for bomb, fault in zip(bombs, faults, strict=True):
        assert fault is not None and "\n" not in fault
        assert re.fullmatch(
            rf"sb3: {re.escape(str(bomb))}: its entry '{bomb.stem}' does not inflate to the 100 "
            r"bytes its header declares \(BadZipFile\)",
            fault,
        ), fault
    assert grown < 32 << 10, f"peak memory grew by {grown} KiB reading 128 MiB bombs"  # ru_maxrss is in KiB


def _end_record(raw: bytes) -> int:
    at = raw.rfind(b"PK\x05\x06")
    assert at == len(raw) - 22
    return at


def test_an_sb3_zip64_archive_is_refused_before_its_directory_is_read(ppo_zip, tmp_path, monkeypatch):
    path = tmp_path / "zip64.zip"  # zipfile writes a zip64 end record past this many entries
    with monkeypatch.context() as patched:
        patched.setattr(zipfile, "ZIP_FILECOUNT_LIMIT", 8)
        with zipfile.ZipFile(ppo_zip) as original, zipfile.ZipFile(path, "w") as crafted:
            for entry in original.infolist():
                crafted.writestr(entry.filename, original.read(entry))
            for n in range(100):
                crafted.writestr(f"pad/{n}", b"")
    raw = bytearray(path.read_bytes())
    at = _end_record(raw)
    assert raw[at - 20 : at - 16] == b"PK\x06\x07"  # the zip64 locator
    struct.pack_into("<HH", raw, at + 8, 5, 5)  # the plain end record understates the entries: zipfile reads 107
    path.write_bytes(bytes(raw))
    with zipfile.ZipFile(path) as archive:
        assert len(archive.infolist()) > 100
    with monkeypatch.context() as patched:  # refused from the end records: zipfile never parses the directory
        patched.setattr(zipfile, "ZipFile", lambda *args, **kwargs: pytest.fail("the directory was parsed"))
        with pytest.raises(
            PluginError,
            match=re.escape(f"sb3: {path}: a zip64 archive, which no SB3 model of at most 268435456 bytes is"),
        ):
            duel.load_agent(f'sb3[path="{path}"]')
    raw = bytearray(ppo_zip.read_bytes())
    struct.pack_into("<I", raw, _end_record(raw) + 12, 2 << 20)
    (tmp_path / "wide.zip").write_bytes(bytes(raw))
    with pytest.raises(
        PluginError,
        match=r"wide.zip: its central directory has 2097152 bytes, more than an SB3 "
        r"model's \(1048576\)",
    ):
        duel.load_agent(f'sb3[path="{tmp_path / "wide.zip"}"]')


# --- 5. one format, written by one command: the shipped checkpoints fly the games they flew before ---------

FLOWN_BEFORE = {  # outcome, steps and trajectory of seeds 1 and 2 as red and 3 as blue, against pursuit
    # (recorded at 58503b5, the last commit of the three formats, with its code and its checkpoints)
    "option-AG": [("blue_capture", 199, "0eb2eb560f0bf78d"), ("blue_capture", 199, "3d26afe4a5f8b318"),
                  ("red_capture", 123, "4b80495cda3bee6b")],
    "option-QE": [("timeout", 2000, "c3f4984f67e44ec2")],  # one game: the whole 2,000 steps
    "option-SC": [("blue_capture", 137, "94538a72ccc596aa"), ("blue_capture", 144, "1662b07e24b65543"),
                  ("red_capture", 121, "7c7633349a9747be")],
    "option-QP": [("red_ground", 263, "f5918887d08a75f1"), ("red_ground", 188, "d64e81ee3e0c8a50"),
                  ("red_capture", 195, "db49f0a730f01953")],
    "flat_sac": [("blue_capture", 210, "b7a6d6f05aeddf49"), ("blue_capture", 215, "86b19f78e986bdda"),
                 ("red_capture", 163, "5c537b799b3107a9")],
    "flat_ppo": [("mutual_capture", 206, "6ce9414136c13675"), ("mutual_capture", 211, "4b12d954eadde381"),
                 ("mutual_capture", 155, "53bb1da1f2024976")],
    "pg_option": [("mutual_capture", 206, "fe892b4e871b3da2"), ("mutual_capture", 212, "e89709482d85aff8"),
                  ("mutual_capture", 154, "44c87c1ebc3e0217")],
    "pg_option_paper": [("blue_capture", 137, "868429d94bd54e67"), ("blue_capture", 144, "ca897306ec483cd1"),
                        ("red_capture", 363, "9bbf853c10406e49")],
    "egreedy_option": [("blue_capture", 139, "6ebbdd0873cb3fef"), ("blue_capture", 144, "e165bf279a5efe9e"),
                       ("red_capture", 121, "4194dbc80add3e4f")],
    f'flat_ppo[checkpoint="{CHECKPOINTS}/league/QP"]': [
        ("mutual_capture", 137, "2205e8da8464b215"), ("mutual_capture", 140, "666ca9d076b91472"),
        ("mutual_capture", 107, "95b4e449c2b77198")],
    f'option-AG[checkpoint="{CHECKPOINTS}/league/AG"]': [  # a league member flown as the option it learnt
        ("mutual_capture", 201, "61496c0ee6c63be7"), ("mutual_capture", 208, "10eca5121c4cd607"),
        ("mutual_capture", 156, "d035cd695ba06031")],
}  # fmt: skip


@pytest.mark.parametrize("agent", FLOWN_BEFORE, ids=lambda spec: spec.replace(str(CHECKPOINTS), ""))
def test_the_shipped_checkpoints_fly_the_games_they_flew_before_the_one_format(agent):
    from duel.arena.play import play_game

    for seed, before in zip((1, 2, 3), FLOWN_BEFORE[agent]):
        game = play_game(*((agent, "pursuit") if seed < 3 else ("pursuit", agent)), "training", seed, record=True)
        trajectory = hashlib.sha256(game.trace.arrays()["state"].tobytes())  # both aircraft, every step
        trajectory.update(json.dumps(game.trace.options, sort_keys=True).encode())
        assert (game.outcome, game.steps, trajectory.hexdigest()[:16]) == before, (agent, seed)


def _older(meta: dict) -> dict:
    """A description as the version before the one format wrote it."""
    notes = {key: value for key, value in meta["provenance"].items() if key != "record"}
    sizes = meta["sizes"]
    if meta["kind"] == "selector":
        return {
            "kind": "policy" if meta["network"] == "logits" else meta["network"],
            "layout": "option observation: eq. 8 13-vector, opponent pitch, opponent heading",
            "obs_size": sizes["observation"],
            "names": list(meta["options"]),
            "state": meta["features"],
            "hidden": sizes["hidden"],
            "options": meta["options"],
            **notes,
        }
    if meta["network"] == "ppo":
        older = {"format": "duel-ppo-policy", "hidden": sizes["hidden"]}
    else:
        older = {
            "format": "duel-option-policy",
            "task": meta["task"],
            "observation_size": sizes["observation"],
            "state": meta["features"],
            "net_arch": sizes["hidden"],
        }
    return {**older, "version": 1, "prior": meta["prior"], "weights": meta["weights"], **notes}


def _written_before(folder: Path) -> dict[Path, bytes]:
    """Every description under ``folder`` rewritten as the version before the one format wrote it, a selector's
    record of its options' SHA-256 theirs as rewritten; what each was."""
    was = {}
    for path in sorted(folder.rglob("*.json"), key=lambda p: p.name == "selector.json"):
        meta = json.loads(path.read_text())
        if meta.get("format") == "duel-checkpoint":
            was[path], older = path.read_bytes(), _older(meta)
            for entry in older.get("options", {}).values():
                entry["sha256"] = _sha(path.parent / entry["path"])
            path.write_text(json.dumps(older, indent=2))
    return was


def _earlier_checkpoints(tmp_path: Path) -> dict[Path, bytes]:
    for name in (*NAMES, "PPO", "selector", "league/AG"):
        _copy(CHECKPOINTS / name, tmp_path / name)
    return _written_before(tmp_path)


def test_the_upgrade_command_rewrites_earlier_checkpoints_as_the_shipped_ones_and_only_those(tmp_path):
    was = _earlier_checkpoints(tmp_path)
    assert len(was) == 7 and all(raw != path.read_bytes() for path, raw in was.items())
    command = "; rewrite one an earlier version wrote with: duel train upgrade-checkpoint FOLDER"
    with pytest.raises(PluginError) as caught:
        load_policy_file(tmp_path / "QP")
    assert (
        str(caught.value)
        == f"{tmp_path}/QP/best.json: not a duel-checkpoint description (format duel-option-policy){command}"
    )
    with pytest.raises(
        PluginError, match=re.escape(f"selector.json: not a duel-checkpoint description (format None){command}")
    ):
        duel.load_agent(str(tmp_path / "selector"))  # the folder face, too
    proc = _cli("train", "upgrade-checkpoint", tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert sorted(json.loads(proc.stdout)["rewritten"]) == sorted(map(str, was))
    for path, raw in was.items():  # as the shipped ones, which the command rewrote: the PPO member's task AG too
        assert path.read_bytes() == raw == (CHECKPOINTS / path.relative_to(tmp_path)).read_bytes(), path
    assert upgrade_checkpoints([tmp_path / "selector", tmp_path / "QP" / "best.json"]) == []


def test_an_earlier_selector_whose_options_changed_since_is_refused_and_nothing_rewritten(tmp_path):
    was = _earlier_checkpoints(tmp_path)
    _edit(tmp_path / "QP" / "best.json", env_steps=5)  # after the selector was written: its SHA-256 is stale
    before = {path: path.read_bytes() for path in was}
    with pytest.raises(
        DuelError, match=f"option QP at {tmp_path}/QP/best.json is not the one the selector was trained"
    ):
        upgrade_checkpoints([tmp_path / "selector"])
    assert {path: path.read_bytes() for path in was} == before  # its four options neither
