"""Train the ε-greedy option baseline: ``duel train egreedy --preset fast --seed 0 --out DIR``.

The "traditional" option method the paper improves on (§3.2): a Q-network
over the same option observation as the selector gives each option's value,
learnt by SMDP Q-learning, and the chooser takes the option of highest value,
a random one with probability ε while training. Same options, same games
(:class:`duel_agents.envs.selector_env.ChooserGames`), same eq. 9 return at the end of
a game, so that only the choosing differs from the PG selector.

A transition runs from one decision to the next (or to the game's end): an
option chosen at s that ran tau steps to s' gives the target

    y = R                              at the game's end (eq. 9: r(tau)/T on a capture, -3 otherwise)
    y = gamma^tau max_g' Q_target(s', g')   otherwise

and Q(s, g) is regressed on y (Huber loss) from a replay buffer; the target
network follows every ``target_every`` updates. ε falls linearly from
``epsilon_start`` to ``epsilon_end`` over the first ``epsilon_episodes``.

Output folder: ``selector.pt`` + ``selector.json`` (kind ``q_values``; the
best greedy evaluation, flown by ``egreedy_option[checkpoint=DIR]``),
``provenance.json``, ``tb/``. With ``--opponent league`` its snapshots fly as ``egreedy_option``.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from duel_agents.options import NAMES, OBS_SIZE, REWARD_SETS
from duel_agents.policies.selector import SelectorNet, save_selector
from duel_agents.torch_threads import torch
from duel_agents.train.config import TrainConfig, again, setting
from duel_agents.train.league import League
from duel_agents.train.loop import Run, at_least, choose, configure, descend
from duel_agents.train.opponents import chooser_games, fixed_opponents
from duel_agents.train.scores import greedy_score, option_paths

from duel.threads import set_threads


@dataclass(frozen=True)
class EGreedyConfig(TrainConfig):
    steps: int = again("steps", 6_400, "training episodes, all games together", "episodes")
    scenario: str = again("scenario", "training,active_capture,pursued")
    eval_every: int = again("eval_every", 640, "episodes between greedy evaluations and checkpoints")
    league_snapshot_every: int = again(
        "league_snapshot_every",
        1_000,
        "with --opponent league: episodes between snapshots of the Q-network (flown as egreedy_option) put "
        "into the pool (0: none)",
    )
    options: str = setting("", "folder holding AG/best.json ... QP/best.json (default: the shipped options)")
    learning_rate: float = setting(1e-3, "Adam's step size")
    gamma: float = setting(0.995, "discount per env step: an option that ran tau steps is discounted by gamma^tau")
    epsilon_start: float = setting(1.0, "probability of a random option at the start")
    epsilon_end: float = setting(0.05, "probability of a random option after epsilon_episodes")
    epsilon_episodes: int = setting(3_200, "episodes over which epsilon falls linearly")
    batch_size: int = setting(256, "transitions per gradient step")
    buffer_size: int = setting(50_000, "transitions kept for replay")
    target_every: int = setting(250, "gradient steps between target-network copies")
    reward_set: str = setting("paper", "the option rewards summed into r(tau): paper or corrected")
    draw_return: float = setting(-3.0, "return of a game nobody won (eq. 9: -3, as a loss)")


PRESETS = {"fast": EGreedyConfig()}


def checked(config: EGreedyConfig) -> EGreedyConfig:
    """``config``, or one line naming its first setting that cannot run (after those every trainer shares)."""
    at_least(config, 1, "epsilon_episodes", "batch_size", "buffer_size", "target_every")
    choose(config, "reward_set", REWARD_SETS)
    fixed_opponents(config)
    return config


class EpsilonGreedy:
    """A random option with probability ``epsilon``, else the one of highest Q-value."""

    def __init__(self, net: SelectorNet, rng: np.random.Generator):
        self.net, self.rng, self.epsilon = net, rng, 1.0

    def __call__(self, seen: np.ndarray, info: dict) -> np.ndarray:
        with torch.no_grad():
            best = self.net(torch.as_tensor(seen)).argmax(dim=-1).numpy()
        explore = self.rng.random(len(seen)) < self.epsilon
        return np.where(explore, self.rng.integers(len(NAMES), size=len(seen)), best)


class Replay:
    """SMDP transitions (s, g, y-parts) in a ring buffer."""

    def __init__(self, size: int):
        self.s = np.zeros((size, OBS_SIZE), dtype=np.float32)
        self.s2 = np.zeros((size, OBS_SIZE), dtype=np.float32)
        self.g = np.zeros(size, dtype=np.int64)
        self.r = np.zeros(size, dtype=np.float32)
        self.tau = np.zeros(size, dtype=np.float32)
        self.end = np.zeros(size, dtype=bool)
        self.size, self.count = size, 0

    def add(self, s, g, r, s2, tau, end) -> None:
        i = self.count % self.size
        self.s[i], self.g[i], self.r[i], self.s2[i], self.tau[i], self.end[i] = s, g, r, s2, tau, end
        self.count += 1

    def add_decisions(self, events, last: list) -> None:
        """The transitions the games' new decisions and ends close; ``last`` holds each game's open one."""
        for g, seen, chosen, clock in zip(events.decided, events.seen, events.chosen, events.clock):
            if last[g] is not None:
                self.add(last[g][0], last[g][1], 0.0, seen, clock - last[g][2], False)
            last[g] = (seen, int(chosen), int(clock))
        for g, value, steps in zip(events.ended, events.returns, events.steps):
            self.add(last[g][0], last[g][1], value, last[g][0], steps - last[g][2], True)
            last[g] = None

    def sample(self, rng: np.random.Generator, k: int):
        i = rng.integers(min(self.count, self.size), size=k)
        return tuple(torch.as_tensor(column[i]) for column in (self.s, self.g, self.r, self.s2, self.tau, self.end))


class QLearner:
    """The Q-network, its target copy (which follows every ``target_every`` updates), its optimiser and its
    generator: SMDP Q-learning from a replay buffer."""

    def __init__(self, config: EGreedyConfig):
        self.config = config
        torch.manual_seed(config.seed)
        self.rng = np.random.default_rng(config.seed)
        self.net = SelectorNet(config.hidden)
        self.target = copy.deepcopy(self.net)
        self.optimiser = torch.optim.Adam(self.net.parameters(), lr=config.learning_rate)
        self.episodes = self.updates = 0

    def epsilon(self) -> float:
        """ε now: from ``epsilon_start`` to ``epsilon_end``, linearly over the first ``epsilon_episodes``."""
        c = self.config
        return c.epsilon_start + (c.epsilon_end - c.epsilon_start) * min(1.0, self.episodes / c.epsilon_episodes)

    def learn(self, replay: Replay) -> None:
        """Once the buffer holds a batch, one step: Q(s, g) towards R at a game's end, else
        gamma^tau max_g' Q_target(s', g')."""
        if replay.count < self.config.batch_size:
            return
        s, g, r, s2, tau, end = replay.sample(self.rng, self.config.batch_size)
        with torch.no_grad():
            y = torch.where(end, r, self.config.gamma**tau * self.target(s2).max(dim=-1).values)
        descend(self.optimiser, torch.nn.functional.smooth_l1_loss(self.net(s).gather(1, g[:, None])[:, 0], y))
        self.updates += 1
        if self.updates % self.config.target_every == 0:
            self.target.load_state_dict(self.net.state_dict())


def train(
    preset: str | None = None,
    seed: int | None = None,
    out: str | Path = "runs/egreedy",
    progress: bool = True,
    **settings,
) -> dict:
    """Train the ε-greedy baseline; returns the provenance written beside it. ``settings``: :class:`EGreedyConfig`
    fields."""
    out, settings = Path(out), {**settings, **({} if seed is None else {"seed": seed})}
    preset, config = configure("egreedy", EGreedyConfig, PRESETS, checked, out, preset, settings, False, "")
    opponents, paths = fixed_opponents(config), option_paths(config.options)
    run = Run(
        "egreedy", config, out, preset=preset, resume=False, total_steps=None, progress=progress, count_key="episodes"
    )
    run.record.update(
        option_checkpoints=paths,
        checkpoint="selector.pt: the evaluation with the highest mean greedy score (wins + draws/2)",
    )
    set_threads(config.threads)
    learner = QLearner(config)
    chooser = EpsilonGreedy(learner.net, learner.rng)

    def save(folder: Path) -> None:
        save_selector(learner.net, folder, paths, {"trained_episodes": learner.episodes}, kind="q_values")

    def save_last() -> None:  # also what Ctrl-C keeps: the learner as it stands and the episodes it has seen
        save(out / "last")
        run.record.update(episodes=learner.episodes, gradient_steps=learner.updates)

    run.save_last = save_last
    league_run = League.of(config, out, "egreedy_option", save, 0, False, digits=9)
    games = chooser_games(config, chooser, paths, league_run, opponents)
    replay = Replay(config.buffer_size)
    last = [None] * config.games  # each game's latest decision: (seen, option, clock)
    with run:
        while learner.episodes < config.steps:
            chooser.epsilon = learner.epsilon()
            events = games.step()
            replay.add_decisions(events, last)
            learner.learn(replay)
            learner.episodes += events.ended.size
            run.advance(config.games)
            if league_run:
                league_run.snapshot(learner.episodes)
            if run.due(config.eval_every, learner.episodes, config.steps):
                save_last()
                if league_run:
                    league_run.report(run, out / "last", config.scenario.split(","), learner.episodes)
                score = greedy_score(out / "last", opponents, config.scenario, config.eval_games, "egreedy_option")
                run.evaluated(
                    {"episodes": learner.episodes, "epsilon": chooser.epsilon, **score}, save_best=lambda: save(out)
                )
    return run.record
