"""Tournaments: schedule, results that survive, fault isolation, standings and the Ray backend."""

import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest

from duel.arena import pool
from duel.arena.standings import RESULTS, bradley_terry_elo, standings, win_matrix
from duel.arena.tournament import Tournament, run
from duel.cli import main
from duel.errors import DuelError
from duel.plugins import split_agents

ROOT = Path(__file__).resolve().parent.parent
FAULTY = Path(__file__).resolve().parent / "plugins" / "faulty.py"
SHORT = str(ROOT / "tests" / "data" / "short.toml")  # the training scene cut to 200 steps
SMALL = Tournament(("hold", "pursuit", "random"), (SHORT,), games=2, seed=5)


def keyed(results):
    return sorted(json.dumps(r, sort_keys=True) for r in results)


def test_every_pair_plays_every_start_twice_with_colours_swapped(tmp_path):
    results = run(SMALL, tmp_path, workers=2)
    assert len(results) == 3 * 2 * 2
    starts = Counter((frozenset((r["red"], r["blue"])), r["seed"]) for r in results)
    assert set(starts.values()) == {2} and len(starts) == 6
    assert all(
        Counter(r["red"] for r in results)[a] == Counter(r["blue"] for r in results)[a] == 4 for a in SMALL.agents
    )
    assert {tuple(sorted(r)) for r in results} == {
        tuple(sorted(["red", "blue", "scenario", "seed", "outcome", "winner", "steps", "error", "fingerprints"]))
    }


def test_results_do_not_depend_on_the_number_of_workers(tmp_path):
    one, two = run(SMALL, tmp_path / "one", workers=1), run(SMALL, tmp_path / "two", workers=2)
    assert keyed(one) == keyed(two)
    assert [s.as_dict() for s in standings(one)] == [s.as_dict() for s in standings(two[::-1])]  # intervals too


def test_an_interrupted_tournament_resumes_without_duplicates(tmp_path):
    args = ["tournament", "--agents", "pursuit,scripted,evade", "--scenarios", SHORT, "--games", "4", "--seed", "1"]
    args += ["--workers", "2", "--out", str(tmp_path)]
    # Only the run that is killed needs a process of its own; the resume runs here.
    proc = subprocess.Popen(
        [sys.executable, "-m", "duel.cli", *args], cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    results = tmp_path / RESULTS
    deadline = time.time() + 120
    while (not results.exists() or results.read_text().count("\n") < 5) and time.time() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)  # no chance to tidy up: the worst case
    proc.wait()
    played = results.read_text().count("\n")
    assert 5 <= played < 24
    with results.open("a") as file:
        file.write('{"red": "pursuit", "blu')  # a line torn by the kill
    assert main(args) == 0
    lines = [json.loads(line) for line in results.read_text().splitlines()]
    assert len(lines) == 24 and len({(r["red"], r["blue"], r["seed"]) for r in lines}) == 24
    clean = run(Tournament(("pursuit", "scripted", "evade"), (SHORT,), 4, seed=1), tmp_path / "clean", 2)
    assert keyed(lines) == keyed(clean)
    standing = json.loads((tmp_path / "standings.json").read_text())
    assert {s["agent"] for s in standing} == {"pursuit", "scripted", "evade"}
    assert all({"wins", "draws", "losses", "elo", "elo_ci95"} <= set(s) for s in standing)


def test_a_folder_of_another_tournament_is_refused(tmp_path, capsys):
    run(SMALL, tmp_path)
    other = ["tournament", "--agents", "hold,pursuit", "--scenarios", SHORT, "--games", "2", "--seed", "5"]
    capsys.readouterr()
    assert main([*other, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert (
        "played by another tournament (agents hold,pursuit,random there, hold,pursuit now; scenarios "
        f"{SHORT} there, {SHORT} now" not in err
    )  # only what differs is named
    assert "(agents hold,pursuit,random there, hold,pursuit now; seed 5 there, 5 now" not in err
    assert "another tournament (agents hold,pursuit,random there, hold,pursuit now)" in err
    assert "--restart" in err
    with pytest.raises(DuelError, match="seed 5 there, 6 now"):
        run(Tournament(SMALL.agents, SMALL.scenarios, 2, seed=6), tmp_path)
    with pytest.raises(DuelError, match=r"time limit \(s\) 1.0 there, 3.0 now"):
        run(Tournament(SMALL.agents, SMALL.scenarios, 2, seed=5, time_limit_s=3.0), tmp_path)
    assert len(run(Tournament(SMALL.agents, SMALL.scenarios, 3, seed=5), tmp_path)) == 18  # more games: fine
    with pytest.raises(DuelError, match="is a file, not a folder"):
        run(SMALL, tmp_path / RESULTS)


@pytest.mark.parametrize(
    "fault, error",
    [
        ("Raises", "act at step 3 raised RuntimeError: boom"),
        ("NaN", "non-finite action"),
        ("WrongShape", "act returned shape (2,), expected (3,)"),
        ("Slow", "at step 3: act exceeded the 0.3 s decision time limit"),
        ("Swallows", "at step 3: act exceeded the 0.3 s decision time limit"),
        ("Hangs", "unresponsive past the 0.3 s decision time limit, worker killed"),
        ("Dies", "its worker died (exit code 3)"),
        ("Exits", "act at step 3 raised SystemExit: 0"),
        ("Interrupts", "act at step 3 raised KeyboardInterrupt"),
        ("Unprintable", "act at step 3 raised _Unprintable: (its message cannot be shown: str() raised)"),
    ],
)
def test_a_faulty_plugin_forfeits_its_games_and_the_tournament_goes_on(fault, error, tmp_path, monkeypatch):
    monkeypatch.setattr(pool, "HANG_GRACE_S", 2.0)  # a hang is seen 2 s past the limit rather than 5
    faulty = f"{FAULTY}:{fault}"
    tournament = Tournament((faulty, "hold", "pursuit"), (SHORT,), games=1, seed=2, time_limit_s=0.3)
    results = run(tournament, tmp_path, workers=2)
    assert len(results) == 6
    for r in results:
        if faulty in (r["red"], r["blue"]):
            side = "red" if r["red"] == faulty else "blue"
            assert r["outcome"] == "forfeit" and r["winner"] == ("blue" if side == "red" else "red")
            assert error in r["error"] and f"({side})" in r["error"]
        else:
            assert r["outcome"] != "forfeit" and r["error"] is None
    forfeits = {s.agent: s.outcomes["forfeits_lost"] for s in standings(results)}
    assert forfeits == {faulty: 4, "hold": 0, "pursuit": 0}


def test_elo_of_a_small_case_by_hand():
    # A beats B 3 times in 4: Bradley-Terry gives P(A beats B) = 3/4, so the gap is 400 log10(3) = 190.8 Elo
    # (a little less for the regularisation); a draw counts half a win each way.
    games = [{"red": "A", "blue": "B", "winner": "red", "outcome": "red_capture"}] * 3 + [
        {"red": "A", "blue": "B", "winner": "blue", "outcome": "blue_capture"}
    ]
    elo = bradley_terry_elo(win_matrix(games, ["A", "B"]))
    assert elo[0] - elo[1] == pytest.approx(400 * math.log10(3), abs=3) and elo.sum() == pytest.approx(0)
    drawn = [{"red": "A", "blue": "B", "winner": None, "outcome": "timeout"}] * 2
    assert win_matrix(drawn, ["A", "B"]).tolist() == [[0, 1], [1, 0]]
    table = standings(games + drawn, ["A", "B"])
    assert [s.agent for s in table] == ["A", "B"] and table[0].wins == 3 and table[0].draws == 2
    assert table[0].score == pytest.approx(4 / 6)
    low, high = table[0].elo_ci95
    assert low < table[0].elo < high


@pytest.mark.slow  # ray's start-up alone takes half a minute
def test_the_ray_backend_agrees_with_the_local_one(tmp_path):
    pytest.importorskip("ray")
    local = run(SMALL, tmp_path / "local", workers=2)
    remote = run(SMALL, tmp_path / "ray", backend="ray")
    assert keyed(local) == keyed(remote)
    slow = Tournament((f"{FAULTY}:Slow", "hold"), ("pursued",), games=1, seed=2, time_limit_s=0.3)
    refereed = run(slow, tmp_path / "slow", backend="ray")  # the referee works inside Ray tasks too
    assert [r["outcome"] for r in refereed] == ["forfeit", "forfeit"]
    assert all("act exceeded the 0.3 s decision time limit" in r["error"] for r in refereed)


def test_the_highlight_is_the_longest_upset_capture():
    from duel.arena.tournament import highlight

    games = [
        {"red": "A", "blue": "B", "winner": "red", "outcome": "red_capture", "steps": 100},
        {"red": "B", "blue": "A", "winner": "red", "outcome": "red_capture", "steps": 50},
        {"red": "B", "blue": "A", "winner": "blue", "outcome": "red_ground", "steps": 900},
    ]
    assert highlight(games, {"A": 100.0, "B": -100.0})["steps"] == 50  # B over A: the upset
    assert highlight(games[:1], {"A": 100.0, "B": -100.0})["steps"] == 100


def test_record_writes_every_game_and_highlight_replays_one(tmp_path, capsys):
    from duel.io.record import check_recording

    tournament = Tournament(("hold", "pursuit"), ("pursued",), games=1, seed=3)
    results = run(tournament, tmp_path, workers=2, record=True)
    assert len(results) == 2 and all(check_recording(Path(r["recording"])) for r in results)
    capsys.readouterr()
    args = ["tournament", "--agents", "hold,pursuit", "--scenarios", "pursued", "--games", "1", "--seed", "3"]
    assert main([*args, "--out", str(tmp_path), "--highlight"]) == 0
    assert "duel replay" in capsys.readouterr().out and check_recording(tmp_path / "highlight.rrd")


def test_the_command_reports_progress_in_plain_lines_and_prints_the_standings(tmp_path, capsys):
    # In this process: capsys's streams are no terminal, as a pipe is not.
    args = ["tournament", "--agents", "hold,pursuit[close_m=1500.0]", "--scenarios", "pursued", "--games", "1"]
    code = main([*args, "--out", str(tmp_path)])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert "tournament: 2/2 games" in err and "leader pursuit[close_m=1500.0]" in err
    assert out.startswith("2 games") and "score of row vs column" in out
    assert main(["standings", str(tmp_path), "--markdown"]) == 0
    assert "| 1 | pursuit[close_m=1500.0] | 2 |" in capsys.readouterr().out


def test_tournament_and_standings_end_with_one_json_object_when_asked(tmp_path, capsys):
    args = ["tournament", "--agents", "hold,pursuit", "--scenarios", "pursued", "--games", "1"]
    code = main([*args, "--out", str(tmp_path), "--json", "--highlight"])
    out, err = capsys.readouterr()
    assert code == 0, err
    summary = json.loads(out)  # the whole of stdout: the table and the hint go unprinted
    assert summary["games"] == 2 and [s["agent"] for s in summary["standings"]] == ["pursuit", "hold"]
    assert summary["standings"] == json.loads((tmp_path / "standings.json").read_text())
    assert Path(summary["highlight"]["recording"]).is_file()
    assert main(["standings", str(tmp_path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == {"games": 2, "standings": summary["standings"]}


def test_agent_lists_split_outside_brackets_only():
    assert split_agents("scripted[noise=0.2,engage_deg=20.0], hold,pursuit") == [
        "scripted[noise=0.2,engage_deg=20.0]",
        "hold",
        "pursuit",
    ]
    with pytest.raises(DuelError, match="at least two agents"):
        Tournament(("hold",), ("pursued",), 1)
    with pytest.raises(DuelError, match="hold listed twice"):
        Tournament(("hold", "hold"), ("pursued",), 1)


def test_a_slow_reset_is_not_a_fault(tmp_path, monkeypatch):
    monkeypatch.setattr(pool, "HANG_GRACE_S", 2.0)  # a decision that long would be a hang: 0.3 s + 2 s
    slow = f"{FAULTY}:SlowReset[seconds=2.6]"
    results = run(Tournament((slow, "hold"), ("pursued",), games=1, seed=2, time_limit_s=0.3), tmp_path, workers=2)
    assert len(results) == 2 and all(r["outcome"] != "forfeit" for r in results)


def test_names_are_kept_as_the_schedule_spells_them_so_a_resume_replays_nothing(tmp_path, capsys):
    scenario = tmp_path / "mine.toml"
    scenario.write_text((ROOT / "duel" / "sim" / "scenarios" / "pursued.toml").read_text())
    out = tmp_path / "out"
    command = ["tournament", "--agents", "hold,scripted[noise=3e-1]", "--scenarios", str(scenario), "--games", "1"]
    command += ["--out", str(out), "--record"]
    assert main(command) == 0
    lines = [json.loads(line) for line in (out / RESULTS).read_text().splitlines()]
    assert len(lines) == 2 and {r["scenario"] for r in lines} == {str(scenario)}
    assert {r["red"] for r in lines} == {"hold", "scripted[noise=0.3]"}
    assert all(r["outcome"] != "forfeit" and Path(r["recording"]).is_file() for r in lines)
    assert main(command) == 0
    assert (out / RESULTS).read_text().count("\n") == 2
    capsys.readouterr()
    assert main(["standings", str(out)]) == 0
    assert capsys.readouterr().out.startswith("2 games")
    with pytest.raises(DuelError, match="listed twice"):
        Tournament(("scripted[noise=0.3]", "scripted[noise=3e-1]"), ("training",), 1)


def test_a_second_run_into_a_folder_in_use_is_refused_naming_the_first(tmp_path):
    from duel.arena.tournament import results_lock

    command = [
        sys.executable,
        "-m",
        "duel.cli",
        "tournament",
        "--agents",
        "hold,pursuit",
        "--scenarios",
        "pursued",
        "--games",
        "1",
        "--out",
        str(tmp_path),
    ]
    with results_lock(tmp_path):
        refused = subprocess.run(command, cwd=ROOT, capture_output=True, text=True)
        with pytest.raises(DuelError, match=f"another run is playing into this folder \\(pid {os.getpid()}"):
            run(SMALL, tmp_path)
    assert refused.returncode == 2 and refused.stderr.count("\n") == 1
    assert f"another run is playing into this folder (pid {os.getpid()}, started" in refused.stderr
    assert not (tmp_path / RESULTS).exists()
    assert len(run(Tournament(("hold", "pursuit"), ("pursued",), 1), tmp_path)) == 2  # let go: usable again


def test_damaged_results_lines_are_skipped_reported_and_never_replay_a_game(tmp_path, capsys):
    tournament = Tournament(("hold", "pursuit"), ("pursued",), games=3, seed=4)
    clean = run(tournament, tmp_path)
    lines = (tmp_path / RESULTS).read_bytes().splitlines(keepends=True)
    damaged = [
        lines[0],
        b"\xff\xfe not utf-8\n",
        b'{"foo": 1}\n',
        lines[1],
        b"null\n",
        b"[1, 2]\n",
        b"garbage {\n",
        *lines[2:4],
    ]  # games 5 and 6 lost, the rest kept
    (tmp_path / RESULTS).write_bytes(b"".join(damaged))
    capsys.readouterr()
    resumed = run(tournament, tmp_path)
    err = capsys.readouterr().err
    assert err.count("skipped 5 line(s) that are not results (line 2, 3, 5, 6, 7)") == 1, err  # said once
    assert keyed(resumed) == keyed(clean)
    assert (tmp_path / RESULTS).read_bytes().count(b"\n") == len(damaged) + 2  # only the 2 lost games replayed
    (tmp_path / "tournament.json").write_text("{ not json")
    assert main(["standings", str(tmp_path)]) == 2
    (error,) = capsys.readouterr().err.splitlines()  # the damaged description, read first: it owns the lines
    assert "tournament.json: not a tournament description (not valid JSON" in error


def test_duplicate_lines_count_once_in_the_standings(tmp_path):
    tournament = Tournament(("hold", "pursuit"), ("pursued",), games=1)
    run(tournament, tmp_path)
    text = (tmp_path / RESULTS).read_text()
    (tmp_path / RESULTS).write_text(text + text)
    from duel.arena.standings import read_results

    assert len(read_results(tmp_path)) == 2


def test_sigterm_stops_a_tournament_tidily_and_it_resumes(tmp_path, capsys):
    args = ["tournament", "--agents", "pursuit,scripted,evade", "--scenarios", SHORT, "--games", "4"]
    args += ["--workers", "2", "--out", str(tmp_path)]
    proc = subprocess.Popen(
        [sys.executable, "-m", "duel.cli", *args],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    results = tmp_path / RESULTS
    deadline = time.time() + 120
    while (not results.exists() or results.read_text().count("\n") < 5) and time.time() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "interrupted" in err and "Traceback" not in err, err
    assert main(args) == 0 and "Traceback" not in capsys.readouterr().err
    assert len({(r["red"], r["blue"], r["seed"]) for r in map(json.loads, results.read_text().splitlines())}) == 24


def test_standings_print_where_standings_json_cannot_be_written(tmp_path, capsys):
    run(Tournament(("hold", "pursuit"), ("pursued",), games=1), tmp_path)
    (tmp_path / "standings.json").unlink(missing_ok=True)
    (tmp_path / ".standings.json.tmp").mkdir()  # writing it fails, as in a read-only folder (even for root)
    capsys.readouterr()
    code = main(["standings", str(tmp_path)])
    out, err = capsys.readouterr()
    assert code == 0 and out.startswith("2 games"), err
    assert "standings.json not written" in err and not (tmp_path / "standings.json").exists()


def test_a_resumed_tournament_says_what_it_keeps_and_rates_only_the_games_played_now(tmp_path, capsys):
    command = ["tournament", "--agents", "hold,pursuit", "--scenarios", "pursued", "--out", str(tmp_path)]
    assert main([*command, "--games", "1"]) == 0 and "resuming" not in capsys.readouterr().err
    code = main([*command, "--games", "3"])
    more = capsys.readouterr().err
    assert code == 0 and "resuming: 2 of 6 games already played" in more, more
    rates = [
        float(line.split(" games, ")[1].split()[0]) for line in more.splitlines() if line.startswith("tournament:")
    ]
    assert rates and max(rates) < 1000  # games per second of this run, not of a clock started at its first game


def test_a_games_first_decision_is_untimed_as_reset_is_and_the_second_is_timed():
    from duel.arena.play import Referee, play_game
    from duel.sim.scenario import load_scenario

    scenario = load_scenario("pursued", max_steps=30)
    started = play_game(f"{FAULTY}:SlowStart", "hold", scenario, seed=0, referee=Referee(0.3))
    assert started.outcome == "timeout" and started.error is None  # 0.6 s over step 1: no forfeit
    slow = play_game(f"{FAULTY}:Slow[at=2]", "hold", scenario, seed=0, referee=Referee(0.3))
    assert slow.outcome == "forfeit" and "at step 2: act exceeded the 0.3 s decision time limit" in slow.error


PLUGIN = """import numpy as np
from pathlib import Path


class Straight:
    def __init__(self, gain={gain}, table=None):
        self.files = [table] if table else []
        self.gain = gain + (float(Path(table).read_text()) if table else 0.0)

    def act(self, obs, info):
        return np.array([0.0, 0.0, self.gain])
"""


def tiny(agent, scenario="pursued"):
    return Tournament((agent, "hold"), (scenario,), games=1, seed=3)


def test_a_changed_plugin_file_scenario_or_data_file_is_refused_naming_it_and_restart_replays(tmp_path, capsys):
    plugin = tmp_path / "mine.py"
    plugin.write_text(PLUGIN.format(gain=0.5))
    table = tmp_path / "table.txt"
    table.write_text("0.25")
    scenario = tmp_path / "short.toml"
    scenario.write_text((ROOT / "duel" / "sim" / "scenarios" / "pursued.toml").read_text())
    agent = f'{plugin}:Straight[table="{table}"]'
    out = tmp_path / "out"
    first = run(tiny(agent, str(scenario)), out)
    assert len(first) == 2 and all(len(r["fingerprints"]["red"]) == 16 for r in first)
    assert run(tiny(agent, str(scenario)), out) == first  # nothing changed: resumed, nothing replayed

    plugin.write_text(PLUGIN.format(gain=0.9))
    with pytest.raises(
        DuelError,
        match=re.escape(f"another tournament ({agent} changed ({plugin} changed)); --restart plays them again"),
    ):
        run(tiny(agent, str(scenario)), out)
    plugin.write_text(PLUGIN.format(gain=0.5))
    table.write_text("0.75")
    with pytest.raises(DuelError, match=re.escape(f"({table} changed)")):
        run(tiny(agent, str(scenario)), out)
    table.write_text("0.25")
    scenario.write_text(scenario.read_text().replace("max_steps = ", "max_steps = 5 #"))
    with pytest.raises(DuelError, match=re.escape(f"scenario {scenario} changed")):
        run(tiny(agent, str(scenario)), out)
    assert [json.loads(line) for line in (out / RESULTS).read_text().splitlines()] == first  # nothing lost

    again = run(tiny(agent, str(scenario)), out, restart=True)
    assert len(again) == 2 and all(r["steps"] <= 5 for r in again)
    aside = [p for p in out.iterdir() if p.name.startswith("replaced-")]
    assert len(aside) == 1 and [json.loads(line) for line in (aside[0] / RESULTS).read_text().splitlines()] == first


def test_a_folder_written_before_fingerprints_resumes_with_one_warning(tmp_path, capsys):
    out = tmp_path / "out"
    first = run(tiny("pursuit"), out)
    config = json.loads((out / "tournament.json").read_text())
    del config["fingerprints"]
    (out / "tournament.json").write_text(json.dumps(config))
    capsys.readouterr()
    assert run(tiny("pursuit"), out) == first
    warning = capsys.readouterr().err
    assert warning.count("\n") == 1 and "before tournaments kept fingerprints" in warning
    assert "fingerprints" in json.loads((out / "tournament.json").read_text())  # and from now on it has them


def test_a_game_with_no_side_to_blame_is_played_again_then_stops_the_run_and_is_never_a_draw():
    from duel.arena.pool import Game, play_local

    # The worker dies letting go of an agent after its game, outside any call into it: no side can be blamed.
    broken = Game(f"{ROOT / 'tests' / 'plugins' / 'hostile.py'}:DiesUnloading", "pursuit", "pursued", 1)
    played = []
    with pytest.raises(
        DuelError,
        match=r"seed 1: failed twice outside any side's decision \(its worker died "
        r"\(exit code 3\)\)",
    ):
        for line in play_local(
            [Game("hold", "pursuit", "pursued", 1), broken, Game("hold", "pursuit", "pursued", 2)], 1.0, 1
        ):
            played.append(line)  # noqa: PERF402 - the lines yielded before the failure are what the test reads
    assert [r["seed"] for r in played] == [1] and played[0]["outcome"] != "forfeit"


def test_an_error_outside_the_sides_decisions_stops_the_run_in_one_line_naming_the_game(tmp_path):
    """The scenario is taken away after the first game, and its games come third: the worker is handed the
    second game (on another scenario) before the first one's result is written, but the third only after it,
    so that whatever the machine's load, the third is the first game that cannot be set up."""
    text = (
        (ROOT / "duel" / "sim" / "scenarios" / "pursued.toml").read_text().replace("max_steps = ", "max_steps = 50 #")
    )
    kept, scenario = tmp_path / "kept.toml", tmp_path / "gone.toml"
    kept.write_text(text)
    scenario.write_text(text)
    out = tmp_path / "out"
    tournament = Tournament(("hold", "pursuit"), (str(kept), str(scenario)), games=1, seed=1)

    def vanish(line, done, total):
        scenario.unlink(missing_ok=True)

    with pytest.raises(
        DuelError,
        match=re.escape(f"on {scenario}, seed")
        + r" \d+: "
        + re.escape(f"{scenario}: no such scenario file; the games played so far are kept"),
    ):
        run(tournament, out, progress=vanish)
    played = [json.loads(line) for line in (out / RESULTS).read_text().splitlines()]
    assert [r["scenario"] for r in played] == [str(kept)] * 2


def test_a_forfeit_line_without_a_winner_is_not_a_result(tmp_path, capsys):
    out = tmp_path / "out"
    first = run(tiny("pursuit"), out)
    void = {**first[0], "outcome": "forfeit", "winner": None, "error": "the worker, between decisions: died"}
    (out / RESULTS).write_text(json.dumps(void) + "\n")
    again = run(tiny("pursuit"), out)  # the void game is played again, as if never played
    assert sorted(map(json.dumps, again)) == sorted(map(json.dumps, first))
    assert "skipped 1 line(s) that are not results" in capsys.readouterr().err


def test_a_match_checks_its_folder_even_when_it_already_holds_enough_games(tmp_path):
    from duel.arena.match import play_match
    from duel.arena.paired import SPRT

    sprt = SPRT.parse("elo0=0,elo1=50,model=logistic")
    first = play_match("pursuit", "hold", "pursued", sprt, 4, tmp_path)
    assert first.games == 4
    for change, message in [
        ({"seed": 5}, "seed 0 there, 5 now"),
        ({"time_limit_s": 3.0}, "time limit (s) 1.0 there, 3.0 now"),
        (
            {"sprt": SPRT.parse("elo0=0,elo1=20")},
            "SPRT elo0=0.0,elo1=50.0,alpha=0.05,beta=0.05,model=logistic there, elo0=0.0,elo1=20.0",
        ),
    ]:
        settings = {"seed": 0, "time_limit_s": 1.0, "sprt": sprt, **change}
        with pytest.raises(DuelError, match=re.escape(message)):
            play_match("pursuit", "hold", "pursued", settings.pop("sprt"), 4, tmp_path, **settings)
    assert play_match("pursuit", "hold", "pursued", sprt, 4, tmp_path) == first  # the same match: resumed as it was


@pytest.mark.slow  # each of its four runs loads torch afresh in a worker of its own: 20 s, none of it games
def test_a_model_retrained_to_the_same_path_never_inherits_the_old_ones_games(tmp_path):
    import torch
    from duel_agents.policies.ppo_agent import load_policy, save_policy

    net, meta = load_policy(ROOT / "agents" / "checkpoints" / "PPO")
    folder = tmp_path / "ppo"
    folder.mkdir()
    save_policy(net, folder / "policy.json", meta["prior"])
    agent = f'flat_ppo[checkpoint="{folder}"]'
    out = tmp_path / "out"
    run(tiny(agent), out)
    (folder / "last.pt").write_bytes(b"a training's own state: not what the plug-in flies")
    run(tiny(agent), out)  # resumed: the files it flies did not change
    with torch.no_grad():
        next(net.parameters()).add_(0.01)
    save_policy(net, folder / "policy.json", meta["prior"])  # "retrained"
    with pytest.raises(
        DuelError,
        match=re.escape(f"{agent} changed ({folder / 'policy.json'} changed; {folder / 'policy.pt'} changed)"),
    ):
        run(tiny(agent), out)


def test_a_match_folder_from_before_the_sprt_was_kept_resumes_with_one_warning(tmp_path, capsys):
    from duel.arena.match import play_match
    from duel.arena.paired import SPRT

    sprt = SPRT.parse("elo0=0,elo1=50,model=logistic")
    first = play_match("pursuit", "hold", "pursued", sprt, 4, tmp_path)
    config = json.loads((tmp_path / "tournament.json").read_text())
    del config["sprt"], config["fingerprints"]
    (tmp_path / "tournament.json").write_text(json.dumps(config))
    capsys.readouterr()
    assert play_match("pursuit", "hold", "pursued", sprt, 4, tmp_path) == first
    warning = capsys.readouterr().err
    assert warning.count("\n") == 1 and "written before tournaments kept sprt and fingerprints" in warning


def test_a_damaged_fingerprint_record_reads_as_changed_not_a_traceback(tmp_path):
    out = tmp_path / "out"
    run(tiny("pursuit"), out)
    config = json.loads((out / "tournament.json").read_text())
    config["fingerprints"] = {"agents": ["not", "a", "dict"], "scenarios": 7}
    (out / "tournament.json").write_text(json.dumps(config))
    with pytest.raises(DuelError, match=r"scenario pursued changed; pursuit changed \(.* now used"):
        run(tiny("pursuit"), out)


def test_a_data_file_changed_during_the_run_stops_it_before_that_game_counts(tmp_path):
    plugin = tmp_path / "mine.py"
    plugin.write_text(PLUGIN.format(gain=0.5))
    table = tmp_path / "table.txt"
    table.write_text("0.25")
    agent = f'{plugin}:Straight[table="{table}"]'
    out = tmp_path / "out"

    def retrain(line, done, total):
        table.write_text("0.75")

    with pytest.raises(DuelError, match=re.escape(f"{agent} changed during the run (")):
        run(Tournament((agent, "hold"), ("pursued",), games=2, seed=3), out, progress=retrain)
    assert len((out / RESULTS).read_text().splitlines()) == 1  # the game after the change is not written


def test_agents_given_short_names_go_by_them_in_results_tables_and_resumes(tmp_path, capsys):
    out = tmp_path / "t"
    agents = "chase=pursuit,calm=scripted[noise=0.0],hold"
    assert (
        main(["tournament", "--agents", agents, "--scenarios", "training", "--games", "1", "--out", str(out), "--json"])
        == 0
    )
    summary = json.loads(capsys.readouterr().out)
    assert sorted(s["agent"] for s in summary["standings"]) == ["calm", "chase", "hold"]
    lines = [json.loads(line) for line in (out / RESULTS).read_text().splitlines()]
    assert {line["red"] for line in lines} == {"chase", "calm", "hold"} and len(lines) == 6
    config = json.loads((out / "tournament.json").read_text())
    assert config["specs"] == {"chase": "pursuit", "calm": "scripted[noise=0.0]"}
    # The same games as under the full specs: the names change only what tables and lines say.
    plain = run(Tournament(("pursuit", "scripted[noise=0.0]", "hold"), ("training",), 1), tmp_path / "plain")
    rename = {"pursuit": "chase", "scripted[noise=0.0]": "calm", "hold": "hold"}
    assert sorted((rename[r["red"]], rename[r["blue"]], r["seed"], r["outcome"], r["steps"]) for r in plain) == sorted(
        (r["red"], r["blue"], r["seed"], r["outcome"], r["steps"]) for r in lines
    )
    assert main(["tournament", "--agents", agents, "--scenarios", "training", "--games", "1", "--out", str(out)]) == 0
    assert "resuming: 6 of 6 games already played" in capsys.readouterr().err
    assert (
        main(
            [
                "tournament",
                "--agents",
                "chase=evade,calm=scripted[noise=0.0],hold",
                "--scenarios",
                "training",
                "--games",
                "1",
                "--out",
                str(out),
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert "short names chase=pursuit,calm=scripted[noise=0.0] there, chase=evade," in err


@pytest.mark.parametrize(
    "agents, message",
    [
        ("a=pursuit,a=scripted", "the short name a is given to pursuit and to scripted"),
        ("a=pursuit,a", "a listed twice"),
        ("x y=pursuit,hold", "the short name 'x y' may hold only letters, digits and _ . -"),
        ("a=b=pursuit,hold", "one short name per agent (NAME=SPEC)"),
    ],
)
def test_bad_short_names_are_one_line_and_nothing_is_written(agents, message, tmp_path, capsys):
    assert main(["tournament", "--agents", agents, "--games", "1", "--out", str(tmp_path / "t")]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and not (tmp_path / "t").exists()


def test_run_from_python_writes_the_standings_the_command_prints(tmp_path, capsys):
    results = run(Tournament(("pursuit", "hold"), ("training",), 2), tmp_path / "py")
    written = json.loads((tmp_path / "py" / "standings.json").read_text())
    assert [row["agent"] for row in written] == ["pursuit", "hold"] and sum(r["games"] for r in written) == 8
    assert written == [s.as_dict() for s in standings(results, ["pursuit", "hold"])]
    assert (
        main(
            [
                "tournament",
                "--agents",
                "pursuit,hold",
                "--scenarios",
                "training",
                "--games",
                "2",
                "--out",
                str(tmp_path / "cli"),
                "--json",
            ]
        )
        == 0
    )
    assert json.loads(capsys.readouterr().out)["standings"] == written
