"""Train one option policy with SAC: ``duel train option QP --preset fast --seed 0 --out DIR``.

Read it top to bottom: the presets, the task score that evaluation reports, then
:func:`train`, a loop of SB3 ``learn`` chunks with evaluation, TensorBoard and
checkpoints between them.

Presets (rules §9, paper Table 3):

- ``paper``: Table 3 as is: one env, batch 64, one gradient step per env step,
  lr 3e-4, replay 100,000, gamma 0.99, tau 0.005, target entropy -3, initial
  entropy coefficient 1, two hidden layers of 256 ReLU.
- ``fast``: the same network and SAC constants, but 32 games per env step,
  batches of 256 and 4 gradient steps per 32 env steps (a replay ratio of 1/8),
  with lr 1e-3: far more experience per gradient step, and gradient steps are
  what costs on a CPU (50-100 a second here, whatever the env).
- ``flat``: for the ``flat_sac`` baseline (``duel train option FLAT``), whose
  budget is the env steps of the four options and the selector together:
  64 whole games per env step and one gradient step per 64 env steps, so that
  millions of env steps fit in minutes.

Output folder: ``last_state.pt`` (weights, optimisers, counts and replay buffer as
plain tensors: what ``--resume`` reads, never unpickling), ``last.zip`` and
``last_buffer.pkl`` (SB3's own pickles of the same, for ``duel train export-policy``
and SB3's tools; no resume reads them), ``best.json`` + ``best.pt`` (the best
evaluation's policy, as data: what the plug-ins load, :mod:`duel_agents.policies.policy_file`),
``provenance.json`` and ``tb/`` (TensorBoard). Every file is written beside its name and moved into
place, so a crash never leaves a torn file; Ctrl-C saves and exits.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from duel_agents.envs.option_env import OptionGames, OptionVecEnv
from duel_agents.options import NAMES, REWARD_SETS, Controller, get_option, prior_problem
from duel_agents.policies.features import OptionFeatures
from duel_agents.policies.option_agent import OptionPolicy
from duel_agents.policies.policy_file import export_policy
from duel_agents.torch_threads import torch
from duel_agents.train.config import as_flags, setting
from duel_agents.train.loop import (
    MOST,
    PROVENANCE,
    Provenance,
    Run,
    Text,
    load_state,
    previous_record,
    quoted,
    recorded_settings,
    resumed_specs,
)
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import configure

from duel import bounds
from duel.errors import DuelError
from duel.io import read
from duel.io.files import replacing_path
from duel.plugins import BatchPlayer


@dataclass(frozen=True)
class Preset:
    n_envs: int = setting(32, "games played at once")
    batch_size: int = setting(256, "transitions per gradient step")
    train_freq: int = setting(1, "env steps (per game) between updates")
    gradient_steps: int = setting(4, "gradient steps per update")
    learning_rate: float = setting(1e-3, "actor and critic step size")
    buffer_size: int = setting(100_000, "transitions kept for replay")
    learning_starts: int = setting(1_000, "env steps before the first update")
    gamma: float = setting(0.99, "discount per step")
    tau: float = setting(0.005, "target-network soft update rate")
    target_entropy: float = setting(-3.0, "SAC's target entropy")
    ent_coef: str = setting("auto_1.0", "SAC's entropy coefficient (auto_X: learnt, from X)")
    net_arch: tuple = setting((256, 256), "hidden layer widths of actor and critics, comma-separated")
    state: str = setting("heading", "what the policy reads from the observation (duel_agents.policies.features)")
    total_steps: int = setting(200_000, "env steps in all, all games together")
    eval_every: int = setting(20_000, "env steps between evaluations and checkpoints")
    eval_episodes: int = setting(100, "task episodes per evaluation")
    demo_steps: int = setting(0, "env steps flown by the demonstrator into the replay buffer before SAC starts")
    demonstrator: str = setting("pursuit", "plug-in that flies the demonstrations")


FLAGGED = ("state", "total_steps", "eval_every", "demo_steps", "demonstrator")
"""Preset fields with flags of their own names (--state, --steps, --eval-every, --demo-steps, --demonstrator)."""


PRESETS = {
    "paper": Preset(
        n_envs=1,
        batch_size=64,
        train_freq=1,
        gradient_steps=1,
        learning_rate=3e-4,
        total_steps=200_000,
        eval_every=20_000,
    ),
    "fast": Preset(
        n_envs=32,
        batch_size=256,
        train_freq=1,
        gradient_steps=4,
        learning_rate=1e-3,
        total_steps=300_000,
        eval_every=30_000,
    ),
    "flat": Preset(
        n_envs=64,
        batch_size=256,
        train_freq=1,
        gradient_steps=1,
        learning_rate=1e-3,
        buffer_size=1_000_000,
        total_steps=3_000_000,
        eval_every=500_000,
    ),
}
EVAL_SEED = 10_000  # evaluation starts are never training starts (training seeds are small)


class OptionRecord(Provenance):
    """An option's provenance, as its resume reads it back: the choices it goes on with are required."""

    preset: Text
    reward_set: Text
    opponent: Text
    prior: Text | None


QUICK_STEPS = 5


def plugin_policy(spec: str, n: int, seed: int) -> Controller:
    player = BatchPlayer(spec, "red", n)
    player.reset([seed + i for i in range(n)])
    return player.act


def play_task(
    option: str, policy: Controller | str, episodes: int = 200, seed: int = EVAL_SEED, opponent: str = "scripted"
) -> dict[str, np.ndarray]:
    """Fly ``episodes`` seeded starts of the option's task once each; per episode, how it went.

    ``policy`` is a batched controller (an :class:`~duel_agents.policies.option_agent.OptionPolicy`)
    or a plug-in name (the baselines): either flies the actions it returns. Every
    policy played with the same seed meets the same starts and opponents.
    Returns arrays over the episodes: ``start_obs`` (the option observation at
    the start), ``success``, ``failure``, ``steps`` (when it ended) and the
    game's ``outcome`` code on that step.
    """
    games = OptionGames(option, episodes, opponent, "paper", seed=seed)
    if isinstance(policy, str):
        policy = plugin_policy(policy, episodes, seed)
    start_obs = games.reset()
    done = np.zeros(episodes, dtype=bool)
    played = {
        "success": np.zeros(episodes, dtype=bool),
        "failure": np.zeros(episodes, dtype=bool),
        "steps": np.zeros(episodes, dtype=int),
        "outcome": np.zeros(episodes, dtype=int),
    }
    step = 0
    while not done.all():
        _, _, terminated, truncated, ends = games.step(policy(games.obs[:, 0], games.info))
        step += 1
        first = (terminated | truncated) & ~done
        for key in ("success", "failure", "outcome"):
            played[key][first] = ends[key][first]
        played["steps"][first] = step
        done |= first
    return {"start_obs": start_obs, **played}


def task_score(
    option: str, policy: Controller | str, episodes: int = 200, seed: int = EVAL_SEED, opponent: str = "scripted"
) -> dict:
    """The option's task success over ``episodes`` seeded starts in its own situation (:func:`play_task`).

    Returns ``success_rate``, ``ci95`` (Wilson), ``episodes``, ``successes``,
    and ``quick_failures``: the episodes (indices) that failed within
    :data:`QUICK_STEPS` steps, too soon for any policy to have changed them
    (an opponent turns its nose 10 degrees a step).
    """
    from scipy.stats import binomtest

    played = play_task(option, policy, episodes, seed, opponent)
    success = played["success"]
    quick = played["failure"] & (played["steps"] <= QUICK_STEPS)
    ci = binomtest(int(success.sum()), episodes).proportion_ci(0.95, method="wilson")
    return {
        "success_rate": float(success.mean()),
        "ci95": [float(ci.low), float(ci.high)],
        "episodes": episodes,
        "successes": int(success.sum()),
        "quick_failures": np.flatnonzero(quick).tolist(),
    }


def demonstrate(model: SAC, env: OptionVecEnv, flyer: Controller, steps: int, seed: int) -> None:
    """Put ``steps`` env steps flown by ``flyer`` (a demonstrator, batched) into SAC's replay buffer.

    SAC learns off-policy, so it learns from these as from its own; its
    critic starts knowing where the demonstrator's flying leads (SAC from
    demonstrations). They are stored as SB3 stores its own: the final
    observation of an ended episode as the next one, truncations flagged.
    The demonstrator plays other starts than training (seed + 1).
    """
    env.seed(seed + 1)
    obs = env.reset()
    for _ in range(steps // env.num_envs):
        actions = flyer(env.games.obs[:, 0], env.games.info)
        next_obs, rewards, dones, infos = env.step(actions)
        stored = next_obs.copy()
        for i in np.flatnonzero(dones):
            stored[i] = infos[i]["terminal_observation"]
        model.replay_buffer.add(obs, stored, actions, rewards, dones, infos)
        obs = next_obs
    env.seed(seed)  # training then starts from the seed's own starts


class _Advance(BaseCallback):
    """Moves the run's progress with SAC's env steps, not only at evaluations."""

    def __init__(self, run: Run):
        super().__init__()
        self.run = run

    def _on_step(self) -> bool:
        if self.n_calls % 50 == 0:
            self.run.advance(self.model.num_timesteps - self.run.env_steps)
        return True


STATE = "last_state.pt"
REPLAY = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")
"""The replay buffer's arrays, as :data:`STATE` keeps their filled rows."""
MOST_REPLAY = 5_000_000
"""Transitions a run may keep for replay: at about 150 bytes each, its :data:`STATE` stays within the
bound a resume reads it back through (:data:`duel.io.read.WEIGHTS`)."""
ADAM_STATE = ("step", "exp_avg", "exp_avg_sq")
"""What SB3's optimiser (Adam, without amsgrad) keeps for each parameter."""


def _save(model: SAC, out: Path, name: str, task: str) -> None:
    """``best``: the policy as data (``best.json`` + ``best.pt``, what the plug-ins load); ``last``: the
    state ``--resume`` reads (:data:`STATE`), then SB3's zip and replay buffer."""
    if name == "best":
        export_policy(model, out / "best.json", task)
    else:
        # The state first: a folder whose last.zip is there (what a pipeline looks for) has its state too.
        with replacing_path(out / STATE) as p:
            torch.save(_state(model), p)
        with replacing_path(out / "last.zip") as p:
            model.save(str(p))
        with replacing_path(out / "last_buffer.pkl") as p:
            model.save_replay_buffer(str(p))


def _state(model: SAC) -> dict:
    """What SB3's zip and buffer pickle keep that training goes on from, as tensors and plain numbers
    (read back by :func:`_restored`). The rest is the run's recorded settings; SB3's last observation is
    not kept, as a resume resets the env (as ``SAC.load`` does), nor the episode statistics, which only
    SB3's own logging (off here) reads. The RNGs are not kept either: a resume seeds them from the seed
    the run was built with, as ``SAC.load`` did."""
    buffer = model.replay_buffer
    rows = buffer.buffer_size if buffer.full else buffer.pos
    state = {
        "seed": model.seed,
        "num_timesteps": model.num_timesteps,
        "n_updates": model._n_updates,
        "policy": model.policy.state_dict(),
        "actor_optimizer": model.actor.optimizer.state_dict(),
        "critic_optimizer": model.critic.optimizer.state_dict(),
        "replay": {
            "pos": buffer.pos,
            "full": buffer.full,
            **{name: torch.from_numpy(getattr(buffer, name)[:rows]) for name in REPLAY},
        },
    }
    if model.ent_coef_optimizer is not None:  # ent_coef auto_X: learnt
        state["log_ent_coef"] = model.log_ent_coef.detach()
        state["ent_coef_optimizer"] = model.ent_coef_optimizer.state_dict()
    return state


def _restored(state: dict, env: OptionVecEnv, config: Preset, prior: str | None) -> SAC:
    """A fresh SAC of the run's recorded settings, given the saved ``state`` once every part of it is checked
    against it; else an error naming the part that does not fit (:func:`load_state` makes it one line)."""
    model = _new_model(env, config, _whole(state["seed"], "seed", 2**32), prior)  # 2**32: what numpy seeds
    policy = _tensors(state["policy"], model.policy, "policy")
    optimizers = {"actor_optimizer": model.actor.optimizer, "critic_optimizer": model.critic.optimizer}
    if model.ent_coef_optimizer is not None:
        optimizers["ent_coef_optimizer"] = model.ent_coef_optimizer
        log_ent_coef = _tensor(state["log_ent_coef"], model.log_ent_coef.detach(), "log_ent_coef")
    moments = {name: _moments(state[name], optimizer, name) for name, optimizer in optimizers.items()}
    num_timesteps = _whole(state["num_timesteps"], "num_timesteps", MOST + 1)
    n_updates = _whole(state["n_updates"], "n_updates", MOST + 1)
    replay = _replay(state["replay"], model.replay_buffer)

    model.policy.load_state_dict(policy)
    for name, optimizer in optimizers.items():
        optimizer.load_state_dict(moments[name])
    if model.ent_coef_optimizer is not None:
        with torch.no_grad():
            model.log_ent_coef.copy_(log_ent_coef)  # in place: the optimiser holds this tensor
    model.num_timesteps, model._n_updates = num_timesteps, n_updates
    buffer = model.replay_buffer
    buffer.pos, buffer.full = replay.pop("pos"), replay.pop("full")
    for name, rows in replay.items():
        getattr(buffer, name)[: len(rows)] = rows.numpy()
    return model


def _whole(value, where: str, below: int) -> int:
    if type(value) is not int or not 0 <= value < below:
        raise ValueError(f"{where} is {quoted(value)}, not a whole number from 0 to {below - 1:,}")
    return value


def _keys(saved: dict, keys, where: str) -> None:
    """``saved`` holds ``keys`` and nothing else (a missing one is a KeyError, as a state's top level's is)."""
    missing, extra = keys - saved.keys(), saved.keys() - keys
    if missing:
        raise KeyError(f"{where}.{min(missing)}")
    if extra:
        raise ValueError(f"{where} holds {quoted(next(iter(extra)))}, which this run's has not")


def _tensor(value, like: torch.Tensor, where: str) -> torch.Tensor:
    """``value`` if it is a finite tensor (in memory) of ``like``'s shape and dtype."""
    if not isinstance(value, torch.Tensor) or value.layout != torch.strided or value.device.type != "cpu":
        raise ValueError(f"{where} is not a tensor")
    if value.shape != like.shape or value.dtype != like.dtype:
        raise ValueError(
            f"{where} is {value.dtype} {tuple(value.shape)}, where this run's is {like.dtype} {tuple(like.shape)}"
        )
    if value.is_floating_point() and not torch.isfinite(value).all():
        raise ValueError(f"{where} is not finite")
    return value


def _tensors(saved, module: torch.nn.Module, where: str) -> dict:
    """A state dict for ``module``: the saved parameters, each of its own shape and finite. Its buffers
    (the features' index and scales) are the code's constants, not learnt, so they must be this code's."""
    if not isinstance(saved, dict):
        raise TypeError(f"{where} is not a state dict")
    fresh, learnt = module.state_dict(), dict(module.named_parameters())
    _keys(saved, fresh.keys(), where)
    checked = {}
    for key, like in fresh.items():
        checked[key] = _tensor(saved[key], like, f"{where}.{key}")
        if key not in learnt and not torch.equal(checked[key], like):
            raise ValueError(f"{where}.{key} is not this code's (a constant of the network, not learnt)")
    return checked


def _moments(saved, optimizer: torch.optim.Optimizer, where: str) -> dict:
    """A state dict for ``optimizer``: the saved Adam moments, each of its parameter's shape and finite. The
    step sizes and the rest of its settings are the run's recorded settings, never the file's."""
    if not isinstance(saved, dict) or not isinstance(saved.get("state"), dict):
        raise TypeError(f"{where} is not an optimiser's state dict")
    params = [p for group in optimizer.param_groups for p in group["params"]]
    state = {}
    for index, moments in saved["state"].items():
        at = f"{where}.state.{quoted(index)}"
        if type(index) is not int or not 0 <= index < len(params):
            raise ValueError(f"{at}: no parameter of this run's has that index")
        if not isinstance(moments, dict) or set(moments) != set(ADAM_STATE):
            raise ValueError(f"{at} is not Adam's {', '.join(ADAM_STATE)}")
        step = moments["step"]
        if not isinstance(step, torch.Tensor) or step.shape != () or not step.is_floating_point():
            raise ValueError(f"{at}.step is not a number")
        if not bool(torch.isfinite(step)) or step < 0:
            raise ValueError(f"{at}.step is {step.item()}, not a count")
        like = params[index].detach()
        state[index] = {
            "step": step,
            "exp_avg": _tensor(moments["exp_avg"], like, f"{at}.exp_avg"),
            "exp_avg_sq": _tensor(moments["exp_avg_sq"], like, f"{at}.exp_avg_sq"),
        }
    return {"state": state, "param_groups": optimizer.state_dict()["param_groups"]}


def _replay(saved, buffer) -> dict:
    """The saved replay buffer's position, whether it is full and its filled rows, each array of the shape
    and dtype this run's buffer holds (so many rows: all when full, else up to the position) and finite."""
    if not isinstance(saved, dict):
        raise TypeError("replay is not a replay buffer")
    _keys(saved, {"pos", "full", *REPLAY}, "replay")
    pos, full = _whole(saved["pos"], "replay.pos", buffer.buffer_size), saved["full"]
    if type(full) is not bool:
        raise ValueError(f"replay.full is {quoted(full)}, not true or false")
    rows = buffer.buffer_size if full else pos
    arrays = {
        name: _tensor(saved[name], torch.from_numpy(getattr(buffer, name)[:rows]), f"replay.{name}") for name in REPLAY
    }
    return {"pos": pos, "full": full, **arrays}


def train(
    option: str,
    preset: str | None = None,
    seed: int = 0,
    out: str | Path = "runs/option",
    resume: bool = False,
    reward_set: str | None = None,
    opponent: str | None = None,
    total_steps: int | None = None,
    eval_every: int | None = None,
    state: str | None = None,
    prior: str | None = None,
    demo_steps: int | None = None,
    demonstrator: str | None = None,
    progress: bool = True,
    **settings,
) -> dict:
    """Train ``option`` with SAC; returns the provenance written beside the checkpoints.

    ``preset``, ``reward_set``, ``opponent``: by default ``fast``, ``corrected`` and ``scripted``. ``prior``: the
    shipped controller the policy corrects, by name (pursuit, evade, hold: :data:`duel_agents.options.PRIORS`), or
    ``"none"`` for none; by default the option's own (``Option.prior``).
    ``demo_steps``, ``demonstrator``: env steps the demonstrator (a plug-in) flies into the replay buffer before
    SAC starts (:func:`demonstrate`). A resumed run goes on with the settings it was started with.
    """
    option, out = get_option(option).name, Path(out)
    preset, reward_set, opponent, prior, config = _resolve(
        option,
        out,
        resume,
        dict(preset=preset, reward_set=reward_set, opponent=opponent, prior=prior),
        dict(
            total_steps=total_steps,
            eval_every=eval_every,
            state=state,
            demo_steps=demo_steps,
            demonstrator=demonstrator,
        ),
        settings,
    )
    if resume and not (out / STATE).is_file():
        raise DuelError(f"{out / STATE}: no such file, nothing to resume from (a resume never loads last.zip)")
    demonstrator_flies = (
        plugin_policy(config.demonstrator, config.n_envs, seed) if config.demo_steps and not resume else None
    )
    command = (
        [
            "option",
            option,
            "--out",
            str(out),
            "--steps",
            str(config.total_steps),
            "--eval-every",
            str(config.eval_every),
            "--resume",
        ]
        if resume
        else _command(option, preset, config, seed, out, reward_set, opponent, prior)
    )
    model = None

    def save_last():  # on Ctrl-C / SIGTERM: the zip and the provenance at the same env step
        if model is not None:
            run.advance(model.num_timesteps - run.env_steps)
            _save(model, out, "last", option)

    run = Run(
        "option",
        config,
        out,
        command=command[1:],
        resume=resume,
        total_steps=config.total_steps,
        progress=progress,
        save_last=save_last,
        score_key="success_rate",
        flags=False,
    )
    run.record.update(
        option=option,
        preset=preset,
        seed=seed,
        reward_set=reward_set,
        opponent=opponent,
        prior=prior,
        checkpoint="best.json + best.pt: the policy of the evaluation with the highest task success",
        resumed="commands: the run's start, then each --resume, which went on from resumed_at_env_steps",
    )
    run.record.setdefault("resumed_at_env_steps", [])
    torch.manual_seed(seed)
    env = OptionVecEnv(option, config.n_envs, opponent, reward_set, seed=seed, prior=prior, gamma=config.gamma)
    with run:
        if resume:

            def go_on(state: dict) -> None:
                nonlocal model
                model = _restored(state, env, config, prior)

            load_state(out / STATE, go_on)
            run.record["resumed_at_env_steps"].append(model.num_timesteps)
        else:
            fresh = _new_model(env, config, seed, prior)
            if config.demo_steps:
                demonstrate(fresh, env, demonstrator_flies, config.demo_steps, seed)
            model = fresh  # only now is there something to save: a half-filled buffer is no start
        model.set_logger(configure(str(out / "tb"), ["tensorboard"]))
        while model.num_timesteps < config.total_steps:
            chunk = min(config.eval_every, config.total_steps - model.num_timesteps)
            model.learn(total_timesteps=chunk, reset_num_timesteps=False, log_interval=None, callback=_Advance(run))
            run.advance(model.num_timesteps - run.env_steps)
            score = task_score(option, OptionPolicy.of_model(model), config.eval_episodes, opponent=opponent)
            model.logger.record("eval/task_success", score["success_rate"])
            model.logger.dump(model.num_timesteps)
            run.record["gradient_steps"] = int(model._n_updates)
            run.evaluated(score, save_best=lambda: _save(model, out, "best", option))
    return run.record


def _new_model(env, config: Preset, seed: int, prior: str | None) -> SAC:
    model = SAC(
        "MlpPolicy",
        env,
        learning_rate=config.learning_rate,
        buffer_size=config.buffer_size,
        learning_starts=config.learning_starts,
        batch_size=config.batch_size,
        tau=config.tau,
        gamma=config.gamma,
        train_freq=config.train_freq,
        gradient_steps=config.gradient_steps,
        ent_coef=config.ent_coef,
        target_entropy=config.target_entropy,
        seed=seed,
        device="cpu",
        policy_kwargs={
            "features_extractor_class": OptionFeatures,
            "features_extractor_kwargs": {"state": config.state},
            "net_arch": list(config.net_arch),
        },
    )
    model.option_prior = prior  # saved with the model: duel_agents.policies.option_agent.OptionPolicy reads it
    return model


def _resolve(option: str, out: Path, resume: bool, chosen: dict, flagged: dict, settings: dict):
    """(preset, reward_set, opponent, prior, config) a run goes on with (a resumed one: its own), checked."""
    if resume and (flagged["demo_steps"] or flagged["demonstrator"]):
        raise DuelError(
            f"{out}: demonstrations fill the replay buffer before training starts; "
            "--resume goes on without them (leave out --demo-steps and --demonstrator)"
        )
    if resume:
        recorded = previous_record(out, "option", OptionRecord)
        for key, value in chosen.items():
            if key != "opponent" and value is not None and value != (recorded[key] or "none"):
                flag = "--" + key.replace("_", "-")
                raise DuelError(
                    f"{out} was trained with {flag} {quoted(recorded[key] or 'none')}; --resume goes on with "
                    f"the same settings (leave out {flag})"
                )
        preset, reward_set, prior = recorded["preset"], recorded["reward_set"], recorded["prior"]
        given = {"opponent": chosen["opponent"]} if chosen["opponent"] is not None else {}
        opponent = resumed_specs(out, recorded, given, ("opponent",))["opponent"]
        config = recorded_settings(recorded, Preset, out)
        flagged["state"] = flagged["state"] or config.get("state")
        # The run's own length and evaluation period, unless given again.
        flagged["total_steps"] = flagged["total_steps"] or config.get("total_steps")
        flagged["eval_every"] = flagged["eval_every"] or config.get("eval_every")
        # The config keeps the demonstrations flown at the run's start (none are flown again).
        flagged["demo_steps"] = config.get("demo_steps", 0)
        flagged["demonstrator"] = config.get("demonstrator")
    else:
        preset = chosen["preset"] or "fast"
        reward_set, opponent = chosen["reward_set"] or "corrected", chosen["opponent"] or "scripted"
        prior = chosen["prior"]
        prior = get_option(option).prior if prior is None else None if prior == "none" else prior
    where = f"{out / PROVENANCE}: " if resume else ""  # a resumed run's settings are its provenance's
    if preset not in PRESETS:
        raise DuelError(f"{where}unknown preset {quoted(repr(preset))}; known: {', '.join(PRESETS)}")
    if reward_set not in REWARD_SETS:
        raise DuelError(f"{where}unknown reward set {quoted(repr(reward_set))}; known: {', '.join(REWARD_SETS)}")
    if resume and settings:
        raise DuelError(
            f"{out}: --resume goes on with the run's own settings (leave out "
            f"{', '.join('--' + k.replace('_', '-') for k in settings)})"
        )
    if resume:  # the recorded config holds the settings given at the start on top of the preset
        settings = {name: value for name, value in config.items() if name not in FLAGGED}
    config = replace(PRESETS[preset], **settings, **{k: v for k, v in flagged.items() if v is not None})
    if prior_problem(prior):
        raise DuelError(f"{where}--prior: {prior_problem(prior)}")
    for name in ("n_envs", "eval_episodes"):  # games played at once
        bounds.games(getattr(config, name), f"{where}--{name.replace('_', '-')}", most=bounds.MAX_BATCH)
    for name in ("total_steps", "eval_every", "batch_size", "train_freq", "buffer_size"):
        if getattr(config, name) < 1:
            flag = "--steps" if name == "total_steps" else "--" + name.replace("_", "-")
            raise DuelError(f"{where}{flag} {getattr(config, name)}: must be 1 or more")
    if config.buffer_size > MOST_REPLAY:
        raise DuelError(
            f"{where}--buffer-size {config.buffer_size:,}: at most {MOST_REPLAY:,} (a resume reads the buffer "
            f"back within {read.WEIGHTS.max_bytes:,} bytes)"
        )
    if config.demo_steps and prior is not None:
        raise DuelError(
            f"--demo-steps with --prior {prior}: demonstrations are actions to fly, and a policy "
            "on a prior learns corrections to it (pass --prior none)"
        )
    return preset, reward_set, opponent, prior, config


def _command(option, preset, config, seed, out, reward_set, opponent, prior) -> list[str]:
    """The command line that starts this run, every setting spelled out (after ``duel train``)."""
    return (
        [
            "option",
            option,
            "--preset",
            preset,
            "--seed",
            str(seed),
            "--out",
            str(out),
            "--reward-set",
            reward_set,
            "--opponent",
            opponent,
            "--steps",
            str(config.total_steps),
            "--eval-every",
            str(config.eval_every),
            "--state",
            config.state,
            "--prior",
            prior or "none",
        ]
        + (["--demo-steps", str(config.demo_steps), "--demonstrator", config.demonstrator] if config.demo_steps else [])
        + as_flags(config, skip=FLAGGED)
    )


__all__ = ["NAMES", "PRESETS", "Preset", "play_task", "task_score", "train"]
