"""``duel check AGENT``: a few games against each shipped opponent, and what would go wrong in a tournament.

Before a plug-in is entered anywhere, this plays it as red and as blue against ``hold``, ``random``, ``scripted``,
``pursuit`` and ``evade`` (two seeds each, on the training scenario) and reports, one line per problem:

- **shape**: ``act`` must return three numbers; ``act_batch`` (if any) (k, 3);
- **range**: each number should lie in [-1, 1] (the core clips what lies outside: an agent that returns ±5 flies as
  ±1, which usually means a scaling bug);
- **speed**: each decision against the tournaments' 1-second limit (the slowest seen, and the median);
- **determinism**: the same seed must play the same game, bit for bit;
- **batch**: where it has ``act_batch``, the batched games must be the games ``act`` plays one by one.

It also says how each game ended, so a newcomer sees at once how beatable the agent is. Exit 0 when nothing is
wrong, 1 when something is, 2 when the agent cannot be loaded.

The agent is played as a tournament plays it, in a worker process under a referee: anything it raises, a decision
past the time limit, or a hang deaf to the alarm (its worker killed) is a **fault**, one line, and the check stops
there.
"""

from __future__ import annotations

import statistics
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from duel.actions import ACTION_SIZE, first_not_finite
from duel.arena.evaluate import seeded_starts
from duel.arena.play import Forfeit, Referee, Watch, other_side
from duel.arena.pool import WorkerLost, call_watched
from duel.envs.batch import BatchEnv
from duel.envs.env import DuelEnv
from duel.errors import DuelError, PluginError
from duel.plugins import BatchPlayer, Player, _guarded, parse_spec
from duel.sim.core import SIDES
from duel.sim.rules import Outcome
from duel.sim.scenario import load_scenario
from duel.sim.seeds import agent_seed, game_seeds

OPPONENTS = ("hold", "random", "scripted", "pursuit", "evade")
BATCH_TOLERANCE_M = 1.0
"""How far a batched game's aircraft may drift from the one-by-one game's in the first 100 steps."""
TIME_LIMIT_S = 1.0
"""What a decision may take in tournaments (``--time-limit``'s default)."""


@dataclass
class Report:
    agent: str
    games: list[dict] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    decision_s: list[float] = field(default_factory=list)
    outside: int = 0
    """Decisions with a number outside [-1, 1]; ``first_outside`` the first of them."""
    first_outside: list | None = None

    def problem(self, text: str) -> None:
        if text not in self.problems:
            self.problems.append(text)


def _play(spec, opponent: str, side: str, seed: int, max_steps: int, report: Report | None, referee: Referee) -> tuple:
    """One game; returns (outcome, steps, the states of every step). Checks every action when ``report``."""
    env = DuelEnv("training", max_steps=max_steps)
    other = other_side(side)
    me, them = referee.build(spec, side), Player(opponent, other)
    referee.reset(me, agent_seed(seed, side))
    them.reset(agent_seed(seed, other))
    obs, infos = env.reset(seed=seed)
    states = [env.state()]
    step = 0
    while env.agents:
        step += 1
        call = "act" if step > 1 else "first act"  # untimed, as the referee's first decision is
        started = time.perf_counter()
        values, wrong = referee.call(side, f"{me.who} at step {step}", call, _decide, me, obs[side], infos[side], step)
        took = time.perf_counter() - started
        if report is not None:
            report.decision_s.append(took)
        if wrong is not None:
            if report is not None:
                report.problem(f"shape: act returned {wrong}, expected three numbers")
            return None, 0, states
        if report is not None:
            if first_not_finite(values) >= 0:
                report.problem(f"range: act returned a non-finite action {values.tolist()}")
                return None, 0, states
            if np.abs(values).max() > 1.0:
                report.outside += 1
                report.first_outside = report.first_outside or values.round(3).tolist()
        actions = {side: values, other: them.act(obs[other], infos[other], step)}
        obs, _, _, _, infos = env.step(actions)
        states.append(env.state())
    return env.outcome.label, int(env.core.steps[0]), np.array(states)


def _decide(me: Player, obs, info, step: int) -> tuple[np.ndarray | None, str | None]:
    """``me``'s action as numbers, and what it returned in words where that is not three numbers."""
    action, values = me.decide(obs, info, step)
    if values is not None and values.shape == (ACTION_SIZE,):
        return values, None
    return values, _guarded(me.who, f"describing what its act at step {step} returned", _what, action)


def _what(action) -> str:
    shape = getattr(np.asarray(action, dtype=object), "shape", None)
    return f"{type(action).__name__} of shape {shape}" if shape is not None else type(action).__name__


def check(spec: str, games: int = 2, max_steps: int = 600) -> Report:
    """Play and check ``spec`` (see the module docstring) in a worker process. Raises
    :class:`duel.errors.PluginError` if it cannot be loaded."""
    agent = str(parse_spec(spec))
    try:
        answer = call_watched(_check, (spec, games, max_steps), TIME_LIMIT_S)
    except WorkerLost as lost:
        report = Report(agent)
        report.problem(f"fault: {agent} ({lost.side}): {lost.why}" if lost.side else f"fault: {lost.why}")
        return report
    if "fatal" in answer:
        raise PluginError(answer["fatal"])
    return Report(**answer)


def _check(spec: str, games: int, max_steps: int, watch: Watch | None = None) -> dict:
    """:func:`check`'s work, in its worker: the report as a dict, or ``{"fatal": why}`` where the agent
    cannot be loaded."""
    referee = Referee(TIME_LIMIT_S, watch)
    try:
        with referee:
            referee.build(spec, "red")  # the one-line error comes from here, before any game
    except (DuelError, Forfeit) as err:
        return {"fatal": str(err)}
    report = Report(str(parse_spec(spec)))
    try:
        with referee:
            _games(spec, games, max_steps, report, referee)
    except (DuelError, Forfeit) as err:
        report.problem(f"fault: {err}")
    return asdict(report)


def _games(spec: str, games: int, max_steps: int, report: Report, referee: Referee) -> None:
    seeds = game_seeds(2026, games)
    for opponent in OPPONENTS:
        for side in SIDES:
            for seed in seeds:
                outcome, steps, _ = _play(spec, opponent, side, seed, max_steps, report, referee)
                if outcome is None:
                    return
                won = Outcome[outcome.upper()].winner == side
                report.games.append(
                    dict(opponent=opponent, side=side, seed=seed, outcome=outcome, steps=steps, won=won)
                )
    again = _play(spec, "scripted", "red", seeds[0], max_steps, None, referee)[2]
    first = _play(spec, "scripted", "red", seeds[0], max_steps, None, referee)[2]
    if again.shape != first.shape or not np.array_equal(again, first):
        report.problem(
            "determinism: the same seed played two different games (seed its randomness from reset's "
            "seed, never from the clock or a global generator)"
        )
    if report.outside:
        report.problem(
            f"range: {report.outside} of {len(report.decision_s)} decisions outside [-1, 1], the first "
            f"{report.first_outside} (the core clips them: a scaling bug?)"
        )
    slowest = max(report.decision_s)
    if slowest > TIME_LIMIT_S:
        report.problem(
            f"speed: a decision took {slowest:.2f} s; tournaments forfeit a side past {TIME_LIMIT_S:g} s (--time-limit)"
        )
    _check_batch(spec, seeds, max_steps, report, referee)


def _check_batch(spec: str, seeds: list[int], max_steps: int, report: Report, referee: Referee) -> None:
    """The first steps of games played batched must be the games played one by one."""
    who = f"{spec} (red)"
    if not referee.call("red", who, "loading", lambda: BatchPlayer(spec, "red", 1).batched):
        return
    steps = min(100, max_steps)
    env = BatchEnv(len(seeds), "training", max_steps=max_steps, starts=seeded_starts(load_scenario("training"), seeds))
    mine = referee.call("red", who, "loading", BatchPlayer, spec, "red", len(seeds))
    theirs = BatchPlayer("scripted", "blue", len(seeds))
    obs, info = env.reset()
    trail = [env.core.state.copy()]
    actions = np.zeros((len(seeds), 2, 3))
    try:
        referee.call("red", who, "reset", mine.reset, [agent_seed(seed, "red") for seed in seeds])
        theirs.reset([agent_seed(seed, "blue") for seed in seeds])
        for step in range(steps):
            actions[:, 0] = referee.call("red", who, "act" if step else "first act", mine.act, obs[:, 0], info)
            actions[:, 1] = theirs.act(obs[:, 1], info)
            obs, _, _, _, info = env.step(actions)
            trail.append(env.core.state.copy())
    except Forfeit as err:  # a plug-in's fault, reported as the line it is
        report.problem(f"batch: act_batch failed: {err}")
        return
    trail = np.array(trail)
    for g, seed in enumerate(seeds):
        one = _play(spec, "scripted", "red", seed, max_steps, None, referee)[2]
        n = min(len(one), steps + 1)
        # A network's float32 rounding may differ with the batch size (a few micrometres after 100 steps);
        # more than a metre is another game.
        apart = np.abs(one[:n, :, :3] - trail[:n, g, :, :3]).max(axis=(1, 2))
        if (apart > BATCH_TOLERANCE_M).any():
            step = int(np.argmax(apart > BATCH_TOLERANCE_M))
            report.problem(
                f"batch: act_batch flies game {g} differently from act (more than "
                f"{BATCH_TOLERANCE_M:g} m apart from step {step} on): each batched row must be the game "
                "one instance would play"
            )
            return


def text(report: Report) -> str:
    lines = [f"{report.agent}: {len(report.games)} games against {', '.join(OPPONENTS)} (both colours, training)"]
    for opponent in OPPONENTS:
        mine = [g for g in report.games if g["opponent"] == opponent]
        if mine:
            ends = ", ".join(sorted({g["outcome"] for g in mine}))
            lines.append(f"  vs {opponent:<9} won {sum(g['won'] for g in mine)}/{len(mine)}  ({ends})")
    if report.decision_s:
        lines.append(
            f"  decisions: median {statistics.median(report.decision_s) * 1000:.2f} ms, slowest "
            f"{max(report.decision_s) * 1000:.1f} ms (limit {TIME_LIMIT_S * 1000:.0f} ms)"
        )
    lines += [f"  problem: {p}" for p in report.problems] or ["  no problems found"]
    return "\n".join(lines)


__all__ = ["OPPONENTS", "Report", "check", "text"]
