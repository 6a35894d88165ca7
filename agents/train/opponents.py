"""Whom a trainer's games are played against: the ``--opponent`` plug-ins, or a league's fixed members
(``--opponent league``: :class:`duel_agents.train.league.League`, for any trainer, whatever its learner is)."""

from __future__ import annotations

from duel_agents.envs.selector_env import ChooserGames
from duel_agents.train.config import LEAGUE, TrainConfig

from duel.errors import DuelError
from duel.plugins import load_agent, parse_spec, split_agents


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


def chooser_games(config: TrainConfig, chooser, paths: list[str], league_run, opponents, episodes=0) -> ChooserGames:
    """A chooser trainer's games, against the league's players or the fixed ``opponents``; a resumed run
    (``episodes`` played) restarts the games that were in play at its checkpoint, from a seed of its own."""
    blue = league_run.players("blue", config.games) if league_run else opponents
    seed = config.seed + 7919 * episodes
    return ChooserGames(
        chooser, paths, blue, config.games, config.scenario, seed, config.reward_set, episodes, config.draw_return
    )
