"""Train the PG-option selector by policy gradient: ``duel train selector --preset fast --seed 0 --out DIR``.

Read it top to bottom: the settings (one dataclass, its presets), the return
of an episode (eq. 9), the loss (eq. 15), then :func:`train`, one loop over
batched game steps.

Many games are played at once on :func:`duel.batch_env`; red is the
hierarchy (:class:`duel_agents.policies.hierarchy.Hierarchy`) with the four trained options
evaluated batched in torch, its chooser sampling the selector's softmax. Each
game records its decisions (the option observation at the moment and the
option chosen); when it ends, every decision of the episode gets the
episode's return (eq. 9):

    R = r(tau) / total_steps   if red captured (success)
    R = -3                     otherwise (captured, crashed, collided, timed out)

where r(tau) sums the per-step rewards of the options that ran (the
``reward_set``'s). The update is REINFORCE (eq. 15), gradient ascent on
sum_i log pi(g_i | s_i) (R - b) over the decisions of a batch of episodes:

- ``paper``: one episode per update, no baseline (b = 0), no entropy bonus,
  against ``scripted``, eq. 9 as printed;
- ``fast``: 64 episodes per update, b = the mean return of the last 1,000
  episodes, an entropy bonus, opponents mixed from ``scripted``, ``pursuit``
  and ``evade``, and a game nobody won returning -1.5 instead of -3, so that
  holding an opponent it cannot beat (pure pursuit) to a draw is worth more
  than losing to it.

- ``ppo``: the same games, updated by PPO over options instead (``--algo ppo``):
  each decision's return is the episode's, discounted by gamma^tau over the
  steps left (semi-Markov), minus a value head's estimate, through the clipped
  surrogate for ``ppo_epochs`` passes over each batch of 64 episodes.

Every ``eval_every`` episodes the selector is flown greedily (its most
probable option) in 200 seeded games per opponent, seeds no training game
uses; ``selector.pt`` keeps the one with the best mean score (wins + draws/2).

Output folder: ``selector.pt`` + ``selector.json`` (the best greedy
evaluation so far: ``pg_option[checkpoint=DIR]`` flies it), ``last/`` (the
latest weights and optimiser, for ``--resume``), ``provenance.json``,
``curve.png`` (the success rate every 50 episodes beside the paper's Figure 8)
and ``tb/`` (TensorBoard). Every file is written beside its name and moved
into place; Ctrl-C and SIGTERM save and exit.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from duel_agents.options import NAMES, REWARD_SETS, WITH_FLAT
from duel_agents.policies.option_agent import check_option_file, option_file
from duel_agents.policies.selector import SelectorNet, load_selector, save_selector
from duel_agents.torch_threads import torch
from duel_agents.train.config import TrainConfig, again, setting
from duel_agents.train.league import League
from duel_agents.train.loop import MOST, Run, at_least, choose, configure, descend, load_state, save_state
from duel_agents.train.opponents import chooser_games, fixed_opponents
from duel_agents.train.scores import greedy_score, option_paths

from duel.arena.fingerprint import file_sha256
from duel.errors import DuelError
from duel.io.files import replacing_path
from duel.threads import set_threads

CURVE_EVERY = 50
"""Episodes per point of the success curve (the paper's Figure 8)."""
PAPER_CURVE = (7200, 0.82)
"""Figure 8: the paper's selector settles at about 82% after about 7,200 episodes."""
LAST = "last/state.pt"
"""What a resume goes on from: the learner's weights, optimisers, generator and counts."""


@dataclass(frozen=True)
class SelectorConfig(TrainConfig):
    steps: int = again("steps", 10_000, "training episodes (the paper's rounds), all games together", "episodes")
    eval_every: int = again("eval_every", 1_000, "episodes between greedy evaluations and checkpoints")
    league_snapshot_every: int = again(
        "league_snapshot_every",
        1_000,
        "with --opponent league: episodes between snapshots of the selector (flown as pg_option) put into the "
        "pool (0: none)",
    )
    options: str = setting("", "folder holding AG/best.json ... QP/best.json (default: the shipped options)")
    init: str = setting("", "selector folder whose weights training starts from (trained on the same options)")
    algo: str = setting(
        "reinforce",
        "the update: reinforce (eq. 15) or ppo (a value head and the clipped "
        "surrogate, ppo_epochs passes over each batch of episodes)",
    )
    ppo_epochs: int = setting(4, "with --algo ppo: passes over each batch")
    ppo_clip: float = setting(0.2, "with --algo ppo: the surrogate's clip range")
    batch_episodes: int = setting(1, "episodes per gradient step")
    learning_rate: float = setting(1e-3, "Adam's step size")
    baseline: bool = setting(False, "subtract the mean return of the last 1,000 episodes from each return")
    entropy: float = setting(0.0, "weight of the selector's entropy in the loss", was="entropy_coef")
    value_baseline: bool = setting(
        False, "subtract a learnt value of each decision's state instead (a critic regressed on the returns)"
    )
    decision_discount: float = setting(
        1.0,
        "each decision's return is R times this to the power of the steps "
        "left in the game (1: eq. 15, every decision gets R)",
    )
    reward_set: str = setting("paper", "the option rewards summed into r(tau): paper or corrected")
    draw_return: float = setting(-3.0, "return of a game nobody won (eq. 9: -3, as a loss)")
    select_by: str = setting(
        "score",
        "what the kept checkpoint maximises: score (wins + draws/2) or success "
        "(captures; a timeout against scripted is then no better than a loss)",
    )
    flat_option: str = setting(
        "",
        "a whole-game policy (a PPO or SAC policy, or its folder) flown as a fifth "
        "option, FLAT, which runs until the game ends or for 500 steps",
    )
    without: str = setting(
        "", "options the selector never chooses, comma-separated: an ablation (what the run loses without them)"
    )
    held: str = setting(
        "pursuit",
        "opponents that no red can beat, only hold to a draw (pure pursuit ties every "
        "capture race): with --select-by success a draw against them counts as half a win",
    )


FAST = SelectorConfig(
    steps=6_400,
    batch_episodes=64,
    learning_rate=3e-3,
    baseline=True,
    entropy=0.01,
    draw_return=-1.5,
    opponent="scripted,pursuit,evade",
    eval_every=640,
)
PRESETS = {
    "paper": SelectorConfig(),
    "fast": FAST,
    "ppo": replace(FAST, algo="ppo", learning_rate=1e-3, baseline=False, decision_discount=0.999),
    # The league's selector: fast's update, against the league (scripted, pursuit, evade and its own snapshots)
    # on the paper scenes and the wide starts.
    "league": replace(
        FAST,
        opponent="league",
        scenario="training,active_capture,pursued,open",
        eval_games=100,
        league_snapshot_every=1_600,
    ),
}


def reinforce_loss(
    net: SelectorNet,
    seen: torch.Tensor,
    chosen: torch.Tensor,
    advantage: torch.Tensor,
    episodes: int,
    entropy_coef: float,
) -> tuple[torch.Tensor, float]:
    """Eq. 15 as a loss: -(1/episodes) sum_i log pi(g_i|s_i) A_i - c * mean entropy; and the entropy."""
    log_probs = torch.log_softmax(net(seen), dim=-1)
    chosen_log_prob = log_probs.gather(1, chosen[:, None])[:, 0]
    entropy = -(log_probs.exp() * log_probs).sum(dim=-1).mean()
    return -(chosen_log_prob * advantage).sum() / episodes - entropy_coef * entropy, float(entropy.detach())


class SampledChooser:
    """Training: sample each new option from the selector's softmax, with its own generator."""

    def __init__(self, net: SelectorNet, generator: torch.Generator):
        self.net, self.generator = net, generator

    def __call__(self, seen: np.ndarray, info: dict) -> np.ndarray:
        with torch.no_grad():
            probs = torch.softmax(self.net(torch.as_tensor(seen)), dim=-1)
        return torch.multinomial(probs, 1, generator=self.generator)[:, 0].numpy()


def plot_curve(curve: list[dict], path: Path, title: str) -> None:
    """The success rate every 50 episodes, and the paper's Figure 8 level, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.6), dpi=110)
    ax.plot([p["episodes"] for p in curve], [p["success_rate"] for p in curve], lw=1.2, label="this run")
    episodes, level = PAPER_CURVE
    ax.axhline(level, color="grey", ls="--", lw=1)
    paper = f"paper, Figure 8: about {level:.0%} after about {episodes:,} episodes"
    ax.plot([episodes], [level], "o", color="black", label=paper)
    ax.set(xlabel="training episodes", ylabel=f"success rate (per {CURVE_EVERY} episodes)", ylim=(0, 1.02), title=title)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    with replacing_path(path) as p:
        fig.savefig(p, format="png")
    plt.close(fig)


def checked(config: SelectorConfig) -> SelectorConfig:
    """``config``, or one line naming its first setting that cannot run (after those every trainer shares)."""
    choose(config, "select_by", ("score", "success"))
    choose(config, "algo", tuple(LEARNERS))
    choose(config, "reward_set", REWARD_SETS)
    if config.ppo_epochs < 1 or config.ppo_clip <= 0:
        raise DuelError(f"--ppo-epochs {config.ppo_epochs}, --ppo-clip {config.ppo_clip}: at least 1, above 0")
    at_least(config, 1, "batch_episodes")
    if config.steps < config.batch_episodes:
        raise DuelError(f"--steps {config.steps}: less than one update ({config.batch_episodes} episodes)")
    fixed_opponents(config)  # a league's fixed members are its evaluation's opponents
    names = WITH_FLAT if config.flat_option else NAMES
    unknown = [name for name in removed(config) if name not in names]
    if unknown or len(set(removed(config))) >= len(names):
        raise DuelError(f"--without {config.without}: name some of {', '.join(names)}, leaving one at least to choose")
    return config


def removed(config: SelectorConfig) -> tuple[str, ...]:
    """The options of ``--without``."""
    return tuple(name.strip().upper() for name in config.without.split(",") if name.strip())


def train(
    preset: str | None = None,
    seed: int | None = None,
    out: str | Path = "runs/selector",
    resume: bool = False,
    progress: bool = True,
    **settings,
) -> dict:
    """Train a selector; returns the provenance written beside it. ``settings``: :class:`SelectorConfig` fields;
    ``init``, a selector folder whose weights the training starts from (trained on the same options)."""
    out, settings = Path(out), {**settings, **({} if seed is None else {"seed": seed})}
    preset, config = configure("selector", SelectorConfig, PRESETS, checked, out, preset, settings, resume, LAST)
    opponents = fixed_opponents(config)
    paths = option_paths(config.options) + _flat_option(config.flat_option)
    start_from = None if resume else _initial_selector(config.init, paths, config)
    torch.manual_seed(config.seed)
    learner = LEARNERS[config.algo](config, config.seed, start_from, len(paths))
    run = _run(config, preset, out, resume, settings, progress, learner, paths)
    set_threads(config.threads)
    if resume:
        load_state(out / LAST, learner.load)
    snapshot = lambda folder: save_selector(learner.net, folder, paths)
    league_run = League.of(config, out, "pg_option", snapshot, learner.episodes, resume, digits=9)
    games = chooser_games(
        config, SampledChooser(learner.net, learner.generator), paths, league_run, opponents, learner.episodes
    )
    episodes = EpisodeLog(config, run.record["curve"], run.writer)
    with run:
        while learner.episodes < config.steps:
            events = games.step()
            learner.env_steps += config.games
            run.advance(config.games)
            if episodes.record(events, learner) and len(episodes.batch) >= config.batch_episodes:
                learner.update(episodes.take(), run.writer)
            if league_run:
                league_run.snapshot(learner.episodes)
            if events.ended.size and run.due(config.eval_every, learner.episodes, config.steps):
                _evaluate(run, learner, league_run, opponents, paths)
    return run.record


def _run(config: SelectorConfig, preset, out: Path, resume, given, progress, learner, paths: list[str]) -> Run:
    """The selector's run: what Ctrl-C saves (the learner, the curve) and what its provenance records."""

    def save_last():
        save_selector_state(learner, out / "last", paths, True)
        run.record["episodes"] = learner.episodes
        if run.record["curve"]:
            plot_curve(run.record["curve"], out / "curve.png", f"selector, preset {preset}, seed {config.seed}")

    run = Run(
        "selector",
        config,
        out,
        preset=preset,
        resume=resume,
        given=given,
        total_steps=None,
        progress=progress,
        save_last=save_last,
        count_key="episodes",
        score_key="success_rate" if config.select_by == "success" else "score",
    )
    run.record.update(
        option_checkpoints=paths,
        checkpoint=f"selector.pt: the evaluation with the highest mean greedy {config.select_by} over the "
        "opponents and scenarios",
    )
    run.record.setdefault("curve", [])
    return run


def _evaluate(run: Run, learner: Learner, league_run: League | None, opponents: list[str], paths: list[str]) -> None:
    """The latest selector (saved in OUT/last with its state) flown greedily against the fixed opponents, and
    the league's payoff table; the best so far kept in OUT."""
    config, out = run.config, run.out
    save_selector_state(learner, out / "last", paths, True)
    if league_run:
        league_run.report(run, out / "last", config.scenario.split(","), learner.episodes)
    held = tuple(config.held.split(",")) if config.select_by == "success" else ()  # a draw there: half a win
    score = greedy_score(out / "last", opponents, config.scenario, config.eval_games, held=held)
    run.evaluated(
        {"episodes": learner.episodes, **score}, save_best=lambda: save_selector_state(learner, out, paths, False)
    )


def _flat_option(given: str) -> list[str]:
    """The fifth option's policy (``--flat-option``), checked as data, or none."""
    if not given:
        return []
    path = option_file(given)
    try:
        check_option_file(path)
    except DuelError as err:
        raise DuelError(f"--flat-option: {err}") from None
    return [str(path)]


def _initial_selector(init: str, paths: list[str], config: SelectorConfig) -> SelectorNet | None:
    """The ``--init`` selector's net, checked against this run's options and layers (None without one)."""
    if not init:
        return None
    try:
        start_from, init_paths = load_selector(init)
    except DuelError as err:
        raise DuelError(f"--init: {err}") from None
    if [file_sha256(p) for p in init_paths] != [file_sha256(p) for p in paths]:
        raise DuelError(f"--init {init}: that selector was trained on other options than these")
    if start_from.hidden != tuple(config.hidden):
        raise DuelError(f"--init {init}: its hidden layers are {start_from.hidden}, this run's {config.hidden}")
    return start_from


class Learner:
    """The selector, its optimiser and sampling generator, the critic where the update keeps one, and the counts;
    each subclass is one update."""

    def __init__(self, config: SelectorConfig, seed: int, start_from: SelectorNet | None, options: int = len(NAMES)):
        self.config = config
        self.net = SelectorNet(config.hidden, outputs=options, without=removed(config))
        if start_from is not None:
            self.net.load_state_dict(start_from.state_dict())
        self.optimiser = torch.optim.Adam(self.net.parameters(), lr=config.learning_rate)
        self.generator = torch.Generator().manual_seed(seed)
        self.critic = SelectorNet(config.hidden, outputs=1) if config.value_baseline or config.algo == "ppo" else None
        self.critic_optimiser = (
            torch.optim.Adam(self.critic.parameters(), lr=config.learning_rate) if self.critic else None
        )
        self.episodes, self.env_steps, self.recent = 0, 0, []

    def update(self, batch: list[tuple[list, list]], writer) -> None:
        """One update on the decisions of ``batch``'s episodes: (decisions (seen, chosen), their returns) each."""
        seen = torch.as_tensor(np.array([s for episode, _ in batch for s, _ in episode]))
        chosen = torch.as_tensor([c for episode, _ in batch for _, c in episode])
        returns = torch.as_tensor([r for _, values in batch for r in values], dtype=torch.float32)
        self.step(batch, seen, chosen, returns, writer)

    def state(self) -> dict:
        state = {
            "net": self.net.state_dict(),
            "optimiser": self.optimiser.state_dict(),
            "generator": self.generator.get_state(),
            "episodes": self.episodes,
            "env_steps": self.env_steps,
            "recent": torch.tensor(self.recent[-1000:]),
        }
        if self.critic is not None:
            state.update(critic=self.critic.state_dict(), critic_optimiser=self.critic_optimiser.state_dict())
        return state

    def load(self, state: dict) -> None:
        """Go on from a :meth:`state` (read back from a file: each count and return checked before it is used)."""
        episodes, env_steps, recent = (state[key] for key in ("episodes", "env_steps", "recent"))
        if not all(type(n) is int and 0 <= n <= MOST for n in (episodes, env_steps)):
            raise ValueError(f"episodes and env_steps must be counts from 0 to {MOST:.0e}")
        if not (isinstance(recent, torch.Tensor) and recent.ndim == 1 and torch.isfinite(recent).all()):
            raise ValueError("recent must be a row of finite returns")
        self.net.load_state_dict(state["net"])
        self.optimiser.load_state_dict(state["optimiser"])
        self.generator.set_state(state["generator"])
        if self.critic is not None:
            self.critic.load_state_dict(state["critic"])
            self.critic_optimiser.load_state_dict(state["critic_optimiser"])
        self.episodes, self.env_steps, self.recent = episodes, env_steps, recent.tolist()


class Reinforce(Learner):
    """Eq. 15: gradient ascent on sum_i log pi(g_i|s_i) (R_i - b), b the recent mean return
    (``baseline``), a learnt value of s_i (``value_baseline``), or 0."""

    def step(self, batch, seen: torch.Tensor, chosen: torch.Tensor, returns: torch.Tensor, writer) -> None:
        if self.critic is not None:
            predicted = self.critic(seen)[:, 0]
            descend(self.critic_optimiser, torch.nn.functional.mse_loss(predicted, returns))
            advantage = returns - predicted.detach()
        else:
            baseline = float(np.mean(self.recent[-1000:])) if self.config.baseline else 0.0
            advantage = torch.as_tensor([r - baseline for _, values in batch for r in values], dtype=torch.float32)
        loss, entropy = reinforce_loss(self.net, seen, chosen, advantage, len(batch), self.config.entropy)
        descend(self.optimiser, loss)
        writer.add_scalar("train/entropy", entropy, self.episodes)
        writer.add_scalar("train/mean_return", float(np.mean(self.recent[-len(batch) :])), self.episodes)


class OptionPPO(Learner):
    """PPO over options: each decision's return is its game's eq. 9 return discounted by gamma^tau over the
    steps left (semi-Markov), its advantage that minus the value head's estimate; clipped surrogate epochs."""

    def step(self, batch, seen: torch.Tensor, chosen: torch.Tensor, returns: torch.Tensor, writer) -> None:
        with torch.no_grad():
            old = torch.log_softmax(self.net(seen), dim=-1).gather(1, chosen[:, None])[:, 0]
            advantage = returns - self.critic(seen)[:, 0]
            advantage = (advantage - advantage.mean()) / (advantage.std() + 1e-8) if len(advantage) > 1 else advantage
        for _ in range(self.config.ppo_epochs):
            log_probs = torch.log_softmax(self.net(seen), dim=-1)
            ratio = (log_probs.gather(1, chosen[:, None])[:, 0] - old).exp()
            clipped = ratio.clamp(1 - self.config.ppo_clip, 1 + self.config.ppo_clip)
            entropy = -(log_probs.exp() * log_probs).sum(dim=-1).mean()
            loss = torch.max(-advantage * ratio, -advantage * clipped).mean() - self.config.entropy * entropy
            descend(self.optimiser, loss)
            value_loss = torch.nn.functional.mse_loss(self.critic(seen)[:, 0], returns)
            descend(self.critic_optimiser, value_loss)
        writer.add_scalar("train/entropy", float(entropy.detach()), self.episodes)
        writer.add_scalar("train/value_loss", float(value_loss.detach()), self.episodes)


LEARNERS = {"reinforce": Reinforce, "ppo": OptionPPO}


def save_selector_state(learner: Learner, folder: Path, paths: list[str], with_state: bool) -> None:
    """The selector (and with ``with_state`` everything a resume needs) into ``folder``."""
    save_selector(learner.net, folder, paths, {"trained_episodes": learner.episodes})
    if with_state:
        save_state(learner.state(), folder / "state.pt")


class EpisodeLog:
    """Each game's decisions until it ends, the finished episodes waiting for an update, the success curve."""

    def __init__(self, config: SelectorConfig, curve: list, writer):
        self.config, self.curve, self.writer = config, curve, writer
        self.decisions: list[list] = [[] for _ in range(config.games)]
        self.batch: list[tuple[list, list]] = []
        self.window: list[bool] = []

    def record(self, events, learner: Learner) -> bool:
        """Note the step's decisions and ended episodes; whether any episode ended."""
        for g, seen, chosen, clock in zip(events.decided, events.seen, events.chosen, events.clock):
            self.decisions[g].append((seen, int(chosen), int(clock)))
        for g, won, value, steps in zip(events.ended, events.success, events.returns, events.steps):
            discounts = self.config.decision_discount ** (steps - np.array([c for _, _, c in self.decisions[g]]))
            self.batch.append(([(s, c) for s, c, _ in self.decisions[g]], (value * discounts).tolist()))
            self.decisions[g] = []
            self.window.append(bool(won))
            learner.recent.append(float(value))
        learner.episodes += events.ended.size
        while len(self.window) >= CURVE_EVERY:
            counted = len(self.curve) * CURVE_EVERY + CURVE_EVERY
            point = {"episodes": counted, "success_rate": float(np.mean(self.window[:CURVE_EVERY]))}
            self.curve.append(point)
            self.writer.add_scalar("train/success_rate", point["success_rate"], counted)
            self.window = self.window[CURVE_EVERY:]
        return bool(events.ended.size)

    def take(self) -> list[tuple[list, list]]:
        batch, self.batch = self.batch, []
        return batch
