"""A league of opponents for a trainer on the batch core: ``--opponent league``.

As AlphaStar's prioritized fictitious self-play (Vinyals et al., 2019): the
pool holds fixed plug-ins (``league_members``: the shipped opponents or any
spec) and frozen snapshots of the learner itself, one every
``league_snapshot_every`` env steps (weights only, in ``OUT/league/``), the
newest ``league_snapshots`` of them in play. Every game that starts draws its
opponent from the pool with probability proportional to f(p), where p is the
learner's recent score against that member (wins + draws / 2, an average over
about its last ``WINDOW`` games):

| ``league_pfsp`` | f(p) | plays most |
|---|---|---|
| ``hard`` | (1 - p)^2 | the members that beat the learner |
| ``var`` | p (1 - p) | the members it is level with |
| ``uniform`` | 1 | every member alike |

The learner plays both colours when its trainer's ``side`` is ``either``.
At every evaluation the trainer writes the payoff table (the learner against
each member, per scene and colour, on held-out starts) to ``OUT/league.json``
and TensorBoard (``league/...``); its games are played in this process,
batched (``league_backend = batch``), or on the tournament's worker pool
(``local``, ``league_workers`` processes, or ``ray``), one refereed game at a
time, as a tournament plays them. With ``league_exploit_steps`` > 0, each evaluation also trains a best response to the learner (``duel
exploit``'s recipe and measure, that many env steps, in ``OUT/exploit/<count>``) and records its score and
interval beside the payoff table and as ``league/exploitability``: the run's exploitability curve (Timbers et
al., 2022). ``league.json`` also holds the pool and each
member's recent score, and a resumed run goes on with them: read back as data (:class:`LeagueState`, every
score a fraction, every count bounded), its specs never loaded.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from duel_agents.train.config import LEAGUE, TrainConfig
from duel_agents.train.loop import Count, Fraction, Text, at_least
from duel_agents.train.opponents import fixed_opponents
from pydantic import BaseModel, ConfigDict, Field

from duel import bounds
from duel.arena.evaluate import evaluate
from duel.arena.pool import Game, play_local, play_ray
from duel.arena.standings import points
from duel.envs.batch import rows_info
from duel.errors import DuelError
from duel.io import read
from duel.io.files import write_json
from duel.plugins import BatchPlayer, parse_spec
from duel.sim.seeds import game_seeds

WEIGHTINGS = {"hard": lambda p: (1.0 - p) ** 2, "var": lambda p: p * (1.0 - p), "uniform": np.ones_like}
WINDOW = 256
"""Games over which a member's recent score is averaged (an exponential average of this reach)."""
BACKENDS = ("batch", "local", "ray")
STATE = "league.json"
EXPLOIT_GAMES = 128
"""Games of the measure of each best response along a league run (``league_exploit_steps``)."""
PAYOFF_SEED = 30_000
"""The league's payoff table's games: neither training's starts nor the evaluations' (10,000)."""
TIME_LIMIT_S = 1.0
"""A side's time per decision in the payoff table's refereed games, as in a tournament."""
SNAPSHOT_FOLDER = re.compile(r"[0-9]{1,20}")
"""A snapshot's folder in OUT/league: its count, in ASCII digits (``str.isdigit`` admits others, such as ²)."""
Many = Field(max_length=1_000_000)


class Member(BaseModel):
    model_config = ConfigDict(extra="forbid")
    spec: Text
    snapshot: Text | None = None
    recent_score: Fraction
    games: Count
    probability: Fraction


class Exploitability(BaseModel):
    model_config = ConfigDict(extra="forbid")
    score: Fraction
    ci95: Annotated[list[Fraction], Field(min_length=2, max_length=2)]
    steps: Count
    games: Count


class PayoffTable(BaseModel):
    model_config = ConfigDict(extra="forbid")
    at: Count
    table: dict[Text, dict[Text, dict[Literal["red", "blue"], Fraction]]]
    exploitability: Exploitability | None = None


class LeagueState(BaseModel):
    """``league.json`` as a resume reads it back: the pool (each member's recent score a fraction, its games a
    bounded count) and every payoff table so far."""

    model_config = ConfigDict(extra="forbid")
    at: Count
    weighting: Text
    keep: Count
    fixed: Annotated[list[Text], Many]
    snapshots: Annotated[list[Text], Many]
    members: Annotated[list[Member], Many]
    payoff: Annotated[list[PayoffTable], Many] = []


def check_settings(config: TrainConfig) -> None:
    """One line naming the first league setting that cannot run."""
    check_weighting(config.league_pfsp)
    if config.league_backend not in BACKENDS:
        raise DuelError(f"--league-backend {config.league_backend!r}: choose {', '.join(BACKENDS)}")
    at_least(config, 0, "league_snapshot_every")
    at_least(config, 1, "league_snapshots", "league_payoff_games")
    at_least(config, 0, "league_exploit_steps")
    bounds.workers(config.league_workers, "--league-workers")
    if not config.league_members.strip(", "):
        raise DuelError("--league-members: a league needs one fixed member at least (its snapshots come later)")


def flown_by(plugin: str, checkpoint: Path) -> str:
    """The spec that flies a saved checkpoint (a file or its folder) with ``plugin``: ``flat_ppo[checkpoint="..."]``."""
    return f"{plugin}[checkpoint={str(checkpoint)!r}]".replace("'", '"')


def tag(spec: str) -> str:
    """A member's name in TensorBoard: a snapshot as ``self-<env steps>``, a plug-in as its spec."""
    found = re.search(r"league/(\d+)", spec)
    return f"self-{int(found.group(1))}" if found else re.sub(r"[^A-Za-z0-9_.=-]+", "_", spec)


def check_weighting(name: str) -> None:
    if name not in WEIGHTINGS:
        raise DuelError(f"--league-pfsp {name!r}: choose {', '.join(WEIGHTINGS)}")


class Pool:
    """The league's members, the learner's recent score against each, and the draw of opponents."""

    def __init__(self, fixed: list[str], weighting: str, keep: int, seed: int):
        check_weighting(weighting)
        if not fixed:
            raise DuelError("--league-members: a league needs one fixed member at least (its snapshots come later)")
        self.members, self.fixed, self.weighting, self.keep = list(fixed), len(fixed), weighting, keep
        self.snapshots: list[str] = []  # every snapshot taken, oldest first; the newest ``keep`` are in the pool
        self.folder_of: dict[str, str] = {}  # a snapshot's spec -> its folder's name in OUT/league
        self.score = np.full(len(fixed), 0.5)
        self.games = np.zeros(len(fixed))
        self.rng = np.random.default_rng(seed)

    def probabilities(self) -> np.ndarray:
        weights = np.asarray(WEIGHTINGS[self.weighting](self.score), dtype=np.float64)
        # a learner that beats (hard) or sweeps (var) every member keeps playing all of them
        return weights / weights.sum() if weights.sum() > 1e-12 else np.full(len(weights), 1.0 / len(weights))

    def draw(self, k: int) -> np.ndarray:
        """k members (indices) for k games that start now."""
        return self.rng.choice(len(self.members), size=k, p=self.probabilities())

    def record(self, members: np.ndarray, scores: np.ndarray) -> None:
        """The learner scored ``scores`` (1, 1/2, 0) in games against ``members``."""
        for m in np.unique(members):
            mine = scores[members == m]
            reach = 1.0 - (1.0 - 1.0 / WINDOW) ** mine.size
            fresh = self.games[m] == 0
            self.score[m] = mine.mean() if fresh else (1.0 - reach) * self.score[m] + reach * mine.mean()
            self.games[m] += mine.size

    def add_snapshot(self, spec: str, folder: str) -> None:
        """Put a snapshot of the learner (flown by ``spec``, saved in ``OUT/league/<folder>``) into the pool, in
        place of the oldest in play where the pool is full."""
        self.folder_of[spec] = folder
        self.snapshots.append(spec)
        self.members.append(spec)
        start = self.score[: self.fixed].mean()  # a new self: as hard as the fixed, at first
        self.score, self.games = np.append(self.score, start), np.append(self.games, 0.0)
        if len(self.members) - self.fixed > self.keep:
            del self.members[self.fixed]
            self.score, self.games = np.delete(self.score, self.fixed), np.delete(self.games, self.fixed)

    def as_dict(self) -> dict:
        return {
            "weighting": self.weighting,
            "keep": self.keep,
            "fixed": self.members[: self.fixed],
            "snapshots": [self.folder_of[spec] for spec in self.snapshots],
            "members": [
                {
                    "spec": spec,
                    **({"snapshot": self.folder_of[spec]} if spec in self.folder_of else {}),
                    "recent_score": round(float(s), 4),
                    "games": int(g),
                    "probability": round(float(q), 4),
                }
                for spec, s, g, q in zip(self.members, self.score, self.games, self.probabilities())
            ],
        }

    def load(self, state: dict, where: Path, flown: Callable[[Path], str]) -> None:
        """Go on with a saved pool (``state``: ``league.json`` in ``where``'s folder, as :func:`read_state` checked
        it), or one line saying why not.

        ``league.json`` is data: its specs are never loaded. The fixed members are this run's own, and each
        snapshot is rebuilt from its folder's name, ``flown(OUT/league/<name>)``, which must load as the
        learner's kind.
        """
        entries = state["members"]
        score = np.array([m["recent_score"] for m in entries], dtype=np.float64)
        games = np.array([m["games"] for m in entries], dtype=np.float64)
        names, taken = [m.get("snapshot") for m in entries[self.fixed :]], state["snapshots"]
        if len(entries) < self.fixed or [m["spec"] for m in entries[: self.fixed]] != self.members[: self.fixed]:
            raise DuelError(f"{where}: its fixed members are not this run's {self.members[: self.fixed]}")
        if len(names) > self.keep:  # each is loaded below: no more than the run keeps in play
            raise DuelError(f"{where}: {len(names)} snapshots in play, more than this run keeps ({self.keep})")
        if not all(isinstance(n, str) and SNAPSHOT_FOLDER.fullmatch(n) for n in [*names, *taken]):
            raise DuelError(f"{where}: a snapshot there is not a folder of OUT/league")
        folders = {n: flown(where.parent / "league" / n) for n in taken}
        specs = [folders.get(n) or flown(where.parent / "league" / n) for n in names]
        for spec in specs:
            try:
                BatchPlayer(spec, "blue", 1)
            except DuelError as err:
                raise DuelError(f"{where}: its snapshot does not load as the learner's kind: {err}") from None
        self.members, self.score, self.games = self.members[: self.fixed] + specs, score, games
        self.snapshots = [folders[n] for n in taken]
        self.folder_of = {spec: name for name, spec in zip([*taken, *names], [*self.snapshots, *specs])}


class LeagueOpponents:
    """One colour of k games, each flown by the pool member its game drew when it started.

    A member flies its own games only. Its players are blocks of ``block`` slots, one batched call each:
    a game that draws it takes a free slot, reset (``reset_games``) with the game's seed. A batched
    player's per-game state has a row for every slot of its block, so a block is called on all of them or
    not at all: a free slot of a block in play flies a copy of one of its block's games, and its action
    is dropped.
    """

    def __init__(self, pool: Pool, side: str, k: int):
        self.pool, self.side, self.k = pool, side, k
        # twice a member's share of the games when the pool is full: most members fly one block (a call costs
        # a hierarchy about as much as a few hundred rows)
        self.block = min(k, -(-2 * k // (pool.fixed + pool.keep)))
        self.players: dict[str, list[BatchPlayer]] = {}
        self.slots: dict[str, np.ndarray] = {}  # a member's slots, block after block: the game each flies, -1 none
        self.member = np.zeros(k, dtype=np.int64)
        self.spec = np.full(k, "", dtype=object)  # no game has drawn yet: reset() draws them all
        self.slot = np.full(k, -1)  # each game's slot among its member's

    def _free_slot(self, spec: str) -> int:
        slots = self.slots.setdefault(spec, np.full(0, -1))
        free = np.flatnonzero(slots < 0)
        if free.size:
            return int(free[0])
        player = BatchPlayer(spec, self.side, self.block)
        player.reset([0] * self.block)
        self.players.setdefault(spec, []).append(player)
        self.slots[spec] = np.append(slots, np.full(self.block, -1))
        return len(slots)

    def reset(self, seeds: list[int], games: np.ndarray | None = None) -> None:
        """Games ``games`` (default: all) start: each draws its opponent, whose slot for it is reset with its seed."""
        games = np.arange(self.k) if games is None else np.asarray(games, dtype=np.int64)
        for g in games[self.slot[games] >= 0]:
            self.slots[self.spec[g]][self.slot[g]] = -1
        self.member[games] = self.pool.draw(games.size)
        self.spec[games] = [self.pool.members[m] for m in self.member[games]]
        for g, seed, spec in zip(games, seeds, self.spec[games]):
            slot = self.slot[g] = self._free_slot(spec)
            self.slots[spec][slot] = g
            self.players[spec][slot // self.block].reset([int(seed)], games=np.array([slot % self.block]))
        for spec in set(self.players) - set(self.spec) - set(self.pool.members):  # gone, and no game of its left
            del self.players[spec], self.slots[spec]

    def finished(self, games: np.ndarray, scores: np.ndarray) -> None:
        """The learner scored ``scores`` in ``games``, which have ended (before they restart)."""
        members = np.array([self.pool.members.index(s) if s in self.pool.members else -1 for s in self.spec[games]])
        kept = members >= 0  # a game against a member that left the pool while it was played counts for none
        self.pool.record(members[kept], np.asarray(scores)[kept])

    def act(self, obs: np.ndarray, info: dict) -> np.ndarray:
        actions = np.empty((self.k, 3))
        for spec, players in self.players.items():
            for block, player in enumerate(players):
                games = self.slots[spec][block * self.block : (block + 1) * self.block]
                flown = games >= 0
                if flown.any():
                    rows = np.where(flown, games, games[flown][0])
                    actions[games[flown]] = player.act(obs[rows], rows_info(info, rows))[flown]
        return actions


def payoff(
    learner: str, members: list[str], scenes: list[str], games: int, seed: int, backend: str = "batch", workers: int = 1
) -> dict:
    """The learner's score (wins + draws / 2) against each member, per scene and colour, over ``games`` seeded
    starts each: ``{member: {scene: {"red": score, "blue": score}}}``."""

    cells = [(m, s, c) for m in members for s in scenes for c in ("red", "blue")]
    table: dict = {m: {s: {} for s in scenes} for m in members}
    if backend == "batch":
        for member, scene, colour in cells:
            red, blue = (learner, member) if colour == "red" else (member, learner)
            table[member][scene][colour] = evaluate(red, blue, scene, games, seed, batch=games).score(colour)
        return table

    me, named = str(parse_spec(learner)), {str(parse_spec(m)): m for m in members}  # as results lines spell them
    schedule = [
        Game(*((me, str(parse_spec(m))) if c == "red" else (str(parse_spec(m)), me)), s, g)
        for m, s, c in cells
        for g in game_seeds(seed, games)
    ]
    lines = play_local(schedule, TIME_LIMIT_S, workers) if backend == "local" else play_ray(schedule, TIME_LIMIT_S)
    tally: dict = {}
    for line in lines:
        colour = "red" if line["red"] == me else "blue"
        member = named[line["blue"] if colour == "red" else line["red"]]
        tally.setdefault((member, line["scenario"], colour), []).append(points(line.get("winner"), colour))
    for (member, scene, colour), scores in tally.items():
        table[member][scene][colour] = float(np.mean(scores))
    return table


class League:
    """A trainer's league: the pool (a resumed run's read back from ``OUT/league.json``), a snapshot of the
    learner put into it every ``league_snapshot_every`` counts (env steps or episodes), and the payoff table at
    each evaluation. ``plugin`` flies a snapshot's folder; ``save`` writes the learner into one; ``count``: the
    run's count now (its draws are seeded from the run's seed plus it, so that a resumed run draws afresh)."""

    def __init__(
        self,
        config: TrainConfig,
        out: Path,
        plugin: str,
        save: Callable[[Path], None],
        count: int,
        resume: bool,
        digits: int = 12,
    ):
        self.config, self.out, self.plugin, self.save, self.last, self.digits = config, out, plugin, save, count, digits
        self.pool = Pool(fixed_opponents(config), config.league_pfsp, config.league_snapshots, config.seed + count)
        saved = read_state(out) if resume else None
        if saved is not None:
            self.pool.load(saved, out / STATE, self.flown)

    @classmethod
    def of(cls, config: TrainConfig, *args, **kwargs) -> League | None:
        """The run's league, or None where it plays ``--opponent``'s plug-ins."""
        return cls(config, *args, **kwargs) if config.opponent == LEAGUE else None

    def flown(self, folder: Path) -> str:
        return flown_by(self.plugin, folder)

    def players(self, side: str, k: int) -> LeagueOpponents:
        return LeagueOpponents(self.pool, side, k)

    def snapshot(self, count: int) -> None:
        """A snapshot of the learner into the pool, if one is due at ``count``."""
        every = self.config.league_snapshot_every
        if every and count // every > self.last // every:
            self.last = count
            folder = self.out / "league" / f"{count:0{self.digits}d}"
            folder.mkdir(parents=True, exist_ok=True)
            self.save(folder)
            self.pool.add_snapshot(self.flown(folder), folder.name)
            write_state(self.out, self.pool, None, count)

    def report(self, run, learner: Path, scenes: list[str], count: int) -> None:
        """The learner saved in ``learner`` against every member of the pool now: the payoff table, with each
        member's draw probability and recent score, to TensorBoard (``league/<member>/...`` at ``count``) and
        ``league.json``."""
        me, members, config = self.flown(learner), list(self.pool.members), self.config
        table = payoff(
            me, members, scenes, config.league_payoff_games, PAYOFF_SEED, config.league_backend, config.league_workers
        )
        for member, probability, recent in zip(members, self.pool.probabilities(), self.pool.score):
            name = tag(member)
            run.writer.add_scalar(f"league/{name}/probability", probability, count)
            run.writer.add_scalar(f"league/{name}/recent_score", recent, count)
            for scene, colours in table[member].items():
                for colour, value in colours.items():
                    run.writer.add_scalar(f"league/{name}/{scene}/{colour}", value, count)
        exploited = self.exploitability(me, count) if config.league_exploit_steps else None
        if exploited:
            run.writer.add_scalar("league/exploitability", exploited["score"], count)
        write_state(run.out, self.pool, table, count, exploited)

    def exploitability(self, me: str, count: int) -> dict:
        """A best response to the learner ``me`` now (``duel exploit``'s recipe, ``league_exploit_steps`` env
        steps, in OUT/exploit/<count>): its score over :data:`EXPLOIT_GAMES` games, with its interval."""
        from duel_agents.train.exploit import exploit  # it trains with PPO, whose trainer imports this module

        steps, config = self.config.league_exploit_steps, self.config
        folder = self.out / "exploit" / f"{count:0{self.digits}d}"
        result = exploit(me, steps, config.seed, folder, EXPLOIT_GAMES, progress=False, threads=config.threads)
        return {"score": result["score"], "ci95": result["ci95"], "steps": result["steps"], "games": result["games"]}


def write_state(out: Path, pool: Pool, table: dict | None, count: int, exploited: dict | None = None) -> None:
    """``league.json``: the pool now and every payoff table so far (``count``: the trainer's env steps or
    episodes), each with the learner's exploitability then where one was measured."""
    state = {"at": count, **pool.as_dict()}
    previous = read_state(out)
    state["payoff"] = previous.get("payoff", []) if previous else []
    if table is not None:
        state["payoff"].append({"at": count, "table": table, **({"exploitability": exploited} if exploited else {})})
    write_json(out / STATE, state)


def read_state(out: Path) -> dict | None:
    """``OUT/league.json``, checked (:class:`LeagueState`), or None where there is none; one line if it fails."""
    path = out / STATE
    if not path.exists():
        return None
    return read.read_model(path, LeagueState, read.LEAGUE).model_dump(exclude_unset=True)
