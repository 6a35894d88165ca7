"""The whole PG-option pipeline from nothing: ``duel train pg-option --preset fast --seed 0 --out DIR``.

``fast`` and ``paper``: stage 1 trains the four options with SAC
(:mod:`duel_agents.train.sac_option`), two at a time, one per core, each with the
settings the shipped option was trained with; stage 2 trains the selector on
them (:mod:`duel_agents.train.selector`) with the settings of the shipped
selector's first stage (``SELECTOR_STAGES``).

``league``: stage 0 trains a fifth option, FLAT, a whole-game PPO policy by
``flat_ppo``'s recipe on both cores (``FLAT_STAGE``); stage 1 the four options
with PPO (``duel train ppo --task``), each a correction to pure pursuit
against a league of ``scripted``, ``pursuit``, ``evade`` and its own
snapshots, from starts in its situation, half of them met in play
(``LEAGUE_OPTION``); stage 2 the selector over the five against the same
league on the paper scenes and ``open`` (``duel train selector --preset league``).

| folder | what |
|---|---|
| ``DIR/AG`` ... ``DIR/QP`` (and ``DIR/FLAT``) | each option's checkpoints and provenance |
| ``DIR/selector`` | the selector (``pg_option[checkpoint=DIR/selector]``, or ``DIR`` itself, flies it) |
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
from duel_agents.train import ppo
from duel_agents.train.config import git_commit
from duel_agents.train.loop import PROVENANCE, Seconds, Seed, Text, quoted, read_record, recorded_settings
from duel_agents.train.sac_option import Preset, train
from duel_agents.train.selector import PRESETS as SELECTOR_PRESETS
from duel_agents.train.selector import SPECS as SELECTOR_SPECS
from duel_agents.train.selector import train as train_selector
from pydantic import BaseModel, ConfigDict, Field

from duel.errors import DuelError
from duel.io import read
from duel.io.files import write_json
from duel.threads import set_threads

OPTION_STAGES: dict[str, dict[str, dict]] = {
    "fast": {
        "AG": {"state": "relative", "total_steps": 180_000, "eval_every": 15_000},
        "QE": {"state": "relative", "total_steps": 180_000, "eval_every": 15_000},
        "SC": {"state": "heading", "total_steps": 90_000, "eval_every": 15_000},
        "QP": {"state": "heading", "total_steps": 180_000, "eval_every": 60_000, "demo_steps": 30_000},
    },
    "paper": {name: {} for name in NAMES},
    "league": {name: {"steps": 8_000_000, "eval_every": 4_000_000} for name in NAMES},
}
"""Per preset, each option's settings: for ``fast``, those of the shipped checkpoints (their provenance)."""
FLAT_STAGE = {"steps": 32_000_000, "eval_every": 16_000_000, "threads": 2}
"""The ``league`` preset's fifth option: ``duel train ppo --preset flat_ppo`` for half the shipped policy's
steps (its best evaluation came at 32M)."""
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
SELECTOR_STAGES: dict[str, dict] = {"fast": {"opponent": "scripted"}, "paper": {}, "league": {}}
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


def _stage_record(folder: Path) -> dict | None:
    """A stage's provenance, checked, or None where the stage has none yet."""
    return read_record(folder / PROVENANCE) if (folder / PROVENANCE).exists() else None


def _option_done(folder: Path, total_steps: int | None, league: bool = False) -> bool:
    record = _stage_record(folder)
    if record is None:
        return False
    config = recorded_settings(record, ppo.PPOConfig if league else Preset, folder)
    steps = config.get("steps" if league else "total_steps", 0)
    return option_file(folder).is_file() and record.get("env_steps", 0) >= (total_steps or steps)


def _resuming(settings: dict, names: tuple[str, ...]) -> dict:
    """The plug-ins of a stage's settings, which its resume is given again (it never takes them from its folder)."""
    return {name: settings[name] for name in names if name in settings}


def _train_option(job: tuple) -> dict:
    name, preset, seed, folder, settings = job

    set_threads(1)  # one core per option: the two run side by side
    started = time.perf_counter()
    if preset == "league":
        resume = (Path(folder) / "last.pt").is_file()
        given = {**LEAGUE_OPTION, "task": name, **settings}
        provenance = (
            ppo.train(
                seed=seed,
                out=folder,
                resume=True,
                progress=False,
                steps=settings["steps"],
                **_resuming(given, ppo.SPECS),
            )
            if resume
            else ppo.train(None, seed, folder, progress=False, **given)
        )
        return {
            "stage": name,
            "commands": provenance["commands"],
            "wall_time_s": round(time.perf_counter() - started, 1),
            "best_task_success": provenance["best"]["score"],
        }
    resume = (Path(folder) / "last.zip").is_file()
    if resume:
        provenance = train(
            name,
            seed=seed,
            out=folder,
            resume=True,
            total_steps=settings.get("total_steps"),
            eval_every=settings.get("eval_every"),
            opponent=settings.get("opponent"),
            progress=False,
        )
    else:
        provenance = train(name, preset, seed, folder, progress=False, **settings)
    return {
        "stage": name,
        "commands": provenance["commands"],
        "wall_time_s": round(time.perf_counter() - started, 1),
        "best_task_success": provenance["best"]["success_rate"],
    }


def _train_flat(folder: Path, seed: int, settings: dict, record: dict, write) -> Path:
    """The ``league`` preset's first stage: the fifth option, FLAT, one PPO policy for the whole game
    (``flat_ppo``'s recipe, on both cores); kept if done, resumed if cut."""

    flat = _stage_record(folder)
    if flat is None or flat.get("env_steps", 0) < settings["steps"]:
        started = time.perf_counter()
        provenance = (
            ppo.train(
                seed=seed,
                out=folder,
                resume=True,
                progress=False,
                steps=settings["steps"],
                **_resuming(settings, ppo.SPECS),
            )
            if (folder / "last.pt").is_file()
            else ppo.train("flat_ppo", seed, folder, progress=False, **settings)
        )
        record["stages"].append(
            {
                "stage": "FLAT",
                "commands": provenance["commands"],
                "wall_time_s": round(time.perf_counter() - started, 1),
                "best_score": provenance["best"]["score"],
            }
        )
        write()
    return folder


def run_pipeline(
    preset: str = "fast",
    seed: int = 0,
    out: str | Path = "runs/pg_option",
    resume: bool = False,
    option_settings: dict[str, dict] | None = None,
    selector_settings: dict | None = None,
    flat_settings: dict | None = None,
) -> dict:
    """Train the options, then the selector; returns the pipeline's provenance.

    ``option_settings`` (per option), ``selector_settings`` and ``flat_settings`` (the ``league`` preset's
    fifth option) replace the preset's settings of a stage (a short run in the tests, say).
    """

    if preset not in OPTION_STAGES or preset not in SELECTOR_PRESETS:
        raise DuelError(f"unknown preset {preset!r}; known: {', '.join(OPTION_STAGES)}")
    out = Path(out)
    if out.exists() and any(out.iterdir()) and not resume:
        raise DuelError(f"{out} is not empty: pass --resume to go on with the run in it, or name a new folder")
    out.mkdir(parents=True, exist_ok=True)
    record_path = out / "provenance.json"
    record = (
        read.read_model(record_path, PipelineRecord, read.PROVENANCE).model_dump(exclude_unset=True)
        if record_path.exists()
        else {
            "command": shlex.join(
                ["duel", "train", "pg-option", "--preset", preset, "--seed", str(seed), "--out", str(out)]
            ),
            "preset": preset,
            "seed": seed,
            "stages": [],
            "wall_time_s": 0.0,
        }
    )
    if record["preset"] != preset or record["seed"] != seed:
        raise DuelError(
            f"{out} holds a run with --preset {quoted(record['preset'])} --seed {record['seed']}; "
            "--resume goes on with the same"
        )
    started = time.perf_counter() - record["wall_time_s"]

    def write() -> None:
        record["wall_time_s"] = round(time.perf_counter() - started, 1)
        record["git_commit"] = git_commit()
        write_json(record_path, record)

    stages = option_settings or OPTION_STAGES[preset]
    if preset == "league":  # the fifth option first: a whole-game policy
        flat = _train_flat(out / "FLAT", seed, flat_settings or FLAT_STAGE, record, write)
    jobs = [
        (name, preset, seed, str(out / name), settings)
        for name, settings in stages.items()
        if not _option_done(out / name, settings.get("total_steps", settings.get("steps")), preset == "league")
    ]
    if jobs:
        with ProcessPoolExecutor(WORKERS, mp_context=get_context("forkserver")) as pool:
            for result in pool.map(_train_option, jobs):
                record["stages"].append(result)
                write()
    selector = out / "selector"
    settings = selector_settings or SELECTOR_STAGES[preset]
    if preset == "league":
        settings = {**settings, "flat_option": str(flat)}
    episodes = settings.get("episodes", SELECTOR_PRESETS[preset].episodes)
    finished = _stage_record(selector)
    if finished is None or finished.get("episodes", 0) < episodes:
        began = time.perf_counter()
        resuming = (selector / "last" / "state.pt").is_file()
        provenance = (
            train_selector(seed=seed, out=selector, resume=True, progress=False, **_resuming(settings, SELECTOR_SPECS))
            if resuming
            else train_selector(preset, seed, selector, options=str(out), progress=False, **settings)
        )
        record["stages"].append(
            {
                "stage": "selector",
                "commands": provenance["commands"],
                "wall_time_s": round(time.perf_counter() - began, 1),
                "best_success": provenance["best"]["success_rate"],
            }
        )
    write()
    return record
