"""Playing games between two plug-ins: what ``duel run``, ``duel eval`` and tournaments share.

Every game is named by one integer seed: it fixes the start (through the env's generator) and, derived from it,
each agent's own seed. :func:`duel.sim.seeds.game_seeds` derives a run's game seeds from its ``--seed``, so a run
repeats exactly whatever the number of worker processes.
"""

from __future__ import annotations

import math
import os
import signal
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from duel import bounds
from duel.envs.env import DuelEnv
from duel.errors import DecisionOverTime, UserInterrupt, catch_user_interrupt, raise_user_interrupt
from duel.plugins import AgentSpec, Player, PluginFault, parse_spec
from duel.sim.core import SIDES, SNAPSHOT_SIZE, split_snapshots
from duel.sim.scenario import Scenario
from duel.sim.seeds import agent_seed


class Trace:
    """Per-step record of one game, for the recorder; row 0 is the start.

    The core writes the rows into a preallocated array in its own compiled step, so
    that recording costs the game almost nothing.
    """

    def __init__(self, players, core, capacity: int, referee):
        self.table = np.empty((capacity, SNAPSHOT_SIZE))
        core.record(self.table)  # the core writes game 0's row itself, in each step's compiled pass
        self.length = 1
        self._referee = referee  # reading an option runs the plug-in's code: through the referee, as every call
        self._optioned = [p for p in players if referee.shown(p, "exposes_option")]
        self.options: dict[str, list] = {p.side: [] for p in self._optioned}
        self.add(core, written=False)

    def add(self, core, written: bool = True) -> None:
        """After a step of ``core``: its row is written, and the option each optioned player now runs."""
        self.length += written
        for player in self._optioned:
            self.options[player.side].append(self._referee.shown(player, "option"))

    def arrays(self) -> dict[str, np.ndarray]:
        """The recorded steps, split as :func:`duel.sim.core.split_snapshots` says."""
        return split_snapshots(self.table[: self.length])


@dataclass
class GameResult:
    seed: int
    red: str
    blue: str
    scenario: str
    outcome: str
    """An outcome label (rules §4), or ``"forfeit"`` when a refereed side failed."""
    winner: str | None
    steps: int
    trace: Trace | None = None
    error: str | None = None
    """Why the loser forfeited; None otherwise."""
    players: tuple | None = field(default=None, repr=False, compare=False)
    """The two :class:`~duel.plugins.Player` that played (their agents as loaded), when it was played here and
    both were loaded."""

    @property
    def title(self) -> str:
        """Who played where: the recording's title."""
        return game_name(vars(self))

    @property
    def summary(self) -> str:
        """How it ended, in one line."""
        return f"{self.winner or 'nobody'} wins: {self.outcome} after {self.steps} steps"

    @property
    def described(self) -> str:
        """How it ended and who played where, in one line: what ``duel run`` prints and a recording ends with."""
        return f"{self.summary} ({self.red} vs {self.blue}, {self.scenario}, seed {self.seed})"

    def as_dict(self) -> dict:
        """The game as its results line holds it."""
        return {
            key: getattr(self, key)
            for key in ("red", "blue", "scenario", "seed", "outcome", "winner", "steps", "error")
        }


def game_name(line: dict) -> str:
    """Who played where, from a results line (or a game's fields)."""
    return f"{line['red']} (red) vs {line['blue']} (blue) on {line['scenario']}, seed {line['seed']}"


def other_side(side: str) -> str:
    return SIDES[1 - SIDES.index(side)]


class Forfeit(Exception):
    def __init__(self, side: str, reason: str):
        super().__init__(reason)
        self.side = side


HANG_GRACE_S = 5.0
"""A decision still running this long past the time limit, deaf to the alarm, is a hang."""

TIMED_CALLS = ("act", "option", "files")
UNTIMED_CALLS = ("first act", "reset", "loading")
"""Calls into a plug-in with no decision time limit: a plug-in may load a checkpoint or compile (numba) in
them. A game's first decision is one: an alarm landing inside a compiler leaves it broken."""
CALLS = TIMED_CALLS + UNTIMED_CALLS

PIPE_CUT = 75
"""The exit code of a worker whose pipe to its supervisor a plug-in closed or replaced (its descriptors
are the plug-in's to close): the supervisor blames the side that was being called."""


class Watch:
    """A worker process's side of its supervisor's watch over the calls into plug-ins.

    ``acting`` and ``since`` (values shared with the supervisor) say which side is being called, for what
    (``acting``: the side's index + 2 x the call's index in :data:`CALLS`, -1 between calls) and since
    when, so that the supervisor can blame a side for a worker that dies or hangs. After each call the
    worker checks that the call left it itself: a copy a plug-in forked ends there without a word (what it
    sent or wrote would be counted twice), and a worker whose pipe the plug-in cut ends blaming it.
    """

    def __init__(self, acting, since, conn=None):
        self.acting, self.since = acting, since
        self.pid = os.getpid()
        self.fd = None if conn is None else conn.fileno()
        self.pipe = _identity(self.fd)
        # A plug-in that changes directory (or deletes the one it went to) must not move a later game's
        # relative paths: the worker goes back here after each call, by descriptor, whatever was renamed.
        self.home_path = os.getcwd()
        self.home = os.open(self.home_path, os.O_RDONLY | os.O_DIRECTORY)
        self.home_id = _identity(self.home)

    def calling(self, side: str, call: str) -> None:
        self.since.value = time.time()
        self.acting.value = SIDES.index(side) + 2 * CALLS.index(call)

    def returned(self) -> None:
        self.intact()
        self.go_home()
        self.acting.value = -1

    def go_home(self) -> None:
        """Back to the worker's starting directory, which a plug-in may have left."""
        if _identity(self.home) != self.home_id:  # a plug-in closed or replaced the descriptor: open it again
            self.home = os.open(self.home_path, os.O_RDONLY | os.O_DIRECTORY)
            self.home_id = _identity(self.home)
        os.fchdir(self.home)

    def intact(self) -> None:
        """End this process unless it is still the worker, with its pipe."""
        if os.getpid() != self.pid:
            os._exit(0)
        if self.fd is not None and _identity(self.fd) != self.pipe:
            os._exit(PIPE_CUT)  # ``acting`` still names the side being called

    @staticmethod
    def read(acting: int) -> tuple[str, str] | None:
        """The side being called and for what, from a worker's ``acting``; None between calls."""
        if not 0 <= acting < 2 * len(CALLS):
            return None
        return SIDES[acting % 2], CALLS[acting // 2]


def _identity(fd: int | None) -> tuple | None:
    if fd is None:
        return None
    try:
        status = os.fstat(fd)
    except OSError:
        return None
    return status.st_dev, status.st_ino


class Referee:
    """Turns a side's faults into a forfeit of the game instead of an error.

    A fault is anything a call into the side's plug-in raises (its loading, ``reset``, ``act`` and the
    conversion of its action, the ``files`` it names), an action of the wrong shape or not finite, or a
    timed call (:data:`TIMED_CALLS`: a decision after the game's first) taking longer than
    ``time_limit_s``; a call still running at the limit is interrupted (SIGALRM, when the game runs in a
    process's main thread; the handler is installed for the game, ``with referee:``). Its ``option``,
    only shown, is read the same way but never forfeits (:attr:`duel.plugins.Player.option`). ``watch``,
    in a worker process, lets its supervisor see every call and kill a worker that hangs in one, deaf
    to the alarm: nothing else can stop foreign code.
    """

    def __init__(self, time_limit_s: float = 1.0, watch: Watch | None = None):
        self.time_limit_s = bounds.time_limit(time_limit_s, "time_limit_s")
        self.watch = watch
        self._alarm = False

    def __enter__(self):
        self._alarm = threading.current_thread() is threading.main_thread()
        catch_user_interrupt()  # so that a plug-in raising KeyboardInterrupt forfeits, and Ctrl-C still stops
        if self._alarm:
            self._previous = signal.signal(signal.SIGALRM, _over_time)
        return self

    def __exit__(self, *exc):
        if self._alarm:
            signal.setitimer(signal.ITIMER_REAL, 0.0)
            signal.signal(signal.SIGALRM, self._previous)
            self._alarm = False

    def call(self, side: str, who: str, call: str, fn, *args):
        """``fn(*args)``, a call into ``side``'s plug-in for ``call`` (one of :data:`CALLS`; ``who`` names the
        side in its faults): watched, interrupted at the time limit if timed, and a forfeit of the side if
        it raises a :class:`~duel.plugins.PluginFault` or runs over time."""
        timed = self._alarm and call in TIMED_CALLS
        if self.watch is not None:
            self.watch.calling(side, call)
        try:
            try:
                if timed:
                    signal.setitimer(signal.ITIMER_REAL, self.time_limit_s)
                return fn(*args)
            finally:  # inside the outer try: an alarm that fires here is still caught
                if self._alarm:
                    # Untimed calls too: a timer a plug-in armed, or a handler it replaced, would otherwise fire
                    # in the other side's call or in duel's own code.
                    signal.setitimer(signal.ITIMER_REAL, 0.0)
                    signal.signal(signal.SIGALRM, _over_time)
                if self.watch is not None:
                    self.watch.returned()
        except PluginFault as err:
            raise Forfeit(side, str(err)) from None
        except UserInterrupt:
            if raise_user_interrupt in (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)):
                raise  # the user's Ctrl-C, or a SIGTERM
            # No Ctrl-C can reach this process (a worker ignores SIGINT): the plug-in raised it itself.
            raise Forfeit(side, f"{who}: {call} raised UserInterrupt") from None
        except DecisionOverTime:
            raise Forfeit(side, f"{who}: {call} exceeded the {self.time_limit_s:g} s decision time limit") from None

    def build(self, spec: str | AgentSpec, side: str) -> Player:
        """The side's player, its plug-in loaded as a call into it (untimed, as reset is)."""
        return self.call(side, f"{spec} ({side})", "loading", Player, spec, side)

    def reset(self, player: Player, seed: int) -> None:
        self.call(player.side, player.who, "reset", player.reset, seed)

    def act(self, player: Player, obs, info, step: int):
        timed = step > 1
        started = time.perf_counter()
        action = self.call(
            player.side, f"{player.who} at step {step}", "act" if timed else "first act", player.act, obs, info, step
        )
        if timed and time.perf_counter() - started > self.time_limit_s:  # no alarm outside the main thread
            raise Forfeit(
                player.side,
                f"{player.who} at step {step}: act exceeded the {self.time_limit_s:g} s decision time limit",
            )
        return action

    def shown(self, player: Player, attribute: str):
        """``player.option`` or ``player.exposes_option``, read as a call into it; one that runs over time
        shows as none, as one that raises does."""
        try:
            return self.call(player.side, player.who, "option", getattr, player, attribute)
        except Forfeit:
            return None

    def files(self, player: Player) -> list[str] | None:
        """``player.files()``, read as a call into it."""
        return self.call(player.side, player.who, "files", player.files)


def _over_time(signum, frame):
    raise DecisionOverTime


class _Unrefereed(Referee):
    """What play_game does without a referee: call the players, no time limit, let their errors raise."""

    def __init__(self):
        self.time_limit_s, self.watch, self._alarm = math.inf, None, False

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        pass

    def call(self, side: str, who: str, call: str, fn, *args):
        return fn(*args)


def play_game(
    red: str | AgentSpec,
    blue: str | AgentSpec,
    scenario: str | Scenario = "training",
    seed: int = 0,
    record: bool = False,
    referee: Referee | None = None,
) -> GameResult:
    """One whole game. Raises :class:`duel.errors.PluginError` if a plug-in fails,
    unless a ``referee`` makes the failing side forfeit (outcome ``"forfeit"``)."""
    env = DuelEnv(scenario)
    names = [str(parse_spec(spec) if isinstance(spec, str) else spec) for spec in (red, blue)]
    players: tuple[Player, ...] = ()
    trace = None
    step = 0
    referee = referee if referee is not None else _Unrefereed()
    try:
        with referee:
            players = (referee.build(red, "red"), referee.build(blue, "blue"))
            for player in players:
                referee.reset(player, agent_seed(seed, player.side))
            observations, infos = env.reset(seed=seed)
            if record:  # after reset: an agent may name its option only then
                trace = Trace(players, env.core, env.scenario.max_steps + 1, referee)
            while env.agents:
                step += 1
                actions = {p.side: referee.act(p, observations[p.side], infos[p.side], step) for p in players}
                observations, _, _, _, infos = env.step(actions)
                if trace is not None:
                    trace.add(env.core)
            if trace is not None:
                env.core.record(None)  # the game is over: its table is the result's, not the core's
    except Forfeit as forfeit:
        winner = other_side(forfeit.side)
        # players: none where a side forfeited while it was being loaded
        return GameResult(
            seed, *names, env.scenario.name, "forfeit", winner, step, trace, str(forfeit), players or None
        )
    info = infos["red"]
    ended = (info["outcome"], info["winner"], info["step"])
    return GameResult(seed, players[0].name, players[1].name, env.scenario.name, *ended, trace, players=players)
