"""The whole PG-option pipeline from nothing: ``duel train pg-option --preset fast --seed 0 --out DIR``.

``fast`` and ``paper``: stage 1 trains the four options with SAC
(:mod:`duel_agents.train.sac_option`), two at a time, one per core, each with the
settings the shipped option was trained with; stage 2 trains the selector on
them (:mod:`duel_agents.train.selector`) with the settings of the shipped
selector's first stage (``SELECTOR_STAGES``).

``league`` (``pg_option_joint``): stage 0 trains FLAT, a whole-game PPO policy by ``flat_ppo``'s recipe
on both cores (``FLAT_STAGE``); stage 2 trains the four options, each starting as a copy of FLAT, and the
selector, starting from the expert rules, together on the game's outcome (``duel train hierarchy --preset
fast``, ``HIERARCHY_STAGE``, on both cores).

``league5`` (the shipped ``pg_option``): stage 0 trains FLAT, the fifth option, as ``league`` does; stage 1
the four options with PPO (``duel train ppo --task``), each a correction to pure pursuit against a league of
``scripted``, ``pursuit``, ``evade`` and its own snapshots, from starts in its situation, half of them met in
play (``LEAGUE_OPTION``); stage 2 the selector over the five against the same league on the paper scenes and
``open`` (``duel train selector --preset league``), the options fixed.

| folder | what |
|---|---|
| ``DIR/AG`` ... ``DIR/QP`` (and ``DIR/FLAT``) | each option's checkpoints and provenance |
| ``DIR/selector`` | the selector (``pg_option[checkpoint=DIR/selector]``, or ``DIR`` itself, flies it) |
| ``DIR/hierarchy`` | ``league``: the options and selector trained together (``pg_option[checkpoint=DIR/hierarchy]``, or ``DIR``) |
| ``DIR/provenance.json`` | every stage's command in order, with its wall time |

Run the same command again with ``--resume`` to go on after an interruption:
finished stages are kept, an option stage that saved a checkpoint resumes from
it, and the others start.
"""

from __future__ import annotations

import shlex
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path
from typing import Annotated

from duel_agents.options import NAMES
from duel_agents.policies.option_agent import option_file
from duel_agents.train import ppo, sac_option, selector
from duel_agents.train.config import git_commit
from duel_agents.train.loop import PROVENANCE, Seconds, Seed, Text, quoted, read_record, recorded_settings
from pydantic import BaseModel, ConfigDict, Field

from duel.errors import DuelError
from duel.io import read
from duel.io.files import write_json
from duel.threads import set_threads

OPTION_STAGES: dict[str, dict[str, dict]] = {
    "fast": {
        "AG": {"state": "relative", "steps": 180_000, "eval_every": 15_000},
        "QE": {"state": "relative", "steps": 180_000, "eval_every": 15_000},
        "SC": {"state": "heading", "steps": 90_000, "eval_every": 15_000},
        "QP": {"state": "heading", "steps": 180_000, "eval_every": 60_000, "demo_steps": 30_000},
    },
    "paper": {name: {} for name in NAMES},
    "league5": {name: {"steps": 8_000_000, "eval_every": 4_000_000} for name in NAMES},
    "league": {},  # the hierarchy's four options start as copies of FLAT
}
"""Per preset, each option's settings: for ``fast``, those of the shipped checkpoints (their provenance)."""
FLAT_STAGE = {"steps": 32_000_000, "eval_every": 16_000_000, "threads": 2}
"""The league presets' whole-game policy (``league5``'s fifth option, ``league``'s options' start): ``duel train
ppo --preset flat_ppo`` for half the shipped policy's steps (its best evaluation came at 32M)."""
HIERARCHY_STAGE = {"threads": 2}
"""The ``league`` preset's last stage: ``duel train hierarchy --preset fast --option-init OUT/FLAT``, on both
cores: the four options start as copies of FLAT (and the critic's every head as FLAT's value). Options trained
on their own tasks start at 37% of the training scene against ``scripted``, and three runs of four from them
stayed there; fixed opponents (``scripted`` twice, ``pursuit``) rather than the trainer's league preset, whose
PFSP plays the members the learner draws with (docs/pg_option.md)."""
LEAGUES = ("league", "league5")
"""The presets whose options are PPO's, trained in a league."""
LEAGUE_OPTION = {
    "prior": "pursuit",
    "init_log_std": -1.0,
    "shaping": "none",
    "gamma": 0.99,
    "side": "red",
    "opponent": "league",
    "league_members": "scripted,pursuit,evade",
    "league_pfsp": "var",
    "option_starts": "visited",
    "eval_games": 100,
    "eval_opponents": "scripted,pursuit",
    "select_by": "mean",
}
"""The ``league`` preset's options: each learnt with PPO (``duel train ppo --task``) as a correction to pure
pursuit, against the league of the fixed opponents and its own snapshots (drawn by ``var``: a member it always
beats, or never can, teaches an option nothing), from starts in its situation, half of them met in play."""
SELECTOR_STAGES: dict[str, dict] = {"fast": {"opponent": "scripted"}, "paper": {}, "league5": {}}
"""Per preset, the selector's settings on top of its preset: for ``fast``, those of the shipped first stage
(``agents/checkpoints/selector_training``): against ``scripted`` alone, which the mix of the preset's
default did not beat (docs/pg_option.md)."""
WORKERS = 2


class Stage(BaseModel):
    model_config = ConfigDict(extra="allow")
    stage: Text
    commands: Annotated[list[Text], Field(max_length=100_000)]
    wall_time_s: Seconds


class PipelineRecord(BaseModel):
    """The pipeline's own ``provenance.json``, as its resume reads it back."""

    model_config = ConfigDict(extra="forbid")
    command: Text
    preset: Text
    seed: Seed
    stages: Annotated[list[Stage], Field(max_length=1_000)]
    wall_time_s: Seconds
    git_commit: Text = ""


def _done(folder: Path, steps: int | None, config_class: type, count: str = "env_steps") -> bool:
    """Whether the stage in ``folder`` trained its ``steps`` (else its recorded settings' own)."""
    if not (folder / PROVENANCE).exists():
        return False
    record = read_record(folder / PROVENANCE)
    return record.get(count, 0) >= (steps or recorded_settings(record, config_class, folder).get("steps", 0))


def _stage(name: str, record: dict, started: float, **best) -> dict:
    """What the pipeline's provenance records of a stage: its commands, its wall time and its best score."""
    return {
        "stage": name,
        "commands": record["commands"],
        "wall_time_s": round(time.perf_counter() - started, 1),
        **best,
    }


def _train_option(job: tuple) -> dict:
    """One option stage, started or resumed (with the same settings: a resume keeps them)."""
    name, preset, seed, folder, settings = job
    set_threads(1)  # one core per option: the two run side by side
    started, folder = time.perf_counter(), Path(folder)
    if preset in LEAGUES:
        given = {**LEAGUE_OPTION, "task": name, **settings}
        record = ppo.train(None, seed, folder, (folder / ppo.LAST).is_file(), False, **given)
        return _stage(name, record, started, best_task_success=record["best"]["score"])
    resume = (folder / sac_option.STATE).is_file()
    record = sac_option.train(name, preset, seed, folder, resume, False, **settings)
    return _stage(name, record, started, best_task_success=record["best"]["success_rate"])


def _train_flat(folder: Path, seed: int, settings: dict, record: dict, write) -> Path:
    """The league presets' first stage: FLAT, one PPO policy for the whole game (``flat_ppo``'s recipe, on both
    cores); kept if done, resumed if cut."""
    if not _done(folder, settings["steps"], ppo.PPOConfig):
        started = time.perf_counter()
        done = ppo.train("flat_ppo", seed, folder, (folder / ppo.LAST).is_file(), False, **settings)
        record["stages"].append(_stage("FLAT", done, started, best_score=done["best"]["score"]))
        write()
    return folder


def _train_selector(out: Path, preset: str, seed: int, settings: dict) -> dict | None:
    """The selector stage over the options in ``out``, unless done; what the pipeline records of it."""
    folder = out / "selector"
    episodes = settings.get("steps", selector.PRESETS[preset].steps)
    if _done(folder, episodes, selector.SelectorConfig, "episodes"):
        return None
    started, resume = time.perf_counter(), (folder / selector.LAST).is_file()
    done = selector.train(preset, seed, folder, resume, False, options=str(out), **settings)
    return _stage("selector", done, started, best_success=done["best"]["success_rate"])


def _train_hierarchy(out: Path, seed: int, settings: dict) -> dict | None:
    """The ``league`` preset's last stage: the options and the selector trained together, unless done."""
    from duel_agents.train import hierarchy

    folder = out / "hierarchy"
    if _done(folder, settings.get("steps"), hierarchy.HierarchyConfig):
        return None
    started, resume = time.perf_counter(), (folder / hierarchy.LAST).is_file()
    done = hierarchy.train("fast", seed, folder, resume, False, **settings)
    return _stage("hierarchy", done, started, best_score=done["best"]["score"])


def run_pipeline(
    preset: str = "fast",
    seed: int = 0,
    out: str | Path = "runs/pg_option",
    resume: bool = False,
    option_settings: dict[str, dict] | None = None,
    selector_settings: dict | None = None,
    flat_settings: dict | None = None,
) -> dict:
    """Train the options, then the selector (or with ``league``, the hierarchy); returns the pipeline's provenance.

    ``option_settings`` (per option), ``selector_settings`` (``league``: the hierarchy stage's) and
    ``flat_settings`` (the ``league5`` preset's fifth option) replace the preset's settings of a stage (a short
    run in the tests, say).
    """
    if preset not in OPTION_STAGES:
        raise DuelError(f"unknown preset {preset!r}; known: {', '.join(OPTION_STAGES)}")
    out = Path(out)
    if out.exists() and any(out.iterdir()) and not resume:
        raise DuelError(f"{out} is not empty: pass --resume to go on with the run in it, or name a new folder")
    out.mkdir(parents=True, exist_ok=True)
    record = _pipeline_record(out, preset, seed)
    started = time.perf_counter() - record["wall_time_s"]

    def write() -> None:
        record["wall_time_s"] = round(time.perf_counter() - started, 1)
        record["git_commit"] = git_commit()
        write_json(out / PROVENANCE, record)

    settings = selector_settings or SELECTOR_STAGES.get(preset) or HIERARCHY_STAGE
    if preset in LEAGUES:  # a whole-game policy first: the fifth option, or every option's start
        flat = _train_flat(out / "FLAT", seed, flat_settings or FLAT_STAGE, record, write)
        settings = {**settings, ("flat_option" if preset == "league5" else "option_init"): str(flat)}
    config_class = ppo.PPOConfig if preset in LEAGUES else sac_option.OptionConfig
    jobs = [
        (name, preset, seed, str(out / name), stage)
        for name, stage in (option_settings or OPTION_STAGES[preset]).items()
        if not (option_file(out / name).is_file() and _done(out / name, stage.get("steps"), config_class))
    ]
    if jobs:
        with ProcessPoolExecutor(WORKERS, mp_context=get_context("forkserver")) as pool:
            for result in pool.map(_train_option, jobs):
                record["stages"].append(result)
                write()
    if preset == "league":
        stage = _train_hierarchy(out, seed, settings)
    else:
        stage = _train_selector(out, "league" if preset == "league5" else preset, seed, settings)
    record["stages"] += [stage] if stage else []
    write()
    return record


def _pipeline_record(out: Path, preset: str, seed: int) -> dict:
    """The pipeline's own provenance: the one in ``out`` (its preset and seed this run's), or a new one."""
    if not (out / PROVENANCE).exists():
        command = ["duel", "train", "pg-option", "--preset", preset, "--seed", str(seed), "--out", str(out)]
        return {"command": shlex.join(command), "preset": preset, "seed": seed, "stages": [], "wall_time_s": 0.0}
    record = read.read_model(out / PROVENANCE, PipelineRecord, read.PROVENANCE).model_dump(exclude_unset=True)
    if record["preset"] != preset or record["seed"] != seed:
        raise DuelError(
            f"{out} holds a run with --preset {quoted(record['preset'])} --seed {record['seed']}; "
            "--resume goes on with the same"
        )
    return record
