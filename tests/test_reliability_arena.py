"""Reliability of the arena's reading: results lines, tournament.json and standings.json through the one bounded
reader (size, nesting, schema), each results line's own fingerprints checked, a training folder fingerprinted
with the code that flies it, plug-in attributes guarded, standings memory linear in what they read, and no
control character from a file or a plug-in reaching the terminal."""

import json
import os
import re
import tracemalloc
from dataclasses import asdict
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from duel.arena import fingerprint as fp
from duel.arena import standings as sd
from duel.arena import tournament as tm
from duel.arena.fingerprint import agent_fingerprint, changes
from duel.arena.standings import (
    CONFIG,
    RESULTS,
    Games,
    format_table,
    marks_of,
    paired_against,
    read_config,
    read_games,
    read_results,
    read_standings,
    save_standings,
    standings,
)
from duel.arena.tournament import Tournament, _differences, highlight, open_results, results_lock
from duel.cli import main
from duel.errors import DuelError, PluginError
from duel.io.read import RESULTS_LINE, STANDINGS, TOURNAMENT

ROOT = Path(__file__).resolve().parent.parent
CONTROL = re.compile(r"[\x00-\x09\x0b-\x1f\x7f-\x9f\u202a-\u202e\u2066-\u2069]")
"""What must never reach a terminal from a file (a newline between lines aside)."""
FINGERPRINTS = {
    "agents": {"hold": {"package duel": "1.0"}, "pursuit": {"package duel": "1.0", "data p.pt": "aa"}},
    "scenarios": {"pursued": "5c"},
}


def line(red="hold", blue="pursuit", seed=1, played_by=None, **fields) -> dict:
    """A results line as a worker writes it; ``played_by``: its fingerprints (by default FINGERPRINTS' marks
    where it names their agents, else none)."""
    marks = marks_of(FINGERPRINTS)
    record = {
        "red": red,
        "blue": blue,
        "scenario": "pursued",
        "seed": seed,
        "outcome": "red_capture",
        "winner": "red",
        "steps": 40,
        "error": None,
    }
    if played_by is None and {red, blue} <= marks["agents"].keys():
        played_by = {
            "red": marks["agents"][red],
            "blue": marks["agents"][blue],
            "scenario": marks["scenarios"]["pursued"],
        }
    return {**record, **({"fingerprints": played_by} if played_by is not None else {}), **fields}


def folder(tmp_path, lines, config=None):
    """A results folder written by hand: ``lines`` (dicts or bytes) and tournament.json (``config``)."""
    tmp_path.mkdir(exist_ok=True)
    encoded = [x if isinstance(x, bytes) else (json.dumps(x) + "\n").encode() for x in lines]
    (tmp_path / RESULTS).write_bytes(b"".join(encoded))
    if config is not None:
        (tmp_path / CONFIG).write_text(json.dumps(config))
    return tmp_path


TOURNAMENT_SETUP = Tournament(("hold", "pursuit"), ("pursued",), games=2, seed=0)


def config(**changed) -> dict:
    return {**asdict(TOURNAMENT_SETUP), "fingerprints": FINGERPRINTS, **changed}


def one_line(err: BaseException) -> str:
    message = str(err)
    assert "\n" not in message and not CONTROL.search(message), message
    return message


# Case 4: a training folder flown as an agent is fingerprinted with the code that flies it.


def test_a_training_folder_is_fingerprinted_with_the_code_of_the_plugin_that_flies_it(tmp_path, monkeypatch):
    run = tmp_path / "run"
    run.mkdir()
    shipped = Path(__file__).resolve().parents[1] / "agents" / "checkpoints" / "PPO" / "policy.json"
    (run / "policy.json").write_bytes(shipped.read_bytes())  # its network: a duel.folders plug-in names flat_ppo
    by_folder = agent_fingerprint(str(run))
    assert by_folder == agent_fingerprint(f'flat_ppo[checkpoint="{run}"]')
    assert "code agents/policies/ppo_agent.py" in by_folder and f"data {run / 'policy.json'}" in by_folder
    real = fp.file_sha256
    monkeypatch.setattr(fp, "file_sha256", lambda path: "edited" if str(path).endswith("ppo_agent.py") else real(path))
    assert changes(by_folder, agent_fingerprint(str(run))) == ["agents/policies/ppo_agent.py changed"]


# Case 5: a results line whose own fingerprints differ from the tournament's is not counted.


def test_a_line_another_version_played_is_not_counted_and_a_resume_plays_it_again(tmp_path, capsys):
    first, second = TOURNAMENT_SETUP.schedule()[:2]
    out = folder(
        tmp_path / "out",
        [
            line(first.red, first.blue, first.seed),
            line(second.red, second.blue, second.seed, played_by={"red": "0" * 16, "blue": "1", "scenario": "2"}),
            {k: v for k, v in line(first.red, first.blue, seed=99).items() if k != "fingerprints"},  # trusted
        ],
        config(),
    )
    for read in (read_results, read_games):
        capsys.readouterr()
        assert len(read(out)) == 2
        said = capsys.readouterr().err
        assert said.count("\n") == 1 and "1 line(s) not counted: played by another version" in said, said
    assert sorted(r["seed"] for r in read_results(out, report=False)) == sorted([first.seed, 99])

    done = open_results(out, TOURNAMENT_SETUP, FINGERPRINTS)  # a resume: the stale game is played again
    assert done == {first.key, (first.red, first.blue, first.scenario, 99)}
    assert capsys.readouterr().err.count("1 line(s) not counted") == 1
    with (out / RESULTS).open("a") as results:  # ... and its new line is the one that counts
        results.write(json.dumps(line(second.red, second.blue, second.seed, steps=7)) + "\n")
    kept = {r["seed"]: r for r in read_results(out, report=False)}
    assert kept[second.seed]["steps"] == 7 and len(read_games(out, report=False)) == 3


# Case 8: small files that exhausted memory or the stack.


def deep(depth: int) -> bytes:
    return b"[" * depth + b"]" * depth


def test_a_deep_or_overlong_results_line_is_skipped_and_counted_by_every_reader(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(sd, "_CHUNK", 1 << 12)  # blocks smaller than the long line: it is dropped as read
    good = [line(seed=s) for s in (1, 2, 3, 4)]
    tail = (json.dumps(line(seed=5))[:-1] + ', "extra": ' + deep(5_000).decode() + "}\n").encode()
    long = json.dumps(line(seed=6, error="x" * RESULTS_LINE.max_bytes)) + "\n"
    out = folder(tmp_path, [good[0], b"[" * 100_000 + b"\n", good[1], tail, good[2], long.encode(), good[3]])
    for read in (read_results, read_games):
        capsys.readouterr()
        assert len(read(out)) == 4
        said = capsys.readouterr().err
        assert "skipped 3 line(s) that are not results (line 2, 4, 6)" in said and said.count("\n") == 1
    tournament = Tournament(("hold", "pursuit"), ("pursued",), games=6, seed=0)
    (out / CONFIG).write_text(json.dumps(asdict(tournament)))
    assert len(open_results(out, tournament)) == 4  # a resume reads through the same parser


@pytest.mark.parametrize("ending", [b"\n", b""])
def test_a_line_longer_than_any_result_is_never_held_whole(tmp_path, capsys, monkeypatch, ending):
    monkeypatch.setattr(sd, "_CHUNK", 1 << 16)
    long = b"x" * (16 << 20) + ending  # ended: skipped and counted; torn at the end of the file: cut off
    out = folder(tmp_path, [line(seed=1), long])
    for read in (read_results, read_games):
        capsys.readouterr()
        tracemalloc.start()
        try:
            assert len(read(out)) == 1
            peak = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
        assert peak < 4 << 20, f"{read.__name__}: {peak / 2**20:.0f} MiB"
        assert ("skipped 1 line(s) that are not results (line 2)" in capsys.readouterr().err) == bool(ending)
    tournament = Tournament(("hold", "pursuit"), ("pursued",), games=1, seed=0)
    (out / CONFIG).write_text(json.dumps(asdict(tournament)))
    open_results(out, tournament)
    kept = (json.dumps(line(seed=1)) + "\n").encode() + (long if ending else b"")
    assert (out / RESULTS).read_bytes() == kept


def test_the_bootstrap_refits_a_bounded_number_of_matrices_at_once(monkeypatch):
    k = 60
    ring = [line(f"a{i % k}", f"a{(i + 1) % k}", seed=i, winner=("red", "blue", None)[i % 3]) for i in range(2 * k)]
    games = Games.from_results(ring).in_order([f"a{i}" for i in range(k)])
    whole = sd.bootstrap_elo(games, np.random.default_rng(3), 100)
    monkeypatch.setattr(sd, "REFIT_ENTRIES", 1 << 14)  # four refits at a time
    tracemalloc.start()
    try:
        chunked = sd.bootstrap_elo(games, np.random.default_rng(3), 100)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 4 << 20, f"{peak / 2**20:.0f} MiB"  # all 100 at once: 100 × 60 × 60 × 8 bytes, several times
    np.testing.assert_allclose(chunked, whole, atol=1e-3)  # the same draws (to the fit's convergence test)


def test_the_paired_counts_grow_with_the_games_not_agents_squared_times_scenarios():
    k, n = 100, 1000
    games = Games(
        [f"a{i}" for i in range(k)],
        [f"s{i}" for i in range(n)],
        ["timeout"],
        1,
        np.arange(n) % k,
        (np.arange(n) + 1) % k,
        np.ones(n, dtype=np.int8),
        np.zeros(n, dtype=np.int64),
        np.arange(n),  # every game on a scenario of its own
        np.zeros(n, dtype=np.int64),
    )
    tracemalloc.start()
    try:
        against = paired_against(games, "a0", ["a1", "a99"])
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 32 << 20, f"{peak / 2**20:.0f} MiB"  # k × k × scenarios × 6 counts: 480 MB
    assert against["a1"]["pairs"] == 0 and sorted(against["a1"]["per_scenario"]) == [f"s{i}" for i in range(0, n, k)]


def test_a_field_too_large_to_rate_is_one_line(tmp_path, capsys):
    many = [f"a{i}" for i in range(sd.MAX_AGENTS + 1)]
    with pytest.raises(DuelError, match=rf"--agents: {len(many)} agents; standings rate at most {sd.MAX_AGENTS}"):
        Tournament(tuple(many), ("pursued",), games=1)
    lines = [line(a, "hold", seed=i, played_by={}) for i, a in enumerate(many)]
    with pytest.raises(DuelError, match=rf"standings of {len(many) + 1} agents; standings rate at most"):
        standings(lines)
    out = folder(tmp_path / "wide", lines)
    with pytest.raises(DuelError, match=rf"{RESULTS}: its games name {len(many) + 1} agents"):
        read_games(out)
    listed = folder(tmp_path / "listed", [line()], config(agents=[f"a{i}" for i in range(5000)]))
    assert main(["standings", str(listed)]) == 2
    error = capsys.readouterr().err
    assert (
        error.count("\n") == 1 and f"{CONFIG}: not a tournament description: agents: List should have at most" in error
    )


def test_a_deep_tournament_description_is_one_line(tmp_path, capsys):
    out = folder(tmp_path, [line()], None)
    (out / CONFIG).write_bytes(b'{"agents": ' + deep(100_000) + b"}")
    assert main(["standings", str(out)]) == 2
    error = capsys.readouterr().err
    assert error.startswith(f"duel: error: {out / CONFIG}: nested") and error.count("\n") == 1


# Case 9: descriptions typed by a schema; a plug-in's attribute guarded.


@pytest.mark.parametrize(
    ("changed", "field"),
    [
        ({"agents": [1, 2]}, "agents.0"),
        ({"agents": ["hold", {"x": 1}]}, "agents.1"),
        ({"seed": "3"}, "seed"),
        ({"games": 0}, "games"),
        ({"time_limit_s": -1.0}, "time_limit_s"),
        ({"scenarios": "pursued"}, "scenarios"),
        ({"specs": {"a": 3}}, "specs.a"),
        ({"sprt": {"elo0": 0}}, "sprt.elo1"),
        ({"gauntlet": 5}, "gauntlet"),
        ({"bogus": 1}, "bogus"),
    ],
)
def test_a_mistyped_tournament_description_is_one_line_naming_the_field(tmp_path, capsys, changed, field):
    out = folder(tmp_path, [line()], config(**changed))
    with pytest.raises(DuelError) as caught:
        read_config(out)
    assert f"{CONFIG}: not a tournament description: {field}" in one_line(caught.value)
    assert main(["standings", str(out)]) == 2 and capsys.readouterr().err.count("\n") == 1


def test_a_mistyped_standings_file_is_one_line_naming_the_field(tmp_path):
    out = folder(tmp_path, [line(), line(seed=2, winner=None, outcome="timeout")])
    save_standings(out, None, read_results(out))
    assert [s.as_dict() for s in read_standings(out)] == [s.as_dict() for s in standings(read_results(out))]
    rows = json.loads((out / "standings.json").read_text())
    for damage, field in [
        (lambda r: r[0].update(agent=7), "0.agent"),
        (lambda r: r[1]["outcomes"].pop("captures"), "1.outcomes.captures"),
        (lambda r: r[0]["against"]["pursuit"]["pentanomial"].update(WW=-1), "0.against.pursuit.pentanomial.WW"),
        (lambda r: r[0].update(elo_ci95=[1.0]), "0.elo_ci95"),
    ]:
        damaged = json.loads(json.dumps(rows))
        damage(damaged)
        (out / "standings.json").write_text(json.dumps(damaged))
        with pytest.raises(DuelError) as caught:
            read_standings(out)
        assert "standings.json: not a standings file: " + field in one_line(caught.value)


class Raises:
    @property
    def files(self):
        raise RuntimeError("\x1b[2Jgone")


class BadPath:
    def __fspath__(self):
        raise OSError("no path today")


@pytest.mark.parametrize(
    ("agent", "message"),
    [
        (SimpleNamespace(files=42), r"hold: its files attribute \(of type int\) is not a path or a list of paths"),
        (SimpleNamespace(files=["a.pt", 42]), r"hold: its files attribute lists an item of type int, not a path"),
        (SimpleNamespace(files=[BadPath()]), r"hold: its files attribute raised OSError: no path today"),
        (Raises(), r"hold: its files attribute raised RuntimeError: \\x1b\[2Jgone"),
    ],
)
def test_a_plugins_files_attribute_of_the_wrong_type_or_that_raises_is_one_line(agent, message):
    with pytest.raises(PluginError, match=message) as caught:
        agent_fingerprint("hold", agent)
    one_line(caught.value)
    assert agent_fingerprint("hold", SimpleNamespace(files=None)) == agent_fingerprint("hold")


# Case 7b: nothing from a file reaches the terminal unescaped.


def test_names_from_a_results_file_are_escaped_in_every_table(tmp_path, capsys):
    hostile = ["ann\x1b[2J\x1b[31m", "bob\r\u202eevil", "cy\x07"]
    lines = [line(a, b, seed) for seed, (a, b) in enumerate(zip(hostile, [hostile[1], hostile[0], hostile[0]]))]
    table = standings(lines)
    for markdown in (False, True):
        text = format_table(table, lines, markdown)
        assert not CONTROL.search(text) and "ann\\x1b[2J\\x1b[31m" in text and "bob\\r\\u202eevil" in text
    out = folder(tmp_path, lines)
    assert main(["standings", str(out)]) == 0
    printed = capsys.readouterr()
    assert not CONTROL.search(printed.out + printed.err) and "cy\\x07" in printed.out
    assert main(["standings", str(out), "--json"]) == 0
    assert {row["agent"] for row in json.loads(capsys.readouterr().out)["standings"]} == set(hostile)


def test_the_match_and_tournament_verdicts_escape_what_they_name(tmp_path, capsys, monkeypatch):
    from duel.arena import match, tournament
    from duel.arena.paired import summary

    scenario = tmp_path / "p\x1b[31m.toml"
    scenario.write_text((ROOT / "duel" / "sim" / "scenarios" / "pursued.toml").read_text())
    counts = {"LL": 0, "LD": 0, "DD": 0, "WL": 1, "WD": 0, "WW": 0}
    monkeypatch.setattr(match, "play_match", lambda *a, **k: match.MatchState(2, 0.0, "inconclusive", summary(counts)))
    argv = ["--scenario", str(scenario), "--sprt", "elo0=0,elo1=50", "--max-games", "2", "--out", str(tmp_path / "m")]
    assert main(["match", "hold", "pursuit", *argv]) == 0
    printed = capsys.readouterr().out
    assert not CONTROL.search(printed) and "p\\x1b[31m.toml" in printed

    lines = [line("hold", "pursuit", 1, scenario=str(scenario)), line("pursuit", "hold", 1, scenario=str(scenario))]

    def run(setup, out, *args, **kwargs):
        save_standings(out, list(setup.agents), lines)
        return lines

    monkeypatch.setattr(tournament, "run", run)
    monkeypatch.setattr(tournament, "record_game", lambda game, path, spec, time_limit_s: path)
    out = tmp_path / "t"
    out.mkdir()
    argv = ["--agents", "hold,pursuit", "--scenarios", str(scenario), "--out", str(out), "--highlight"]
    assert main(["tournament", *argv]) == 0
    printed = capsys.readouterr().out
    assert not CONTROL.search(printed) and f"on {tmp_path}/p\\x1b[31m.toml, seed 1" in printed


def test_a_refusal_escapes_what_the_folder_recorded(tmp_path):
    out = folder(tmp_path, [line()], config(agents=["hold\x1b]0;owned\x07", "pursuit"]))
    with pytest.raises(DuelError, match=r"agents hold\\x1b\]0;owned\\x07,pursuit there, hold,pursuit now") as caught:
        open_results(out, TOURNAMENT_SETUP, FINGERPRINTS)
    one_line(caught.value)
    recorded = {**read_config(out), "agents": ["hold", "pursuit"]}
    recorded["fingerprints"]["agents"]["hold"] = {"code \x1b[2Jx.py": "1"}
    said = _differences(recorded, TOURNAMENT_SETUP, FINGERPRINTS)
    assert said == ["hold changed (\\x1b[2Jx.py no longer used; duel now used)"]


# Fuzz: each kind of file, damaged every way, reads cleanly, skips cleanly, or is one DuelError line.

json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=4), inner, max_size=3),
    max_leaves=8,
)


def paths(value, prefix=()):
    """Every place in a JSON value (dict keys, list indices), the top included."""
    yield prefix
    items = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, list) else ()
    for key, inner in items:
        yield from paths(inner, (*prefix, key))


def put(value, where, new):
    if not where:
        return new
    value = json.loads(json.dumps(value))
    holder = value
    for key in where[:-1]:
        holder = holder[key]
    holder[where[-1]] = new
    return value


@st.composite
def damaged(draw, real, kind) -> bytes:
    """``real`` (a JSON value) truncated, nested deeply, made huge, mistyped or out of range somewhere."""
    how = draw(st.sampled_from(["truncated", "deep", "huge", "mistyped", "extreme", "dropped"]))
    where = draw(st.sampled_from(list(paths(real))))
    if how == "truncated":
        text = json.dumps(real).encode()
        return text[: draw(st.integers(0, len(text)))]
    if how == "deep":
        nested = deep(draw(st.sampled_from([kind.max_depth, kind.max_depth + 1, 3_000, 100_000])))
        return json.dumps(put(real, where, "@")).encode().replace(b'"@"', nested)
    if how == "huge":
        return json.dumps(put(real, where, "x" * (kind.max_bytes + 1))).encode()
    if how == "mistyped":
        return json.dumps(put(real, where, draw(json_values))).encode()
    if how == "extreme":
        number = draw(st.sampled_from(["-1", "1e999", "NaN", "-Infinity", "9" * 5000, "1" + "0" * 30, "0.5"]))
        return json.dumps(put(real, where, "@")).encode().replace(b'"@"', number.encode())
    if where:
        holder = put(real, where, None)
        return json.dumps(holder).replace("null", "", 1).encode()  # a value gone: not JSON, or a key lost
    return b""


def rows(games: Games) -> list[tuple]:
    return sorted(
        (games.agents[r], games.agents[b], int(p), games.outcomes[o], games.scenarios[s])
        for r, b, p, o, s in zip(games.red, games.blue, games.points, games.outcome, games.scenario)
    )


FUZZ = settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@given(data=st.data())
@FUZZ
def test_fuzz_a_results_line_is_read_or_skipped_never_a_traceback(tmp_path, data):
    bad = data.draw(damaged(line(seed=2), RESULTS_LINE))
    out = folder(tmp_path / "fuzz", [line(seed=1), bad.replace(b"\n", b" ") + b"\n", line(seed=3)], config())
    kept = read_results(out, report=False)
    assert {1, 3} <= {r["seed"] for r in kept} and len(kept) in (2, 3)
    assert rows(read_games(out, report=False)) == rows(Games.from_results(kept))  # both readers agree


@given(data=st.data())
@FUZZ
def test_fuzz_a_tournament_description_is_read_or_one_line(tmp_path, data):
    out = folder(tmp_path / "fuzz", [line()])
    (out / CONFIG).write_bytes(data.draw(damaged(config(), TOURNAMENT)))
    try:
        recorded = read_config(out)
    except DuelError as err:
        one_line(err)
        return
    assert all(isinstance(a, str) for a in recorded["agents"])
    _differences(recorded, TOURNAMENT_SETUP, FINGERPRINTS)  # what is read is used without a traceback
    sd.recorded_marks(out)


@given(data=st.data())
@FUZZ
def test_fuzz_a_standings_file_is_read_or_one_line(tmp_path, data):
    lines = [line(), line(seed=2, winner=None, outcome="timeout"), line("pursuit", "hold", seed=1)]
    rows = [s.as_dict() for s in standings(lines)]
    out = folder(tmp_path / "fuzz", lines)
    (out / "standings.json").write_bytes(data.draw(damaged(rows, STANDINGS)))
    try:
        table = read_standings(out)
    except DuelError as err:
        one_line(err)
        return
    format_table(table, lines)  # what is read is used without a traceback


# A results folder's files that are not regular files, or links planted there: one line, never a hang
# (a FIFO blocks a read for ever, a link to /dev/zero never ends) nor a write through the link.


def odd(path: Path, what: str, target: Path | None = None) -> None:
    if what == "fifo":
        os.mkfifo(path)
    else:
        path.symlink_to(target or "/dev/zero")


@pytest.mark.parametrize("what", ["fifo", "device"])
def test_an_odd_file_at_results_jsonl_is_one_line_for_every_reader(tmp_path, capsys, what):
    out = folder(tmp_path / "out", [], config())
    (out / RESULTS).unlink()
    odd(out / RESULTS, what)
    for read in (read_results, read_games):
        with pytest.raises(DuelError, match=rf"{RESULTS}: not a regular file, so not a results file") as err:
            read(out)
        one_line(err.value)
    with pytest.raises(DuelError, match=rf"{RESULTS}: (not a regular file|a symbolic link)") as err:
        open_results(out, TOURNAMENT_SETUP, FINGERPRINTS)  # a resume
    one_line(err.value)
    capsys.readouterr()
    assert main(["standings", str(out)]) == 2
    said = capsys.readouterr().err
    assert said.count("\n") == 1 and f"{RESULTS}: not a regular file" in said, said


def test_an_odd_tournament_description_is_one_line_not_a_run_without_its_fingerprints(tmp_path, capsys):
    first = TOURNAMENT_SETUP.schedule()[0]
    out = folder(tmp_path / "out", [line(first.red, first.blue, first.seed)])
    odd(out / CONFIG, "fifo")
    for read in (read_results, read_games):
        with pytest.raises(DuelError, match=rf"{CONFIG}: not a regular file"):
            read(out)
    with pytest.raises(DuelError, match=rf"{CONFIG}: not a regular file") as err:
        open_results(out, TOURNAMENT_SETUP, FINGERPRINTS)
    one_line(err.value)
    assert main(["standings", str(out)]) == 2
    said = capsys.readouterr().err
    assert said.count("\n") == 1 and f"{CONFIG}: not a regular file" in said, said


@pytest.mark.parametrize("name", [RESULTS, CONFIG])
def test_a_link_planted_in_a_results_folder_is_never_written_through(tmp_path, name):
    first = TOURNAMENT_SETUP.schedule()[0]
    out = folder(tmp_path / "out", [line(first.red, first.blue, first.seed), b'{"torn'], config())
    victim = tmp_path / "victim"
    os.replace(out / name, victim)
    before = victim.read_bytes()
    odd(out / name, "link", victim)
    with pytest.raises(DuelError, match=rf"{name}: a symbolic link") as err:
        open_results(out, TOURNAMENT_SETUP, FINGERPRINTS)
    one_line(err.value)
    assert victim.read_bytes() == before


def test_a_link_planted_after_the_resume_looked_is_not_appended_through(tmp_path, monkeypatch):
    first = TOURNAMENT_SETUP.schedule()[0]
    out = folder(tmp_path / "out", [], config())
    victim = tmp_path / "victim"
    victim.write_bytes(b"precious\n")

    def plant(*_):
        (out / RESULTS).unlink()
        odd(out / RESULTS, "link", victim)
        return set()

    monkeypatch.setattr(tm, "open_results", plant)
    monkeypatch.setattr(tm, "play_local", lambda *_: iter([line(first.red, first.blue, first.seed)]))
    with pytest.raises(DuelError, match=rf"{RESULTS}: a symbolic link"):
        tm._run(TOURNAMENT_SETUP, out, 1, "local", None, False, None, None, FINGERPRINTS, False)
    assert victim.read_bytes() == b"precious\n"


@pytest.mark.parametrize("what", ["link", "fifo"])
def test_an_odd_lock_is_one_line_and_a_linked_target_untouched(tmp_path, what):
    out = tmp_path / "out"
    out.mkdir()
    victim = tmp_path / "victim"
    victim.write_bytes(b"precious\n")
    odd(out / ".lock", what, victim)
    with pytest.raises(DuelError, match=r"\.lock: (a symbolic link|not a regular file)") as err, results_lock(out):
        pass
    one_line(err.value)
    assert victim.read_bytes() == b"precious\n"


def test_a_line_of_an_agent_against_itself_is_skipped_and_counted_by_every_reader(tmp_path, capsys):
    out = folder(tmp_path / "out", [line(seed=1), line("hold", "hold", seed=2), line(seed=3)])
    for read in (read_results, read_games):
        capsys.readouterr()
        assert len(read(out)) == 2
        said = capsys.readouterr().err
        assert said.count("\n") == 1 and "skipped 1 line(s) that are not results (line 2)" in said, said


def test_the_highlight_takes_a_line_without_steps_as_none_played():
    lines = [line(seed=1, steps=None), line(seed=2, steps=5), line(seed=3, steps=None, outcome="timeout", winner=None)]
    assert highlight(lines, {"hold": 0.0, "pursuit": 0.0})["seed"] == 2
    assert highlight(lines[:1], {"hold": 0.0, "pursuit": 0.0})["seed"] == 1
