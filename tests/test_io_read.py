"""The bounded reader (duel.io.read) and the writes that cannot be redirected (duel.io.files)."""

import json
import os

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from duel.io import read
from duel.io.files import write_json, write_text
from duel.io.read import TOURNAMENT, FileFault, Kind, nesting_depth, parse_json, read_bytes, read_json, read_toml

SMALL = Kind("test file", 64, max_depth=4)


def depth_of(value) -> int:
    if isinstance(value, list):
        return 1 + max(map(depth_of, value), default=0)
    if isinstance(value, dict):
        return 1 + max(map(depth_of, value.values()), default=0)
    return 0


json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.text(alphabet='[]{}"\\ab\n'),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(alphabet='[]{}"\\a'), inner, max_size=3),
    max_leaves=20,
)


@given(json_values)
@settings(max_examples=200, deadline=None)
def test_nesting_depth_is_the_parsers_depth_whatever_the_strings_hold(value):
    assert nesting_depth(json.dumps(value).encode()) == depth_of(value)


def test_a_deep_file_is_refused_before_the_parser_sees_it(tmp_path, monkeypatch):
    path = tmp_path / "deep.json"
    path.write_bytes(b"[" * 100_000 + b"]" * 100_000)
    monkeypatch.setattr(read, "_STRICT_DECODER", None)  # parsing would raise AttributeError
    with pytest.raises(FileFault, match=r"deep.json: nested too deeply for a tournament description \(100,000 levels"):
        read_json(path, TOURNAMENT)


def test_a_big_file_is_refused_from_its_size_before_a_byte_is_read(tmp_path, monkeypatch):
    path = tmp_path / "big.json"
    with path.open("wb") as file:
        file.truncate(65)  # sparse: 65 bytes by stat
    reads = []
    real = os.read
    monkeypatch.setattr(os, "read", lambda *a: reads.append(a) or real(*a))
    with pytest.raises(FileFault, match=r"big.json: 65 bytes, too big for a test file \(at most 64\)"):
        read_bytes(path, SMALL)
    assert reads == []
    path.write_bytes(b"[1]")
    assert read_json(path, SMALL) == [1]


def test_what_is_not_a_regular_file_is_one_line_and_never_blocks(tmp_path):
    os.mkfifo(tmp_path / "fifo")  # no writer: a plain open would wait for ever
    with pytest.raises(FileFault, match="fifo: not a regular file, so not a test file"):
        read_bytes(tmp_path / "fifo", SMALL)
    with pytest.raises(FileFault, match="folder: not a regular file"):
        (tmp_path / "folder").mkdir()
        read_bytes(tmp_path / "folder", SMALL)
    with pytest.raises(FileFault, match="gone.json: no such file"):
        read_bytes(tmp_path / "gone.json", SMALL)


@pytest.mark.parametrize(
    "data, fault",
    [
        (b'{"a": NaN}', "NaN is not a number JSON allows"),
        (b'{"a": -Infinity}', "-Infinity is not a number JSON allows"),
        (b"\xff\xfe", "not UTF-8 text"),
        (b'{"a": 1', "not valid JSON"),
        (b"1" * 5000, "not valid JSON"),  # past Python's digits for an int
    ],
)
def test_json_that_is_not_data_is_one_line(data, fault):
    with pytest.raises(FileFault, match=fault) as caught:
        parse_json(data, "f.json", Kind("test file", 1 << 20))
    assert "\n" not in str(caught.value)


def test_toml_nested_deeply_is_refused_before_the_parser(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text("a = " + "[" * 40 + "]" * 40 + "\n")
    with pytest.raises(FileFault, match="nested too deeply"):
        read_toml(path, Kind("test file", 1024, max_depth=4))


def test_a_symlink_planted_at_the_temporary_name_is_not_followed(tmp_path):
    target = tmp_path / "elsewhere.txt"
    target.write_text("precious")
    os.symlink(target, tmp_path / ".out.json.tmp")
    with pytest.raises(OSError, match=r"in the way of the write, and not a file of ours") as caught:
        write_json(tmp_path / "out.json", {"a": 1})
    assert caught.value.filename == str(tmp_path / ".out.json.tmp")
    assert target.read_text() == "precious" and not (tmp_path / "out.json").exists()


def test_a_stale_temporary_file_of_ours_is_replaced(tmp_path):
    (tmp_path / ".out.txt.tmp").write_text("left by a crash, longer than what is written now")
    write_text(tmp_path / "out.txt", "new")
    assert (tmp_path / "out.txt").read_text() == "new" and not (tmp_path / ".out.txt.tmp").exists()


def test_a_symlink_at_the_final_name_is_replaced_not_written_through(tmp_path):
    target = tmp_path / "elsewhere.txt"
    target.write_text("precious")
    os.symlink(target, tmp_path / "out.txt")
    write_text(tmp_path / "out.txt", "new")
    assert target.read_text() == "precious"
    assert not (tmp_path / "out.txt").is_symlink() and (tmp_path / "out.txt").read_text() == "new"
