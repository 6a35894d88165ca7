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

from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np
from duel_agents.envs.option_env import OptionVecEnv
from duel_agents.options import REWARD_SETS, STATES, Controller, get_option, prior_problem
from duel_agents.policies.features import OptionFeatures
from duel_agents.policies.option_agent import OptionPolicy
from duel_agents.policies.policy_file import export_policy
from duel_agents.torch_threads import torch
from duel_agents.train.config import LEAGUE, TrainConfig, again, flag, setting
from duel_agents.train.loop import MOST, Run, at_least, choose, configure, load_state, quoted, save_state
from duel_agents.train.opponents import checked_opponents
from duel_agents.train.scores import plugin_policy, task_score
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import configure as logger_to

from duel.errors import DuelError
from duel.io import read
from duel.io.files import replacing_path
from duel.threads import set_threads


@dataclass(frozen=True)
class OptionConfig(TrainConfig):
    steps: int = again("steps", 200_000, "env steps in all, all games together", "total_steps")
    games: int = again("games", 32, was="n_envs")
    eval_every: int = again("eval_every", 20_000, "env steps between evaluations and checkpoints")
    eval_games: int = again("eval_games", 100, "task episodes per evaluation", "eval_episodes")
    hidden: tuple = again("hidden", (256, 256), "hidden layer widths of actor and critics, comma-separated", "net_arch")
    opponent: str = again("opponent", "scripted", "the blue plug-in the option is trained against")
    batch_size: int = setting(256, "transitions per gradient step")
    train_freq: int = setting(1, "env steps (per game) between updates")
    gradient_steps: int = setting(4, "gradient steps per update")
    learning_rate: float = setting(1e-3, "actor and critic step size")
    buffer_size: int = setting(100_000, "transitions kept for replay")
    learning_starts: int = setting(1_000, "env steps before the first update")
    gamma: float = setting(0.99, "discount per step")
    tau: float = setting(0.005, "target-network soft update rate")
    target_entropy: float = setting(-3.0, "SAC's target entropy")
    entropy: str = setting(
        "auto_1.0", "SAC's entropy coefficient (auto_X: learnt, from X; or a number)", was="ent_coef"
    )
    state: str = setting("heading", "what the policy reads: heading, relative, or eq6 (the paper's)")
    reward_set: str = setting("corrected", "the option's rewards: corrected or paper")
    prior: str = setting(
        "none", "the shipped controller whose actions the policy corrects: pursuit, evade, hold or none"
    )
    demo_steps: int = setting(0, "env steps flown by the demonstrator into the replay buffer before SAC starts")
    demonstrator: str = setting("pursuit", "plug-in that flies the demonstrations")
    UNUSED: ClassVar[tuple[str, ...]] = tuple(
        f for f in TrainConfig.__dataclass_fields__ if f.startswith("league_")
    ) + ("scenario",)
    """Shared settings SAC has no use for: an option's starts are its situation's, and it trains against one
    plug-in (a league trains an option with ``duel train ppo --task``)."""


PRESETS = {  # the rest of each preset: OptionConfig's defaults
    "paper": OptionConfig(games=1, batch_size=64, gradient_steps=1, learning_rate=3e-4),
    "fast": OptionConfig(steps=300_000, eval_every=30_000),
    "flat": OptionConfig(games=64, gradient_steps=1, buffer_size=1_000_000, steps=3_000_000, eval_every=500_000),
}


def checked(config: OptionConfig) -> OptionConfig:
    """``config``, or one line naming its first setting that cannot run (after those every trainer shares)."""
    for name in OptionConfig.UNUSED:
        if getattr(config, name) != getattr(OptionConfig, name):
            raise DuelError(f"{flag(name)}: not a setting of duel train option (a league: duel train ppo --task)")
    if config.opponent == LEAGUE or len(checked_opponents(config.opponent, "--opponent")) != 1:
        raise DuelError(f"--opponent {config.opponent}: SAC trains an option against one plug-in")
    choose(config, "reward_set", REWARD_SETS)
    choose(config, "state", STATES)
    if config.prior != "none" and prior_problem(config.prior):
        raise DuelError(f"--prior: {prior_problem(config.prior)}")
    at_least(config, 1, "batch_size", "train_freq", "buffer_size")
    if config.buffer_size > MOST_REPLAY:
        raise DuelError(
            f"--buffer-size {config.buffer_size:,}: at most {MOST_REPLAY:,} (a resume reads the buffer "
            f"back within {read.WEIGHTS.max_bytes:,} bytes)"
        )
    if config.demo_steps and config.prior != "none":
        raise DuelError(
            f"--demo-steps with --prior {config.prior}: demonstrations are actions to fly, and a policy "
            "on a prior learns corrections to it (pass --prior none)"
        )
    return config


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
SAC_SETTINGS = "learning_rate buffer_size learning_starts batch_size tau gamma train_freq gradient_steps target_entropy"
"""The settings SAC takes by their own names."""


def _save_last(model: SAC, out: Path) -> None:
    """The state ``--resume`` reads (:data:`STATE`), then SB3's zip and replay buffer."""
    # The state first: what a resume reads, so that SB3's own pickles never stand in a folder without it.
    save_state(_state(model), out / STATE)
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


def _restored(state: dict, env: OptionVecEnv, config: OptionConfig, prior: str | None) -> SAC:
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
    seed: int | None = None,
    out: str | Path = "runs/option",
    resume: bool = False,
    progress: bool = True,
    **settings,
) -> dict:
    """Train ``option`` with SAC; returns the provenance written beside the checkpoints. ``settings``:
    :class:`OptionConfig` fields; ``demo_steps`` env steps of the ``demonstrator`` go into the replay buffer
    before SAC starts (:func:`demonstrate`; a resume flies none)."""
    option, out = get_option(option).name, Path(out)
    settings = {**settings, **({} if seed is None else {"seed": seed})}
    preset, config = configure("option", OptionConfig, PRESETS, checked, out, preset, settings, resume, STATE)
    prior = None if config.prior == "none" else config.prior
    flyer = plugin_policy(config.demonstrator, config.games, config.seed) if config.demo_steps and not resume else None
    model = None

    def save_last():  # on Ctrl-C / SIGTERM: the state and the provenance at the same env step
        if model is not None:
            run.advance(model.num_timesteps - run.env_steps)
            _save_last(model, out)

    run = Run(
        "option",
        config,
        out,
        preset=preset,
        resume=resume,
        given=settings,
        words=(option,),
        total_steps=config.steps,
        progress=progress,
        save_last=save_last,
        score_key="success_rate",
    )
    if run.record.setdefault("option", option) != option:
        raise DuelError(f"--resume {out}: it trains option {quoted(run.record['option'])}, not {option}")
    run.record.update(
        checkpoint="best.json + best.pt: the policy of the evaluation with the highest task success",
        resumed="commands: the run's start, then each --resume, which went on from resumed_at_env_steps",
    )
    set_threads(config.threads)
    torch.manual_seed(config.seed)
    env = OptionVecEnv(option, config.games, config.opponent, config.reward_set, config.seed, prior, config.gamma)
    with run:
        model = _model(env, config, prior, flyer, out if resume else None, run)
        model.set_logger(logger_to(str(out / "tb"), ["tensorboard"]))
        while model.num_timesteps < config.steps:
            chunk = min(config.eval_every, config.steps - model.num_timesteps)
            model.learn(total_timesteps=chunk, reset_num_timesteps=False, log_interval=None, callback=_Advance(run))
            run.advance(model.num_timesteps - run.env_steps)
            score = task_score(option, OptionPolicy.of_model(model), config.eval_games, opponent=config.opponent)
            model.logger.record("eval/task_success", score["success_rate"])
            model.logger.dump(model.num_timesteps)
            run.record["gradient_steps"] = int(model._n_updates)
            run.evaluated(score, save_best=lambda: export_policy(model, out / "best.json", option))
    return run.record


def _model(env, config: OptionConfig, prior: str | None, flyer: Controller | None, resumed: Path | None, run) -> SAC:
    """The model a run trains: a resumed run's saved one, else a fresh one (its replay buffer first filled
    with the demonstrator's flying)."""
    if resumed is not None:
        models = []
        load_state(resumed / STATE, lambda state: models.append(_restored(state, env, config, prior)))
        run.record.setdefault("resumed_at_env_steps", []).append(models[0].num_timesteps)
        return models[0]
    model = _new_model(env, config, config.seed, prior)
    if config.demo_steps:
        demonstrate(model, env, flyer, config.demo_steps, config.seed)
    return model


def _new_model(env, config: OptionConfig, seed: int, prior: str | None) -> SAC:
    model = SAC(
        "MlpPolicy",
        env,
        **{name: getattr(config, name) for name in SAC_SETTINGS.split()},
        ent_coef=config.entropy,
        seed=seed,
        device="cpu",
        policy_kwargs={
            "features_extractor_class": OptionFeatures,
            "features_extractor_kwargs": {"state": config.state},
            "net_arch": list(config.hidden),
        },
    )
    model.option_prior = prior  # saved with the model: duel_agents.policies.option_agent.OptionPolicy reads it
    return model
