"""A SAC option's resume reads its state as data (``last_state.pt``: tensors and plain numbers, loaded
weights-only through the bounded reader), checked against the run before use, and never unpickles SB3's
``last.zip`` or ``last_buffer.pkl``."""

import base64
import copy
import json
import pickle
import random
import shutil
import zipfile
from pathlib import Path

import cloudpickle
import numpy as np
import pytest
import torch
from duel_agents.train.sac_option import MOST_REPLAY, REPLAY, STATE, train
from stable_baselines3 import SAC
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

from duel.errors import DuelError

TINY = dict(games=4, learning_starts=16, eval_games=2, buffer_size=1000)
CUT, END = 64, 128  # env steps, all games together: the run is cut after one evaluation, then resumed


def one_line(call) -> str:
    """The message of the DuelError ``call`` raises, checked to be one line."""
    with pytest.raises(DuelError) as caught:
        call()
    message = str(caught.value)
    assert message and "\n" not in message and "\r" not in message, repr(message)
    return message


def cut(out: Path, **settings) -> Path:
    train("QP", seed=3, out=out, steps=CUT, eval_every=CUT, progress=False, **{**TINY, **settings})
    return out


@pytest.fixture(scope="module")
def cut_run(tmp_path_factory) -> Path:
    return cut(tmp_path_factory.mktemp("cut") / "QP")


@pytest.fixture
def out(cut_run, tmp_path) -> Path:
    """A copy of the cut run's folder, for a test to resume (which writes it) or damage."""
    return Path(shutil.copytree(cut_run, tmp_path / "QP"))


def resume(out: Path) -> dict:
    return train("QP", out=out, steps=END, resume=True, progress=False)


def snapshot(model: SAC) -> dict:
    """Everything SAC goes on training from, copied: weights, optimisers, counts, replay buffer and RNGs."""
    buffer = model.replay_buffer
    rows = buffer.buffer_size if buffer.full else buffer.pos
    return {
        "seed": model.seed,
        "counts": (model.num_timesteps, model._n_updates),
        "policy": {k: v.clone() for k, v in model.policy.state_dict().items()},
        "optimisers": copy.deepcopy(
            [o.state_dict() for o in (model.actor.optimizer, model.critic.optimizer, model.ent_coef_optimizer)]
        ),
        "log_ent_coef": model.log_ent_coef.detach().clone(),
        "replay": (buffer.pos, buffer.full, {name: getattr(buffer, name)[:rows].copy() for name in REPLAY}),
        "rngs": (
            torch.get_rng_state(),
            np.random.get_state(),
            random.getstate(),
            model.action_space.np_random.bit_generator.state,
        ),
    }


def same(a, b) -> bool:
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return isinstance(b, (list, tuple)) and len(a) == len(b) and all(map(same, a, b))
    if isinstance(a, torch.Tensor):
        return isinstance(b, torch.Tensor) and a.dtype == b.dtype and torch.equal(a, b)
    if isinstance(a, np.ndarray):
        return isinstance(b, np.ndarray) and a.dtype == b.dtype and np.array_equal(a, b)
    return a == b


@pytest.mark.parametrize("buffer_size", [1000, 40], ids=["filling", "full"])  # 40: 10 rows of 4 games, wrapped
def test_a_cut_run_goes_on_from_exactly_what_sb3_s_own_load_gave(tmp_path, monkeypatch, buffer_size):
    out = cut(tmp_path / "QP", buffer_size=buffer_size)
    # What the resume used to load: SB3's pickles of our own run (trusted here), and the RNGs that left.
    loaded = SAC.load(str(out / "last.zip"), device="cpu")
    loaded.load_replay_buffer(str(out / "last_buffer.pkl"))
    expected = snapshot(loaded)
    assert expected["counts"][0] == CUT and expected["counts"][1] > 0 and expected["replay"][0] > 0
    assert expected["replay"][1] == (buffer_size == 40)
    seen = []
    learn = SAC.learn

    def learn_seen(self, *args, **kwargs):
        if not seen:
            seen.append(snapshot(self))
        return learn(self, *args, **kwargs)

    monkeypatch.setattr(SAC, "learn", learn_seen)
    resumed = resume(out)
    assert same(seen[0], expected)
    assert resumed["env_steps"] == END and resumed["resumed_at_env_steps"] == [CUT]
    assert [e["env_steps"] for e in resumed["evaluations"]] == [CUT, END]
    assert (
        resumed["commands"][1]
        == f"duel train option QP --out {out} --steps {END} --eval-every {CUT} --threads 1 --resume"
    )


class _Payload:
    """Unpickling this runs code: it writes a marker file."""

    def __init__(self, marker: Path):
        self.marker = str(marker)

    def __reduce__(self):
        return (Path.write_text, (Path(self.marker), "pwned"))


def test_a_resume_never_unpickles(out, monkeypatch, tmp_path):
    marker = tmp_path / "pwned"
    payload = pickle.dumps(_Payload(marker))
    (out / "last_buffer.pkl").write_bytes(payload)
    with zipfile.ZipFile(out / "last.zip") as archive:
        entries = {name: archive.read(name) for name in archive.namelist()}
    data = json.loads(entries["data"])
    data["policy_class"][":serialized:"] = base64.b64encode(payload).decode()  # what SB3 cloudpickle-loads
    entries["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(out / "last.zip", "w") as archive:
        for name, content in entries.items():
            archive.writestr(name, content)
    unpickled = []

    def refuse(*args, **kwargs):
        unpickled.append(args)
        raise AssertionError("the resume unpickled")

    for owner, name in [
        (pickle, "load"),
        (pickle, "loads"),
        (cloudpickle, "load"),
        (cloudpickle, "loads"),
        (SAC, "load"),
        (OffPolicyAlgorithm, "load_replay_buffer"),
    ]:
        monkeypatch.setattr(owner, name, refuse)
    resumed = resume(out)
    assert not unpickled and not marker.exists()
    assert resumed["env_steps"] == END and resumed["resumed_at_env_steps"] == [CUT]


def _edit(change):
    """A damage that loads the state, changes it with ``change`` and saves it back as tensors."""

    def damage(path: Path) -> None:
        state = torch.load(path, weights_only=True)
        change(state)
        torch.save(state, path)

    return damage


def _set(*keys, to):
    def change(state):
        for key in keys[:-1]:
            state = state[key]
        state[keys[-1]] = to(state[keys[-1]]) if callable(to) else to

    return _edit(change)


def _nan(tensor: torch.Tensor) -> torch.Tensor:
    tensor = tensor.clone()
    tensor.view(-1)[0] = float("nan")
    return tensor


MU = "actor.mu.weight"


@pytest.mark.parametrize(
    "damage, said",
    [
        (lambda p: p.write_bytes(b"\x00junk"), "not a saved state"),
        (lambda p: p.write_bytes(p.read_bytes()[: p.stat().st_size // 2]), "not a saved state"),
        (lambda p: torch.save(_Payload(p.with_name("pwned")), p), "not a saved state (UnpicklingError)"),
        (lambda p: torch.save([1, 2], p), "not a saved state (a list, not a dict)"),
        (lambda p: p.open("r+b").truncate(2**30 + 1), "1,073,741,825 bytes, too big for a weights file"),
        (_edit(lambda s: s.pop("replay")), "replay is missing"),
        (_set("seed", to="3"), "seed is 3, not a whole number from 0 to 4,294,967,295"),
        (_set("num_timesteps", to=-1), "num_timesteps is -1, not a whole number"),
        (_set("policy", MU, to=torch.zeros(3, 7)), f"policy.{MU} is torch.float32 (3, 7), where this run's is"),
        (_set("policy", MU, to=lambda t: t.double()), f"policy.{MU} is torch.float64"),
        (_set("policy", MU, to=_nan), f"policy.{MU} is not finite"),
        (_set("policy", MU, to=[0.0]), f"policy.{MU} is not a tensor"),
        (_edit(lambda s: s["policy"].pop(MU)), f"policy.{MU} is missing"),
        (_set("policy", "extra", to=torch.zeros(1)), "policy holds extra, which this run's has not"),
        (
            _set("policy", "actor.features_extractor.scale", to=lambda t: t * 2),
            "policy.actor.features_extractor.scale is not this code's",
        ),
        (_set("critic_optimizer", "state", 0, "exp_avg", to=torch.zeros(2)), "critic_optimizer.state.0.exp_avg is"),
        (_set("critic_optimizer", "state", 0, "exp_avg_sq", to=_nan), "critic_optimizer.state.0.exp_avg_sq is not"),
        (_set("actor_optimizer", "state", 0, "step", to=torch.tensor(-1.0)), "state.0.step is -1.0, not a count"),
        (_set("actor_optimizer", "state", 999, to={}), "actor_optimizer.state.999: no parameter of this run's"),
        (_set("log_ent_coef", to=_nan), "log_ent_coef is not finite"),
        (_set("replay", "rewards", to=_nan), "replay.rewards is not finite"),
        (_set("replay", "pos", to=10**9), "replay.pos is 1000000000, not a whole number from 0 to 249"),
        (_set("replay", "pos", to=lambda pos: pos - 1), "replay.observations is torch.float32 ("),
        (_set("replay", "full", to=1), "replay.full is 1, not true or false"),
        (_set("replay", "actions", to=lambda t: t[:, :, :2]), "replay.actions is torch.float32"),
    ],
)
def test_a_damaged_state_is_one_line_naming_the_file(out, damage, said):
    damage(out / STATE)
    before = sorted(p.name for p in out.iterdir())
    message = one_line(lambda: resume(out))
    assert message.startswith(f"{out / STATE}: ") and said in message, message
    assert sorted(p.name for p in out.iterdir()) == before  # nothing written
    assert not (out / "pwned").exists()


def test_a_folder_with_only_sb3_s_pickles_is_refused_rather_than_unpickled(out):
    (out / STATE).unlink()
    message = one_line(lambda: resume(out))
    assert message == f"--resume {out}: no {STATE} there, nothing to resume from"


def test_a_replay_buffer_too_big_to_read_back_is_refused_before_training(tmp_path):
    message = one_line(lambda: cut(tmp_path / "QP", buffer_size=MOST_REPLAY + 1))
    assert message.startswith(f"--buffer-size {MOST_REPLAY + 1:,}: at most {MOST_REPLAY:,}")
    assert not (tmp_path / "QP").exists()
