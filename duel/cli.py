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
    except (DuelError, OSError) as err:  # an OSError: a folder that cannot be written, a disk that is full...
        if getattr(args, "debug", False):
            raise
        text = str(err)
        if isinstance(err, OSError):
            text = (f"{err.filename}: " if err.filename else "") + f"{err.strerror or err}"
        print(f"duel: error: {_escaped(text)}", file=sys.stderr)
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
    """The parser of every command in :data:`COMMANDS`, then of the commands installed packages add."""
    common = argparse.ArgumentParser(add_help=False)
    _add(common, COMMON)
    parser = argparse.ArgumentParser(prog="duel", description="One-on-one UAV pursuit-evasion in 3D.", parents=[common])
    parser.add_argument("--version", action="version", version=f"duel {_version()}")
    sub = parser.add_subparsers(dest="command", required=True)
    for name, about, handler, *arguments in COMMANDS:
        _add(sub.add_parser(name, parents=[common], help=about), arguments).set_defaults(func=handler)
    # Commands of installed packages (training lives in agents/), as plug-ins like the agents.
    for entry in entry_points(group="duel.commands"):
        entry.load()(sub, common)
    return parser


def _add(parser: argparse.ArgumentParser, arguments) -> argparse.ArgumentParser:
    for flags, options in arguments:
        parser.add_argument(*flags, **options)
    return parser


def _arg(*flags: str, **options) -> tuple[tuple[str, ...], dict]:
    """One argument of a command, as ``add_argument`` takes it."""
    return flags, options


def _plot(what: str, more: str = "") -> tuple[tuple[str, ...], dict]:
    return _arg("--plot", type=Path, help=f"also draw {what} as OUT.png or OUT.svg{more}")


def _restart(held: str) -> tuple[tuple[str, ...], dict]:
    return _arg(
        "--restart",
        action="store_true",
        help=f"OUT holds {held} agents that changed since: set them aside in OUT/replaced-<time>/ and play afresh",
    )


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
    (line,) = play_local([game], bounds.time_limit(args.time_limit), 1)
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
            with contextlib.suppress(subprocess.TimeoutExpired):
                viewer.wait(timeout=5)
                break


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
    _check_plot(args.plot)
    time_limit = bounds.time_limit(args.time_limit)
    results = []
    for scenario in scenarios:
        progress = _GameProgress(args.episodes, f"{red} vs {blue}" + (f" on {scenario}" if len(scenarios) > 1 else ""))
        try:
            with _plugin_output_to_stderr(args.json):
                for spec in (red, blue):  # a bad plug-in is one line here, before any game starts
                    loaded_fingerprint(str(spec))
                games = (args.episodes, args.seed, args.workers, progress, args.batch, time_limit)
                results.append(evaluate(red, blue, scenario, *games))
        finally:
            progress.close()
    dicts = [r.as_dict() for r in results]
    if args.plot is not None:
        from duel.io.plots import evaluation_plot

        evaluation_plot(dicts, args.plot)
    if args.json:
        print(json.dumps(dicts[0] if len(dicts) == 1 else {"evaluations": dicts}))
        return 0
    for result in results:
        low, high = result.ci95
        game = f"{result.red} (red) vs {result.blue} (blue) on {result.scenario}, {result.episodes} games"
        print(_escaped(f"{game}, seed {args.seed}"))
        print(
            f"red success rate {result.success_rate:.1%}  (95% CI {low:.1%}-{high:.1%}), "
            f"mean length {result.mean_steps:.0f} steps"
        )
        for outcome, count in result.outcomes.items():
            print(_escaped(f"  {outcome:<15} {count}"))
    if args.plot is not None:
        print(f"plot: {args.plot}")
    return 0


def _check_plot(path: Path | None) -> None:
    """A ``--plot`` path refused before any game, not after them all."""
    if path is not None:
        from duel.io.plots import check_plot_path

        check_plot_path(path)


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
    report = _TournamentProgress()
    try:
        with _plugin_output_to_stderr(args.json):  # run() loads every agent here before the games
            where = (args.out, args.workers, args.backend, args.address, args.record, report)
            results = run(tournament, *where, starting=report.start, restart=args.restart)
    finally:
        report.close()
    from duel.arena.standings import format_table, read_standings
    from duel.io.read import printable

    standing = read_standings(args.out)  # run() wrote them
    table = [s.as_dict() for s in standing]
    summary = {"games": len(results), "standings": table, "highlight": None}
    if not args.json:
        print(f"{len(results)} games\n" + format_table(standing, results))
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
    load_scenario(args.scenario)
    _check_plot(args.plot)

    def show(state) -> None:
        pairs = state.stats["pairs"]
        if state.decision != "inconclusive" or (pairs and pairs % 10 == 0 and state.games % 2 == 0):
            print(f"match: {_match_line(state, sprt)}", file=sys.stderr, flush=True)

    with _plugin_output_to_stderr(args.json):
        games = (args.max_games, args.out, args.seed, args.workers, bounds.time_limit(args.time_limit))
        state = play_match(args.a, args.b, args.scenario, sprt, *games, report=show, restart=args.restart)
    verdict = {
        "H1": f"H1 accepted: {a} is ahead by elo1 = {sprt.elo1:g} {sprt.unit} or more",
        "H0": f"H0 accepted: {a} is not ahead by more than elo0 = {sprt.elo0:g} {sprt.unit}",
        "inconclusive": f"inconclusive after {state.games} games (--max-games {args.max_games})",
    }[state.decision]
    if args.json:
        hypotheses = {"elo0": sprt.elo0, "elo1": sprt.elo1, "unit": sprt.unit}
        about = {"sprt": state.decision, "games": state.games, "llr": state.llr, "bounds": list(sprt.bounds)}
        print(json.dumps({**about, "hypotheses": hypotheses, **state.stats}))
    else:
        said = f"{a} vs {b} on {args.scenario} (SPRT {sprt.describe()}): {verdict}; {_match_line(state, sprt)}"
        print(printable(f"{said}, pentanomial {state.stats['pentanomial']}"))
    if args.plot is not None:
        from duel.arena.match import history
        from duel.arena.standings import read_results
        from duel.io.plots import match_plot

        games = read_results(args.out, report=False)
        match_plot(history(games, a, b, args.scenario, sprt), args.plot, f"{a} vs {b} on {args.scenario}: {verdict}")
        if not args.json:
            print(f"plot: {args.plot}")
    return 0


def _match_line(state, sprt) -> str:
    """Where a match stands: its games, its LLR between the SPRT's bounds, and the pair model's Elo estimate with
    its unit (logistic Elo; normalized Elo, the SPRT's default unit, beside it; a sweep as its one-sided bound)."""
    from duel.arena.paired import elo_text

    lower, upper = sprt.bounds
    stats = state.stats
    if not stats["pairs"]:
        elo = "Elo undefined (no complete pair yet)"
    else:
        nelo = "" if stats["sweep"] else f", {stats['nelo']:+.0f} normalized Elo"
        elo = f"Elo {elo_text(stats)} (logistic){nelo}, LOS {stats['los']:.1%}"
    return f"{state.games} games, LLR {state.llr:+.2f} ({lower:.2f}, {upper:.2f}), {elo}"


def cmd_standings(args) -> int:
    from duel.arena.standings import CONFIG, field, format_table, read_config, read_games, save_standings, standings

    _check_plot(args.plot)
    results = read_games(args.out)  # arrays, not a dict a line: a million lines fit in memory and seconds
    agents = read_config(args.out)["agents"] if os.path.lexists(args.out / CONFIG) else None  # odd files: one line
    if not results:
        raise DuelError(f"{args.out}: no games played yet")
    try:
        standing = save_standings(args.out, agents, results)
    except OSError as err:  # a read-only folder: the table is printed all the same
        print(f"duel: {args.out}: standings.json not written ({err.strerror})", file=sys.stderr)
        standing = standings(results, field(results, agents))
    table = [s.as_dict() for s in standing]
    if args.plot is not None:
        from duel.arena.standings import win_matrix
        from duel.io.plots import standings_plot

        wins = win_matrix(results, [row["agent"] for row in table])
        standings_plot(table, wins, wins + wins.T, args.plot, f"{args.out}: {len(results)} games")
    if args.json:
        print(json.dumps({"games": len(results), "standings": table}))
    else:
        print(f"{len(results)} games\n" + format_table(standing, results, args.markdown))
        if args.plot is not None:
            print(f"plot: {args.plot}")
    return 0


class _Progress:
    """A live bar on a terminal; a plain line per tenth of the games otherwise (a log, a pipe, CI)."""

    bar = None

    def _open(self, total: int, what: str, already: int = 0) -> None:
        self.started = time.perf_counter()
        if sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=already, unit="game", desc=what, file=sys.stderr)

    def _rate(self, played: int) -> float:
        return played / max(time.perf_counter() - self.started, 1e-9)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


class _GameProgress(_Progress):
    def __init__(self, total: int, what: str):
        self.total, self.what, self.done = total, what, 0
        self._open(total, what)

    def __call__(self, _result) -> None:
        self.done += 1
        if self.bar is not None:
            self.bar.update()
        elif self.done == self.total or self.done % max(1, self.total // 10) == 0:
            rate = self._rate(self.done)
            print(
                f"eval: {self.done}/{self.total} games, {rate:.1f} games/s ({self.what})", file=sys.stderr, flush=True
            )


class _TournamentProgress(_Progress):
    """With the games and the rate, the leader so far."""

    def __init__(self):
        self.points, self.games, self.played = {}, {}, 0
        self.started = time.perf_counter()

    def start(self, already: int, total: int) -> None:
        """Before the first game: say what a resume keeps; the rate then counts the games played now."""
        if already:
            print(f"resuming: {already} of {total} games already played", file=sys.stderr, flush=True)
        self._open(total, "tournament", already)

    def __call__(self, line: dict, done: int, total: int) -> None:
        from duel.arena.standings import points  # as every command's modules: loaded when used (start-up)

        self.played += 1
        for side in ("red", "blue"):
            agent = line[side]
            self.points[agent] = self.points.get(agent, 0.0) + points(line["winner"], side)
            self.games[agent] = self.games.get(agent, 0) + 1
        leader = max(self.points, key=lambda a: self.points[a] / self.games[a])
        lead = f"{leader} {self.points[leader] / self.games[leader]:.0%}"
        rate = self._rate(self.played)
        if self.bar is not None:
            self.bar.n = done
            self.bar.set_postfix_str(f"{rate:.1f} games/s, leader {lead}")
        elif done == total or done % max(1, total // 10) == 0:
            print(f"tournament: {done}/{total} games, {rate:.1f} games/s, leader {lead}", file=sys.stderr, flush=True)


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
        times = sorted(report.decision_s)
        decision_s = {"median": float(times[len(times) // 2]), "max": max(times)} if times else None
        about = {"agent": report.agent, "games": report.games, "problems": report.problems}
        print(json.dumps({**about, "decision_s": decision_s}))
    else:
        print(_escaped(text(report)))
    return 1 if report.problems else 0


def cmd_scenarios(args) -> int:
    from duel.sim import scenarios  # the files' own descriptions: checking them would need numba, playing one does

    for name in scenarios.names():
        print(f"{name:<16} {scenarios.description(name)}")
    return 0


# SUPPRESS: a subcommand's default must not undo a --debug given before it.
COMMON = (
    _arg(
        "--threads",
        type=int,
        default=argparse.SUPPRESS,
        metavar="N",
        help="threads for numba and torch in this process (default: DUEL_THREADS or 1; "
        "more pays only on cores nothing else uses)",
    ),
    _arg("--debug", action="store_true", default=argparse.SUPPRESS, help="show tracebacks instead of one-line errors"),
)
_SCENARIO = _arg("--scenario", default="training", help="scenario name or .toml path (default: training)")
_SEED = _arg("--seed", type=int, default=0)
_WORKERS = _arg("--workers", type=int, default=1, help="worker processes (default: 1)")
_DECISION = _arg("--time-limit", type=float, default=1.0, help="seconds a decision may take (default: 1)")
_JSON = _arg("--json", action="store_true", help="print one JSON object on stdout")
_GAME = (
    _arg("--red", required=True, help="red agent: NAME, module:attr or file.py:attr, optionally NAME[key=value,...]"),
    _arg("--blue", required=True, help="blue agent, as --red"),
    _SCENARIO,
    _arg("--seed", type=int, default=0, help="seed (default: 0)"),
    _JSON,
    _arg(
        "--time-limit",
        type=float,
        default=1.0,
        help="seconds a decision may take; a side "
        "slower than that forfeits, an error here (default: 1, as in tournaments)",
    ),
)
COMMANDS = (
    (
        "run",
        "play one game",
        cmd_run,
        *_GAME,
        _arg("--out", type=Path, help="write the game as a Rerun recording (.rrd) or as Tacview ACMI text (.acmi)"),
    ),
    (
        "export",
        "a recorded game (.rrd) as Tacview ACMI 2.2 text (.acmi)",
        cmd_export,
        _arg("recording", type=Path),
        _arg("out", type=Path, help="the .acmi file to write"),
    ),
    (
        "replay",
        "open a recording in the Rerun viewer",
        cmd_replay,
        _arg("path", type=Path),
        _arg("--web", action="store_true", help="serve the web viewer on 127.0.0.1 instead"),
        _arg(
            "--port",
            type=int,
            help="the viewer's port (with --web: the web page's, and the data's is the next one; "
            "default: 9090 and 9876)",
        ),
    ),
    (
        "eval",
        "red's success rate over many seeded games",
        cmd_eval,
        *_GAME,
        _arg("--episodes", type=int, default=100),
        _WORKERS,
        _arg(
            "--batch",
            type=int,
            default=0,
            help="play this many games at once in one process "
            "(the same games; fastest for agents with act_batch; default: 0, one by one)",
        ),
        _plot("how the games ended, per scenario,", " (--scenario may name several, comma-separated)"),
    ),
    (
        "tournament",
        "colour-swapped round robin between plug-ins",
        cmd_tournament,
        _arg(
            "--agents",
            required=True,
            type=split_agents,
            help="comma-separated agent specs (at least two), e.g. pursuit,scripted,evade",
        ),
        _arg("--gauntlet", help="an agent that plays each of --agents, which do not play each other"),
        _arg(
            "--scenarios",
            default="training,active_capture,pursued",
            type=split_agents,
            help="comma-separated scenarios (default: the paper's three)",
        ),
        _arg(
            "--games",
            type=int,
            default=10,
            help="seeded starts per pair and scenario, each played twice with the colours swapped (default: 10)",
        ),
        _SEED,
        _WORKERS,
        _arg("--out", type=Path, required=True, help="folder for results.jsonl and standings.json"),
        _DECISION,
        _arg("--record", action="store_true", help="also write each game's .rrd under OUT/games"),
        _arg(
            "--json",
            action="store_true",
            help="end with one JSON object on stdout: the games, the standings and the highlight's recording",
        ),
        _arg(
            "--highlight",
            nargs="?",
            const=True,
            default=None,
            metavar="AGENT",
            help="record the game most worth watching (the longest capture by the lower-rated side) as "
            "OUT/highlight.rrd; with AGENT, the one most worth watching among that agent's games",
        ),
        _restart("games of another tournament, or of"),
        _arg("--backend", default="local", help="local (default) or ray"),
        _arg("--address", help="Ray cluster address (default: start a local Ray)"),
    ),
    (
        "match",
        "two agents, colour-swapped pairs until the SPRT decides",
        cmd_match,
        _arg("a", help="the first agent (its Elo is reported against the second)"),
        _arg("b", help="the second agent"),
        _SCENARIO,
        _arg(
            "--sprt",
            default="elo0=0,elo1=20,alpha=0.05,beta=0.05",
            help="the test: elo0=,elo1=,alpha=,beta=[,model=normalized|logistic] "
            "(default: elo0=0,elo1=20,alpha=0.05,beta=0.05)",
        ),
        _arg("--max-games", type=int, default=1000, help="stop here if undecided (default: 1000)"),
        _SEED,
        _arg("--workers", type=int, default=1),
        _DECISION,
        _arg("--out", type=Path, required=True, help="folder for results.jsonl (resumed like a tournament)"),
        _restart("another match's games, or games of"),
        _arg("--json", action="store_true", help="end with one JSON object on stdout"),
        _plot("the LLR path between its bounds and the Elo estimate over the games"),
    ),
    (
        "standings",
        "print a tournament's standings",
        cmd_standings,
        _arg("out", type=Path, help="the tournament's folder"),
        _arg("--markdown", action="store_true", help="as Markdown tables"),
        _arg("--json", action="store_true", help="one JSON object on stdout: the games and the standings"),
        _plot("the Elo ratings and the head-to-head scores"),
    ),
    ("agents", "list the registered agents", cmd_agents),
    (
        "check",
        "play an agent against each shipped opponent and "
        "report shape, range, speed, determinism and batch problems before it enters anything",
        cmd_check,
        _arg("agent", help="the agent: NAME, module:attr, file.py:attr, a folder, optionally [key=value,...]"),
        _arg("--games", type=int, default=2, help="seeds per opponent and colour (default: 2)"),
        _JSON,
    ),
    ("scenarios", "list the scenarios", cmd_scenarios),
)
"""Every command of ``duel``: its name, its help, its handler, then its arguments, as ``--help`` lists them."""


if __name__ == "__main__":
    sys.exit(main())
