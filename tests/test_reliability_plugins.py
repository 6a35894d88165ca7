"""Plug-ins that attack what lies around the guarded call, never return, or fork: each fault is a forfeit
blamed on its side (one line where a command stops), and nothing a plug-in does changes what is counted."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from duel.arena.play import Referee, Watch, play_game
from duel.arena.pool import Game, play_local
from duel.arena.standings import RESULTS
from duel.arena.tournament import Tournament, run
from duel.cli import main
from duel.errors import DuelError

ROOT = Path(__file__).resolve().parent.parent
PLUGINS = Path(__file__).resolve().parent / "plugins"
HOSTILE = PLUGINS / "hostile.py"

SHORT = """
name = "short"
description = "twenty steps of the pursued start, for games that must be quick"
max_steps = 20

[red]
position_km = [2.1, 2.9, 3.0]
pitch_deg = 2.0
yaw_deg = 50.0
speed = 70.0

[blue]
position_km = [-1.8, 8.7, 3.6]
pitch_deg = 1.0
yaw_deg = 70.0
speed = 90.0
"""

UNTIMED_LIMIT = "import sys, duel.arena.pool as pool; pool.RESET_LIMIT_S = 1.0; from duel.cli import main; sys.exit(main(sys.argv[1:]))"
"""``duel`` with the untimed calls' limit at 1 s instead of 120, so that a hang in one is seen quickly."""


@pytest.fixture(scope="module")
def short(tmp_path_factory) -> str:
    path = tmp_path_factory.mktemp("scenario") / "short.toml"
    path.write_text(SHORT)
    return str(path)


def duel(*args, script: str | None = None, timeout: float = 120) -> subprocess.CompletedProcess:
    command = [sys.executable, "-c", script] if script else [sys.executable, "-m", "duel.cli"]
    return subprocess.run([*command, *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout)


def running(pid: int) -> bool:
    """Whether ``pid`` is a live process (a zombie, killed and not yet reaped, is not)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (FileNotFoundError, ProcessLookupError):
        return False


def gone(pids: list[int], within_s: float = 5.0) -> bool:
    deadline = time.monotonic() + within_s
    while any(map(running, pids)) and time.monotonic() < deadline:
        time.sleep(0.05)
    return not any(map(running, pids))


def kill_all(pids: Path) -> None:
    """What a failing test would otherwise leave running."""
    for pid in map(int, pids.read_text().split() if pids.exists() else []):
        if running(pid):
            os.kill(pid, signal.SIGKILL)


@pytest.mark.parametrize(
    "fault, error",
    [
        ("BadArray", "converting what its act at step 3 returned raised RuntimeError: no array for you"),
        ("ClosesFds", "cut the pipe between its worker and the supervisor (closed its descriptor)"),
        ("BadFiles", "files raised RuntimeError: no files for you"),
    ],
)
def test_a_fault_outside_act_itself_forfeits_for_its_side_and_the_tournament_goes_on(fault, error, short, tmp_path):
    agent = f"{HOSTILE}:{fault}"
    results = run(Tournament((agent, "hold"), (short,), games=1, seed=1), tmp_path)
    assert len(results) == 2
    for r in results:
        side, other = ("red", "blue") if r["red"] == agent else ("blue", "red")
        assert r["outcome"] == "forfeit" and r["winner"] == other
        assert r["error"] == f"{agent} ({side}): {error}"


def test_an_option_that_raises_shows_as_none_and_recording_changes_no_game(short, tmp_path):
    tournament = Tournament((f"{HOSTILE}:BadOption", "hold"), (short,), games=1, seed=1)
    recorded = run(tournament, tmp_path / "recorded", record=True)
    plain = run(tournament, tmp_path / "plain")
    assert [(r["outcome"], r["steps"]) for r in recorded] == [(r["outcome"], r["steps"]) for r in plain]
    assert [r["outcome"] for r in plain] == ["timeout", "timeout"]
    assert all(Path(r["recording"]).is_file() for r in recorded)


def test_a_worker_that_dies_while_a_side_is_loaded_forfeits_for_that_side(short):
    (line,) = play_local([Game(f"{PLUGINS / 'faulty.py'}:DiesLoading", "hold", short, 1)], 1.0, 1)
    assert line["outcome"] == "forfeit" and line["winner"] == "blue"
    assert line["error"] == f"{PLUGINS / 'faulty.py'}:DiesLoading (red): its worker died (exit code 3)"


def test_a_plugin_that_forks_changes_nothing_that_is_counted(short, tmp_path):
    tournament = Tournament((f"{HOSTILE}:Forks", "hold", "pursuit"), (short,), games=2, seed=2)
    results = run(tournament, tmp_path, workers=2)
    written = [json.loads(line) for line in (tmp_path / RESULTS).read_text().splitlines()]
    keys = [(r["red"], r["blue"], r["scenario"], r["seed"]) for r in written]
    assert len(results) == 12 and sorted(keys) == sorted(game.key for game in tournament.schedule())
    assert not any(r["outcome"] == "forfeit" for r in written)


def test_a_copy_a_plugin_forks_ends_where_its_call_returns_without_a_word():
    from multiprocessing import Value

    watch = Watch(Value("b", -1, lock=False), Value("d", 0.0, lock=False))
    said, told = os.pipe()
    child = Referee(1.0, watch).call("red", "forks (red)", "act", os.fork)
    if child == 0:  # only where the copy got past its call: said, and ended before it runs the rest of the tests
        os.write(told, b"the copy carried on")
        os._exit(1)
    os.close(told)
    _, status = os.waitpid(child, 0)
    assert os.waitstatus_to_exitcode(status) == 0 and os.read(said, 100) == b"" and watch.acting.value == -1


def test_an_answer_for_a_game_the_worker_was_not_given_is_never_counted(short, tmp_path):
    agent = f'{HOSTILE}:Impostor[once="{tmp_path / "once"}"]'
    results = run(Tournament((agent, "hold"), (short,), games=1, seed=1), tmp_path / "out")
    assert (tmp_path / "once").exists()  # it answered once for its worker, while it was being called
    assert [r["outcome"] for r in results] == ["forfeit", "timeout"]
    forfeit = results[0]
    assert forfeit[forfeit["winner"]] == "hold" and "sent what is not the answer" in forfeit["error"]
    written = [json.loads(line) for line in (tmp_path / "out" / RESULTS).read_text().splitlines()]
    assert len(written) == 2 and "forged" not in {w["red"] for w in written}


def test_what_a_plugin_forks_does_not_outlive_the_run(short, tmp_path):
    pids = tmp_path / "pids"
    agent = f'{HOSTILE}:ForksAndLingers[pids="{pids}"]'
    try:
        results = run(Tournament((agent, "hold"), (short,), games=1, seed=1), tmp_path / "out")
        assert [r["outcome"] for r in results] == ["timeout", "timeout"]
        forked = [int(pid) for pid in pids.read_text().split()]
        assert len(forked) == 2 and gone(forked)
    finally:
        kill_all(pids)


def test_a_run_never_says_complete_with_a_scheduled_game_missing_nor_counts_one_twice(monkeypatch, tmp_path):
    tournament = Tournament(("hold", "pursuit"), ("pursued",), games=1, seed=1)
    first = tournament.schedule()[0]

    def lossy(games, *args):  # a backend that sends one game's line twice and the other's never
        line = {**first.named(), "outcome": "timeout", "winner": None, "steps": 5, "error": None}
        yield line
        yield dict(line)

    monkeypatch.setattr("duel.arena.tournament.play_local", lossy)
    with pytest.raises(DuelError, match=r": 1 of the 2 scheduled games have no result; the games played so far"):
        run(tournament, tmp_path)
    assert len((tmp_path / RESULTS).read_text().splitlines()) == 1


def test_duel_run_and_check_make_an_action_that_cannot_be_converted_one_line(short, capsys):
    agent = f"{HOSTILE}:BadArray"
    assert main(["run", "--red", agent, "--blue", "hold", "--scenario", short]) == 2
    assert capsys.readouterr().err == (
        f"duel: error: {agent} (red): converting what its act at step 3 returned raised RuntimeError: no array for you\n"
    )
    assert main(["check", agent, "--games", "1"]) == 1
    said = capsys.readouterr().out
    assert said.endswith(
        f"  problem: fault: {agent} (red): converting what its act at step 3 returned raised RuntimeError: "
        "no array for you\n"
    )


@pytest.mark.parametrize(
    "command, code, said",
    [
        ("run --red {agent} --blue hold --scenario {short}", 2, "duel: error: {agent} (red): "),
        ("check {agent} --games 1", 1, "  problem: fault: {agent} (red): "),
    ],
)
def test_a_plugin_deaf_to_every_exception_from_its_first_decision_is_killed_within_the_untimed_limit(
    command, code, said, short
):
    agent = f"{HOSTILE}:DeafFirst"
    proc = duel(*command.format(agent=agent, short=short).split(), script=UNTIMED_LIMIT)
    assert proc.returncode == code, proc.stderr
    shown = proc.stderr if code == 2 else proc.stdout.splitlines()[-1] + "\n"
    assert shown == said.format(agent=agent) + "first act ran past 1 s, worker killed\n"


def test_sigterm_ends_duel_run_with_a_plugin_deaf_to_it_and_leaves_nothing_running(short, tmp_path):
    pids = tmp_path / "pids"
    proc = subprocess.Popen(
        [sys.executable, "-m", "duel.cli", "run", "--red", f'{HOSTILE}:DeafFirst[pids="{pids}"]', "--blue", "hold"]
        + ["--scenario", short],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 60
        while not (pids.exists() and pids.read_text().strip()) and time.monotonic() < deadline:
            time.sleep(0.05)
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=20)
        assert proc.returncode == 130 and err == "duel: interrupted (anything finished was saved)\n" and out == ""
        assert gone([int(pids.read_text())])
    finally:
        proc.kill()
        kill_all(pids)


@pytest.mark.parametrize(
    "command",
    [
        "tournament --agents {agent},hold --scenarios {short} --games 1 --out {out} --json",
        "check {agent} --games 1 --json",
    ],
)
def test_json_is_duel_s_alone_whatever_a_plugin_prints(command, short, tmp_path):
    proc = duel(*command.format(agent=f"{HOSTILE}:Loud", short=short, out=tmp_path).split())
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.count("\n") == 1 and isinstance(json.loads(proc.stdout), dict)
    assert "loud: python" in proc.stderr and "loud: fd 1" in proc.stderr


def test_a_plugin_s_error_text_reaches_the_terminal_escaped(short):
    result = play_game(f"{HOSTILE}:Escapes", "hold", short, referee=Referee(1.0))
    assert result.outcome == "forfeit" and "\x1b" not in result.error and "\r" not in result.error
    assert result.error.endswith("act at step 3 raised RuntimeError: \\x1b[2J\\x1b[31mgone\\r")


def test_a_tournament_loads_its_agents_where_a_constructor_that_kills_its_process_cannot_end_the_run(short, tmp_path):
    """Agents are loaded (and fingerprinted) before the games in a watched worker: a constructor that ends its
    process is one line naming the agent, and this process goes on."""
    dies = f"{PLUGINS / 'faulty.py'}:DiesLoading"
    with pytest.raises(DuelError, match=r"DiesLoading: its worker died \(exit code 3\) while it was loaded"):
        run(Tournament(("hold", dies), (short,), games=1), tmp_path / "out")
    assert not (tmp_path / "out" / RESULTS).exists()


def test_the_highlight_is_replayed_refereed_so_a_plugin_deaf_to_the_alarm_cannot_hang_it(short, tmp_path):
    from duel.arena.tournament import record_game

    line = {"red": f"{HOSTILE}:Deaf", "blue": "hold", "scenario": short, "seed": 1}
    started = time.monotonic()
    with pytest.raises(DuelError, match=r"played again to record it, it ended forfeit \(.*Deaf \(red\): unresponsive"):
        record_game(line, tmp_path / "highlight.rrd", time_limit_s=0.2)
    assert time.monotonic() - started < 60 and not (tmp_path / "highlight.rrd").exists()


def test_a_plugin_that_raises_duel_s_own_interrupt_forfeits_rather_than_stopping_the_run(short):
    (line,) = play_local([Game(f"{HOSTILE}:RaisesInterrupt", "hold", short, 1)], 1.0, 1)
    assert line["outcome"] == "forfeit" and line["winner"] == "blue"
    assert line["error"].endswith("RaisesInterrupt (red) at step 3: act raised UserInterrupt")


def test_a_long_error_message_is_cut_so_that_its_game_keeps_its_result(short, tmp_path):
    agent = f"{HOSTILE}:LongError"
    results = run(Tournament((agent, "hold"), (short,), games=1, seed=1), tmp_path)
    assert len(results) == 2 and all(r["outcome"] == "forfeit" for r in results)
    assert all(len(r["error"]) <= 1000 and r["error"].endswith("x...") for r in results)


def test_a_file_named_in_files_that_cannot_be_read_is_a_forfeit_of_its_side_or_one_line(short, tmp_path):
    agent = f"{HOSTILE}:UnreadableFiles"
    (line,) = play_local([Game(agent, "hold", short, 1)], 1.0, 1)
    assert line["outcome"] == "forfeit" and line["winner"] == "blue"
    assert (
        line["error"].startswith(f"{agent} (red): its files name /proc/")
        and "mem which cannot be read" in line["error"]
    )
    with pytest.raises(DuelError, match=r"UnreadableFiles: its files name /proc/\S*mem which cannot be read"):
        run(Tournament((agent, "hold"), (short,), games=1), tmp_path / "out")


def test_a_plugin_that_changes_directory_moves_no_later_game_s_relative_paths(short):
    scenario = os.path.relpath(short)
    games = [Game(f"{HOSTILE}:ChangesDir", "hold", scenario, seed) for seed in (1, 2)]
    lines = list(play_local(games, 1.0, 1))
    assert [line["outcome"] for line in lines] == ["timeout", "timeout"]


@pytest.mark.parametrize("junk", ["Junk", "DeepJunk"])
def test_junk_written_on_the_worker_s_pipe_is_blamed_on_the_side_being_called(junk, short):
    (line,) = play_local([Game(f"{HOSTILE}:{junk}", "hold", short, 1)], 1.0, 1)
    assert line["outcome"] == "forfeit" and line["winner"] == "blue"
    assert line["error"].endswith(f"{junk} (red): its worker sent what is not the answer for the game it was given")


def test_a_timer_a_plugin_leaves_armed_fires_in_nobody_s_code(short):
    lines = list(play_local([Game(f"{HOSTILE}:ArmsAlarm", "hold", short, 1)], 1.0, 1))
    assert [line["outcome"] for line in lines] == ["timeout"]


def test_a_plugin_that_ignores_the_alarm_is_still_stopped_by_it(short):
    (line,) = play_local([Game(f"{HOSTILE}:IgnoresAlarm", "hold", short, 1)], 1.0, 1)
    assert line["outcome"] == "forfeit" and line["winner"] == "blue"
    assert line["error"].endswith("IgnoresAlarm (red) at step 3: act exceeded the 1 s decision time limit")


@pytest.mark.parametrize("how", ["fingerprints", "bare"])
def test_a_malformed_answer_a_plugin_forges_for_its_own_game_is_never_counted(how, short):
    (line,) = play_local([Game(f'{HOSTILE}:Misanswers[how="{how}"]', "hold", short, 1)], 1.0, 1)
    assert line["outcome"] == "forfeit" and line["winner"] == "blue", line
    assert "sent what is not the answer" in line["error"]


@pytest.mark.parametrize("how", ["loop", "generator"])
def test_files_that_never_return_at_load_time_are_stopped_at_the_untimed_limit(how, monkeypatch):
    from duel.arena import pool

    monkeypatch.setattr(pool, "RESET_LIMIT_S", 0.5)
    started = time.monotonic()
    answer = pool._loaded(f'{HOSTILE}:EndlessFiles[how="{how}"]')
    assert time.monotonic() - started < 10
    assert answer["error"].endswith("files exceeded the 0.5 s decision time limit")
