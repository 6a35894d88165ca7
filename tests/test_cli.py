"""The duel command: outputs, exit codes, one-line errors, nothing half-written."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import duel
from duel.cli import main

ROOT = Path(__file__).resolve().parent.parent


def duel_cmd(*args, env=None):
    return subprocess.run(
        [sys.executable, "-m", "duel.cli", *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env={**os.environ, **(env or {})},
        timeout=120,
    )


def test_run_prints_winner_outcome_and_steps(capsys):
    assert main(["run", "--red", "pursuit", "--blue", "hold", "--scenario", "pursued", "--seed", "3"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("red wins: red_capture after ") and "seed 3" in out


def test_run_json_is_exactly_one_object(capsys):
    assert main(["run", "--red", "pursuit", "--blue", "scripted", "--seed", "4", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert {"outcome", "winner", "steps", "seed"} <= set(result) and result["seed"] == 4
    # The same game flown step by step on the PettingZoo env, not through the runner duel run uses: identical.
    from duel.plugins import Player
    from duel.sim.seeds import agent_seed

    env, players = duel.parallel_env("training"), (Player("pursuit", "red"), Player("scripted", "blue"))
    for player in players:
        player.reset(agent_seed(4, player.side))
    obs, infos = env.reset(seed=4)
    step = 0
    while env.agents:
        step += 1
        obs, _, _, _, infos = env.step({p.side: p.act(obs[p.side], infos[p.side], step) for p in players})
    assert (infos["red"]["outcome"], infos["red"]["step"]) == (result["outcome"], result["steps"])


def test_eval_json_counts_every_outcome(capsys):
    args = ["eval", "--red", "pursuit", "--blue", "hold", "--scenario", "pursued", "--episodes", "8", "--json"]
    assert main(args) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["episodes"] == 8 and sum(result["outcomes"].values()) == 8
    assert result["success_rate"] == result["outcomes"]["red_capture"] / 8
    assert result["ci95"][0] <= result["success_rate"] <= result["ci95"][1]
    assert main(args + ["--workers", "2"]) == 0
    assert json.loads(capsys.readouterr().out) == result


def test_eval_text_report(capsys):
    assert main(["eval", "--red", "hold", "--blue", "scripted", "--episodes", "3", "--seed", "1"]) == 0
    out = capsys.readouterr().out
    assert "red success rate 0.0%" in out and "blue_capture" in out


def test_agents_and_scenarios_list_one_line_each(capsys):
    main(["agents"])
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == [
        "egreedy_option",
        "evade",
        "flat_ppo",
        "flat_sac",
        "hold",
        "option-AG",
        "option-QE",
        "option-QP",
        "option-SC",
        "pg_option",
        "pg_option_joint",
        "pg_option_paper",
        "pursuit",
        "random",
        "rule_option",
        "sb3",
        "scripted",
    ]
    scripted = next(line for line in lines if line.startswith("scripted"))
    assert (
        "[programme=[[20,80,0,0]," in scripted and "noise=0.1, engage_deg=30.0, engage_range=unset]" in scripted
    )  # unset: the game's D_max
    assert "[path, algo=unset, deterministic=true]" in next(line for line in lines if line.startswith("sb3"))
    assert '[checkpoint=shipped, play="greedy"]' in next(line for line in lines if line.startswith("pg_option "))
    main(["scenarios"])
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == ["active_capture", "open", "pursued", "training"]
    assert "Table 4" in lines[3]


@pytest.mark.parametrize(
    "args, message",
    [
        (["run", "--red", "nosuch", "--blue", "hold"], "unknown agent 'nosuch'"),
        (["run", "--red", "hold", "--blue", "hold", "--scenario", "trainig"], "unknown scenario 'trainig'; known:"),
        (["run", "--red", "hold", "--blue", "hold", "--out", "README.md/x.rrd"], "README.md is a file, not a folder"),
        (
            ["eval", "--red", "hold", "--blue", "hold", "--episodes", "0"],
            "--episodes 0: must be a whole number from 1 to",
        ),
        (["eval", "--red", "hold", "--blue", "hold", "--workers", "1000"], "--workers 1000: must be from 1 to"),
        (["eval", "--red", "hold", "--blue", "hold", "--batch", "1000000"], "--batch 1000000: must be a whole number"),
        (["eval", "--red", "hold", "--blue", "hold", "--time-limit", "inf"], "--time-limit inf: must be more than 0"),
        (
            ["tournament", "--agents", "hold,pursuit", "--time-limit", "inf", "--out", "runs/never"],
            "--time-limit inf: must be more than 0 and at most 3600 seconds",
        ),
        (
            ["tournament", "--agents", "hold,pursuit", "--time-limit", "1e308", "--out", "runs/never"],
            "--time-limit 1e+308",
        ),
        (["tournament", "--agents", "hold,pursuit", "--time-limit", "nan", "--out", "runs/never"], "--time-limit nan"),
        (
            ["tournament", "--agents", "hold,pursuit", "--games", "1000000000", "--out", "runs/never"],
            "--games 1000000000: must be a whole number from 1 to 1,000,000",
        ),
        (
            ["tournament", "--agents", "hold,pursuit,random", "--games", "200000", "--out", "runs/never"],
            "--games 200000: schedules 3,600,000 games; at most 1,000,000 in one run",
        ),
        (
            ["tournament", "--agents", "hold,pursuit", "--workers", "1000", "--out", "runs/never"],
            "--workers 1000: must be from 1 to",
        ),
        (["match", "hold", "pursuit", "--time-limit", "inf", "--out", "runs/never"], "--time-limit inf"),
        (["match", "hold", "pursuit", "--max-games", "3", "--out", "runs/never"], "--max-games 3: must be an even"),
        (
            ["match", "hold", "pursuit", "--max-games", "10000000", "--out", "runs/never"],
            "--max-games 10000000: must be",
        ),
        (["match", "hold", "pursuit", "--workers", "0", "--out", "runs/never"], "--workers 0: must be from 1 to"),
        (["eval", "--red", "missing.py:X", "--blue", "hold"], "missing.py: no such file"),
        (["replay", "nothing.rrd"], "nothing.rrd: no such file"),
        (["replay", "pyproject.toml"], "pyproject.toml: not a Rerun recording"),
        (
            ["run", "--red", "tests/plugins/faulty.py:Exits", "--blue", "hold"],
            "(red): act at step 3 raised SystemExit: 0",
        ),
        (
            ["eval", "--red", "hold", "--blue", "tests/plugins/faulty.py:Interrupts", "--episodes", "2"],
            "(blue): act at step 3 raised KeyboardInterrupt",
        ),
        (["run", "--red", "hold", "--blue", "hold", "--seed", "-1"], "--seed -1: must be 0 or more"),
        (
            ["tournament", "--agents", "hold,pursuit", "--scenarios", "pursued", "--games", "1", "--out", "/proc/duel"],
            "/proc/duel: No such file or directory",
        ),
        (["eval", "--red", "hold", "--blue", "hold", "--seed", "-5"], "--seed -5: must be 0 or more"),
        (["tournament", "--agents", "hold,pursuit", "--seed", "-1", "--out", "runs/never"], "--seed -1: must be 0"),
        (
            ["run", "--red", "tests/plugins/faulty.py:Unprintable", "--blue", "hold"],
            "raised _Unprintable: (its message cannot be shown: str() raised)",
        ),
        (
            ["train", "egreedy", "--epsilon-episodes", "0", "--out", "runs/never"],
            "--epsilon-episodes 0: must be 1 or more",
        ),
        (["train", "egreedy", "--eval-every", "0", "--out", "runs/never"], "--eval-every 0: must be 1 or more"),
        (["check", "nosuch"], "unknown agent 'nosuch'"),
        (["tournament", "--agents", "a=hold,a=pursuit", "--out", "runs/never"], "the short name a is given to hold"),
        (
            ["tournament", "--agents", "hold,pursuit", "--highlight", "evade", "--out", "runs/never"],
            "--highlight evade: not among the agents (hold, pursuit)",
        ),
        (
            ["standings", "runs", "--plot", "runs/never/s.png"],
            "--plot runs/never/s.png: folder runs/never does not exist",
        ),
    ],
)
def test_bad_input_is_one_line_and_exit_2_without_traceback(args, message, capsys, monkeypatch):
    # In this process (a traceback would be an exception out of main): a fresh interpreter for each case
    # costs seconds of imports; the process's own exit code is test_bad_input_exits_2_from_the_shell's.
    monkeypatch.chdir(ROOT)
    assert main(args) == 2
    assert not (ROOT / "runs" / "never").exists()  # refused before anything is written
    out, err = capsys.readouterr()
    assert err.count("\n") == 1 and err.startswith("duel: error: ") and message in err and out == ""


def test_bad_input_exits_2_from_the_shell():
    proc = duel_cmd("run", "--red", "nosuch", "--blue", "hold")
    assert proc.returncode == 2 and proc.stderr.startswith("duel: error: unknown agent 'nosuch'; registered: ")
    assert proc.stderr.count("\n") == 1 and proc.stdout == ""


def test_version():
    proc = duel_cmd("--version")
    assert proc.returncode == 0 and proc.stdout.strip() == "duel 0.1.0"


def test_debug_shows_the_traceback():
    proc = duel_cmd("--debug", "run", "--red", "nosuch", "--blue", "hold")
    assert proc.returncode != 0 and "Traceback" in proc.stderr


def test_a_plugin_failing_mid_game_leaves_no_recording(tmp_path, capsys):
    bad = tmp_path / "bad.py"
    bad.write_text("class Bad:\n    def act(self, obs, info):\n        return [0.0, float('nan'), 0.0]\n")
    out = tmp_path / "game.rrd"
    assert main(["run", "--red", f"{bad}:Bad", "--blue", "hold", "--out", str(out)]) == 2
    assert "Bad (red) at step 1: act returned a non-finite action" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == [bad]


def test_replay_runs_the_viewer_on_localhost(tmp_path, capsys, monkeypatch):
    rrd = tmp_path / "game.rrd"
    assert main(["run", "--red", "pursuit", "--blue", "hold", "--out", str(rrd)]) == 0
    argv_file = tmp_path / "argv.txt"
    viewer = tmp_path / "viewer.sh"
    viewer.write_text(f'#!/bin/sh\necho "$@" > {argv_file}\n')
    viewer.chmod(0o755)
    monkeypatch.setenv("RERUN_CLI_PATH", str(viewer))
    monkeypatch.setenv("DISPLAY", ":99")
    assert main(["replay", str(rrd)]) == 0
    assert argv_file.read_text().split() == [str(rrd), "--bind", "127.0.0.1"]
    monkeypatch.setenv("DISPLAY", "")
    capsys.readouterr()
    assert main(["replay", str(rrd), "--web"]) == 0
    out = capsys.readouterr().out
    assert argv_file.read_text().split() == [
        str(rrd),
        "--bind",
        "127.0.0.1",
        "--serve-web",
        "--web-viewer-port",
        "9090",
        "--port",
        "9876",
    ]
    assert out.startswith("the viewer: http://127.0.0.1:9090/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A9876%2Fproxy")
    assert "ssh -L 9090:127.0.0.1:9090 -L 9876:127.0.0.1:9876" in out


def test_replay_without_a_display_says_so_at_once_and_suggests_web(tmp_path):
    rrd = tmp_path / "game.rrd"
    main(["run", "--red", "hold", "--blue", "hold", "--out", str(rrd)])
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    proc = subprocess.run(
        [sys.executable, "-m", "duel.cli", "replay", str(rrd)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env=env,
        timeout=120,  # a hang, not a slow start on a loaded machine
    )
    assert proc.returncode == 2 and "no display" in proc.stderr and "--web" in proc.stderr


def test_example_opponent_from_the_readme_plays(capsys):
    assert (
        main(
            [
                "run",
                "--red",
                "examples/weave.py:Weave[amplitude_deg=30]",
                "--blue",
                "scripted",
                "--scenario",
                "pursued",
                "--json",
            ]
        )
        == 0
    )
    assert json.loads(capsys.readouterr().out)["outcome"] == "red_capture"


def test_the_agents_page_shows_the_example_opponent_as_it_is_in_the_file():
    source = (ROOT / "examples" / "weave.py").read_text()
    code = source[source.index("import math") :]
    assert code.strip() in (ROOT / "docs" / "agents.md").read_text()


@pytest.mark.parametrize(
    "args",
    [
        ["run", "--red", "tests/plugins/faulty.py:Chatty", "--blue", "hold", "--scenario", "pursued"],
        ["eval", "--red", "hold", "--blue", "tests/plugins/faulty.py:Chatty", "--episodes", "2", "--workers", "2"],
    ],
)
def test_json_output_is_one_object_even_when_a_plugin_prints(args):
    proc = duel_cmd(*args, "--json")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.count("\n") == 1 and isinstance(json.loads(proc.stdout), dict)
    assert "chatty: thinking" in proc.stderr and "chatty: fd 1" in proc.stderr


@pytest.mark.parametrize(
    "args, message",
    [
        (
            ["run", "--red", "tests/plugins/faulty.py:Slow", "--blue", "hold", "--time-limit", "0.3"],
            "(red) at step 3: act exceeded the 0.3 s decision time limit",
        ),
        (
            ["run", "--red", "hold", "--blue", "tests/plugins/faulty.py:Hangs", "--time-limit", "0.3"],
            "(blue): unresponsive past the 0.3 s decision time limit, worker killed",
        ),
        (
            [
                "eval",
                "--red",
                "tests/plugins/faulty.py:Hangs",
                "--blue",
                "hold",
                "--episodes",
                "2",
                "--time-limit",
                "0.3",
            ],
            "(red): unresponsive past the 0.3 s decision time limit, worker killed",
        ),
        (
            ["eval", "--red", "tests/plugins/faulty.py:Dies", "--blue", "hold", "--episodes", "3", "--workers", "2"],
            "(red): its worker died (exit code 3)",
        ),
        (
            [
                "eval",
                "--red",
                "hold",
                "--blue",
                "tests/plugins/faulty.py:Segfaults",
                "--episodes",
                "3",
                "--workers",
                "2",
            ],
            "(blue): its worker died (exit code -11)",
        ),
        (
            [
                "eval",
                "--red",
                "tests/plugins/faulty.py:Hangs",
                "--blue",
                "hold",
                "--episodes",
                "2",
                "--workers",
                "2",
                "--time-limit",
                "0.3",
            ],
            "(red): unresponsive past the 0.3 s decision time limit, worker killed",
        ),
        (["run", "--red", "hold", "--blue", "hold", "--time-limit", "0"], "--time-limit 0: must be more than 0"),
    ],
)
def test_run_and_eval_are_refereed_and_a_fault_is_one_line(args, message, capsys, monkeypatch):
    # In this process, as the bad input above (the worker, not this process, meets the fault); a hang is
    # seen 2 s past the limit here rather than 5, which only the plug-ins that hang wait out.
    from duel.arena import pool

    monkeypatch.chdir(ROOT)
    monkeypatch.setattr(pool, "HANG_GRACE_S", 2.0)
    code = main(args)
    out, err = capsys.readouterr()
    assert code == 2, err
    assert err.count("\n") == 1 and err.startswith("duel: error: ") and message in err
    assert "Traceback" not in err and out == ""


def test_replay_refuses_damaged_and_foreign_recordings(tmp_path, capsys):
    rrd = tmp_path / "game.rrd"
    assert main(["run", "--red", "pursuit", "--blue", "hold", "--out", str(rrd)]) == 0
    data = rrd.read_bytes()
    cases = {
        "truncated.rrd": (data[: len(data) // 2], "damaged or truncated"),
        "garbage.rrd": (b"RRF2" + bytes(range(256)) * 20, "damaged or truncated"),
        "short.rrd": (b"RRF", "not a Rerun recording"),
    }
    for name, (content, message) in cases.items():
        (tmp_path / name).write_bytes(content)
        capsys.readouterr()
        code = main(["replay", str(tmp_path / name), "--web"])
        err = capsys.readouterr().err
        assert code == 2 and err.count("\n") == 1 and message in err, (name, err)
    import rerun as rr

    foreign = tmp_path / "foreign.rrd"
    with rr.RecordingStream("other") as rec:
        rec.save(str(foreign))
        rec.log("points", rr.Points3D([[0, 0, 0]]))
    assert main(["replay", str(foreign), "--web"]) == 2
    assert "not of a duel game" in capsys.readouterr().err


def test_replay_refuses_a_busy_port_and_ends_its_viewer_with_it(tmp_path, capsys):
    import signal
    import socket
    import time

    rrd = tmp_path / "game.rrd"
    assert main(["run", "--red", "pursuit", "--blue", "hold", "--out", str(rrd)]) == 0
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        capsys.readouterr()
        code = main(["replay", str(rrd), "--web", "--port", str(port)])
    assert code == 2 and f"port {port} on 127.0.0.1 is in use" in capsys.readouterr().err
    pid_file = tmp_path / "viewer.pid"
    viewer = tmp_path / "viewer.sh"
    viewer.write_text(f"#!/bin/sh\necho $$ > {pid_file}\nexec sleep 60\n")
    viewer.chmod(0o755)
    replay = subprocess.Popen(
        [sys.executable, "-m", "duel.cli", "replay", str(rrd), "--web"],
        cwd=ROOT,
        env={**os.environ, "RERUN_CLI_PATH": str(viewer)},
        stderr=subprocess.PIPE,
    )
    deadline = time.time() + 30
    while not pid_file.exists() and time.time() < deadline:
        time.sleep(0.1)
    child = int(pid_file.read_text())
    replay.send_signal(signal.SIGTERM)
    assert replay.wait(timeout=20) == 130
    time.sleep(0.5)
    stat = Path(f"/proc/{child}/stat")
    assert not stat.exists() or stat.read_text().split(") ")[1][0] == "Z"  # the viewer ended with the command


def test_eval_reports_progress_in_plain_lines_off_a_terminal(capsys):
    # capsys's streams are no terminal, as a pipe is not
    code = main(["eval", "--red", "pursuit", "--blue", "hold", "--scenario", "pursued", "--episodes", "10", "--json"])
    out, err = capsys.readouterr()
    lines = [line for line in err.splitlines() if line.startswith("eval: ")]
    assert code == 0 and len(lines) == 10 and lines[-1].startswith("eval: 10/10 games, ")
    assert json.loads(out)["episodes"] == 10


@pytest.mark.parametrize(
    "args",
    [
        [b"run", b"--red", b"pursuit", b"--blue", b"hold", b"--scenario", b"pursued", b"--out", b"OUT/\xff.rrd"],
        [
            b"tournament",
            b"--agents",
            b"pursuit,hold",
            b"--scenarios",
            b"pursued",
            b"--games",
            b"1",
            b"--out",
            b"OUT/\xff",
        ],
    ],
)
def test_a_path_that_is_not_utf8_is_one_line_and_nothing_is_written(args, tmp_path):
    args = [arg.replace(b"OUT", os.fsencode(tmp_path)) for arg in args]
    proc = subprocess.run(
        [os.fsencode(sys.executable), b"-m", b"duel.cli", *args], capture_output=True, cwd=ROOT, timeout=120
    )
    assert proc.returncode == 2 and proc.stdout == b""
    assert proc.stderr.endswith(b"\\xff: not valid UTF-8; name it in UTF-8\n") or proc.stderr.endswith(
        b"\\xff.rrd: not valid UTF-8; name it in UTF-8\n"
    )
    assert proc.stderr.count(b"\n") == 1 and list(tmp_path.iterdir()) == []


def test_run_makes_the_folder_its_recording_goes_into(tmp_path, capsys):
    out = tmp_path / "runs" / "demo.rrd"  # the README's first command, on a fresh clone with no runs/
    assert (
        main(
            ["run", "--red", "pursuit", "--blue", "scripted", "--scenario", "pursued", "--seed", "7", "--out", str(out)]
        )
        == 0
    )
    assert out.is_file() and out.stat().st_size > 1000
    mask = os.umask(0)
    os.umask(mask)
    assert out.stat().st_mode & 0o777 == 0o666 & ~mask  # as open() would make it, not mkstemp's 0600
    acmi = tmp_path / "runs" / "demo.acmi"
    assert main(["export", str(out), str(acmi)]) == 0 and acmi.stat().st_mode & 0o777 == 0o666 & ~mask


def test_a_reader_that_stops_early_ends_the_command_quietly():
    import subprocess

    proc = subprocess.Popen(
        [sys.executable, "-m", "duel.cli", "agents"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    proc.stdout.close()  # as `duel agents | head -0` does, before anything is written
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 141 and err == "", err


@pytest.mark.parametrize("command", [["--help"], ["scenarios"], ["agents"], ["standings", "OUT"], ["train", "--help"]])
def test_commands_that_play_nothing_start_without_numba_torch_or_rerun(command, tmp_path):
    """Their start-up time is benchmarks/startup.py's; here, that they never load what makes it long."""
    (tmp_path / "results.jsonl").write_text(
        json.dumps(
            {
                "red": "a",
                "blue": "b",
                "scenario": "training",
                "seed": 0,
                "steps": 5,
                "outcome": "red_capture",
                "winner": "red",
            }
        )
        + "\n"
    )
    argv = [str(tmp_path) if word == "OUT" else word for word in command]
    probe = (
        f"import sys\nfrom duel.cli import main\ntry:\n    code = main({argv!r})\nexcept SystemExit as end:\n"
        "    code = end.code\nprint('LOADED', sorted(m for m in ('numba', 'torch', 'rerun', "
        "'stable_baselines3', 'pettingzoo') if m in sys.modules), code)"
    )
    out = subprocess.run(
        [sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True, timeout=120, check=False
    ).stdout
    assert out.splitlines()[-1] == "LOADED [] 0", out[-500:]


def test_agents_listed_from_source_say_what_importing_them_says():
    """`duel agents` reads docstrings and defaults from the source; importing each one must agree."""
    import inspect

    from duel import plugins

    names = plugins.registered()
    for name in names:
        static = plugins._static_listing(*names[name].split(":"))
        assert static is not None, name  # every shipped agent is listed without importing it
        target = plugins._resolve(name)
        imported = [
            (p.name, plugins._NO_DEFAULT if p.default is p.empty else p.default)
            for p in inspect.signature(target).parameters.values()
            if p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
        ]
        assert static == (inspect.getdoc(target) or "", imported), name


def _picture(path: Path) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB"))


def test_plots_of_standings_matches_and_evaluations_are_drawn(tmp_path, capsys):
    out = tmp_path / "t"
    assert (
        main(
            [
                "tournament",
                "--agents",
                "pursuit,hold,random",
                "--scenarios",
                "training",
                "--games",
                "2",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert main(["standings", str(out), "--plot", str(tmp_path / "standings.png")]) == 0
    assert (
        main(
            [
                "match",
                "pursuit",
                "hold",
                "--max-games",
                "20",
                "--out",
                str(tmp_path / "m"),
                "--plot",
                str(tmp_path / "match.svg"),
            ]
        )
        == 0
    )
    assert (
        main(
            [
                "eval",
                "--red",
                "pursuit",
                "--blue",
                "scripted",
                "--scenario",
                "training,pursued",
                "--episodes",
                "20",
                "--batch",
                "20",
                "--plot",
                str(tmp_path / "eval.png"),
                "--json",
            ]
        )
        == 0
    )
    printed = capsys.readouterr().out
    assert [e["scenario"] for e in json.loads(printed.splitlines()[-1])["evaluations"]] == ["training", "pursued"]
    for name in ("standings.png", "eval.png"):
        pixels = _picture(tmp_path / name)
        assert pixels.shape[0] > 300 and pixels.shape[1] > 500
        colours = np.unique(pixels.reshape(-1, 3) // 32, axis=0)
        assert len(colours) > 12, name  # drawn: bars, points, a heat map, not a blank page
    svg = (tmp_path / "match.svg").read_text()
    assert svg.startswith("<?xml") and svg.count("<path") > 10 and "SPRT" in svg


@pytest.fixture(scope="module")
def played(tmp_path_factory) -> Path:
    """A tournament's folder, played once for the tests that only read a copy of it."""
    out = tmp_path_factory.mktemp("played") / "t"
    args = ["tournament", "--agents", "hold,random", "--scenarios", "training", "--games", "1", "--out", str(out)]
    assert main(args) == 0
    return out


@pytest.mark.parametrize(
    "argv, message",
    [
        (["standings", "OUT", "--plot", "nowhere/s.png"], "--plot nowhere/s.png: folder nowhere does not exist"),
        (["standings", "OUT", "--plot", "s.pdf"], "--plot s.pdf: name the picture .png or .svg"),
        (["eval", "--red", "hold", "--blue", "hold", "--plot", "notes.txt/e.png"], "notes.txt is a file, not a folder"),
    ],
)
def test_a_plot_that_cannot_be_written_is_one_line_before_any_game(
    argv, message, played, tmp_path, capsys, monkeypatch
):
    import shutil

    out = Path(shutil.copytree(played, tmp_path / "t"))
    (tmp_path / "notes.txt").write_text("")
    monkeypatch.chdir(tmp_path)
    capsys.readouterr()
    assert main([str(out) if word == "OUT" else word for word in argv]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt", "t"]


CHECKED = """
import random

import numpy as np


class Loud:
    def act(self, obs, info):
        return np.array([5.0, random.random(), 0.0])


class Lazy:
    def act(self, obs, info):
        return np.array([0.0, 0.0, 0.5])

    def act_batch(self, obs, info):
        return np.zeros((len(obs), 3))


class Tuple:
    def act(self, obs, info):
        return (0.0, 0.0)


class Strings:
    def act(self, obs, info):
        return ["0.5", "0", "0"]
"""


def test_check_finds_range_determinism_batch_and_shape_problems_and_passes_a_good_agent(tmp_path, capsys):
    plugin = tmp_path / "checked.py"
    plugin.write_text(CHECKED)
    assert main(["check", "pursuit", "--games", "1", "--json"]) == 0
    good = json.loads(capsys.readouterr().out)
    assert good["problems"] == [] and len(good["games"]) == 10 and good["decision_s"]["max"] < 1.0
    assert {g["opponent"] for g in good["games"]} == {"hold", "random", "scripted", "pursuit", "evade"}
    assert main(["check", f"{plugin}:Loud", "--games", "1"]) == 1
    loud = capsys.readouterr().out
    assert "range: " in loud and "outside [-1, 1], the first [5.0," in loud
    assert "determinism: the same seed played two different games" in loud
    assert main(["check", f"{plugin}:Lazy", "--games", "1"]) == 1
    assert "batch: act_batch flies game 0 differently from act" in capsys.readouterr().out
    assert main(["check", f"{plugin}:Tuple", "--games", "1"]) == 1
    assert "shape: act returned tuple of shape (2,), expected three numbers" in capsys.readouterr().out
    assert main(["check", f"{plugin}:Strings", "--games", "1"]) == 1  # as duel run would refuse them
    assert "shape: act returned list of shape (3,), expected three numbers" in capsys.readouterr().out
    assert main(["check", "nosuch"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("duel: error: unknown agent 'nosuch'") and err.count("\n") == 1


def test_a_recording_named_like_an_option_reaches_the_viewer_as_a_file(tmp_path, monkeypatch):
    rrd = tmp_path / "game.rrd"
    assert main(["run", "--red", "pursuit", "--blue", "hold", "--out", str(rrd)]) == 0
    (tmp_path / "--version").write_bytes(rrd.read_bytes())
    argv_file, viewer = tmp_path / "argv.txt", tmp_path / "viewer.sh"
    viewer.write_text(f'#!/bin/sh\necho "$@" > {argv_file}\n')
    viewer.chmod(0o755)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("RERUN_CLI_PATH", str(viewer))
    monkeypatch.setenv("DISPLAY", ":99")
    assert main(["replay", "--", "--version"]) == 0
    assert argv_file.read_text().split()[0] == str(tmp_path / "--version")


def test_names_from_a_scenario_or_a_plugin_reach_the_terminal_escaped(tmp_path, capsys):
    scenario = tmp_path / "ansi.toml"
    text = (ROOT / "duel" / "sim" / "scenarios" / "pursued.toml").read_text()
    scenario.write_text(text.replace('name = "pursued"', 'name = "\\u001b]0;pwned\\u0007evil\\r"') + "")
    assert "pwned" in scenario.read_text()
    code = main(["run", "--red", "hold", "--blue", "evade", "--scenario", str(scenario)])
    out, err = capsys.readouterr()
    assert code == 0 and "\\x1b]0;pwned\\x07evil\\r" in out, out + err
    assert "\x1b" not in out and "\r" not in out
    plugin = tmp_path / "evil.py"
    plugin.write_text(
        "class Evil:\n    def act(self, obs, info):\n        return type('\\x1b]0;pwned\\x07EVIL', (), {})()\n"
    )
    assert main(["run", "--red", f"{plugin}:Evil", "--blue", "hold", "--scenario", str(scenario)]) == 2
    err = capsys.readouterr().err
    assert "\\x1b]0;pwned\\x07EVIL, not numbers" in err, err
    assert "\x1b" not in err and err.count("\n") == 1
