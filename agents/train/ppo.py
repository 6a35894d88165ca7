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

``--resume`` goes on with the settings the provenance recorded, changing only what each setting's resume rule
lets it (:func:`duel_agents.train.loop.configure`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from duel_agents.envs.game_env import GAME, Games
from duel_agents.options import NAMES, prior_problem
from duel_agents.policies.ppo_agent import PPONet, load_policy, save_policy
from duel_agents.torch_threads import torch
from duel_agents.train import league
from duel_agents.train.config import LEAGUE, PLUGIN, TrainConfig, again, flag, setting
from duel_agents.train.league import League
from duel_agents.train.loop import Run, at_least, choose, configure, load_state, save_state
from duel_agents.train.opponents import checked_opponents, fixed_opponents, split_opponents
from duel_agents.train.scores import EVAL_SEED, summary, task_score

import duel
from duel.arena.evaluate import evaluate
from duel.errors import DuelError
from duel.threads import set_threads

LAST = "last.pt"
"""What a resume goes on from: the weights and the optimiser."""


@dataclass(frozen=True)
class PPOConfig(TrainConfig):
    steps: int = again("steps", 30_000_000, "env steps in all (games x steps each)")
    games: int = again("games", 1024)
    eval_every: int = again("eval_every", 5_000_000, "env steps between evaluations (and best checkpoints)")
    opponent: str = again("opponent", "scripted,pursuit")
    scenario: str = again("scenario", "open,training,active_capture,pursued")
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
    eval_opponents: str = setting("scripted,pursuit", "opponents of the evaluations, comma-separated", PLUGIN)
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


def checked(config: PPOConfig) -> PPOConfig:
    """``config``, or one line naming its first setting that cannot run (after those every trainer shares)."""
    choose(config, "side", ("red", "blue", "either", "both"))
    choose(config, "select_by", ("worst", "mean"))
    choose(config, "task", (GAME, *NAMES))
    choose(config, "option_starts", ("situation", "visited"))
    choose(config, "shaping", ("none", "angle", "angle_range"))
    if config.task != GAME and config.side != "red":
        raise DuelError(
            f"--task {config.task}: an option is learnt as red (its starts are red's situation), "
            f"not --side {config.side}"
        )
    at_least(config, 1, "rollout", "epochs", "minibatches")
    for name, low, high in (("learning_rate", 0.0, 1.0), ("gamma", 0.0, 1.0), ("clip", 0.0, 10.0)):
        if not low < getattr(config, name) <= high:
            raise DuelError(f"{flag(name)} {getattr(config, name)}: must be above {low:g}, at most {high:g}")
    if not 0.0 <= config.gae_lambda <= 1.0:
        raise DuelError(f"--gae-lambda {config.gae_lambda}: must be within [0, 1]")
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
    if config.opponent == LEAGUE and config.side == "both":
        raise DuelError("--opponent league: a league plays the learner against others; --side both is self-play")
    opponents = fixed_opponents(config)
    checked_opponents(config.eval_opponents, "--eval-opponents")
    if config.side != "both" and config.opponent != LEAGUE and len(opponents) > config.games:
        raise DuelError(
            f"--opponent: {len(opponents)} opponents for {config.games} games; each needs one game at least"
        )
    if config.init:
        _initial(config)
    for name in config.eval_scenarios.split(","):
        duel.load_scenario(name)
    return config


def make_config(preset: str | None = None, **settings) -> PPOConfig:
    """The preset with the given settings, checked: one line naming a bad one."""
    return configure("ppo", PPOConfig, PRESETS, checked, Path(), preset, settings, False, LAST)[1]


def train(
    preset: str | None = None,
    seed: int | None = None,
    out: str | Path = "runs/ppo",
    resume: bool = False,
    progress: bool = True,
    **settings,
) -> dict:
    """Train with PPO; returns the provenance written beside the policy. ``settings``: :class:`PPOConfig` fields."""
    out, settings = Path(out), {**settings, **({} if seed is None else {"seed": seed})}
    preset, config = configure("ppo", PPOConfig, PRESETS, checked, out, preset, settings, resume, LAST)
    net, optimiser = _learner(config)
    prior = None if config.prior == "none" else config.prior
    run = Run(
        "ppo",
        config,
        out,
        preset=preset,
        resume=resume,
        given=settings,
        total_steps=config.steps,
        progress=progress,
        save_last=lambda: save_state({"net": net.state_dict(), "optimiser": optimiser.state_dict()}, out / LAST),
        score_key="worst_then_mean" if config.select_by == "worst" else "score",
    )
    kept = "worst cell" if config.select_by == "worst" else "mean"
    run.record["checkpoint"] = f"policy.json + policy.pt: the evaluation whose {kept} scored best"
    set_threads(config.threads)
    if resume:
        load_state(
            out / LAST, lambda last: (net.load_state_dict(last["net"]), optimiser.load_state_dict(last["optimiser"]))
        )
    torch.manual_seed(config.seed + run.env_steps)

    def save(path: Path) -> None:
        save_policy(net, path, prior, {"env_steps": run.env_steps}, config.task)

    league_run = League.of(config, out, "flat_ppo", lambda folder: save(folder / "policy.json"), run.env_steps, resume)
    games = Games(config, config.seed + run.env_steps, league_run)
    rollout = Rollout(config.rollout, len(games.sides), net.features.features_dim)
    with run:
        while run.env_steps < config.steps:
            for group in optimiser.param_groups:
                group["lr"] = config.learning_rate * (1.0 - run.env_steps / config.steps)
            advantage = rollout.collect(net, games, config)
            stats = {**update(net, optimiser, config, *rollout.samples(advantage)), **games.take_tally()}
            run.advance(config.games * config.rollout, **stats, **{"charts/steps_per_s": run.steps_per_s()})
            if league_run:
                league_run.snapshot(run.env_steps)
            if run.due(config.eval_every):
                save_policy(net, out / "last_policy.json", prior, task=config.task)
                if league_run:
                    league_run.report(run, out / "last_policy.json", config.eval_scenarios.split(","), run.env_steps)
                run.evaluated(score(out / "last_policy.json", config), save_best=lambda: save(out / "policy.json"))
    return run.record


class Rollout:
    """The rollout's buffers (CleanRL's obs, actions, logprobs, values, rewards, dones), allocated once and
    written in place."""

    def __init__(self, steps: int, learners: int, size: int):
        self.x = torch.zeros((steps, learners, size))
        self.u, self.logp = torch.zeros((steps, learners, 3)), torch.zeros((steps, learners))
        self.value, self.reward, self.done = (torch.zeros((steps, learners)) for _ in range(3))

    @torch.no_grad()
    def collect(self, net: PPONet, games: Games, config: PPOConfig) -> torch.Tensor:
        """A rollout of every game, the policy sampling its actions; their advantages by GAE."""
        for t in range(config.rollout):
            self.x[t] = net.normalised(torch.as_tensor(games.seen()), update=True)
            dist = net.distribution(self.x[t])
            self.u[t] = dist.sample()
            self.logp[t], self.value[t] = dist.log_prob(self.u[t]).sum(1), net.value(self.x[t])
            r, ended, _ = games.step(torch.tanh(self.u[t]).numpy().astype(np.float64))
            self.reward[t], self.done[t] = torch.as_tensor(r), torch.as_tensor(ended, dtype=torch.float32)
        after = net.value(net.normalised(torch.as_tensor(games.seen())))
        return gae(self.reward, self.done, self.value, after, config.gamma, config.gae_lambda)

    def samples(self, advantage: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """(observations, actions, log-probabilities, advantages, returns), flat over steps and learners."""
        flat = advantage.flatten()
        return self.x.flatten(0, 1), self.u.flatten(0, 1), self.logp.flatten(), flat, (advantage + self.value).flatten()


def score(policy: Path, config: PPOConfig, seed: int = EVAL_SEED, plugin: str = "flat_ppo") -> dict:
    """The saved policy's (flown by ``plugin``) deterministic play on held-out starts (:func:`~duel_agents.train.scores.summary` of
    its cells): as red against every evaluation opponent in every evaluation scenario, and as blue against
    each, a cell's score wins + draws / 2 over its games; or with ``--task``, the option's task success
    against each evaluation opponent, on starts in its situation."""
    me, cells = league.flown_by(plugin, policy), {}
    for opponent in split_opponents(config.eval_opponents):
        if config.task != GAME:
            done = task_score(config.task, me, config.eval_games, seed, opponent)
            cells[f"{config.task} vs {opponent}"] = {
                "successes": done["successes"],
                "games": done["episodes"],
                "score": done["success_rate"],
            }
            continue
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
    return summary(cells)


def _learner(config: PPOConfig) -> tuple[PPONet, torch.optim.Optimizer]:
    """The policy at the run's start (seeded; ``--init``'s weights where given) and its optimiser."""
    torch.manual_seed(config.seed)
    net = PPONet(config.hidden)
    if config.init:
        net.load_state_dict(_initial(config).state_dict())
    net.log_std.data.fill_(config.init_log_std)
    return net, torch.optim.Adam(net.parameters(), lr=config.learning_rate, eps=1e-5)


def _initial(config: PPOConfig) -> PPONet:
    """The network of ``--init``, or one line saying why it cannot start this run."""
    try:
        start, meta = load_policy(config.init)
    except DuelError as err:
        raise DuelError(f"--init: {err}") from None
    prior = None if config.prior == "none" else config.prior
    if tuple(meta["sizes"]["hidden"]) != tuple(config.hidden) or meta["prior"] != prior:
        raise DuelError(
            f"--init {config.init}: hidden {meta['sizes']['hidden']} and prior {meta['prior']} are not this "
            f"run's ({list(config.hidden)}, {prior})"
        )
    return start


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
