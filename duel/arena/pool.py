"""The worker pool: refereed games in worker processes (or Ray tasks), each result a results line.

Under :mod:`duel.arena.play` (one game, its referee) and above nothing but it: the tournament, evaluations,
``duel run``, ``duel check`` (:func:`call_watched`) and the league's payoff table hand their games here,
so that a plug-in is only ever called where it can be killed. A worker that dies or hangs forfeits its
game for the side it was being called for and is replaced; a game with no side to blame is played again
once, then stops the run.

What a worker's plug-ins do cannot change what is counted: a worker runs in a process group of its own,
killed whole (what a plug-in forks and leaves running goes with it); it sends its plug-ins' stdout to
stderr (stdout is duel's: ``--json``); it answers in JSON, so nothing it sends is unpickled here; and an
answer is taken only for the game its worker was given, once (a copy a plug-in forked ends before it can
answer: :class:`~duel.arena.play.Watch`).
"""

from __future__ import annotations

import json
import multiprocessing
import os
import signal
import sys
import time
from collections import deque
from collections.abc import Iterator
from contextlib import suppress
from dataclasses import dataclass, field
from multiprocessing.connection import wait
from pathlib import Path
from types import SimpleNamespace

from duel import bounds
from duel.arena.fingerprint import agent_fingerprint, file_sha256, scenario_fingerprint, short
from duel.arena.play import (
    HANG_GRACE_S,
    PIPE_CUT,
    TIMED_CALLS,
    Forfeit,
    GameResult,
    Referee,
    Watch,
    game_name,
    other_side,
    play_game,
)
from duel.arena.standings import is_result
from duel.errors import DuelError, PluginError
from duel.io.read import FileFault, Kind, parse_json
from duel.plugins import describe_fault
from duel.sim.core import SIDES
from duel.sim.scenario import load_scenario
from duel.threads import set_threads

RESET_LIMIT_S = 120.0
"""A worker whose side has been in an untimed call (:data:`~duel.arena.play.UNTIMED_CALLS`: it may load a
checkpoint) this long is killed."""
MAX_ERROR_CHARS = 1000
"""The most of a plug-in's error text a results line carries: the results reader skips a line over 64 KiB,
and a game whose line is skipped is lost (and played again on every resume)."""
ANSWER = Kind("worker's answer", 64 << 20)
"""What a worker's answer may hold (a results line is a few hundred bytes, a check's report a few MB)."""


@dataclass(frozen=True)
class Game:
    """One scheduled game; its key names it in the results file."""

    red: str
    blue: str
    scenario: str
    seed: int
    red_spec: str | None = field(default=None, compare=False)
    """What red is loaded from, where ``red`` is a short name (else ``red`` itself)."""
    blue_spec: str | None = field(default=None, compare=False)
    recording: str | None = field(default=None, compare=False)
    """Where this game's recording goes (``duel run --out``: ``.rrd``, or ``.acmi`` for Tacview), written only
    if the game is played out, so that a run that ends in an error leaves no file; without it, a file named
    by the game in the pool's ``record_dir``, if it has one."""

    @property
    def key(self) -> tuple:
        return (self.red, self.blue, self.scenario, self.seed)

    def named(self) -> dict:
        """The game as its results line names it."""
        return {"red": self.red, "blue": self.blue, "scenario": self.scenario, "seed": self.seed}


def play_refereed(game: Game, time_limit_s: float, record_dir: Path | None = None, watch: Watch | None = None) -> dict:
    """One game under a :class:`~duel.arena.play.Referee`; its results line (and its recording).

    Run in a worker (a local process, watched, or a Ray task), so on one thread: a second would wait on a
    core another worker holds."""
    set_threads(1)
    referee = Referee(time_limit_s, watch)
    try:
        result = play_game(
            game.red_spec or game.red,
            game.blue_spec or game.blue,
            game.scenario,
            game.seed,
            record=record_dir is not None or game.recording is not None,
            referee=referee,
        )
    except DuelError as err:  # outside any side's decision (a scenario or checkpoint gone mid-run): no result
        return {**game.named(), "fatal": capped(str(err))}
    line = {**result.as_dict(), **game.named()}  # the schedule's spelling, whatever the game calls itself
    if result.players is not None:
        try:
            with referee:
                loaded = [referee.files(player) for player in result.players]
        except Forfeit as forfeit:
            if line["outcome"] != "forfeit":  # a forfeit in the game stands: it came first
                line.update(outcome="forfeit", winner=other_side(forfeit.side), error=str(forfeit))
        else:
            # What this game's agents loaded, here, now: a checkpoint retrained during the run is caught by its
            # games. The files as the referee read them: the fingerprint then touches no plug-in code.
            fingerprints = {}
            for side, name, spec, files in zip(SIDES, (game.red, game.blue), (game.red_spec, game.blue_spec), loaded):
                try:
                    fingerprints[side] = short(
                        agent_fingerprint(spec or name, None if files is None else SimpleNamespace(files=files))
                    )
                except OSError as err:  # a file the side named that cannot be read (/proc/self/mem): its fault
                    if line["outcome"] != "forfeit":
                        line.update(
                            outcome="forfeit", winner=other_side(side), error=f"{name} ({side}): {_unread(err, files)}"
                        )
                    break
            else:
                line["fingerprints"] = {**fingerprints, "scenario": short(scenario_fingerprint(game.scenario))}
    if result.trace is not None:  # a forfeit in reset leaves nothing to show
        if game.recording is not None:
            if line["outcome"] != "forfeit":
                line["recording"] = str(write_game(result, game.scenario, Path(game.recording)))
        elif record_dir is not None:
            name = f"{_slug(game.red)}-vs-{_slug(game.blue)}-{_slug(game.scenario)}-{game.seed}.rrd"
            line["recording"] = str(write_game(result, game.scenario, record_dir / name))
    if line.get("error") is not None:
        line["error"] = capped(line["error"])
    return line


def capped(text: str) -> str:
    """``text``, cut to :data:`MAX_ERROR_CHARS`."""
    return text if len(text) <= MAX_ERROR_CHARS else text[: MAX_ERROR_CHARS - 3] + "..."


def _unread(err: OSError, files: list[str] | None) -> str:
    name = err.filename
    if name is None:  # a read (not an open) failed, which names no file: find the one
        for path in files or ():
            try:
                file_sha256(path)
            except OSError:
                name = os.path.realpath(path)
                break
    return f"its files name {name} which cannot be read ({err.strerror or type(err).__name__})"


def _loaded(spec: str, watch: Watch | None = None) -> dict:
    """``spec`` loaded as a game's worker loads it, and its fingerprint (from the ``files`` it names, read as a
    call into it); or the one line saying why it cannot be."""
    # The untimed limit for all of it, ``files`` too: this check is no game, and a ``files`` that never
    # returns must be stopped long before the longest decision limit (an hour).
    referee = Referee(RESET_LIMIT_S, watch)
    try:
        with referee:
            player = referee.build(spec, SIDES[0])
            files = referee.files(player)
        return {"fingerprint": agent_fingerprint(spec, None if files is None else SimpleNamespace(files=files))}
    except (Forfeit, DuelError) as err:
        return {"error": capped(str(err))}
    except OSError as err:
        return {"error": f"{spec}: {_unread(err, files)}"}


def loaded_fingerprint(spec: str) -> dict[str, str]:
    """The fingerprint of the agent ``spec`` names, loaded in a watched worker (its constructor is foreign
    code: one that forks, closes descriptors, hangs or dies is one line here, never the caller's end)."""
    try:
        answer = call_watched(_loaded, (spec,), RESET_LIMIT_S)
    except WorkerLost as lost:
        raise PluginError(f"{spec}: {lost.why} while it was loaded") from None
    if not isinstance(answer.get("fingerprint"), dict):
        raise PluginError(str(answer.get("error", f"{spec}: its worker gave no fingerprint")))
    return answer["fingerprint"]


def write_game(result: GameResult, scenario: str, path: Path) -> Path:
    """A played game's recording at ``path``: Tacview's ACMI text for a ``.acmi``, else Rerun's ``.rrd``."""
    path.parent.mkdir(parents=True, exist_ok=True)  # runs/demo.rrd on a fresh clone: runs/ is made
    if path.suffix == ".acmi":
        from duel.io.acmi import write_acmi

        names = {"red": result.red, "blue": result.blue}
        state = result.trace.arrays()["state"]
        return write_acmi(path, state, names, result.title, result.outcome, result.described)
    from duel.io.record import write_recording  # here: Rerun loads in the workers of a --record run only

    return write_recording(path, result.trace, load_scenario(scenario).game_rules(), result.title, result.described)


def _slug(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in name)


def _serve(conn, acting, since) -> None:
    """A worker: run the jobs it is sent, each ``(function, args)`` called with this worker's watch, and
    answer each with the dict it returns, as JSON, until it is sent None."""
    os.setsid()  # a process group of its own, killed whole
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the supervisor's to handle
    sys.stdout.flush()
    os.dup2(2, 1)  # what its plug-ins print, from Python or below it
    watch = Watch(acting, since, conn)
    try:
        while (job := conn.recv()) is not None:
            function, args = job
            try:
                watch.go_home()
                answer = json.dumps(function(*args, watch=watch)).encode()
            except BaseException as err:  # noqa: BLE001 - a plug-in can make duel's own code raise anything
                # Whatever escapes a job is told, never a silent exit: the supervisor is waiting for an answer.
                watch.intact()
                named = args[0].named() if args and isinstance(args[0], Game) else {}
                why = capped(
                    str(err)  # duel's own line (a scenario gone mid-run) says it all
                    if isinstance(err, DuelError)
                    else f"its worker failed outside any side's call: {describe_fault(err)}"
                )
                answer = json.dumps({**named, "fatal": why}).encode()
            watch.intact()
            conn.send_bytes(answer)
    except (EOFError, OSError):  # the supervisor is gone (killed): nobody to report to
        pass


class WorkerLost(DuelError):
    """A worker that died or hung: ``side``, the side it was being called for (None if none was), and why."""

    def __init__(self, side: str | None, why: str):
        super().__init__(why)
        self.side, self.why = side, why


class _Worker:
    def __init__(self, context):
        self.conn, child = context.Pipe()
        self.acting = context.Value("b", -1, lock=False)
        self.since = context.Value("d", 0.0, lock=False)
        self.process = context.Process(target=_serve, daemon=True, args=(child, self.acting, self.since))
        self.process.start()
        child.close()
        self.game: Game | None = None
        self.cut = False
        """Its pipe ended: its death (or a hang) tells the rest."""

    def send(self, job) -> None:
        try:
            self.conn.send(job)
        except OSError:  # it died meanwhile: lost() says so
            self.cut = True

    def answered(self) -> bool:
        return not self.cut and self.conn.poll()

    def receive(self) -> dict | None:
        """Its answer, or None: where its pipe ended (``cut``: its death, or a hang, tells the rest) or where
        it sent what is no answer (then it is lost, whatever it does next)."""
        try:
            data = self.conn.recv_bytes(ANSWER.max_bytes)
        except EOFError:
            self.cut = True
            return None
        except OSError:  # longer than any answer: nothing after it can be read
            return None
        try:  # the bounded parser: a plug-in may write on its worker's pipe (nested 100,000 deep, say)
            answer = parse_json(data, "a worker's answer", ANSWER)
        except FileFault:
            return None
        return answer if isinstance(answer, dict) else None

    def lost(self, time_limit_s: float) -> WorkerLost | None:
        """Why this worker is lost, and whom to blame: it died, or hangs in a call into a plug-in."""
        called = Watch.read(self.acting.value)
        if called is not None:
            side, call = called
            timed = call in TIMED_CALLS
            if time.time() - self.since.value > (time_limit_s + HANG_GRACE_S if timed else RESET_LIMIT_S):
                if timed:
                    within = "" if call == "act" else f" in {call}"
                    return WorkerLost(
                        side, f"unresponsive{within} past the {time_limit_s:g} s decision time limit, worker killed"
                    )
                return WorkerLost(side, f"{call} ran past {RESET_LIMIT_S:g} s, worker killed")
        if self.process.is_alive():
            return None
        side = None if (called := Watch.read(self.acting.value)) is None else called[0]
        if self.process.exitcode == PIPE_CUT:
            return WorkerLost(side, "cut the pipe between its worker and the supervisor (closed its descriptor)")
        return WorkerLost(side, f"its worker died (exit code {self.process.exitcode})")

    def stop(self, kill: bool = False) -> None:
        if not kill:
            self.send(None)
            self.process.join(timeout=5)
        # The worker's process group (itself, and whatever its plug-ins forked), then the worker itself in
        # case it was killed before it made its group.
        with suppress(ProcessLookupError, PermissionError):
            os.killpg(self.process.pid, signal.SIGKILL)
        if self.process.is_alive():
            self.process.kill()
        self.process.join()
        self.conn.close()


def _forfeit(game: Game, lost: WorkerLost) -> dict:
    """The results line of a game its worker lost while ``lost.side`` was being called: that side forfeits."""
    return {
        **game.named(),
        "outcome": "forfeit",
        "winner": other_side(lost.side),
        "steps": None,
        "error": capped(f"{getattr(game, lost.side)} ({lost.side}): {lost.why}"),
    }


def _context():
    # forkserver: workers never inherit numba's or rerun's threads from this process. The server imports the
    # game's modules once (importing starts no threads), so that a worker forks ready to play.
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(["duel.arena.pool"])
    return context


def play_local(games: list[Game], time_limit_s: float, workers: int, record_dir: Path | None = None) -> Iterator[dict]:
    """Results lines of ``games``, as they finish, from ``workers`` processes that get replaced if they die."""
    context = _context()
    bounds.workers(workers)
    bounds.time_limit(time_limit_s, "time limit")
    queue = deque(games)
    failed: set[Game] = set()
    pool = [_Worker(context) for _ in range(min(workers, len(games)))]

    def give(worker: _Worker) -> None:
        worker.game = queue.popleft()
        worker.send((play_refereed, (worker.game, time_limit_s, record_dir)))

    try:
        for worker in pool:
            give(worker)
        while any(w.game is not None for w in pool):
            busy = [w for w in pool if w.game is not None]
            wait([w.conn for w in busy if not w.cut] + [w.process.sentinel for w in busy], timeout=0.5)
            for i, worker in enumerate(pool):
                if worker.game is None:
                    continue
                lost = None
                if worker.answered():
                    acting = worker.acting.value  # before the answer is read: who was being called as it came
                    line = worker.receive()
                    if _well_formed(line) and all(line.get(k) == v for k, v in worker.game.named().items()):
                        worker.game = None  # once: whatever else it sends meets the next game's key
                        if queue:  # the next game first: the worker plays while the caller writes this result
                            give(worker)
                        yield line
                        continue
                    if not worker.cut:
                        # What a side's plug-in wrote on the pipe while it was being called is its fault.
                        side = None if (called := Watch.read(acting)) is None else called[0]
                        lost = WorkerLost(side, "its worker sent what is not the answer for the game it was given")
                lost = lost or worker.lost(time_limit_s)
                if lost is None:
                    continue
                game = worker.game
                worker.stop(kill=True)
                pool[i] = _Worker(context)
                if lost.side is None:
                    _once_more(game, lost.why, failed)
                    queue.appendleft(game)
                else:
                    yield _forfeit(game, lost)
                if queue:
                    give(pool[i])
    finally:
        for worker in pool:
            worker.stop(kill=worker.game is not None)


def _well_formed(line) -> bool:
    """Whether a worker's answer is a results line the supervisor can count, or a ``fatal`` one: a plug-in
    may have patched what its worker sends."""
    if not isinstance(line, dict):
        return False
    if set(line) == {"red", "blue", "scenario", "seed", "fatal"}:
        return isinstance(line["fatal"], str)
    return (
        is_result(line)  # its fingerprints, if any, texts; here one for each side and the scenario
        and (line.get("fingerprints") is None or set(line["fingerprints"]) == {*SIDES, "scenario"})
        and isinstance(line.get("recording", ""), str)
        and isinstance(line.get("error", ""), (str, type(None)))
    )


def call_watched(function, args: tuple, time_limit_s: float) -> dict:
    """``function(*args, watch=...)`` in a worker process, watched as the pool's games are (``function``
    returns a dict, which comes back as JSON carries it). Raises :class:`WorkerLost` where the worker dies
    or hangs."""
    worker = _Worker(_context())
    answer = None
    try:
        worker.send((function, args))
        while answer is None:
            wait(([] if worker.cut else [worker.conn]) + [worker.process.sentinel], timeout=0.5)
            if worker.answered():
                answer = worker.receive()
                if answer is None and not worker.cut:
                    raise WorkerLost(None, "its worker sent what is no answer")
            if answer is None and (lost := worker.lost(time_limit_s)) is not None:
                raise lost
        return answer
    finally:
        worker.stop(kill=answer is None)


def _once_more(game: Game, why: str, failed: set) -> None:
    """A game that ended with no result is played once more; a second such end stops the run."""
    if game in failed:
        raise DuelError(
            f"{game_name(game.named())}: failed twice outside any side's decision ({why}); "
            "the games played so far are kept"
        )
    failed.add(game)


def play_ray(
    games: list[Game], time_limit_s: float, address: str | None = None, record_dir: Path | None = None
) -> Iterator[dict]:
    """Results lines of ``games`` as they finish, each game a Ray task (``pip install .[ray]``)."""
    try:
        import ray
    except ImportError:
        raise DuelError("--backend ray: Ray is not installed (pip install 'duel[ray]')") from None
    if not ray.is_initialized():
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
    task = ray.remote(max_retries=0)(play_refereed)
    pending = {task.remote(game, time_limit_s, record_dir): game for game in games}
    failed: set[Game] = set()
    while pending:
        done, _ = ray.wait(list(pending), num_returns=1)
        for ref in done:
            game = pending.pop(ref)
            try:
                yield ray.get(ref)
            except ray.exceptions.RayError as err:  # the worker died: nobody to blame for sure, so no result
                _once_more(game, f"its Ray worker failed: {type(err).__name__}", failed)
                pending[task.remote(game, time_limit_s, record_dir)] = game


__all__ = ["Game", "WorkerLost", "call_watched", "loaded_fingerprint", "play_local", "play_ray", "play_refereed"]
