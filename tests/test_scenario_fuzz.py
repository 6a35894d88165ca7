"""Hostile scenario files: each kind is refused by ``duel run`` with exit 2 and one line naming it."""

from __future__ import annotations

import pytest

from duel.cli import main

HEAD = 'name = "fuzz"\ndescription = "a scenario file under attack"\n'
RED = "[red]\nposition_km = [2.0, 3.5, -3.0]\npitch_deg = 2.0\nyaw_deg = 50.0\nspeed = 70.0\n"
BLUE = "[blue]\nposition_km = [-3.5, 3.0, 2.0]\npitch_deg = 1.0\nyaw_deg = -40.0\nspeed = 75.0\n"
GOOD = HEAD + RED + BLUE


def red(**fields) -> str:
    """The good file with red's fields replaced (TOML text for each value)."""
    base = {"position_km": "[2.0, 3.5, -3.0]", "pitch_deg": "2.0", "yaw_deg": "50.0", "speed": "70.0", **fields}
    return HEAD + "[red]\n" + "".join(f"{k} = {v}\n" for k, v in base.items() if v is not None) + BLUE


def top(line: str) -> str:
    return HEAD + line + "\n" + RED + BLUE


def table(name: str, body: str) -> str:
    return GOOD + f"[{name}]\n{body}\n"


CASES = {
    # wrong types
    "name a number": ('name = 1\ndescription = "x"\n' + RED + BLUE, "name"),
    "description a list": ('name = "x"\ndescription = []\n' + RED + BLUE, "description"),
    "max_steps a string": (top('max_steps = "2000"'), "max_steps"),
    "max_steps a float": (top("max_steps = 2000.5"), "max_steps"),
    "max_steps a bool": (top("max_steps = true"), "max_steps"),
    "max_steps a table": (top("max_steps = {a = 1}"), "max_steps"),
    "position a string": (red(position_km='"north"'), "position_km"),
    "position of strings": (red(position_km='["a", 2.0, 3.0]'), "position_km"),
    "position of bools": (red(position_km="[true, 2.0, 3.0]"), "position_km"),
    "position nested": (red(position_km="[[1.0], 2.0, 3.0]"), "position_km"),
    "pitch a string": (red(pitch_deg='"2"'), "pitch_deg"),
    "yaw a bool": (red(yaw_deg="true"), "yaw_deg"),
    "speed a date": (red(speed="1979-05-27"), "speed"),
    "speed a list": (red(speed="[70.0]"), "speed"),
    "red a number": (HEAD + "red = 5\n" + BLUE, "red"),
    "blue a string": (HEAD + 'blue = "b"\n' + RED, "blue: Input should be a valid dictionary"),
    "rules a number": (top("rules = 3"), "rules"),
    "randomize a list": (top("randomize = [1]"), "randomize"),
    "ground a string": (table("rules", 'ground = "yes"'), "ground"),
    "d_min a string": (table("rules", 'd_min = "100"'), "d_min"),
    "position_m a string": (table("randomize", 'position_m = "1"'), "position_m"),
    "red as an array of tables": (HEAD + "[[red]]\nspeed = 70.0\n" + BLUE, "red"),
    # missing keys
    "no name": ('description = "x"\n' + RED + BLUE, "name"),
    "no description": ('name = "x"\n' + RED + BLUE, "description"),
    "no red": (HEAD + BLUE, "red"),
    "no blue": (HEAD + RED, "blue"),
    "no position": (red(position_km=None), "position_km"),
    "no pitch": (red(pitch_deg=None), "pitch_deg"),
    "no yaw": (red(yaw_deg=None), "yaw_deg"),
    "no speed": (red(speed=None), "speed"),
    # wrong lengths
    "two coordinates": (red(position_km="[1.0, 2.0]"), "position_km"),
    "four coordinates": (red(position_km="[1.0, 2.0, 3.0, 4.0]"), "position_km"),
    "no coordinates": (red(position_km="[]"), "position_km"),
    # extra keys
    "extra top-level key": (top("colour = 1"), "colour"),
    "extra aircraft key": (red(fuel="1.0"), "fuel"),
    "extra rules key": (table("rules", "gravity = 9.8"), "gravity"),
    "extra randomize key": (table("randomize", "speed = 1.0"), "speed"),
    "extra table": (table("weather", "wind = 3.0"), "weather"),
    # non-finite numbers
    "position nan": (red(position_km="[nan, 3.5, -3.0]"), "position_km"),
    "position inf": (red(position_km="[inf, 3.5, -3.0]"), "position_km"),
    "position -inf": (red(position_km="[2.0, 3.5, -inf]"), "position_km"),
    "pitch nan": (red(pitch_deg="nan"), "pitch_deg"),
    "yaw inf": (red(yaw_deg="inf"), "yaw_deg"),
    "speed nan": (red(speed="nan"), "speed"),
    "t_max inf": (table("rules", "t_max = inf"), "t_max"),
    "d_max nan": (table("rules", "d_max = nan"), "d_max"),
    "position_m inf": (table("randomize", "position_m = inf"), "position_m"),
    # huge and out-of-range numbers
    "position 1e306": (red(position_km="[1e306, 3.5, -3.0]"), "position_km"),
    "position -1e306": (red(position_km="[2.0, 3.5, -1e306]"), "position_km"),
    "position 10,000 km": (red(position_km="[10000.0, 3.5, -3.0]"), "position_km"),
    "position a huge integer": (red(position_km="[9223372036854775807, 3.5, -3.0]"), "position_km"),
    "max_steps 10**12": (top("max_steps = 1000000000000"), "max_steps"),
    "max_steps past int64": (top("max_steps = 100000000000000000000"), "max_steps"),
    "max_steps zero": (top("max_steps = 0"), "max_steps"),
    "max_steps negative": (top("max_steps = -1"), "max_steps"),
    "t_max 1e300": (table("rules", "t_max = 1e300"), "t_max"),
    "t_max negative": (table("rules", "t_max = -1.0"), "t_max"),
    "d_max 1e12": (table("rules", "d_max = 1e12"), "d_max"),
    "d_min zero": (table("rules", "d_min = 0.0"), "d_min"),
    "d_min above d_max": (table("rules", "d_min = 5000.0\nd_max = 1000.0"), "d_max"),
    "q_max zero": (table("rules", "q_max_deg = 0.0"), "q_max_deg"),
    "q_max above 180": (table("rules", "q_max_deg = 181.0"), "q_max_deg"),
    "position_m 1e9": (table("randomize", "position_m = 1e9"), "position_m"),
    "position_m negative": (table("randomize", "position_m = -1.0"), "position_m"),
    "speed 1e9": (red(speed="1e9"), "speed"),
    "speed below the minimum": (red(speed="10.0"), "speed"),
    "pitch 1000": (red(pitch_deg="1000.0"), "pitch_deg"),
    "yaw -180": (red(yaw_deg="-180.0"), "yaw_deg"),
    "yaw 1e300": (red(yaw_deg="1e300"), "yaw_deg"),
    "starts too close": (red(position_km="[-3.5, 3.0, 2.0]"), "can start 0 m apart, closer than d_min"),
    "start under the ground": (red(position_km="[2.0, -1.0, -3.0]"), "ground"),
    # unicode
    "unicode key": (red(**{'"spéed"': "70.0"}), "spéed"),
    "unicode digits": (red(speed="٧٠"), "not valid TOML"),
    "emoji bare key": (top("✈ = 1"), "not valid TOML"),
    "utf-16 file": (GOOD.encode("utf-16"), "not UTF-8 text"),
    "latin-1 bytes": (top('name2 = "caf\xe9"').encode("latin-1"), "not UTF-8 text"),
    # not scenario files at all
    "empty": ("", "missing key"),
    "whitespace only": ("  \n\t\n", "missing key"),
    "comments only": ("# nothing here\n", "missing key"),
    "binary": (bytes(range(256)) * 4, "not"),
    "null bytes": (b"\x00" * 64, "not valid TOML"),
    "unclosed bracket": (red(position_km="[2.0, 3.5"), "not valid TOML"),
    "duplicate key": (red(speed="70.0\nspeed = 80.0"), "not valid TOML"),
    "deeply nested array": (top("deep = " + "[" * 5000 + "]" * 5000), "nested too deeply"),
    "deeply nested inline tables": (top("deep = " + "{a = " * 3000 + "1" + "}" * 3000), "nested too deeply"),
    "deeply nested table header": (GOOD + "[" + ".".join(["a"] * 3000) + "]\n", "unknown key 'a'"),
    "over a megabyte": (GOOD + "# " + "x" * 1_100_000 + "\n", "too big"),
}


@pytest.mark.parametrize("kind", list(CASES))
def test_a_hostile_scenario_file_is_one_line_and_exit_2(kind, tmp_path, capsys):
    content, named = CASES[kind]
    path = tmp_path / "fuzz.toml"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content, encoding="utf-8")
    out = tmp_path / "game.rrd"
    code = main(["run", "--red", "hold", "--blue", "hold", "--scenario", str(path), "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 2, (kind, captured)
    assert captured.err.count("\n") == 1 and captured.err.startswith(f"duel: error: {path}: "), captured.err
    assert named in captured.err, captured.err
    assert captured.out == "" and not out.exists()


@pytest.mark.parametrize(
    "kind, make",
    [
        ("a folder", lambda p: p.mkdir()),
        ("a missing file", lambda p: None),
    ],
)
def test_a_path_that_is_not_a_file_is_one_line(kind, make, tmp_path, capsys):
    path = tmp_path / "fuzz.toml"
    make(path)
    assert main(["run", "--red", "hold", "--blue", "hold", "--scenario", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(path) in err


def test_the_table_holds_at_least_seventy_kinds_and_the_good_file_plays(tmp_path, capsys):
    assert len(CASES) >= 70
    path = tmp_path / "good.toml"
    path.write_text(top("max_steps = 5"))
    assert main(["run", "--red", "hold", "--blue", "hold", "--scenario", str(path)]) == 0
    assert "timeout" in capsys.readouterr().out
