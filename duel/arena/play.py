"""Playing games between two plug-ins: what ``duel run``, ``duel eval`` and tournaments share.

Every game is named by one integer seed: it fixes the start (through the env's
generator) and, derived from it, each agent's own seed. :func:`duel.sim.seeds.game_seeds`
derives a run's game seeds from its ``--seed``, so a run repeats exactly
whatever the number of worker processes.
"""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from duel import bounds
from duel.envs.env import DuelEnv
from duel.errors import DecisionOverTime, PluginError, catch_user_interrupt
from duel.plugins import AgentSpec, Player
from duel.sim.core import SIDES, SNAPSHOT_SIZE, split_snapshots
from duel.sim.scenario import Scenario
from duel.sim.seeds import agent_seed


class Trace:
    """Per-step record of one game, for the recorder; row 0 is the start.

    The core writes the rows into a preallocated array in its own compiled step, so
    that recording costs the game almost nothing.
    """

    def __init__(self, players, core, capacity: int):
        self.table = np.empty((capacity, SNAPSHOT_SIZE))
        core.record(self.table)  # the core writes game 0's row itself, in each step's compiled pass
        self.length = 1
        self._optioned = [p for p in players if p.exposes_option]
        self.options: dict[str, list] = {p.side: [] for p in self._optioned}
        self.add(core, written=False)

    def add(self, core, written: bool = True) -> None:
        """After a step of ``core``: its row is written, and the option each optioned player now runs."""
        self.length += written
        for player in self._optioned:
            self.options[player.side].append(player.option)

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
    """The two :class:`~duel.plugins.Player` that played (their agents as loaded), when it was played here."""

    @property
    def title(self) -> str:
        """Who played where: the recording's title."""
        return f"{self.red} (red) vs {self.blue} (blue) on {self.scenario}, seed {self.seed}"

    @property
    def summary(self) -> str:
        """How it ended, in one line."""
        return f"{self.winner or 'nobody'} wins: {self.outcome} after {self.steps} steps"

    def as_dict(self) -> dict:
        return {
            "red": self.red,
            "blue": self.blue,
            "scenario": self.scenario,
            "seed": self.seed,
            "outcome": self.outcome,
            "winner": self.winner,
            "steps": self.steps,
            "error": self.error,
        }


class Forfeit(Exception):
    def __init__(self, side: str, reason: str):
        super().__init__(reason)
        self.side = side


HANG_GRACE_S = 5.0
"""A decision still running this long past the time limit, deaf to the alarm, is a hang."""


class Referee:
    """Turns a side's faults into a forfeit of the game instead of an error.

    A fault is an ``act`` or ``reset`` that raises, an action of the wrong shape
    or not finite, or a decision (one ``act``, after a game's first, which is
    untimed as ``reset`` is) taking longer than
    ``time_limit_s``; a decision still running at the limit is interrupted
    (SIGALRM, when the game runs in a process's main thread; the handler is
    installed for the game, ``with referee:``). ``acting`` and ``since``, when
    given (shared values), tell a supervising process which side is being
    called and since when (``acting``: the side's index in a decision, the
    index + 2 in an untimed call, -1 between calls), so that it can blame a
    side for a worker that dies or hangs.
    """

    def __init__(
        self, time_limit_s: float = 1.0, acting=None, since=None, on_hang: Callable[[str], None] | None = None
    ):
        self.time_limit_s = bounds.time_limit(time_limit_s, "time_limit_s")
        self.acting, self.since = acting, since
        self.on_hang = on_hang
        self._alarm = False
        self._calling_now: tuple[Player, float] | None = None
        self._done = threading.Event()

    def __enter__(self):
        self._alarm = threading.current_thread() is threading.main_thread()
        catch_user_interrupt()  # so that a plug-in raising KeyboardInterrupt forfeits, and Ctrl-C still stops
        if self._alarm:
            self._previous = signal.signal(signal.SIGALRM, _over_time)
        if self.on_hang is not None:
            self._done.clear()
            threading.Thread(target=self._watch, daemon=True).start()
        return self

    def __exit__(self, *exc):
        self._done.set()
        if self._alarm:
            signal.setitimer(signal.ITIMER_REAL, 0.0)
            signal.signal(signal.SIGALRM, self._previous)
            self._alarm = False

    def _watch(self) -> None:
        """With no supervising process: a decision deaf to the alarm (HANG_GRACE_S past the limit) is
        reported to ``on_hang``, which ends the process (nothing else can stop foreign code)."""
        while not self._done.wait(0.25):
            calling = self._calling_now
            if calling is not None and time.perf_counter() - calling[1] > self.time_limit_s + HANG_GRACE_S:
                player = calling[0]
                self.on_hang(
                    f"{player.name} ({player.side}): act did not return within the "
                    f"{self.time_limit_s:g} s decision time limit, nor when interrupted"
                )
                return

    def _calling(self, player: Player | None, untimed: bool = False) -> None:
        self._calling_now = None if player is None or untimed else (player, time.perf_counter())
        if self.acting is not None:
            if player is not None:
                self.since.value = time.time()
            self.acting.value = -1 if player is None else SIDES.index(player.side) + (2 if untimed else 0)

    def reset(self, player: Player, seed: int) -> None:
        self._calling(player, untimed=True)  # untimed: resetting may load a checkpoint
        try:
            player.reset(seed)
        except PluginError as err:
            raise Forfeit(player.side, str(err)) from None
        finally:
            self._calling(None)

    def act(self, player: Player, obs, info, step: int):
        # A game's first decision is untimed, as reset is: a plug-in may compile (numba) or load what it needs
        # then, and an alarm landing inside a compiler leaves it broken.
        timed = step > 1
        self._calling(player, untimed=not timed)
        started = time.perf_counter()
        try:
            try:
                if self._alarm and timed:
                    signal.setitimer(signal.ITIMER_REAL, self.time_limit_s)
                action = player.act(obs, info, step)
            finally:  # inside the outer try: an alarm that fires here is still caught
                if self._alarm and timed:
                    signal.setitimer(signal.ITIMER_REAL, 0.0)
                self._calling(None)
        except PluginError as err:
            raise Forfeit(player.side, str(err)) from None
        except DecisionOverTime:
            raise Forfeit(player.side, self._over(player, step)) from None
        if timed and time.perf_counter() - started > self.time_limit_s:
            raise Forfeit(player.side, self._over(player, step))
        return action

    def _over(self, player: Player, step: int) -> str:
        return f"{player.name} ({player.side}) at step {step}: act exceeded the {self.time_limit_s:g} s decision time limit"


def _over_time(signum, frame):
    raise DecisionOverTime


class _Unrefereed:
    """What play_game does without a referee: call the players, let their errors raise."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        pass

    def reset(self, player: Player, seed: int) -> None:
        player.reset(seed)

    def act(self, player: Player, obs, info, step: int):
        return player.act(obs, info, step)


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
    players = (Player(red, "red"), Player(blue, "blue"))
    trace = None
    step = 0
    referee = referee if referee is not None else _Unrefereed()
    try:
        with referee:
            for player in players:
                referee.reset(player, agent_seed(seed, player.side))
            observations, infos = env.reset(seed=seed)
            if record:  # after reset: an agent may name its option only then
                trace = Trace(players, env.core, env.scenario.max_steps + 1)
            while env.agents:
                step += 1
                actions = {p.side: referee.act(p, observations[p.side], infos[p.side], step) for p in players}
                observations, _, _, _, infos = env.step(actions)
                if trace is not None:
                    trace.add(env.core)
            if trace is not None:
                env.core.record(None)  # the game is over: its table is the result's, not the core's
    except Forfeit as forfeit:
        winner = "blue" if forfeit.side == "red" else "red"
        return GameResult(
            seed,
            players[0].name,
            players[1].name,
            env.scenario.name,
            "forfeit",
            winner,
            step,
            trace,
            error=str(forfeit),
            players=players,
        )
    info = infos["red"]
    return GameResult(
        seed,
        players[0].name,
        players[1].name,
        env.scenario.name,
        info["outcome"],
        info["winner"],
        info["step"],
        trace,
        players=players,
    )
