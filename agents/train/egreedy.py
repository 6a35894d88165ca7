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
``provenance.json``, ``tb/``.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from duel_agents.envs.selector_env import ChooserGames
from duel_agents.options import NAMES, OBS_SIZE
from duel_agents.policies.selector import SelectorNet, save_selector
from duel_agents.torch_threads import torch
from duel_agents.train.config import setting
from duel_agents.train.loop import Run
from duel_agents.train.selector import greedy_score, option_paths, split_opponents

from duel.errors import DuelError


@dataclass(frozen=True)
class EGreedyConfig:
    episodes: int = setting(6_400, "training episodes, all games together")
    games: int = setting(64, "games played at once")
    learning_rate: float = setting(1e-3, "Adam's step size")
    gamma: float = setting(0.995, "discount per env step: an option that ran tau steps is discounted by gamma^tau")
    epsilon_start: float = setting(1.0, "probability of a random option at the start")
    epsilon_end: float = setting(0.05, "probability of a random option after epsilon_episodes")
    epsilon_episodes: int = setting(3_200, "episodes over which epsilon falls linearly")
    batch_size: int = setting(256, "transitions per gradient step")
    buffer_size: int = setting(50_000, "transitions kept for replay")
    target_every: int = setting(250, "gradient steps between target-network copies")
    hidden: tuple = setting((64, 64), "hidden layer widths, comma-separated")
    reward_set: str = setting("paper", "the option rewards summed into r(tau): paper or corrected")
    draw_return: float = setting(-3.0, "return of a game nobody won (eq. 9: -3, as a loss)")
    opponent: str = setting("scripted", "blue plug-in, or a comma-separated mix")
    scenario: str = setting(
        "training,active_capture,pursued", "the scenario the games start from, or a comma-separated mix"
    )
    eval_every: int = setting(640, "episodes between greedy evaluations and checkpoints")
    eval_games: int = setting(200, "games per opponent in each evaluation")


PRESETS = {"fast": EGreedyConfig()}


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
        return (
            torch.as_tensor(self.s[i]),
            torch.as_tensor(self.g[i]),
            torch.as_tensor(self.r[i]),
            torch.as_tensor(self.s2[i]),
            torch.as_tensor(self.tau[i]),
            torch.as_tensor(self.end[i]),
        )


def train(
    preset: str | None = None,
    seed: int = 0,
    out: str | Path = "runs/egreedy",
    options: str | None = None,
    progress: bool = True,
    **overrides,
) -> dict:
    """Train the ε-greedy baseline; returns the provenance written beside it."""
    out, preset = Path(out), preset or "fast"
    if preset not in PRESETS:
        raise DuelError(f"unknown preset {preset!r}; known: {', '.join(PRESETS)}")
    config = replace(PRESETS[preset], **overrides)
    for name in (
        "episodes",
        "games",
        "epsilon_episodes",
        "batch_size",
        "buffer_size",
        "target_every",
        "eval_every",
        "eval_games",
    ):
        if getattr(config, name) < 1:
            raise DuelError(f"--{name.replace('_', '-')} must be at least 1, got {getattr(config, name)}")
    try:
        opponents = split_opponents(config.opponent)
    except DuelError as err:
        raise DuelError(f"--opponent: {err}") from None
    paths = option_paths(options)
    run = Run(
        "egreedy",
        config,
        out,
        command=["--preset", preset, "--seed", str(seed), "--out", str(out)]
        + (["--options", str(options)] if options else []),
        resume=False,
        total_steps=None,
        progress=progress,
        count_key="episodes",
    )
    run.record.update(
        preset=preset,
        seed=seed,
        options=options,
        option_checkpoints=paths,
        checkpoint="selector.pt: the evaluation with the highest mean greedy score (wins + draws/2)",
    )
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    net = SelectorNet(config.hidden)
    target = copy.deepcopy(net)
    optimiser = torch.optim.Adam(net.parameters(), lr=config.learning_rate)
    chooser = EpsilonGreedy(net, rng)
    games = ChooserGames(
        chooser,
        paths,
        opponents,
        config.games,
        config.scenario,
        seed=seed,
        reward_set=config.reward_set,
        draw_return=config.draw_return,
    )
    replay = Replay(config.buffer_size)
    last = [None] * config.games  # each game's latest decision: (seen, option, clock)
    episodes = updates = 0
    with run:
        while episodes < config.episodes:
            chooser.epsilon = config.epsilon_start + (config.epsilon_end - config.epsilon_start) * min(
                1.0, episodes / config.epsilon_episodes
            )
            events = games.step()
            replay.add_decisions(events, last)
            if replay.count >= config.batch_size:
                q_learning_step(net, target, optimiser, replay.sample(rng, config.batch_size), config.gamma)
                updates += 1
                if updates % config.target_every == 0:
                    target.load_state_dict(net.state_dict())
            episodes += events.ended.size
            run.advance(config.games)
            if run.due(config.eval_every, episodes, config.episodes):
                save_selector(net, out / "last", paths, {"trained_episodes": episodes}, kind="q_values")
                score = greedy_score(
                    out / "last", opponents, config.scenario, config.eval_games, plugin="egreedy_option"
                )
                run.record.update(episodes=episodes, gradient_steps=updates)
                run.evaluated(
                    {"episodes": episodes, "epsilon": chooser.epsilon, **score},
                    save_best=lambda done=episodes: save_selector(
                        net, out, paths, {"trained_episodes": done}, kind="q_values"
                    ),
                )
    return run.record


def q_learning_step(net: SelectorNet, target: SelectorNet, optimiser, batch, gamma: float) -> None:
    """One SMDP Q-learning step: Q(s, g) towards R at a game's end, else gamma^tau max_g' Q_target(s', g')."""
    s, g, r, s2, tau, end = batch
    with torch.no_grad():
        y = torch.where(end, r, gamma**tau * target(s2).max(dim=-1).values)
    q = net(s).gather(1, g[:, None])[:, 0]
    loss = torch.nn.functional.smooth_l1_loss(q, y)
    optimiser.zero_grad()
    loss.backward()
    optimiser.step()
