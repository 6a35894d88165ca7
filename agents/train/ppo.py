"""Train a flat policy with PPO on the batch core: ``duel train ppo --preset fast --seed 0 --out DIR``.

CleanRL's ``ppo_continuous_action.py`` on :func:`duel.batch_env`, with no Python
per game: ``games`` games step together, the opponents' plug-ins fly their
share of them through ``act_batch``, and the rollout buffers are allocated once
and written in place. The policy (:class:`duel_agents.policies.ppo_agent.PPONet`) reads the
15-vector of the options through running-normalised ``heading`` features; its
actions are a Gaussian squashed by tanh; GAE, the clipped objective and
advantage normalisation as in CleanRL.

Reward, per learner step: the outcome at the game's end (+1 win, -1 loss,
``draw_reward`` for a draw of any kind), plus with ``shaping = "angle"`` the
potential-based term gamma Phi(s') - Phi(s), Phi = ``shaping_scale`` (q_t - q_m) / pi:
worth more behind the opponent than in front of it, and leaving the optimum
unchanged (Ng et al., 1999); ``angle_range`` also counts closing in
(Phi minus ``shaping_scale`` min(d / 10 km, 1)). ``prior``: the policy's action corrects a shipped controller's
(action = prior + 2 policy, clipped), as the SAC options may.

``side``: ``red`` or ``blue`` against ``opponent`` (a comma-separated mix splits
the games evenly), or ``both``: one policy flies both colours of every game
(self-play; each game's two observations are two samples).

Output folder: ``policy.json`` + ``policy.pt`` (the best evaluation, flown by
``flat_ppo[checkpoint=DIR]``), ``last.pt`` (weights and optimiser, for
``--resume``: plain tensors), ``provenance.json``, ``tb/``.

``--resume`` goes on with the settings the provenance recorded, checked as a fresh run's are; the plug-ins
(``--opponent``, ``--league-members``, ``--eval-opponents``) it takes from its command line again, or
where they are agents duel ships by name, from the record (:func:`duel_agents.train.loop.resumed_specs`).
"""

from __future__ import annotations

import shlex
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
from duel_agents.envs.option_env import SituationStarts, VisitedStarts
from duel_agents.options import (
    NAMES,
    OPTION_STEPS,
    get_option,
    load_prior,
    option_ends,
    option_observation,
    prior_problem,
    with_prior,
)
from duel_agents.policies.hierarchy import take_info
from duel_agents.policies.policy_file import widths_problem
from duel_agents.policies.ppo_agent import PPONet, load_policy, save_policy
from duel_agents.torch_threads import torch
from duel_agents.train import league
from duel_agents.train.config import setting
from duel_agents.train.loop import (
    PROVENANCE,
    Run,
    load_state,
    previous_record,
    quoted,
    recorded_settings,
    resumed_specs,
)
from duel_agents.train.selector import split_opponents

import duel
from duel import bounds
from duel.arena.evaluate import evaluate
from duel.arena.standings import DRAW, LOSS, WIN
from duel.errors import DuelError
from duel.plugins import BatchPlayer
from duel.sim.core import SIDES
from duel.sim.observation import Q_M, Q_T, D
from duel.sim.rules import Outcome
from duel.sim.scenario import MixedStarts
from duel.threads import check_threads, set_threads

EVAL_SEED = 10_000  # evaluation starts are never training starts
PAYOFF_SEED = 30_000  # nor the league's payoff table's
LEAGUE = league.LEAGUE
GAME = "game"
SPECS = ("opponent", "league_members", "eval_opponents")
"""The settings that name plug-ins: a resume takes them from its command line, never from its folder."""


@dataclass(frozen=True)
class PPOConfig(league.LeagueSettings):
    steps: int = setting(30_000_000, "env steps in all (games x steps each)")
    games: int = setting(1024, "games played at once")
    rollout: int = setting(64, "steps of every game between updates")
    epochs: int = setting(3, "passes over each rollout")
    minibatches: int = setting(8, "minibatches per pass")
    learning_rate: float = setting(3e-4, "Adam's step size, annealed linearly to 0")
    gamma: float = setting(0.995, "discount per step")
    gae_lambda: float = setting(0.95, "GAE's lambda")
    clip: float = setting(0.2, "the surrogate's clip range")
    entropy: float = setting(0.0, "entropy bonus coefficient")
    init_log_std: float = setting(
        0.0, "the Gaussian's log std at the start (lower: explore closer to the mean, or to the prior's flight)"
    )
    value_coef: float = setting(0.5, "value loss coefficient")
    max_grad_norm: float = setting(0.5, "gradient norm clip")
    hidden: tuple = setting((64, 64), "hidden widths of actor and critic, comma-separated")
    side: str = setting(
        "red",
        "the learner's colour: red, blue, either (half its games each, against the opponents), or both (self-play)",
    )
    task: str = setting(
        "game",
        "what is learnt: game (to win it: the outcome, draw_reward and shaping) or an "
        "option, AG, QE, SC or QP (its reward and ends, rules 6-7, from starts in its situation, as red)",
    )
    option_starts: str = setting(
        "situation",
        "with --task: the option's starts, situation (drawn from random "
        "geometry and the scenes' starts) or visited (half of them states met in games "
        "the prior flies from the scenes against the opponents)",
    )
    opponent: str = setting(
        "scripted,pursuit",
        "opponent plug-in(s), comma-separated; the games split evenly; "
        "or league: the league's members and the learner's snapshots, drawn by PFSP",
    )
    scenario: str = setting("open,training,active_capture,pursued", "scenario or comma-separated mix of the starts")
    draw_reward: float = setting(-0.5, "reward of a draw (mutual capture, collision, timeout...)")
    shaping: str = setting(
        "angle",
        "per-step shaping: none, angle (potential (q_t - q_m) / pi) or "
        "angle_range (that minus the range over 10 km, capped at 1)",
    )
    shaping_scale: float = setting(0.1, "weight of the shaping potential")
    prior: str = setting(
        "none", "the shipped controller whose actions the policy corrects: pursuit, evade, hold or none"
    )
    eval_every: int = setting(5_000_000, "env steps between evaluations (and best checkpoints)")
    eval_games: int = setting(200, "games per opponent and scenario in each evaluation")
    eval_opponents: str = setting("scripted,pursuit", "opponents of the evaluations, comma-separated")
    eval_scenarios: str = setting("training,active_capture,pursued,open", "scenarios of the evaluations")
    select_by: str = setting(
        "worst",
        "what the kept policy maximises: worst (its lowest score over the evaluation cells, then the mean) or mean",
    )
    init: str = setting(
        "",
        "a PPO policy (policy.json or its folder) whose weights training starts from; its "
        "hidden widths and prior must be this run's",
    )
    threads: int = setting(1, "threads for numba and torch (1 unless both cores are this run's alone)")


PRESETS = {
    "fast": PPOConfig(),
    # The shipped flat_ppo: a correction to pure pursuit, scripted weighted 2:1 and the training scene 2:1.
    "flat_ppo": PPOConfig(
        steps=64_000_000,
        prior="pursuit",
        init_log_std=-1.0,
        shaping="angle_range",
        shaping_scale=0.3,
        opponent="scripted,scripted,pursuit",
        scenario="training,training,open,active_capture,pursued",
        eval_every=16_000_000,
        eval_games=100,
    ),
    "smoke": PPOConfig(
        steps=131_072, games=256, rollout=32, eval_every=65_536, eval_games=20, eval_scenarios="training"
    ),
}
SIDE_CHOICES = ("red", "blue", "either", "both")
SHAPINGS = ("none", "angle", "angle_range")
OPTION_STARTS = ("situation", "visited")
_DRAW = np.array([o is not Outcome.NONE and o.winner is None for o in Outcome])
_WINNER = np.array([SIDES.index(o.winner) if o.winner else -1 for o in Outcome])  # outcome code -> winning side


def make_config(preset: str | None, **overrides) -> PPOConfig:
    """The preset with the command line's settings, checked: one line naming a bad one."""
    preset = preset or "fast"
    if preset not in PRESETS:
        raise DuelError(f"unknown preset {preset!r}; known: {', '.join(PRESETS)}")
    config = replace(PRESETS[preset], **overrides)
    if config.side not in SIDE_CHOICES:
        raise DuelError(f"--side {config.side!r}: choose red, blue, either or both")
    if config.select_by not in ("worst", "mean"):
        raise DuelError(f"--select-by {config.select_by!r}: choose worst or mean")
    if config.task != GAME and config.task not in NAMES:
        raise DuelError(f"--task {config.task!r}: choose game or an option ({', '.join(NAMES)})")
    if config.task != GAME and config.side != "red":
        raise DuelError(
            f"--task {config.task}: an option is learnt as red (its starts are red's situation), "
            f"not --side {config.side}"
        )
    if config.option_starts not in OPTION_STARTS:
        raise DuelError(f"--option-starts {config.option_starts!r}: choose {' or '.join(OPTION_STARTS)}")
    if config.shaping not in SHAPINGS:
        raise DuelError(f"--shaping {config.shaping!r}: choose {' or '.join(SHAPINGS)}")
    check_threads(config.threads, "--threads")
    for name in ("steps", "rollout", "epochs", "minibatches", "eval_every"):
        if getattr(config, name) < 1:
            raise DuelError(f"--{name.replace('_', '-')} {getattr(config, name)}: must be 1 or more")
    for name in ("games", "eval_games"):  # each is one batch of games played at once
        bounds.games(getattr(config, name), f"--{name.replace('_', '-')}", most=bounds.MAX_BATCH)
    for name, low, high in (("learning_rate", 0.0, 1.0), ("gamma", 0.0, 1.0), ("clip", 0.0, 10.0)):
        if not low < getattr(config, name) <= high:
            raise DuelError(
                f"--{name.replace('_', '-')} {getattr(config, name)}: must be above {low:g}, at most {high:g}"
            )
    if not 0.0 <= config.gae_lambda <= 1.0:
        raise DuelError(f"--gae-lambda {config.gae_lambda}: must be within [0, 1]")
    if widths_problem("hidden", list(config.hidden)):  # the loader's own rule: what is saved must load
        raise DuelError(f"--hidden {config.hidden}: must be 1 to 8 widths of 1 to 4096")
    if config.prior != "none" and prior_problem(config.prior):
        raise DuelError(f"--prior: {prior_problem(config.prior)}")
    if config.steps < config.games * config.rollout:
        raise DuelError(f"--steps {config.steps}: less than one update ({config.games} games x {config.rollout} steps)")
    samples = config.games * config.rollout * (2 if config.side == "both" else 1)
    if samples < 2 * config.minibatches:
        raise DuelError(
            f"--minibatches {config.minibatches}: a rollout of {samples} samples cannot fill them "
            "(at least 2 samples each)"
        )
    if config.opponent == LEAGUE:
        if config.side == "both":
            raise DuelError("--opponent league: a league plays the learner against others; --side both is self-play")
        league.check_settings(config)
    for flag, text in (
        (("--league-members", config.league_members),)
        if config.opponent == LEAGUE
        else (("--opponent", config.opponent),)
    ) + (("--eval-opponents", config.eval_opponents),):
        try:
            split_opponents(text)
        except DuelError as err:
            raise DuelError(f"{flag}: {err}") from None
    if config.side != "both" and config.opponent != LEAGUE and len(split_opponents(config.opponent)) > config.games:
        raise DuelError(
            f"--opponent: {len(split_opponents(config.opponent))} opponents for {config.games} games; "
            "each needs one game at least"
        )
    if config.init:
        _initial(config)
    MixedStarts(config.scenario.split(","))  # a bad scenario or mix: ScenarioError, one line
    for name in config.eval_scenarios.split(","):
        duel.load_scenario(name)
    return config


class Games:
    """The batch core's games seen from the learner: its observations in, its rewards and ends out."""

    def __init__(self, config: PPOConfig, seed: int, pool: league.Pool | None = None):
        self.config, self.rng = config, np.random.default_rng(seed)
        self.option = None if config.task == GAME else get_option(config.task)
        if self.option is None:
            starts = MixedStarts(config.scenario.split(","))
            self.env = duel.batch_env(config.games, starts.scenario, seed=seed, starts=starts, threads=config.threads)
        else:
            starts = (
                SituationStarts(self.option)
                if config.option_starts == "situation"
                else VisitedStarts(
                    self.option,
                    config.prior if config.prior != "none" else "pursuit",
                    split_opponents(config.league_members if config.opponent == LEAGUE else config.opponent),
                    sorted(set(config.scenario.split(","))),
                    seed=seed,
                )
            )
            self.env = duel.batch_env(
                config.games, "training", seed=seed, starts=starts, max_steps=OPTION_STEPS, threads=config.threads
            )
            self.running = np.full(config.games, self.option.index)
        self.sides = [0, 1] if config.side == "both" else [SIDES.index(config.side)] if config.side in SIDES else [-1]
        """The learner's sides of every game, in the order of its rows; -1: one side a game, ``side_of``."""
        half = config.games // 2 if config.side == "either" else config.games * (config.side == "red")
        self.side_of = (np.arange(config.games) >= half).astype(np.int64)  # the learner's side in each game
        self.prior = load_prior(None if config.prior == "none" else config.prior)
        self.obs, self.info = self.env.reset()
        if pool is not None:  # (its games, its side, the player): each colour's games draw from the league
            self.opponents = [
                (rows, 1 - side, league.LeagueOpponents(pool, SIDES[1 - side], len(rows)))
                for side, rows in self._halves()
            ]
        else:
            self.opponents = (
                []
                if config.side == "both"
                else [
                    (rows, 1 - side, BatchPlayer(spec, SIDES[1 - side], len(rows)))
                    for side, games in self._halves()
                    for rows, spec in zip(
                        np.array_split(games, len(split_opponents(config.opponent))), split_opponents(config.opponent)
                    )
                ]
            )
        for rows, _, player in self.opponents:
            player.reset(self._seeds(len(rows)))
        self.actions = np.zeros((config.games, 2, 3))
        self.potential = self._potential(self.obs)
        self.tally = np.zeros(3)  # the learner's wins, draws, losses since the last take_tally

    def seen(self) -> np.ndarray:
        """The learner's option observations (learners, 15), side after side (by game where it has one side)."""
        if self.sides == [-1]:
            seen = np.empty((self.config.games, 15), dtype=np.float32)
            for side, rows in self._halves():
                seen[rows] = option_observation(self.obs[rows, side], take_info(self.info, rows), side)
            return seen
        return np.concatenate([option_observation(self.obs[:, s], self.info, s) for s in self.sides])

    def step(self, policy_actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Fly the learner's actions; (rewards (learners,), ended (learners,), outcome codes (games,))."""
        n = self.config.games
        if self.sides == [-1]:
            for side, rows in self._halves():
                self.actions[rows, side] = with_prior(
                    self.prior, self.obs[rows, side], take_info(self.info, rows), policy_actions[rows]
                )
        else:
            for k, s in enumerate(self.sides):
                self.actions[:, s] = with_prior(
                    self.prior, self.obs[:, s], self.info, policy_actions[k * n : (k + 1) * n]
                )
        for rows, other, player in self.opponents:
            self.actions[rows, other] = player.act(self.obs[rows, other], take_info(self.info, rows))
        self.obs, rewards, over, timeout, self.info = self.env.step(self.actions)
        outcome = self.info["outcome"]
        if self.option is not None:
            reward, ended, scores = self._option_step(over, timeout, outcome)
        else:
            ended = outcome != 0
            winner = _WINNER[outcome]
            scores = np.where(winner == self.side_of, WIN, np.where(winner == -1, DRAW, LOSS))
            if ended.any():
                for s in self.sides:
                    mine = self.side_of[ended] if s == -1 else s
                    won = winner[ended]
                    self.tally += [(won == mine).sum(), (won == -1).sum(), (won == 1 - mine).sum()]
            reward = (
                rewards[np.arange(n), self.side_of][None] if self.sides == [-1] else rewards[:, self.sides].T.copy()
            )
            reward = reward + self.config.draw_reward * _DRAW[outcome]
            after = np.where(ended, 0.0, self._potential(self.info["final_obs"]))
            reward += self.config.gamma * after - self.potential
            self.potential = self._potential(self.obs)
        for rows, other, player in self.opponents:
            restarted = np.flatnonzero(ended[rows])
            if restarted.size:
                if isinstance(player, league.LeagueOpponents):
                    player.finished(restarted, scores[rows[restarted]])
                player.reset(self._seeds(restarted.size), games=restarted)
        return reward.ravel(), np.tile(ended, len(self.sides)), outcome

    def _option_step(self, over, timeout, outcome) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """An option's episodes (the learner red): its reward, and each episode's end (success, failure, the
        game's end or 500 steps), after which the game restarts from a start in the option's situation.
        The learner's score: 1 a success, 0 a failure, 1/2 neither (500 steps)."""
        final = self.info["final_obs"][:, 0]
        captured = outcome == Outcome.RED_CAPTURE
        success, failure = option_ends(self.running, final, captured, self.info["rules"])
        failure = (failure | (over & ~captured)) & ~success  # losing the game fails the option
        ended = success | failure | over | timeout
        reward = self.option.reward(
            "corrected", final, success | captured, failure, self.config.gamma, self.info["rules"]
        )
        self.tally += [success.sum(), (ended & ~success & ~failure).sum(), failure.sum()]
        going_on = np.flatnonzero(ended & (outcome == Outcome.NONE))  # the option ended, the game did not
        if going_on.size:
            self.obs = self.env.restart(going_on)
            self.info.update(self.env.state_info())
        return reward[None], ended, np.where(success, WIN, np.where(failure, LOSS, DRAW))

    def take_tally(self) -> dict:
        """The learner's win, draw and loss rates over the games that ended since the last call."""
        wins, draws, losses = self.tally / max(self.tally.sum(), 1.0)
        self.tally[:] = 0
        return {"charts/win_rate": wins, "charts/draw_rate": draws, "charts/loss_rate": losses}

    def _potential(self, obs: np.ndarray) -> np.ndarray:
        if self.config.shaping == "none":
            return np.zeros((len(self.sides), self.config.games))
        mine = obs[np.arange(len(obs)), self.side_of][:, None] if self.sides == [-1] else obs[:, self.sides]
        q = mine[..., [Q_M, Q_T]].astype(np.float64)  # (games, sides, [q_m, q_t])
        potential = (q[..., 1] - q[..., 0]) / np.pi
        if self.config.shaping == "angle_range":
            potential -= np.minimum(mine[..., D].astype(np.float64) / 10_000.0, 1.0)
        return (self.config.shaping_scale * potential).T

    def _halves(self):
        """(the learner's side, its games) for each side it plays in some game."""
        return [(side, np.flatnonzero(self.side_of == side)) for side in (0, 1) if (self.side_of == side).any()]

    def _seeds(self, k: int) -> list[int]:
        return [int(s) for s in self.rng.integers(2**63, size=k)]


def _resumed(out: Path, preset: str | None, overrides: dict) -> tuple[str, int, dict]:
    """The preset, seed and settings the run in ``out`` goes on with, or one line saying why it cannot."""
    record = previous_record(out, "ppo")
    given = sorted(set(overrides) - {"steps", "eval_every", "threads", *SPECS})
    if preset is not None or given:
        flags = ", ".join(["--preset"] * (preset is not None) + ["--" + k.replace("_", "-") for k in given])
        raise DuelError(
            f"{out}: --resume goes on with the run's own settings; give only --steps, --eval-every "
            f"or --threads (not {flags}), and the plug-ins it flies as it recorded them"
        )
    if not (out / "last.pt").is_file():
        raise DuelError(f"--resume {out}: no last.pt there, nothing to resume from")
    preset, seed = _started(record, out / PROVENANCE)
    settings = {**asdict(PRESETS[preset]), **recorded_settings(record, PPOConfig, out)}
    settings.update(resumed_specs(out, settings, overrides, SPECS, words=(LEAGUE,)))
    try:  # checked as the run's start was, before the command line's own
        make_config(preset, **settings)
    except DuelError as err:
        raise DuelError(f"{out / PROVENANCE}: config: {err}") from None
    return preset, seed, {**settings, **overrides}


def _started(record: dict, where: Path) -> tuple[str, int]:
    """The preset and seed a run started with: recorded, or for a run from before they were, its first
    command's."""
    preset, seed = record.get("preset"), record.get("seed")
    try:
        started = shlex.split(record["commands"][0]) if preset is None or seed is None else []
        preset = preset or started[started.index("--preset") + 1]
        seed = int(started[started.index("--seed") + 1]) if seed is None else seed
    except (IndexError, ValueError):
        raise DuelError(f"{where}: no preset and seed of the run's start there") from None
    if preset not in PRESETS:
        raise DuelError(f"{where}: preset {quoted(repr(preset))} is none of {', '.join(PRESETS)}")
    if not 0 <= seed < 2**63:
        raise DuelError(f"{where}: the seed of its first command is not a whole number from 0 to 2**63 - 1")
    return preset, seed


def score(policy: Path, config: PPOConfig, seed: int = EVAL_SEED) -> dict:
    """The saved policy's deterministic play on held-out starts: as red against every evaluation opponent
    in every evaluation scenario, and as blue against each. A cell's score is wins + draws / 2 over its games;
    ``score`` is their mean, ``worst_score`` the lowest (a controller is as good as its worst opponent)."""
    me, cells = _flown(policy), {}
    if config.task != GAME:
        return _task_score(me, config, seed)
    for opponent in split_opponents(config.eval_opponents):
        for scenario in config.eval_scenarios.split(","):
            for colour, red, blue in (("red", me, opponent), ("blue", opponent, me)):
                result = evaluate(red, blue, scenario, config.eval_games, seed, batch=config.eval_games)
                wins, _, losses = result.tally(colour)
                cells[f"{colour} vs {opponent} in {scenario}"] = {
                    "wins": wins,
                    "losses": losses,
                    "games": result.episodes,
                    "score": result.score(colour),
                }
    worst = min(cells, key=lambda k: cells[k]["score"])
    mean = float(np.mean([c["score"] for c in cells.values()]))
    return {
        "score": mean,
        "worst": worst,
        "worst_score": cells[worst]["score"],
        "worst_then_mean": cells[worst]["score"] + 1e-3 * mean,
        "cells": cells,
    }


def train(
    preset: str | None = None,
    seed: int = 0,
    out: str | Path = "runs/ppo",
    resume: bool = False,
    progress: bool = True,
    **overrides,
) -> dict:
    """Train with PPO; returns the provenance written beside the policy. A resumed run goes on with its own
    preset, seed and settings; only ``steps``, ``eval_every`` and ``threads`` may be given again."""
    out = Path(out)
    if resume:
        preset, seed, overrides = _resumed(out, preset, overrides)
    config = make_config(preset, **overrides)
    torch.manual_seed(seed)
    net = PPONet(config.hidden)
    if config.init:
        net.load_state_dict(_initial(config).state_dict())
    net.log_std.data.fill_(config.init_log_std)
    optimiser = torch.optim.Adam(net.parameters(), lr=config.learning_rate, eps=1e-5)
    prior = None if config.prior == "none" else config.prior

    def save_last():
        torch.save({"net": net.state_dict(), "optimiser": optimiser.state_dict()}, out / "last.pt")

    run = Run(
        "ppo",
        config,
        out,
        command=["--preset", preset or "fast", "--seed", str(seed), "--out", str(out)] + ["--resume"] * resume,
        resume=resume,
        total_steps=config.steps,
        progress=progress,
        save_last=save_last,
        score_key="worst_then_mean" if config.select_by == "worst" else "score",
    )
    run.record.update(
        preset=preset or "fast",
        seed=seed,
        checkpoint="policy.json + policy.pt: the evaluation "
        f"whose {'worst cell' if config.select_by == 'worst' else 'mean'} scored best",
    )
    set_threads(config.threads)
    if resume:

        def go_on(last: dict) -> None:
            net.load_state_dict(last["net"])
            optimiser.load_state_dict(last["optimiser"])

        load_state(out / "last.pt", go_on)
    torch.manual_seed(seed + run.env_steps)
    pool = None
    if config.opponent == LEAGUE:
        pool = league.Pool(
            split_opponents(config.league_members), config.league_pfsp, config.league_snapshots, seed + run.env_steps
        )
        saved = league.read_state(out) if resume else None
        if saved is not None:
            pool.load(saved, out / league.STATE, _flown)
    games = Games(config, seed + run.env_steps, pool)
    snapshot_every = config.league_snapshot_every if pool is not None else 0
    last_snapshot = run.env_steps
    learners, size = config.games * len(games.sides), net.features.features_dim
    x = torch.zeros((config.rollout, learners, size))
    u, logp = torch.zeros((config.rollout, learners, 3)), torch.zeros((config.rollout, learners))
    value, reward, done = (torch.zeros((config.rollout, learners)) for _ in range(3))
    with run:
        while run.env_steps < config.steps:
            for group in optimiser.param_groups:
                group["lr"] = config.learning_rate * (1.0 - run.env_steps / config.steps)
            with torch.no_grad():
                for t in range(config.rollout):
                    x[t] = net.normalised(torch.as_tensor(games.seen()), update=True)
                    dist = net.distribution(x[t])
                    u[t] = dist.sample()
                    logp[t], value[t] = dist.log_prob(u[t]).sum(1), net.value(x[t])
                    r, ended, _ = games.step(torch.tanh(u[t]).numpy().astype(np.float64))
                    reward[t], done[t] = torch.as_tensor(r), torch.as_tensor(ended, dtype=torch.float32)
                advantage = gae(
                    reward,
                    done,
                    value,
                    net.value(net.normalised(torch.as_tensor(games.seen()))),
                    config.gamma,
                    config.gae_lambda,
                )
            stats = update(
                net,
                optimiser,
                config,
                x.flatten(0, 1),
                u.flatten(0, 1),
                logp.flatten(),
                advantage.flatten(),
                (advantage + value).flatten(),
            )
            run.advance(
                config.games * config.rollout,
                **stats,
                **games.take_tally(),
                **{"charts/steps_per_s": run.steps_per_s()},
            )
            if snapshot_every and run.env_steps // snapshot_every > last_snapshot // snapshot_every:
                last_snapshot = run.env_steps
                folder = out / "league" / f"{run.env_steps:012d}"
                folder.mkdir(parents=True, exist_ok=True)
                save_policy(net, folder / "policy.json", prior, {"env_steps": run.env_steps})
                pool.add_snapshot(_flown(folder), folder.name)
                league.write_state(out, pool, None, run.env_steps)
            if run.due(config.eval_every):
                save_policy(net, out / "last_policy.json", prior)
                if pool is not None:
                    league.report(
                        run,
                        pool,
                        _flown(out / "last_policy.json"),
                        config.eval_scenarios.split(","),
                        config,
                        PAYOFF_SEED,
                        run.env_steps,
                    )
                run.evaluated(
                    score(out / "last_policy.json", config),
                    save_best=lambda: save_policy(net, out / "policy.json", prior, {"env_steps": run.env_steps}),
                )
    return run.record


def _task_score(me: str, config: PPOConfig, seed: int) -> dict:
    """An option's task success against every evaluation opponent, on held-out starts in its situation;
    ``score`` is the mean, ``worst_score`` the lowest."""
    from duel_agents.train.sac_option import task_score  # SB3 loads only for an option task's score

    cells = {
        f"{config.task} vs {opponent}": task_score(config.task, me, config.eval_games, seed, opponent)
        for opponent in split_opponents(config.eval_opponents)
    }
    cells = {
        key: {"successes": c["successes"], "games": c["episodes"], "score": c["success_rate"]}
        for key, c in cells.items()
    }
    worst = min(cells, key=lambda k: cells[k]["score"])
    mean = float(np.mean([c["score"] for c in cells.values()]))
    return {
        "score": mean,
        "worst": worst,
        "worst_score": cells[worst]["score"],
        "worst_then_mean": cells[worst]["score"] + 1e-3 * mean,
        "cells": cells,
    }


def _initial(config: PPOConfig) -> PPONet:
    """The network of ``--init``, or one line saying why it cannot start this run."""
    try:
        start, meta = load_policy(config.init)
    except DuelError as err:
        raise DuelError(f"--init: {err}") from None
    prior = None if config.prior == "none" else config.prior
    if tuple(meta["hidden"]) != tuple(config.hidden) or meta["prior"] != prior:
        raise DuelError(
            f"--init {config.init}: hidden {meta['hidden']} and prior {meta['prior']} are not this "
            f"run's ({list(config.hidden)}, {prior})"
        )
    return start


def _flown(policy: Path) -> str:
    return league.flown_by("flat_ppo", policy)


def gae(reward, done, value, next_value, gamma: float, lam: float) -> torch.Tensor:
    """Generalised advantage estimates; ``done[t]``: the game ended at step t (the next row is a new game)."""
    advantage, running = torch.zeros_like(reward), torch.zeros_like(next_value)
    for t in reversed(range(len(reward))):
        following = next_value if t == len(reward) - 1 else value[t + 1]
        going_on = 1.0 - done[t]
        delta = reward[t] + gamma * following * going_on - value[t]
        advantage[t] = running = delta + gamma * lam * going_on * running
    return advantage


def update(net: PPONet, optimiser, config: PPOConfig, x, u, old_logp, advantage, returns) -> dict:
    """CleanRL's clipped-surrogate epochs over one rollout; the last minibatch's losses, for TensorBoard."""
    size = len(x) // config.minibatches
    for _ in range(config.epochs):
        order = torch.randperm(len(x))
        for start in range(0, size * config.minibatches, size):
            mb = order[start : start + size]
            dist = net.distribution(x[mb])
            ratio = (dist.log_prob(u[mb]).sum(1) - old_logp[mb]).exp()
            adv = (advantage[mb] - advantage[mb].mean()) / (advantage[mb].std() + 1e-8)
            policy_loss = torch.max(-adv * ratio, -adv * ratio.clamp(1 - config.clip, 1 + config.clip)).mean()
            value_loss = 0.5 * ((net.value(x[mb]) - returns[mb]) ** 2).mean()
            entropy = dist.entropy().sum(1).mean()
            loss = policy_loss - config.entropy * entropy + config.value_coef * value_loss
            optimiser.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(net.parameters(), config.max_grad_norm)
            optimiser.step()
    return {
        "losses/policy": policy_loss.item(),
        "losses/value": value_loss.item(),
        "losses/entropy": entropy.item(),
        "charts/std": net.log_std.exp().mean().item(),
    }


__all__ = ["PRESETS", "PPOConfig", "score", "train"]
