"""The worker pool: refereed games in worker processes (or Ray tasks), each result a results line.

Under :mod:`duel.arena.play` (one game, its referee) and above nothing but it: the tournament, evaluations
with ``--workers`` and the league's payoff table hand their games here. A worker that dies or hangs
forfeits its game for the side it was deciding for and is replaced; a game with no side to blame is
played again once, then stops the run.
"""

from __future__ import annotations

import multiprocessing
import signal
import time
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass, field
from multiprocessing.connection import wait
from pathlib import Path

from duel import bounds
from duel.arena.fingerprint import agent_fingerprint, scenario_fingerprint, short
from duel.arena.play import HANG_GRACE_S, GameResult, Referee, play_game
from duel.errors import DuelError
from duel.sim.core import SIDES
from duel.sim.scenario import load_scenario
from duel.threads import set_threads

RESET_LIMIT_S = 120.0
"""A worker whose side has been in ``reset`` this long (untimed: it may load a checkpoint) is killed."""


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

    @property
    def key(self) -> tuple:
        return (self.red, self.blue, self.scenario, self.seed)

    def named(self) -> dict:
        """The game as its results line names it."""
        return {"red": self.red, "blue": self.blue, "scenario": self.scenario, "seed": self.seed}


def play_refereed(game: Game, time_limit_s: float, record_dir: Path | None = None, acting=None, since=None) -> dict:
    """One game under a :class:`~duel.arena.play.Referee`; its results line (and its recording).

    Run in a worker (a local process or a Ray task), so on one thread: a second would wait on a core
    another worker holds."""
    set_threads(1)
    try:
        result = play_game(
            game.red_spec or game.red,
            game.blue_spec or game.blue,
            game.scenario,
            game.seed,
            record=record_dir is not None,
            referee=Referee(time_limit_s, acting, since),
        )
    except DuelError as err:  # outside any side's decision (a scenario or checkpoint gone mid-run): no result
        return {**game.named(), "fatal": str(err)}
    line = {**result.as_dict(), **game.named()}  # the schedule's spelling, whatever the game calls itself
    # What this game's agents loaded, here, now: a checkpoint retrained during the run is caught by its games.
    line["fingerprints"] = {
        side: short(agent_fingerprint(spec or name, player.agent))
        for side, name, spec, player in zip(
            SIDES, (game.red, game.blue), (game.red_spec, game.blue_spec), result.players
        )
    }
    line["fingerprints"]["scenario"] = short(scenario_fingerprint(game.scenario))
    if record_dir is not None and result.trace is not None:  # a forfeit in reset leaves nothing to show
        name = f"{_slug(game.red)}-vs-{_slug(game.blue)}-{_slug(game.scenario)}-{game.seed}.rrd"
        line["recording"] = str(write_game(result, game.scenario, record_dir / name))
    return line


def write_game(result: GameResult, scenario: str, path: Path) -> Path:
    """A played game's recording at ``path``."""
    from duel.io.record import write_recording  # here: Rerun loads in the workers of a --record run only

    return write_recording(path, result.trace, load_scenario(scenario).game_rules(), result.title, result.summary)


def _slug(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in name)


def _serve(conn, acting, since, time_limit_s: float, record_dir: Path | None) -> None:
    """A worker: play the games it is sent until it is sent None."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the supervisor's to handle
    try:
        while (game := conn.recv()) is not None:
            conn.send(play_refereed(game, time_limit_s, record_dir, acting, since))
    except (EOFError, OSError):  # the supervisor is gone (killed): nobody to report to
        pass


class _Worker:
    def __init__(self, context, time_limit_s: float, record_dir: Path | None):
        self.conn, child = context.Pipe()
        self.acting = context.Value("b", -1, lock=False)
        self.since = context.Value("d", 0.0, lock=False)
        self.process = context.Process(
            target=_serve, daemon=True, args=(child, self.acting, self.since, time_limit_s, record_dir)
        )
        self.process.start()
        child.close()
        self.game: Game | None = None

    def give(self, game: Game) -> None:
        self.game = game
        self.conn.send(game)

    def blame(self, why: str) -> dict | None:
        """The results line of a game its worker lost: the side that was deciding forfeits. None when no
        side was (the worker failed between decisions): that game has no result, and is played again."""
        game, side = self.game, SIDES[self.acting.value % 2] if self.acting.value >= 0 else None
        self.game = None
        if side is None:
            return None
        winner = "blue" if side == "red" else "red"
        return {
            **game.named(),
            "outcome": "forfeit",
            "winner": winner,
            "steps": None,
            "error": f"{getattr(game, side)} ({side}): {why}",
        }

    def stop(self, kill: bool = False) -> None:
        if kill:
            self.process.kill()
        else:
            try:
                self.conn.send(None)
            except OSError:
                pass
        self.process.join(timeout=5)
        if self.process.is_alive():
            self.process.kill()
            self.process.join()


def play_local(games: list[Game], time_limit_s: float, workers: int, record_dir: Path | None = None) -> Iterator[dict]:
    """Results lines of ``games``, as they finish, from ``workers`` processes that get replaced if they die."""
    # forkserver: workers never inherit numba's or rerun's threads from this process. The server imports the
    # game's modules once (importing starts no threads), so that a worker forks ready to play.
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(["duel.arena.pool"])
    bounds.workers(workers)
    bounds.time_limit(time_limit_s, "time limit")
    queue = deque(games)
    failed: set[Game] = set()
    pool = [_Worker(context, time_limit_s, record_dir) for _ in range(min(workers, len(games)))]
    try:
        for worker in pool:
            worker.give(queue.popleft())
        while any(w.game is not None for w in pool):
            busy = [w for w in pool if w.game is not None]
            ready = wait([w.conn for w in busy] + [w.process.sentinel for w in busy], timeout=0.5)
            for i, worker in enumerate(pool):
                if worker.game is None:
                    continue
                if worker.conn in ready or worker.conn.poll():
                    try:
                        line = worker.conn.recv()
                        worker.game = None
                    except (EOFError, OSError):
                        line = None
                    if line is not None:
                        if queue:  # the next game first: the worker plays while the caller writes this result
                            worker.give(queue.popleft())
                        yield line
                        continue
                calling = worker.acting.value
                hung = calling >= 0 and time.time() - worker.since.value > (
                    time_limit_s + HANG_GRACE_S if calling < 2 else RESET_LIMIT_S
                )
                if not worker.process.is_alive() or hung:
                    why = (
                        f"its worker died (exit code {worker.process.exitcode})"
                        if not hung
                        else f"unresponsive past the {time_limit_s:g} s decision time limit, worker killed"
                        if calling < 2
                        else f"reset ran past {RESET_LIMIT_S:g} s, worker killed"
                    )
                    game = worker.game
                    worker.stop(kill=True)
                    line = worker.blame(why)
                    pool[i] = _Worker(context, time_limit_s, record_dir)
                    if line is None:
                        _once_more(game, why, failed)
                        queue.appendleft(game)
                    else:
                        yield line
                    if queue:
                        pool[i].give(queue.popleft())
    finally:
        for worker in pool:
            worker.stop(kill=worker.game is not None)


def _once_more(game: Game, why: str, failed: set) -> None:
    """A game that ended with no result is played once more; a second such end stops the run."""
    if game in failed:
        raise DuelError(
            f"{game_name(game.named())}: failed twice outside any side's decision ({why}); "
            "the games played so far are kept"
        )
    failed.add(game)


def game_name(line: dict) -> str:
    return f"{line['red']} (red) vs {line['blue']} (blue) on {line['scenario']}, seed {line['seed']}"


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


__all__ = ["Game", "play_local", "play_ray", "play_refereed"]
