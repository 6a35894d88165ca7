"""The ``duel`` command: run, replay, eval, agents, scenarios.

Errors of the package (:class:`duel.errors.DuelError`) print as one line
``duel: error: ...`` and exit 2; ``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import subprocess
import sys
import time
from importlib.metadata import entry_points
from pathlib import Path

# Only what every command needs: each command imports its own (numba, Rerun, torch through a plug-in), so
# that `duel --help`, `duel agents` and `duel standings` start at once.
from duel import bounds
from duel.errors import DuelError, catch_termination, catch_user_interrupt
from duel.plugins import split_agents
from duel.threads import check_threads, set_threads, threads

DEMO_HINT = "replay it with: duel replay {path}   (no display? add --web and open the printed address)"


def main(argv: list[str] | None = None) -> int:
    # A path of bytes that are not UTF-8 (a surrogate escape in Python) is shown escaped, not a traceback.
    for stream in (sys.stdout, sys.stderr):
        if hasattr(stream, "reconfigure"):
            stream.reconfigure(errors="backslashreplace")
    parser = build_parser()
    args = parser.parse_args(argv)
    catch_user_interrupt()
    catch_termination()
    try:
        seed = getattr(args, "seed", None)
        if isinstance(seed, int) and seed < 0:
            raise DuelError(f"--seed {seed}: must be 0 or more")
        set_threads(check_threads(args.threads, "--threads") if hasattr(args, "threads") else threads())
        _check_text(args, sys.argv[1:] if argv is None else argv)
        code = args.func(args)
        sys.stdout.flush()  # here, not at exit: a reader that stopped early (| head) is caught below
        return code
    except BrokenPipeError:
        # The reader closed the pipe (duel standings | head): stop quietly, as the shell's own tools do.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except DuelError as err:
        if getattr(args, "debug", False):
            raise
        print(f"duel: error: {_escaped(str(err))}", file=sys.stderr)
        return 2
    except OSError as err:  # a folder that cannot be written, a disk that is full...
        if getattr(args, "debug", False):
            raise
        where = f"{err.filename}: " if err.filename else ""
        print(f"duel: error: {_escaped(f'{where}{err.strerror or err}')}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("duel: interrupted (anything finished was saved)", file=sys.stderr)
        return 130


def _escaped(text: str) -> str:
    """``text`` with every control character but its line breaks escaped: names, errors and outcomes come from
    plug-ins and files, and none may move the cursor, retitle the terminal or hide a line."""
    from duel.io.read import printable  # here: the reader's imports wait for the first line printed from data

    return "\n".join(printable(line) for line in text.split("\n"))


def _check_text(args, argv: list[str]) -> None:
    """Names and paths must be UTF-8: recordings, results and the viewer store them as UTF-8 text."""
    for name, value in vars(args).items():
        for text in value if isinstance(value, (list, tuple)) else [value]:
            if isinstance(text, (str, Path)):
                try:
                    str(text).encode("utf-8")
                except UnicodeEncodeError:
                    flag = "--" + name.replace("_", "-")
                    flag = flag if any(a.split("=")[0] == flag for a in argv) else name
                    shown = str(text).encode("utf-8", "surrogateescape").decode("ascii", "backslashreplace")
                    raise DuelError(f"{flag} {shown}: not valid UTF-8; name it in UTF-8") from None


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("duel")
    except PackageNotFoundError:
        return "(not installed)"


def build_parser() -> argparse.ArgumentParser:
    common = argparse.ArgumentParser(add_help=False)
    # SUPPRESS: a subcommand's default must not undo a --debug given before it.
    common.add_argument(
        "--threads",
        type=int,
        default=argparse.SUPPRESS,
        metavar="N",
        help="threads for numba and torch in this process (default: DUEL_THREADS or 1; "
        "more pays only on cores nothing else uses)",
    )
    common.add_argument(
        "--debug", action="store_true", default=argparse.SUPPRESS, help="show tracebacks instead of one-line errors"
    )
    parser = argparse.ArgumentParser(prog="duel", description="One-on-one UAV pursuit-evasion in 3D.", parents=[common])
    parser.add_argument("--version", action="version", version=f"duel {_version()}")
    sub = parser.add_subparsers(dest="command", required=True)

    def game_args(p: argparse.ArgumentParser) -> None:
        p.add_argument(
            "--red", required=True, help="red agent: NAME, module:attr or file.py:attr, optionally NAME[key=value,...]"
        )
        p.add_argument("--blue", required=True, help="blue agent, as --red")
        p.add_argument("--scenario", default="training", help="scenario name or .toml path (default: training)")
        p.add_argument("--seed", type=int, default=0, help="seed (default: 0)")
        p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
        p.add_argument(
            "--time-limit",
            type=float,
            default=1.0,
            help="seconds a decision may take; a side "
            "slower than that forfeits, an error here (default: 1, as in tournaments)",
        )

    run = sub.add_parser("run", parents=[common], help="play one game")
    game_args(run)
    run.add_argument(
        "--out", type=Path, help="write the game as a Rerun recording (.rrd) or as Tacview ACMI text (.acmi)"
    )
    run.set_defaults(func=cmd_run)

    export = sub.add_parser("export", parents=[common], help="a recorded game (.rrd) as Tacview ACMI 2.2 text (.acmi)")
    export.add_argument("recording", type=Path)
    export.add_argument("out", type=Path, help="the .acmi file to write")
    export.set_defaults(func=cmd_export)

    replay = sub.add_parser("replay", parents=[common], help="open a recording in the Rerun viewer")
    replay.add_argument("path", type=Path)
    replay.add_argument("--web", action="store_true", help="serve the web viewer on 127.0.0.1 instead")
    replay.add_argument(
        "--port",
        type=int,
        help="the viewer's port (with --web: the web page's, and the data's is the next one; default: 9090 and 9876)",
    )
    replay.set_defaults(func=cmd_replay)

    ev = sub.add_parser("eval", parents=[common], help="red's success rate over many seeded games")
    game_args(ev)
    ev.add_argument("--episodes", type=int, default=100)
    ev.add_argument("--workers", type=int, default=1, help="worker processes (default: 1)")
    ev.add_argument(
        "--batch",
        type=int,
        default=0,
        help="play this many games at once in one process "
        "(the same games; fastest for agents with act_batch; default: 0, one by one)",
    )
    ev.add_argument(
        "--plot",
        type=Path,
        help="also draw how the games ended, per scenario, as OUT.png or OUT.svg "
        "(--scenario may name several, comma-separated)",
    )
    ev.set_defaults(func=cmd_eval)

    tour = sub.add_parser("tournament", parents=[common], help="colour-swapped round robin between plug-ins")
    tour.add_argument(
        "--agents",
        required=True,
        type=split_agents,
        help="comma-separated agent specs (at least two), e.g. pursuit,scripted,evade",
    )
    tour.add_argument("--gauntlet", help="an agent that plays each of --agents, which do not play each other")
    tour.add_argument(
        "--scenarios",
        default="training,active_capture,pursued",
        type=split_agents,
        help="comma-separated scenarios (default: the paper's three)",
    )
    tour.add_argument(
        "--games",
        type=int,
        default=10,
        help="seeded starts per pair and scenario, each played twice with the colours swapped (default: 10)",
    )
    tour.add_argument("--seed", type=int, default=0)
    tour.add_argument("--workers", type=int, default=1, help="worker processes (default: 1)")
    tour.add_argument("--out", type=Path, required=True, help="folder for results.jsonl and standings.json")
    tour.add_argument("--time-limit", type=float, default=1.0, help="seconds a decision may take (default: 1)")
    tour.add_argument("--record", action="store_true", help="also write each game's .rrd under OUT/games")
    tour.add_argument(
        "--json",
        action="store_true",
        help="end with one JSON object on stdout: the games, the standings and the highlight's recording",
    )
    tour.add_argument(
        "--highlight",
        nargs="?",
        const=True,
        default=None,
        metavar="AGENT",
        help="record the game most worth watching (the longest capture by the lower-rated side) as "
        "OUT/highlight.rrd; with AGENT, the one most worth watching among that agent's games",
    )
    tour.add_argument(
        "--restart",
        action="store_true",
        help="OUT holds games of another tournament, or "
        "of agents that changed since: set them aside in OUT/replaced-<time>/ and play afresh",
    )
    tour.add_argument("--backend", default="local", help="local (default) or ray")
    tour.add_argument("--address", help="Ray cluster address (default: start a local Ray)")
    tour.set_defaults(func=cmd_tournament)

    match = sub.add_parser("match", parents=[common], help="two agents, colour-swapped pairs until the SPRT decides")
    match.add_argument("a", help="the first agent (its Elo is reported against the second)")
    match.add_argument("b", help="the second agent")
    match.add_argument("--scenario", default="training", help="scenario name or .toml path (default: training)")
    match.add_argument(
        "--sprt",
        default="elo0=0,elo1=20,alpha=0.05,beta=0.05",
        help="the test: elo0=,elo1=,alpha=,beta=[,model=normalized|logistic] "
        "(default: elo0=0,elo1=20,alpha=0.05,beta=0.05)",
    )
    match.add_argument("--max-games", type=int, default=1000, help="stop here if undecided (default: 1000)")
    match.add_argument("--seed", type=int, default=0)
    match.add_argument("--workers", type=int, default=1)
    match.add_argument("--time-limit", type=float, default=1.0, help="seconds a decision may take (default: 1)")
    match.add_argument("--out", type=Path, required=True, help="folder for results.jsonl (resumed like a tournament)")
    match.add_argument(
        "--restart",
        action="store_true",
        help="OUT holds another match's games, or games of "
        "agents that changed since: set them aside in OUT/replaced-<time>/ and play afresh",
    )
    match.add_argument("--json", action="store_true", help="end with one JSON object on stdout")
    match.add_argument(
        "--plot",
        type=Path,
        help="also draw the LLR path between its bounds and the Elo estimate over the games as OUT.png or OUT.svg",
    )
    match.set_defaults(func=cmd_match)

    stand = sub.add_parser("standings", parents=[common], help="print a tournament's standings")
    stand.add_argument("out", type=Path, help="the tournament's folder")
    stand.add_argument("--markdown", action="store_true", help="as Markdown tables")
    stand.add_argument("--json", action="store_true", help="one JSON object on stdout: the games and the standings")
    stand.add_argument(
        "--plot", type=Path, help="also draw the Elo ratings and the head-to-head scores as OUT.png or OUT.svg"
    )
    stand.set_defaults(func=cmd_standings)

    sub.add_parser("agents", parents=[common], help="list the registered agents").set_defaults(func=cmd_agents)
    check = sub.add_parser(
        "check",
        parents=[common],
        help="play an agent against each shipped opponent and "
        "report shape, range, speed, determinism and batch problems before it enters anything",
    )
    check.add_argument("agent", help="the agent: NAME, module:attr, file.py:attr, a folder, optionally [key=value,...]")
    check.add_argument("--games", type=int, default=2, help="seeds per opponent and colour (default: 2)")
    check.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    check.set_defaults(func=cmd_check)
    sub.add_parser("scenarios", parents=[common], help="list the scenarios").set_defaults(func=cmd_scenarios)
    # Commands of installed packages (training lives in agents/), as plug-ins like the agents.
    for entry in entry_points(group="duel.commands"):
        entry.load()(sub, common)
    return parser


def _check_out_folder(out: Path) -> None:
    """Before a game is played: the folders ``out`` needs can be made (its nearest existing one is a folder)."""
    above = out.parent
    while not above.exists() and above != above.parent:
        above = above.parent
    if not above.is_dir():
        raise DuelError(f"--out {out}: {above} is a file, not a folder")


def cmd_run(args) -> int:
    from duel import plugins
    from duel.arena.play import GameResult
    from duel.arena.pool import Game, play_local
    from duel.sim.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    if args.out is not None:
        _check_out_folder(args.out)
    red, blue = (str(plugins.parse_spec(spec)) for spec in (args.red, args.blue))
    # Played in a worker of the pool, as a tournament's games are: a plug-in deaf to the alarm is killed there,
    # and nothing a plug-in does (print, fork, close descriptors) reaches this process's output.
    game = Game(red, blue, args.scenario, args.seed, recording=None if args.out is None else str(args.out))
    (line,) = play_local([game], _time_limit(args), 1)
    if "fatal" in line:
        raise DuelError(line["fatal"])
    if line["outcome"] == "forfeit":
        raise DuelError(line["error"])
    result = GameResult(
        line["seed"], line["red"], line["blue"], scenario.name, line["outcome"], line["winner"], line["steps"]
    )
    summary = result.as_dict()
    if args.out is not None:
        summary["recording"] = str(args.out)
    if args.json:
        print(json.dumps(summary))
    else:
        print(_escaped(result.described))
        if args.out is not None and args.out.suffix != ".acmi":
            print(DEMO_HINT.format(path=args.out))
    return 0


def _time_limit(args) -> float:
    return bounds.time_limit(args.time_limit)


@contextlib.contextmanager
def _plugin_output_to_stderr(enabled: bool):
    """With ``--json``, stdout carries one JSON object and nothing else: whatever the plug-ins print (from
    Python or below it, in this process or in the workers it starts) goes to stderr."""
    if not enabled:
        yield
        return
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    try:
        with contextlib.redirect_stdout(sys.stderr):
            yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def cmd_export(args) -> int:
    from duel.io.acmi import check_output, export

    check_output(args.out, args.recording)  # before the suffix: a folder is told it is a folder
    if args.out.suffix != ".acmi":
        raise DuelError(f"{args.out}: name the ACMI file with .acmi")
    print(export(args.recording, args.out))
    return 0


def cmd_replay(args) -> int:
    from urllib.parse import quote

    from duel.io.record import check_recording

    path = check_recording(args.path)
    # Absolute: a recording named "-x" would be read by the viewer as an option.
    command = [sys.executable, "-m", "rerun_cli", str(Path(path).absolute()), "--bind", "127.0.0.1"]
    if args.web:
        web_port = args.port if args.port is not None else 9090
        ports = {"--web-viewer-port": web_port, "--port": 9876 if args.port is None else web_port + 1}
        command.append("--serve-web")
    else:
        if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            raise DuelError(f"no display to open the viewer on (DISPLAY is unset); use: duel replay {path} --web")
        ports = {"--port": args.port} if args.port is not None else {}
    for flag, port in ports.items():
        _check_port_free(port)
        command += [flag, str(port)]
    if args.web:
        web, grpc = ports["--web-viewer-port"], ports["--port"]
        source = quote(f"rerun+http://127.0.0.1:{grpc}/proxy", safe="")
        print(
            f"the viewer: http://127.0.0.1:{web}/?url={source}  (Ctrl-C ends it)\n"
            f"from another machine: ssh -L {web}:127.0.0.1:{web} -L {grpc}:127.0.0.1:{grpc} THIS-HOST, "
            "then open the same address there",
            flush=True,
        )
    return _run_until_done(command)


def _check_port_free(port: int) -> None:
    import socket

    if not 0 < port < 65536:
        raise DuelError(f"--port {port}: not a port number (1 to 65535)")
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        try:
            probe.bind(("127.0.0.1", port))
        except OSError:
            raise DuelError(
                f"port {port} on 127.0.0.1 is in use (another viewer?); pass --port with a free one"
            ) from None


def _run_until_done(command: list[str]) -> int:
    """Run the viewer as part of this command: Ctrl-C or SIGTERM here ends it too (no orphaned server)."""
    import signal

    # Its own process group: the wrapper (python -m rerun_cli) and the viewer it starts end together.
    viewer = subprocess.Popen(command, start_new_session=True)
    try:
        return viewer.wait()  # SIGTERM, like Ctrl-C, raises here (main's catch_termination)
    except KeyboardInterrupt:
        return 130
    finally:
        for ending in (signal.SIGTERM, signal.SIGKILL):
            try:
                os.killpg(viewer.pid, ending)
            except ProcessLookupError:
                break
            try:
                viewer.wait(timeout=5)
                break
            except subprocess.TimeoutExpired:
                continue


def cmd_eval(args) -> int:
    from duel import plugins
    from duel.arena.evaluate import evaluate
    from duel.arena.pool import loaded_fingerprint
    from duel.sim.scenario import load_scenario

    bounds.games(args.episodes, "--episodes")
    bounds.workers(args.workers)
    bounds.games(args.batch, "--batch", least=0, most=bounds.MAX_BATCH)
    red, blue = plugins.parse_spec(args.red), plugins.parse_spec(args.blue)
    scenarios = split_agents(args.scenario)
    for scenario in scenarios:  # a bad scenario fails here, before any game
        load_scenario(scenario)
    if args.plot is not None:
        from duel.io.plots import check_plot_path

        check_plot_path(args.plot)
    time_limit = _time_limit(args)
    results = []
    for scenario in scenarios:
        progress = _GameProgress(args.episodes, f"{red} vs {blue}" + (f" on {scenario}" if len(scenarios) > 1 else ""))
        try:
            with _plugin_output_to_stderr(args.json):
                for spec in (red, blue):  # a bad plug-in is one line here, before any game starts
                    loaded_fingerprint(str(spec))
                results.append(
                    evaluate(
                        red,
                        blue,
                        scenario,
                        args.episodes,
                        args.seed,
                        args.workers,
                        progress=progress,
                        batch=args.batch,
                        time_limit_s=time_limit,
                    )
                )
        finally:
            progress.close()
    if args.plot is not None:
        from duel.io.plots import evaluation_plot

        evaluation_plot([r.as_dict() for r in results], args.plot)
    if args.json:
        dicts = [r.as_dict() for r in results]
        print(json.dumps(dicts[0] if len(dicts) == 1 else {"evaluations": dicts}))
        return 0
    for result in results:
        low, high = result.ci95
        print(
            _escaped(
                f"{result.red} (red) vs {result.blue} (blue) on {result.scenario}, {result.episodes} games, "
                f"seed {args.seed}"
            )
        )
        print(
            f"red success rate {result.success_rate:.1%}  (95% CI {low:.1%}-{high:.1%}), "
            f"mean length {result.mean_steps:.0f} steps"
        )
        for outcome, count in result.outcomes.items():
            print(_escaped(f"  {outcome:<15} {count}"))
    if args.plot is not None:
        print(f"plot: {args.plot}")
    return 0


def cmd_tournament(args) -> int:
    from duel import plugins
    from duel.arena.tournament import Tournament, run

    agents = tuple(args.agents)
    if args.gauntlet is not None:
        canonical = {str(plugins.parse_spec(plugins.split_name(agent)[1])) for agent in agents}
        if str(plugins.parse_spec(plugins.split_name(args.gauntlet, "--gauntlet")[1])) in canonical:
            raise DuelError(
                f"--gauntlet {args.gauntlet}: also in --agents; a gauntlet plays it against the others, never itself"
            )
        agents = (args.gauntlet, *agents)
    tournament = Tournament(agents, tuple(args.scenarios), args.games, args.seed, args.time_limit, args.gauntlet)
    among = None if args.highlight in (None, True) else args.highlight  # --highlight AGENT: among its games
    if among is not None and among not in tournament.agents:
        raise DuelError(f"--highlight {among}: not among the agents ({', '.join(tournament.agents)})")
    report = _TournamentProgress(len(tournament.schedule()))
    try:
        with _plugin_output_to_stderr(args.json):  # run() loads every agent here before the games
            results = run(
                tournament,
                args.out,
                args.workers,
                args.backend,
                args.address,
                args.record,
                report,
                starting=report.start,
                restart=args.restart,
            )
    finally:
        report.close()
    from duel.arena.standings import format_table, read_standings
    from duel.io.read import printable

    standing = read_standings(args.out)  # run() wrote them
    text, table = f"{len(results)} games\n" + format_table(standing, results), [s.as_dict() for s in standing]
    summary = {"games": len(results), "standings": table, "highlight": None}
    if not args.json:
        print(text)
    if args.highlight:
        from duel.arena.tournament import highlight, record_game

        game = highlight(
            [r for r in results if among in (None, r["red"], r["blue"])], {s["agent"]: s["elo"] for s in table}
        )
        if game is not None:
            path = record_game(game, args.out / "highlight.rrd", tournament.spec, tournament.time_limit_s)
            summary["highlight"] = {**game, "recording": str(path)}
            if not args.json:
                said = printable(  # the names and ending as results.jsonl holds them
                    f"{game['red']} (red) vs {game['blue']} (blue) on {game['scenario']}, seed {game['seed']}: "
                    f"{game['winner'] or 'nobody'} wins by {game['outcome']} after {game['steps']} steps"
                )
                print(f"\nworth watching: {said}")
                print(DEMO_HINT.format(path=path))
    if args.json:
        print(json.dumps(summary))
    return 0


def cmd_match(args) -> int:
    from duel.arena.match import play_match
    from duel.arena.paired import SPRT
    from duel.io.read import printable
    from duel.plugins import parse_spec, split_name
    from duel.sim.scenario import load_scenario

    # As the results and tables name them: the short name, else the spec as the tournament spells it.
    a, b = (split_name(agent, "agent")[0] or str(parse_spec(agent)) for agent in (args.a, args.b))
    sprt = SPRT.parse(args.sprt)
    lower, upper = sprt.bounds
    load_scenario(args.scenario)
    if args.plot is not None:
        from duel.io.plots import check_plot_path

        check_plot_path(args.plot)

    def show(state) -> None:
        pairs = state.stats["pairs"]
        if state.decision != "inconclusive" or (pairs and pairs % 10 == 0 and state.games % 2 == 0):
            print(
                f"match: {state.games} games, LLR {state.llr:+.2f} ({lower:.2f}, {upper:.2f}), "
                f"{_elo_text(state.stats)}",
                file=sys.stderr,
                flush=True,
            )

    with _plugin_output_to_stderr(args.json):
        state = play_match(
            args.a,
            args.b,
            args.scenario,
            sprt,
            args.max_games,
            args.out,
            args.seed,
            args.workers,
            _time_limit(args),
            report=show,
            restart=args.restart,
        )
    verdict = {
        "H1": f"H1 accepted: {a} is ahead by elo1 = {sprt.elo1:g} {sprt.unit} or more",
        "H0": f"H0 accepted: {a} is not ahead by more than elo0 = {sprt.elo0:g} {sprt.unit}",
        "inconclusive": f"inconclusive after {state.games} games (--max-games {args.max_games})",
    }[state.decision]
    if args.json:
        print(
            json.dumps(
                {
                    "sprt": state.decision,
                    "games": state.games,
                    "llr": state.llr,
                    "bounds": [lower, upper],
                    "hypotheses": {"elo0": sprt.elo0, "elo1": sprt.elo1, "unit": sprt.unit},
                    **state.stats,
                }
            )
        )
    else:
        print(
            printable(
                f"{a} vs {b} on {args.scenario} (SPRT {sprt.describe()}): {verdict}; {state.games} games, "
                f"LLR {state.llr:+.2f} ({lower:.2f}, {upper:.2f}), {_elo_text(state.stats)}, "
                f"pentanomial {state.stats['pentanomial']}"
            )
        )
    if args.plot is not None:
        from duel.arena.match import history
        from duel.arena.standings import read_results
        from duel.io.plots import match_plot

        match_plot(
            history(read_results(args.out, report=False), a, b, args.scenario, sprt),
            args.plot,
            f"{a} vs {b} on {args.scenario}: {verdict}",
        )
        if not args.json:
            print(f"plot: {args.plot}")
    return 0


def _elo_text(stats: dict) -> str:
    """The pair model's estimate with its unit (logistic Elo; normalized Elo, the SPRT's default unit, beside
    it); a sweep as its one-sided bound."""
    from duel.arena.paired import elo_text

    if not stats["pairs"]:
        return "Elo undefined (no complete pair yet)"
    nelo = "" if stats["sweep"] else f", {stats['nelo']:+.0f} normalized Elo"
    return f"Elo {elo_text(stats)} (logistic){nelo}, LOS {stats['los']:.1%}"


def cmd_standings(args) -> int:
    from duel.arena.standings import CONFIG, read_config, read_games

    if args.plot is not None:
        from duel.io.plots import check_plot_path

        check_plot_path(args.plot)
    results = read_games(args.out)  # arrays, not a dict a line: a million lines fit in memory and seconds
    agents = read_config(args.out)["agents"] if os.path.lexists(args.out / CONFIG) else None  # odd files: one line
    if not results:
        raise DuelError(f"{args.out}: no games played yet")
    text, table = _write_standings(args.out, agents, results, args.markdown, required=False)
    if args.plot is not None:
        from duel.arena.standings import win_matrix
        from duel.io.plots import standings_plot

        wins = win_matrix(results, [row["agent"] for row in table])
        standings_plot(table, wins, wins + wins.T, args.plot, f"{args.out}: {len(results)} games")
    print(json.dumps({"games": len(results), "standings": table}) if args.json else text)
    if args.plot is not None and not args.json:
        print(f"plot: {args.plot}")
    return 0


def _write_standings(
    out: Path, agents, results: list[dict], markdown: bool = False, required: bool = True
) -> tuple[str, list[dict]]:
    """The standings as a table to print and as the rows of ``out/standings.json``, which is written too
    (where ``out`` is read-only and the file is not ``required``, the table is only printed)."""
    from duel.arena.standings import field, format_table, save_standings, standings

    try:
        table = save_standings(out, agents, results)
    except OSError as err:
        if required:
            raise DuelError(f"{out}: cannot write standings.json ({err.strerror})") from None
        print(f"duel: {out}: standings.json not written ({err.strerror})", file=sys.stderr)
        table = standings(results, field(results, agents))
    return f"{len(results)} games\n" + format_table(table, results, markdown), [s.as_dict() for s in table]


class _GameProgress:
    """A live bar on a terminal; a plain line per tenth of the games otherwise (a log, a pipe, CI)."""

    def __init__(self, total: int, what: str):
        self.total, self.what, self.done, self.started = total, what, 0, time.perf_counter()
        self.bar = None
        if sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="game", desc=what, file=sys.stderr)

    def __call__(self, _result) -> None:
        self.done += 1
        if self.bar is not None:
            self.bar.update()
        elif self.done == self.total or self.done % max(1, self.total // 10) == 0:
            rate = self.done / max(time.perf_counter() - self.started, 1e-9)
            print(
                f"eval: {self.done}/{self.total} games, {rate:.1f} games/s ({self.what})", file=sys.stderr, flush=True
            )

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


class _TournamentProgress:
    """A live bar on a terminal (games, games/s, leader); a plain line per tenth of the games otherwise."""

    def __init__(self, total: int):
        self.total, self.points, self.games = total, {}, {}
        self.started, self.played = time.perf_counter(), 0
        self.bar = None

    def start(self, already: int, total: int) -> None:
        """Before the first game: say what a resume keeps; the rate then counts the games played now."""
        if already:
            print(f"resuming: {already} of {total} games already played", file=sys.stderr, flush=True)
        if sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=already, unit="game", desc="tournament", file=sys.stderr)
        self.started = time.perf_counter()

    def __call__(self, line: dict, done: int, total: int) -> None:
        from duel.arena.standings import points  # as every command's modules: loaded when used (start-up)

        self.played += 1
        for side in ("red", "blue"):
            agent = line[side]
            self.points[agent] = self.points.get(agent, 0.0) + points(line["winner"], side)
            self.games[agent] = self.games.get(agent, 0) + 1
        leader = max(self.points, key=lambda a: self.points[a] / self.games[a])
        lead = f"{leader} {self.points[leader] / self.games[leader]:.0%}"
        rate = self.played / max(time.perf_counter() - self.started, 1e-9)
        if self.bar is not None:
            self.bar.n = done
            self.bar.set_postfix_str(f"{rate:.1f} games/s, leader {lead}")
        elif done == total or done % max(1, total // 10) == 0:
            print(f"tournament: {done}/{total} games, {rate:.1f} games/s, leader {lead}", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def cmd_agents(args) -> int:
    from duel import plugins

    names = plugins.registered()
    width = max(map(len, names))
    for name in sorted(names):
        doc, params = plugins.about(name, names)
        print(f"{name:<{width}}  {doc}" + (f"  [{params}]" if params else ""))
    return 0


def cmd_check(args) -> int:
    from duel.arena.check import check, text

    bounds.games(args.games, "--games", most=20)
    report = check(args.agent, args.games)  # in a worker, whose plug-in's output goes to stderr
    if args.json:
        print(
            json.dumps(
                {
                    "agent": report.agent,
                    "games": report.games,
                    "problems": report.problems,
                    "decision_s": {
                        "median": float(sorted(report.decision_s)[len(report.decision_s) // 2]),
                        "max": max(report.decision_s),
                    }
                    if report.decision_s
                    else None,
                }
            )
        )
    else:
        print(_escaped(text(report)))
    return 1 if report.problems else 0


def cmd_scenarios(args) -> int:
    from duel.sim import scenarios  # the files' own descriptions: checking them would need numba, playing one does

    for name in scenarios.names():
        print(f"{name:<16} {scenarios.description(name)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
