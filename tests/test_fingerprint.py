"""duel.arena.fingerprint on its own: what an agent is made of, as hashes, and what changed between two."""

import hashlib
import shutil
from pathlib import Path
from types import SimpleNamespace

import pytest

from duel.arena.fingerprint import agent_fingerprint, changes, short

ROOT = Path(__file__).resolve().parent.parent
PLUGIN = "class Agent:\n    def __init__(self, side, checkpoint=None):\n        self.side = side\n"


def sha(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


@pytest.fixture
def agent(tmp_path, monkeypatch) -> str:
    """A file plug-in given a folder, in a working folder of its own: ``plug.py:Agent[checkpoint="ckpt"]``."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "plug.py").write_text(PLUGIN)
    (tmp_path / "ckpt").mkdir()
    (tmp_path / "ckpt" / "weights.pt").write_bytes(b"w" * 100)
    (tmp_path / "ckpt" / "policy.json").write_text('{"hidden": 64}')
    return 'plug.py:Agent[checkpoint="ckpt"]'


def test_a_folder_parameter_counts_every_file_in_it_and_the_plugins_code(agent):
    assert agent_fingerprint(agent) == {
        "code plug.py": sha("plug.py"),
        "data ckpt/policy.json": sha("ckpt/policy.json"),
        "data ckpt/weights.pt": sha("ckpt/weights.pt"),
    }


def test_nothing_changed_is_the_same_fingerprint(agent):
    before = agent_fingerprint(agent)
    assert agent_fingerprint(agent) == before and changes(before, agent_fingerprint(agent)) == []
    assert short(agent_fingerprint(agent)) == short(before)


def test_a_file_changed_in_the_folder_changes_the_fingerprint(agent):
    before = agent_fingerprint(agent)
    Path("ckpt/weights.pt").write_bytes(b"v" * 101)
    now = agent_fingerprint(agent)
    assert now["data ckpt/weights.pt"] == sha("ckpt/weights.pt") != before["data ckpt/weights.pt"]
    assert short(now) != short(before) and changes(before, now) == ["ckpt/weights.pt changed"]


def test_a_file_moved_out_of_or_into_the_folder_changes_the_fingerprint(agent):
    before = agent_fingerprint(agent)
    Path("elsewhere").mkdir()
    shutil.move("ckpt/policy.json", "elsewhere/policy.json")
    gone = agent_fingerprint(agent)
    assert "data ckpt/policy.json" not in gone and short(gone) != short(before)
    assert changes(before, gone) == ["ckpt/policy.json no longer used"]
    Path("ckpt/extra.bin").write_bytes(b"x")
    assert changes(gone, agent_fingerprint(agent)) == ["ckpt/extra.bin now used"]


def test_a_file_renamed_in_the_folder_is_the_same_agent_by_its_contents(agent):
    """Data are compared by contents, not names: the same checkpoint under another name plays the same."""
    before = agent_fingerprint(agent)
    Path("ckpt/weights.pt").rename("ckpt/renamed.pt")
    now = agent_fingerprint(agent)
    assert now != before and now["data ckpt/renamed.pt"] == before["data ckpt/weights.pt"]
    assert short(now) == short(before) and changes(before, now) == []


def test_the_same_folder_reached_from_elsewhere_has_the_same_short_form(agent, tmp_path):
    shutil.copytree("ckpt", tmp_path / "copy")
    other = agent_fingerprint(f'plug.py:Agent[checkpoint="{tmp_path / "copy"}"]')
    assert short(other) == short(agent_fingerprint(agent))


def test_the_plugins_code_is_counted(agent):
    before = agent_fingerprint(agent)
    Path("plug.py").write_text(PLUGIN + "# one line more\n")
    now = agent_fingerprint(agent)
    assert now["code plug.py"] == sha("plug.py") != before["code plug.py"]
    assert short(now) != short(before) and changes(before, now) == ["plug.py changed"]


def test_a_registered_plugin_counts_its_packages_code_and_version():
    fingerprint = agent_fingerprint("hold")
    assert fingerprint["code opponents/hold.py"] == sha(ROOT / "opponents" / "hold.py")
    assert {k for k in fingerprint if k.startswith("package ")} == {"package duel"}
    assert not any(k.startswith("data ") for k in fingerprint)


def test_the_files_an_agent_names_replace_its_parameters(agent):
    named = agent_fingerprint(agent, SimpleNamespace(files=["ckpt/weights.pt", "missing.pt"]))
    assert {k for k in named if k.startswith("data ")} == {"data ckpt/weights.pt"}


def test_the_short_form_is_sixteen_hex_digits_of_the_whole(agent):
    fingerprint = agent_fingerprint(agent)
    assert len(short(fingerprint)) == 16 and int(short(fingerprint), 16) >= 0
    assert short("abc") == hashlib.sha256(b"abc").hexdigest()[:16]
    for key in fingerprint:  # every entry, code or data, counts
        assert short({**fingerprint, key: "0" * 64}) != short(fingerprint), key
