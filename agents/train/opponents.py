"""Whom a trainer's games are played against: the ``--opponent`` plug-ins, or a league (``--opponent league``:
:mod:`duel_agents.train.league`) kept by :class:`League` for any trainer, whatever its learner is."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from duel_agents.train import league
from duel_agents.train.config import LEAGUE, TrainConfig

from duel.errors import DuelError
from duel.plugins import load_agent, parse_spec, split_agents

PAYOFF_SEED = 30_000
"""The league's payoff table's games: neither training's starts nor the evaluations' (10,000)."""


def split_opponents(text: str) -> list[str]:
    """A comma-separated mix -> plug-in specs, each loaded once here so a bad one fails before training."""
    specs = split_agents(text)
    for spec in specs:
        load_agent(parse_spec(spec))
    return specs


def checked_opponents(text: str, flag: str) -> list[str]:
    """:func:`split_opponents`, a fault one line naming ``flag``."""
    try:
        return split_opponents(text)
    except DuelError as err:
        raise DuelError(f"{flag}: {err}") from None


def fixed_opponents(config: TrainConfig) -> list[str]:
    """The opponents that do not learn: ``--opponent``'s, or a league's fixed members."""
    if config.opponent == LEAGUE:
        return checked_opponents(config.league_members, "--league-members")
    return checked_opponents(config.opponent, "--opponent")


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
        self.pool = league.Pool(
            fixed_opponents(config), config.league_pfsp, config.league_snapshots, config.seed + count
        )
        saved = league.read_state(out) if resume else None
        if saved is not None:
            self.pool.load(saved, out / league.STATE, self.flown)

    @classmethod
    def of(cls, config: TrainConfig, *args, **kwargs) -> League | None:
        """The run's league, or None where it plays ``--opponent``'s plug-ins."""
        return cls(config, *args, **kwargs) if config.opponent == LEAGUE else None

    def flown(self, folder: Path) -> str:
        return league.flown_by(self.plugin, folder)

    def players(self, side: str, k: int) -> league.LeagueOpponents:
        return league.LeagueOpponents(self.pool, side, k)

    def snapshot(self, count: int) -> None:
        """A snapshot of the learner into the pool, if one is due at ``count``."""
        every = self.config.league_snapshot_every
        if every and count // every > self.last // every:
            self.last = count
            folder = self.out / "league" / f"{count:0{self.digits}d}"
            folder.mkdir(parents=True, exist_ok=True)
            self.save(folder)
            self.pool.add_snapshot(self.flown(folder), folder.name)
            league.write_state(self.out, self.pool, None, count)

    def report(self, run, learner: Path, scenes: list[str], count: int) -> None:
        """The payoff table of the learner saved in ``learner`` against the pool now."""
        league.report(run, self.pool, self.flown(learner), scenes, self.config, PAYOFF_SEED, count)
