"""Train the whole hierarchy on the game's outcome: ``duel train hierarchy --preset fast --seed 0 --out DIR``.

The options and the selector learn together, from what wins, as the hierarchy flies them: PPO over options in
the option-critic family (Bacon, Harb and Precup, 2017, "The Option-Critic Architecture"; its PPO form, PPOC,
Klissarov et al., 2017), with the paper's terminations kept fixed (rules §7, Table 1) rather than learnt.

Read it top to bottom: the settings, then :func:`train`, one loop of rollouts and updates on the batch core
(:class:`duel_agents.envs.game_env.Games`, the same games as ``duel train ppo``'s). In every game:

- when the running option has ended (or the game has just begun), the selector samples the next one from its
  softmax, on the option observation (15);
- the running option's PPO network (a correction to pure pursuit, as each option is) samples the action; only
  that network runs on that game, the games batched by option;
- the critic gives Q(s, w), the value of flying on with option w from s: one head per option, as option-critic's.

The reward is PPO's game reward (the outcome, ``draw_reward``, the potential shaping), plus, with
``option_reward`` > 0, that weight times the running option's own per-step task reward (rules §6, the
``corrected`` set without its terminal values): the options' tasks kept as shaping.

The update, on each rollout (GAE over the Q(s_t, w_t) of the options flown):

- each option: PPO's clipped surrogate on the steps it flew, with those steps' advantages (the intra-option
  policy gradient);
- the selector: the clipped surrogate on its decisions, with the advantage of the option it chose over the
  selector's own mean, G_t - sum_w pi(w|s) Q(s, w) (option-critic's A_Omega), and an entropy bonus;
- the critic: Q(s_t, w_t) regressed on the λ-returns G_t.

It starts from trained options (``options``: a folder of AG/ QE/ SC/ QP/ PPO policies, all correcting the same
prior), or with ``option_init`` from one policy copied into all four; and a selector that imitates the expert
rules (``selector_init = rules``: a few hundred steps of cross-entropy to each state's situation, rules §6), a
uniform one (``none``) or a trained selector's weights (its folder, over the same four).

Output folder, flown as ``pg_option[checkpoint=DIR]`` (or ``duel run --red DIR``): ``selector.json`` +
``selector.pt`` and ``AG/`` ... ``QP/`` (``policy.json`` + ``policy.pt``), the best evaluation's; ``last/``, the
latest, with ``state.pt`` (every network and the optimiser, for ``--resume``); ``provenance.json``; ``tb/``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from duel_agents.envs.game_env import GAME, Games
from duel_agents.options import NAMES, OPTION_STEPS, RULES, option_ends, situation
from duel_agents.policies.option_agent import CHECKPOINTS, option_file
from duel_agents.policies.ppo_agent import PPONet, load_policy, mlp, save_policy
from duel_agents.policies.selector import SelectorNet, load_selector, save_selector
from duel_agents.torch_threads import torch
from duel_agents.train import ppo
from duel_agents.train.config import again, setting
from duel_agents.train.league import League
from duel_agents.train.loop import Run, configure, load_state, save_state

from duel.errors import DuelError
from duel.sim.rewards import CORRECTED, terms
from duel.threads import set_threads

LAST = "last/state.pt"
"""What a resume goes on from: every network, the optimiser."""
RULES_FIT_STEPS = 300
"""Adam steps of the selector's imitation of the expert rules (``selector_init = rules``)."""


PPO = ppo.PPOConfig


@dataclass(frozen=True)
class HierarchyConfig(PPO):
    UNUSED = ("task", "option_starts", "init")
    steps: int = again("steps", 16_000_000)
    eval_every: int = again("eval_every", 4_000_000)
    opponent: str = again("opponent", "scripted,scripted,pursuit")
    scenario: str = again("scenario", "training,training,open,active_capture,pursued")
    prior: str = again("prior", "pursuit", "the controller every option corrects (the options' own)", of=PPO)
    init_log_std: float = again("init_log_std", -1.0, of=PPO)
    shaping: str = again("shaping", "angle_range", of=PPO)
    shaping_scale: float = again("shaping_scale", 0.3, of=PPO)
    eval_games: int = again("eval_games", 100)
    eval_opponents: str = again("eval_opponents", "scripted,pursuit,evade", of=PPO)
    select_by: str = again("select_by", "mean", of=PPO)  # the worst cell is pursuit's draw, whatever was learnt
    options: str = setting(
        "", "folder of the PPO options the hierarchy starts from (AG/ QE/ SC/ QP/; default: pg_option's four)"
    )
    option_init: str = setting("", "a PPO policy (or its folder) copied into all four options instead")
    selector_init: str = setting(
        "rules", "the selector at the start: rules (imitates the expert rules), none (uniform) or a selector folder"
    )
    selector_entropy: float = setting(
        0.05, "the selector's entropy bonus (too little, and it settles on one option before trying the others)"
    )
    option_reward: float = setting(
        0.0, "weight of the running option's own per-step task reward (rules 6, corrected) added as shaping"
    )
    critic_warmup: int = setting(
        2_000_000,
        "env steps at the start in which only the critic learns, the options and the selector held: a new "
        "critic's advantages are noise, and trained options updated on them forget what they knew",
    )


FAST = HierarchyConfig()
PRESETS = {
    "fast": FAST,
    "league": replace(FAST, opponent="league", league_pfsp="hard", league_snapshots=4),
    "smoke": replace(
        FAST,
        steps=65_536,
        games=128,
        rollout=32,
        eval_every=65_536,
        eval_games=10,
        eval_scenarios="training",
        critic_warmup=2048,
    ),
}


def checked(config: HierarchyConfig) -> HierarchyConfig:
    """``config``, or one line naming its first setting that cannot run."""
    if config.side == "both":
        raise DuelError("--side both: the hierarchy learns against others, not in self-play")
    ppo.checked(replace(config, task=GAME, init=""))
    if config.selector_entropy < 0 or config.option_reward < 0 or config.critic_warmup < 0:
        raise DuelError("--selector-entropy, --option-reward and --critic-warmup: at least 0")
    _start(config)
    return config


def make_config(preset: str | None = None, **settings) -> HierarchyConfig:
    return configure("hierarchy", HierarchyConfig, PRESETS, checked, Path(), preset, settings, False, LAST)[1]


class OptionValues(torch.nn.Module):
    """Q(s, w) for each option w: option-critic's critic, on running-normalised features (PPONet's)."""

    def __init__(self, hidden: tuple[int, ...], options: int):
        super().__init__()
        self.base = PPONet(hidden)  # its features and normaliser; its own heads stay unused
        self.head = mlp(self.base.features.features_dim, tuple(hidden), options, 1.0)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(x)

    @torch.no_grad()
    def start_from(self, net: PPONet) -> None:
        """Every head from the whole-game policy ``net``'s critic and statistics: where all options are copies
        of that policy, Q(s, w) is its V(s) for every w, and the first advantages mean what they say."""
        if tuple(net.hidden) != tuple(self.base.hidden):
            raise DuelError(f"--option-init: its hidden layers {net.hidden} are not this run's {self.base.hidden}")
        for name in ("mean", "var", "count"):
            getattr(self.base, name).copy_(getattr(net, name))
        for mine, theirs in zip(self.head[:-1], net.critic[:-1]):
            if isinstance(mine, torch.nn.Linear):
                mine.weight.copy_(theirs.weight), mine.bias.copy_(theirs.bias)
        self.head[-1].weight.copy_(net.critic[-1].weight.expand_as(self.head[-1].weight))
        self.head[-1].bias.copy_(net.critic[-1].bias.expand_as(self.head[-1].bias))


class Learner:
    """The four options, the selector and the critic, one optimiser over them all."""

    def __init__(self, config: HierarchyConfig):
        torch.manual_seed(config.seed)
        self.options, self.selector = _start(config)
        for net in self.options:
            net.log_std.data.fill_(config.init_log_std)
        self.critic = OptionValues(config.hidden, len(NAMES))
        if config.option_init:
            self.critic.start_from(self.options[0])
        parts = [*self.options, self.selector, self.critic.head]
        self.params = [p for part in parts for p in part.parameters()]
        self.optimiser = torch.optim.Adam(self.params, lr=config.learning_rate, eps=1e-5)
        self.generator = torch.Generator().manual_seed(config.seed)

    def state(self) -> dict:
        return {
            "options": [net.state_dict() for net in self.options],
            "selector": self.selector.state_dict(),
            "critic": self.critic.state_dict(),
            "optimiser": self.optimiser.state_dict(),
            "generator": self.generator.get_state(),
        }

    def load(self, state: dict) -> None:
        for net, saved in zip(self.options, state["options"], strict=True):
            net.load_state_dict(saved)
        self.selector.load_state_dict(state["selector"])
        self.critic.load_state_dict(state["critic"])
        self.optimiser.load_state_dict(state["optimiser"])
        self.generator.set_state(state["generator"])

    def save(self, folder: Path, prior: str, extra: dict | None = None) -> None:
        """The hierarchy as ``pg_option`` flies it: the options first, then the selector naming their SHA-256."""
        paths = []
        for name, net in zip(NAMES, self.options):
            (folder / name).mkdir(parents=True, exist_ok=True)
            paths.append(save_policy(net, folder / name / "policy.json", prior, extra, name))
        save_selector(self.selector, folder, [str(p) for p in paths], extra)


def train(
    preset: str | None = None,
    seed: int | None = None,
    out: str | Path = "runs/hierarchy",
    resume: bool = False,
    progress: bool = True,
    **settings,
) -> dict:
    """Train the hierarchy; returns the provenance. ``settings``: :class:`HierarchyConfig` fields."""
    out, settings = Path(out), {**settings, **({} if seed is None else {"seed": seed})}
    preset, config = configure("hierarchy", HierarchyConfig, PRESETS, checked, out, preset, settings, resume, LAST)
    learner = Learner(config)
    run = Run(
        "hierarchy",
        config,
        out,
        preset=preset,
        resume=resume,
        given=settings,
        total_steps=config.steps,
        progress=progress,
        save_last=lambda: _save_last(learner, out, config),
        score_key="worst_then_mean" if config.select_by == "worst" else "score",
    )
    run.record["checkpoint"] = "selector.json + AG/ ... QP/: the evaluation that scored best"
    set_threads(config.threads)
    if resume:
        load_state(out / LAST, learner.load)
    elif config.selector_init == "rules":
        _imitate_rules(learner.selector, config)
    torch.manual_seed(config.seed + run.env_steps)
    league_run = League.of(
        config, out, "pg_option", lambda folder: learner.save(folder, config.prior), run.env_steps, resume
    )
    games = Games(replace(config, task=GAME), config.seed + run.env_steps, league_run)
    rollout = Rollout(config, len(games.sides))
    with run:
        while run.env_steps < config.steps:
            for group in learner.optimiser.param_groups:
                group["lr"] = config.learning_rate * (1.0 - run.env_steps / config.steps)
            rollout.collect(learner, games)
            held = run.env_steps < config.critic_warmup
            stats = {**update(learner, config, rollout, held), **games.take_tally(), **rollout.shares()}
            run.advance(config.games * config.rollout, **stats, **{"charts/steps_per_s": run.steps_per_s()})
            if league_run:
                league_run.snapshot(run.env_steps)
            if run.due(config.eval_every):
                _save_last(learner, out, config)
                if league_run:
                    league_run.report(run, out / "last", config.eval_scenarios.split(","), run.env_steps)
                run.evaluated(
                    ppo.score(out / "last", config, plugin="pg_option"),
                    save_best=lambda: learner.save(out, config.prior, {"env_steps": run.env_steps}),
                )
    return run.record


class Rollout:
    """The rollout's buffers, allocated once and written in place; ``running``/``steps``: each game's option and
    how long it has run, carried from one rollout to the next as the games are."""

    def __init__(self, config: HierarchyConfig, learners: int):
        self.config, t, n = config, config.rollout, learners
        size = PPONet(config.hidden).features.features_dim
        self.x, self.q_x = torch.zeros((t, n, size)), torch.zeros((t, n, size))
        self.seen = torch.zeros((t, n, 15))
        self.u, self.logp = torch.zeros((t, n, 3)), torch.zeros((t, n))
        self.option, self.decided = torch.zeros((t, n), dtype=torch.long), torch.zeros((t, n), dtype=torch.bool)
        self.choice_logp, self.mean_value = torch.zeros((t, n)), torch.zeros((t, n))
        self.value, self.reward, self.done = (torch.zeros((t, n)) for _ in range(3))
        self.running, self.steps = np.full(n, -1), np.zeros(n, dtype=np.int64)

    def ends(self, seen: np.ndarray) -> np.ndarray:
        """The games whose running option has ended (Table 1; 500 steps), or that have none yet."""
        success, failure = option_ends(self.running, seen, np.zeros(len(seen), dtype=bool), RULES)
        return (self.running < 0) | success | failure | (self.steps >= OPTION_STEPS)

    @torch.no_grad()
    def collect(self, learner: Learner, games: Games) -> None:
        config = self.config
        for t in range(config.rollout):
            seen = games.seen()
            self.seen[t] = seen_t = torch.as_tensor(seen)
            decide = self.ends(seen)
            self.decided[t] = torch.as_tensor(decide)
            self.q_x[t] = learner.critic.base.normalised(seen_t, update=True)
            q = learner.critic(self.q_x[t])
            if decide.any():
                rows = torch.as_tensor(np.flatnonzero(decide))
                probs = torch.softmax(learner.selector(seen_t[rows]), dim=-1)
                chosen = torch.multinomial(probs, 1, generator=learner.generator)[:, 0]
                self.choice_logp[t, rows] = probs.gather(1, chosen[:, None])[:, 0].log()
                self.mean_value[t, rows] = (probs * q[rows]).sum(1)
                self.running[decide], self.steps[decide] = chosen.numpy(), 0
            self.option[t] = option = torch.as_tensor(self.running)
            for index, net in enumerate(learner.options):
                rows = torch.nonzero(option == index)[:, 0]
                if rows.numel():
                    # An option's statistics stay as it was trained: updated on the states of its situation
                    # alone, they would move its actor's inputs (a FLAT copy fell from 91% to 39% in 4M steps).
                    self.x[t, rows] = x = net.normalised(seen_t[rows])
                    dist = net.distribution(x)
                    self.u[t, rows] = u = dist.sample()
                    self.logp[t, rows] = dist.log_prob(u).sum(1)
            self.value[t] = q.gather(1, option[:, None])[:, 0]
            reward, ended, _ = games.step(torch.tanh(self.u[t]).numpy().astype(np.float64))
            if config.option_reward:
                reward = reward + config.option_reward * _task_rewards(
                    self.running, games.mine(games.info["final_obs"])
                )
            self.reward[t], self.done[t] = torch.as_tensor(reward), torch.as_tensor(ended, dtype=torch.float32)
            self.steps += 1
            self.running[ended] = -1
        seen = games.seen()
        x = learner.critic.base.normalised(torch.as_tensor(seen))
        q, probs = learner.critic(x), torch.softmax(learner.selector(torch.as_tensor(seen)), dim=-1)
        flying_on = torch.as_tensor(~self.ends(seen))
        carried = q.gather(1, torch.as_tensor(np.maximum(self.running, 0))[:, None])[:, 0]
        after = torch.where(flying_on, carried, (probs * q).sum(1))
        self.advantage = ppo.gae(self.reward, self.done, self.value, after, config.gamma, config.gae_lambda)
        self.returns = self.advantage + self.value

    def shares(self) -> dict:
        """The share of this rollout's steps each option flew, for TensorBoard."""
        counts = torch.bincount(self.option.flatten(), minlength=len(NAMES)).float()
        return {f"options/{name}": float(share) for name, share in zip(NAMES, counts / counts.sum())}


def _task_rewards(running: np.ndarray, after: np.ndarray) -> np.ndarray:
    """Each game's running option's per-step task reward (corrected, no terminal values) at ``after`` (L, 13)."""
    reward, found = np.zeros(len(running)), terms(after)
    for index, name in enumerate(NAMES):
        rows = running == index
        if rows.any():
            reward[rows] = CORRECTED[name](found)[rows]
    return reward


def update(learner: Learner, config: HierarchyConfig, rollout: Rollout, critic_only: bool = False) -> dict:
    """PPO's epochs over one rollout: each option on the steps it flew, the selector on its decisions, the
    critic on the λ-returns (with ``critic_only``, the critic alone). The last minibatch's losses, for
    TensorBoard."""
    flat = lambda a: a.flatten(0, 1)
    x, q_x, seen, u, logp = flat(rollout.x), flat(rollout.q_x), flat(rollout.seen), flat(rollout.u), flat(rollout.logp)
    option, decided, choice_logp = flat(rollout.option), flat(rollout.decided), flat(rollout.choice_logp)
    advantage, returns = flat(rollout.advantage), flat(rollout.returns)
    choice_adv = returns - flat(rollout.mean_value)
    if decided.sum() > 1:
        chosen = choice_adv[decided]
        choice_adv = (choice_adv - chosen.mean()) / (chosen.std() + 1e-8)
    size, clip = len(x) // config.minibatches, config.clip
    for _ in range(config.epochs):
        order = torch.randperm(len(x))
        for start in range(0, size * config.minibatches, size):
            mb = order[start : start + size]
            adv = (advantage[mb] - advantage[mb].mean()) / (advantage[mb].std() + 1e-8)
            option_loss = torch.zeros(())
            for index, net in enumerate(learner.options):
                rows = torch.nonzero(option[mb] == index)[:, 0]
                if rows.numel():
                    ratio = (net.distribution(x[mb][rows]).log_prob(u[mb][rows]).sum(1) - logp[mb][rows]).exp()
                    a = adv[rows]
                    option_loss = option_loss + torch.max(-a * ratio, -a * ratio.clamp(1 - clip, 1 + clip)).sum()
            option_loss = option_loss / len(mb)
            choices = mb[decided[mb]]
            choice_loss, entropy = torch.zeros(()), torch.zeros(())
            if choices.numel():
                log_probs = torch.log_softmax(learner.selector(seen[choices]), dim=-1)
                ratio = (log_probs.gather(1, option[choices][:, None])[:, 0] - choice_logp[choices]).exp()
                a = choice_adv[choices]
                choice_loss = torch.max(-a * ratio, -a * ratio.clamp(1 - clip, 1 + clip)).mean()
                entropy = -(log_probs.exp() * log_probs).sum(1).mean()
            q = learner.critic(q_x[mb]).gather(1, option[mb][:, None])[:, 0]
            value_loss = 0.5 * ((q - returns[mb]) ** 2).mean()
            loss = option_loss + choice_loss - config.selector_entropy * entropy
            loss = config.value_coef * value_loss + (0.0 if critic_only else loss)
            learner.optimiser.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(learner.params, config.max_grad_norm)
            learner.optimiser.step()
    return {
        "losses/options": option_loss.item(),
        "losses/selector": choice_loss.item(),
        "losses/value": value_loss.item(),
        "losses/selector_entropy": entropy.item(),
        "charts/decisions_per_step": float(decided.float().mean()),
    }


def _start(config: HierarchyConfig) -> tuple[list[PPONet], SelectorNet]:
    """The four options and the selector training starts from, or one line naming the setting that cannot."""
    if config.option_init:
        try:
            start, meta = load_policy(config.option_init)
        except DuelError as err:
            raise DuelError(f"--option-init: {err}") from None
        options, priors = [start] + [load_policy(config.option_init)[0] for _ in NAMES[1:]], [meta["prior"]]
    else:
        options, priors = [], []
        for name in NAMES:
            path = option_file(Path(config.options or CHECKPOINTS / "league") / name)
            try:
                net, meta = load_policy(path)
            except DuelError as err:
                raise DuelError(f"--options: {err}") from None
            options.append(net)
            priors.append(meta["prior"])
    wrong = {p for p in priors if p != config.prior}
    if wrong:
        raise DuelError(f"--prior {config.prior}: the options correct {', '.join(map(str, sorted(wrong, key=str)))}")
    if config.selector_init in ("rules", "none"):
        selector = SelectorNet(tuple(config.hidden))
    else:
        try:
            selector, paths = load_selector(config.selector_init)
        except DuelError as err:
            raise DuelError(f"--selector-init: {err}") from None
        if len(paths) != len(NAMES):
            raise DuelError(f"--selector-init {config.selector_init}: chooses among {len(paths)} options, not 4")
    return options, selector


def _imitate_rules(selector: SelectorNet, config: HierarchyConfig) -> None:
    """Fit the selector to the expert rules (each state's situation, rules §6) on states from the training
    scenes' games: a start that flies as ``rule_option`` does, for the outcome to improve on."""
    games = Games(replace(config, task=GAME, opponent="scripted", games=min(config.games, 256)), config.seed)
    seen = []
    for _ in range(64):
        seen.append(games.seen())
        games.step(np.zeros((len(games.sides), 3)))
    seen = torch.as_tensor(np.concatenate(seen))
    target = torch.as_tensor(situation(seen[:, :13].numpy().astype(np.float64)))
    optimiser = torch.optim.Adam(selector.parameters(), lr=3e-3)
    for _ in range(RULES_FIT_STEPS):
        loss = torch.nn.functional.cross_entropy(selector(seen), target)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()


def _save_last(learner: Learner, out: Path, config: HierarchyConfig) -> None:
    learner.save(out / "last", config.prior)
    save_state(learner.state(), out / LAST)
