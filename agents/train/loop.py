"""What every trainer shares, so that a trainer's own file holds only its algorithm.

    preset, config = configure("ppo", PPOConfig, PRESETS, checked, out, preset, settings, resume, "last.pt")
    run = Run("ppo", config, out, preset=preset, resume=resume, given=settings, total_steps=config.steps)
    with run:                                  # Ctrl-C / SIGTERM: save_last, provenance, exit
        while run.env_steps < config.steps:
            ...                                # collect, update
            run.advance(env_steps_done)        # progress bar (env steps, steps/s), TensorBoard clock
            if run.due(config.eval_every):     # every N env steps, and at the end
                run.evaluated(score, save_best)  # keeps the best: save_best, save_last, then provenance.json

The output folder holds ``provenance.json`` (the trainer, every command in
order, its preset, the settings as ``asdict``, commit, env steps, wall time,
evaluations, the best), ``tb/`` and whatever the trainer saves; the provenance
is written after the files it describes. ``--resume`` of a folder written by
another trainer, or a fresh run into a folder that holds one, is refused in one
line before anything is written. What a resume may change is each setting's
``resume`` rule (:func:`configure`).

What a resume reads back is data, typed and bounded before use (:class:`Provenance`, :func:`settings_schema`,
:func:`load_state`), and never a plug-in to load: the settings that name plug-ins come from the command line
again, or are names duel ships (:func:`resumed_specs`), and what the folder recorded is only compared with them.
"""

from __future__ import annotations

import dataclasses
import shlex
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, replace
from importlib.metadata import entry_points
from pathlib import Path
from typing import Annotated, Any

from duel_agents.policies.policy_file import widths_problem
from duel_agents.train.config import CHANGE, KEEP, LEAGUE, PLUGIN, as_flags, flag, git_commit, rule, spelled
from pydantic import BaseModel, ConfigDict, Field, Strict, StrictBool, create_model

from duel import bounds
from duel.errors import DuelError
from duel.io import read
from duel.io.files import replacing_path, write_json
from duel.plugins import ENTRY_POINT_GROUP, split_agents
from duel.sim.scenario import MixedStarts
from duel.threads import check_threads

PROVENANCE = "provenance.json"
MOST = 10**15
"""Bound of every count a provenance holds (env steps, episodes, settings): more than any run reaches."""

Count = Annotated[int, Strict(), Field(ge=0, le=MOST)]
Seed = Annotated[int, Strict(), Field(ge=0, lt=2**63)]  # what numpy's generators take
Seconds = Annotated[float, Strict(), Field(ge=0, le=MOST, allow_inf_nan=False)]
Real = Annotated[float, Strict(), Field(ge=-1e9, le=1e9, allow_inf_nan=False)]
Fraction = Annotated[float, Strict(), Field(ge=0, le=1, allow_inf_nan=False)]
Text = Annotated[str, Strict(), Field(max_length=100_000)]
Widths = Annotated[tuple[Annotated[int, Strict(), Field(ge=1, le=65_536)], ...], Field(min_length=1, max_length=16)]


class Evaluation(BaseModel):
    """One evaluation a provenance records: its count and the scores a run compares with the next."""

    model_config = ConfigDict(extra="allow")
    env_steps: Count = 0
    episodes: Count = 0
    wall_time_s: Seconds = 0.0
    score: Fraction | None = None
    success_rate: Fraction | None = None
    worst_then_mean: Annotated[float, Strict(), Field(ge=0, le=2, allow_inf_nan=False)] | None = None


class CurvePoint(BaseModel):
    model_config = ConfigDict(extra="forbid")
    episodes: Count
    success_rate: Fraction


class Provenance(BaseModel):
    """``provenance.json`` as a resume reads it back: every field a trainer goes on with, typed and bounded
    (``config``: by the trainer's own :func:`settings_schema`). Fields of older versions are carried on."""

    model_config = ConfigDict(extra="allow")
    trainer: Text | None = None
    command: Text = ""
    commands: Annotated[list[Text], Field(max_length=100_000)] = []
    config: dict[str, Any]
    git_commit: Text = ""
    env_steps: Count = 0
    episodes: Count = 0
    wall_time_s: Seconds = 0.0
    env_steps_per_s: Seconds = 0.0
    interrupted_at_env_steps: Count = 0
    evaluations: Annotated[list[Evaluation], Field(max_length=1_000_000)] = []
    best: Evaluation | None = None
    preset: Text | None = None
    seed: Seed | None = None
    curve: Annotated[list[CurvePoint], Field(max_length=1_000_000)] = []
    options: Text | None = None
    init: Text | None = None
    option: Text | None = None
    reward_set: Text | None = None
    opponent: Text | None = None
    prior: Text | None = None
    resumed_at_env_steps: Annotated[list[Count], Field(max_length=100_000)] = []
    gradient_steps: Count = 0


_KINDS = {bool: StrictBool, int: Count, float: Real, str: Text, tuple: Widths}


def settings_schema(config_class: type) -> type[BaseModel]:
    """The fields of a trainer's settings dataclass as its provenance's ``config`` records them, each typed as
    its default is and bounded (the trainer's own checks come after). None is required: a run recorded before
    a setting existed goes on with its preset's."""
    fields = {
        f.name: (Seed if f.name == "seed" else _KINDS[type(f.default)], None) for f in dataclasses.fields(config_class)
    }
    return create_model(f"{config_class.__name__}Record", __config__=ConfigDict(extra="forbid"), **fields)


class Run:
    """One training run's folder, clock, progress and record.

    ``count_key``: the unit of the trainer's evaluation cadence (``env_steps``, or ``episodes`` for a trainer
    that gives its own count to :meth:`due`); a resumed run goes on from its last evaluation's.
    """

    def __init__(
        self,
        trainer: str,
        config: Any,
        out: str | Path,
        *,
        preset: str,
        resume: bool,
        total_steps: int | None,
        given: dict | tuple = (),
        words: tuple[str, ...] = (),
        progress: bool = True,
        save_last: Callable[[], None] | None = None,
        score_key: str = "score",
        count_key: str = "env_steps",
    ):
        self.trainer, self.config, self.out = trainer, config, Path(out)
        self.total_steps, self.score_key, self.save_last = total_steps, score_key, save_last
        # A start spells every setting; a resume, what it may change and what was given.
        changed = {f.name for f in dataclasses.fields(config) if rule(f) == CHANGE} | set(given)
        start, flags = (
            ([], as_flags(config, changed) + ["--resume"]) if resume else (["--preset", preset], as_flags(config))
        )
        self.command = shlex.join(["duel", "train", trainer, *words, *start, "--out", str(out), *flags])
        if not resume and (self.out / PROVENANCE).exists():
            raise DuelError(
                f"{self.out}: holds a run already ({PROVENANCE}); add --resume to go on with it, "
                "or choose another --out"
            )
        self.record = previous_record(self.out, trainer) if resume else {}
        best = self.record.get("best")
        if best is not None and best.get(score_key) is None:  # every evaluation is compared with it
            raise read.FileFault(f"{self.out / PROVENANCE}: not a {read.PROVENANCE.name}: best.{score_key} is missing")
        self.record.update(trainer=trainer, preset=preset, config=asdict(config), git_commit=git_commit())
        self.record.setdefault("commands", []).append(self.command)
        self.record.setdefault("command", self.command)  # the run's start
        self.record.setdefault("evaluations", [])
        self.record.setdefault("best", None)
        self.env_steps = self.record.get("env_steps", 0)
        self._wall_before = self.record.get("wall_time_s", 0.0)
        evaluations = self.record["evaluations"]
        self._last_eval = evaluations[-1].get(count_key, 0) if evaluations else 0
        self._speed = 0.0
        self._progress, self._bar, self._writer = progress, None, None

    @property
    def wall_time_s(self) -> float:
        return round(self._wall_before + time.perf_counter() - self._started, 1)

    @property
    def writer(self):
        if self._writer is None:
            from torch.utils.tensorboard import SummaryWriter

            # purge_step: a resumed run drops what the interrupted one logged after its last save
            self._writer = SummaryWriter(str(self.out / "tb"), purge_step=self.env_steps or None)
        return self._writer

    def __enter__(self) -> Run:
        self.out.mkdir(parents=True, exist_ok=True)
        self._started = time.perf_counter()
        self._steps_at_start = self.env_steps
        if self._progress and sys.stderr.isatty():
            from tqdm import tqdm

            self._bar = tqdm(
                total=self.total_steps,
                initial=self.env_steps,
                unit="step",
                unit_scale=True,
                desc=self.trainer,
                smoothing=0.1,
            )
        return self

    def __exit__(self, kind, error, trace) -> None:
        if kind is not None and issubclass(kind, KeyboardInterrupt):  # Ctrl-C and SIGTERM (duel.errors)
            if self.save_last is not None:
                self.save_last()
            self.record["interrupted_at_env_steps"] = self.env_steps
            self.write()
        if self._bar is not None:
            self._bar.close()
        if self._writer is not None:
            self._writer.close()

    def advance(self, env_steps: int, **scalars: float) -> None:
        """``env_steps`` more were played; ``scalars`` go to TensorBoard at the new count."""
        self.env_steps += env_steps
        for name, value in scalars.items():
            self.writer.add_scalar(name, value, self.env_steps)
        if self._bar is not None:
            self._bar.update(env_steps)
            self._bar.set_postfix_str(f"{self.steps_per_s():,.0f} steps/s")

    def steps_per_s(self) -> float:
        return (self.env_steps - self._steps_at_start) / max(time.perf_counter() - self._started, 1e-9)

    def due(self, every: int, count: int | None = None, total: int | None = None) -> bool:
        """Whether an evaluation is due: ``every`` env steps since the last, or training is over. A trainer
        that counts otherwise (episodes) gives its ``count`` and ``total``."""
        count, total = (self.env_steps, self.total_steps) if count is None else (count, total)
        due = count // every > self._last_eval // every or count >= total
        if due:
            self._speed = self.steps_per_s()  # training's own speed, before the evaluation's games
            self._last_eval = count
        return due

    def evaluated(self, score: dict, save_best: Callable[[], None] | None = None) -> bool:
        """Record an evaluation; if it is the best so far, ``save_best()``. Then ``save_last()`` and the
        provenance, in that order, so that the record never names files not yet written."""
        entry = {
            "env_steps": self.env_steps,
            "wall_time_s": self.wall_time_s,
            "training_steps_per_s": round(self._speed, 1),
            **score,
        }
        self.record["evaluations"].append(entry)
        for name, value in score.items():
            if isinstance(value, (int, float)):
                self.writer.add_scalar(f"eval/{name}", value, self.env_steps)
        best = self.record["best"] is None or score[self.score_key] >= self.record["best"][self.score_key]
        if best:
            if save_best is not None:
                save_best()
            self.record["best"] = entry
        if self.save_last is not None:
            self.save_last()
        if self._bar is None and self._progress:
            print(
                f"[{self.trainer}] {self.env_steps:,} env steps, {self.score_key} {score[self.score_key]:.3f}, "
                f"{self.steps_per_s():,.0f} steps/s, {self.wall_time_s:.0f} s",
                file=sys.stderr,
                flush=True,
            )
        self.write()
        return best

    def write(self) -> None:
        self.record.update(
            env_steps=self.env_steps,
            wall_time_s=self.wall_time_s,
            env_steps_per_s=round(self.env_steps / max(self.wall_time_s, 1e-9), 1),
        )
        write_json(self.out / PROVENANCE, self.record)


def previous_record(out: str | Path, trainer: str) -> dict:
    """The provenance of the run in ``out`` that ``trainer`` is to go on with, checked, or one line saying why
    not."""
    path = Path(out) / PROVENANCE
    if not path.exists():
        raise DuelError(f"--resume {out}: no {PROVENANCE} there, nothing to resume from")
    record = read.read_json(path, read.PROVENANCE)
    written_by = _trainer_of(record)
    if written_by != trainer:
        writer = f"duel train {quoted(written_by)}" if written_by else "another trainer"
        raise DuelError(f"--resume {out}: written by {writer}, not duel train {trainer}")
    return read.checked(record, Provenance, str(path), read.PROVENANCE).model_dump(exclude_unset=True)


def read_record(path: Path) -> dict:
    """A provenance another step reads back (a pipeline its stages'), checked, or one line naming the field."""
    return read.read_model(path, Provenance, read.PROVENANCE).model_dump(exclude_unset=True)


BESIDE = ("seed", "options", "init", "reward_set", "opponent", "prior")
"""Settings older provenances recorded beside their ``config``, not in it."""


def recorded_settings(record: dict, config_class: type, out: Path) -> dict:
    """The settings ``record`` (a checked provenance) holds for ``config_class``, checked, as recorded: its
    ``config`` by each field's name now (``was``: the name older runs gave it), with what older runs recorded
    beside it (:data:`BESIDE`, else their first command's ``--seed``)."""
    fields = dataclasses.fields(config_class)
    now = {f.metadata["was"]: f.name for f in fields if f.metadata.get("was")}
    config = {k: record[k] for k in BESIDE if record.get(k) is not None and k in {f.name for f in fields}}
    seed = _started(record, "--seed")
    if "seed" not in config and seed is not None:  # a seed that is no count stays text: one line, config.seed
        config["seed"] = int(seed) if seed.isascii() and seed.isdigit() else seed
    config.update({now.get(k, k): v for k, v in record["config"].items()})
    within = create_model("Settings", config=(settings_schema(config_class), ...))  # faults named config.<field>
    checked = read.checked({"config": config}, within, str(out / PROVENANCE), read.PROVENANCE)
    return checked.config.model_dump(exclude_unset=True)


def configure(
    trainer: str,
    config_class: type,
    presets: dict,
    check: Callable[[Any], Any],
    out: Path,
    preset: str | None,
    given: dict,
    resume: bool,
    last: str,
) -> tuple[str, Any]:
    """The preset and settings a run trains with, checked by ``check`` (one line naming a bad one).

    A start: the preset (``fast`` by default) with the ``given`` settings. A resume (of a folder holding ``last``):
    the settings its provenance recorded, and of the given ones, by each field's ``resume`` rule: a
    :data:`~duel_agents.train.config.CHANGE` field's value; a :data:`~duel_agents.train.config.KEEP` field's only
    as recorded (another is one line naming the field); a :data:`~duel_agents.train.config.PLUGIN` field's as
    :func:`resumed_specs` takes it.
    """
    if not resume:
        preset = preset or "fast"
        if preset not in presets:
            raise DuelError(f"unknown preset {preset!r}; known: {', '.join(presets)}")
        return preset, _checked(check, replace(presets[preset], **given))
    record = previous_record(out, trainer)
    if not (out / last).is_file():
        raise DuelError(f"--resume {out}: no {last} there, nothing to resume from")
    started = record.get("preset") or _started(record, "--preset")
    if started not in presets:
        raise DuelError(f"{out / PROVENANCE}: preset {quoted(repr(started))} is none of {', '.join(presets)}")
    settings = {**asdict(presets[started]), **recorded_settings(record, config_class, out)}
    rules = {f.name: rule(f) for f in dataclasses.fields(config_class)}
    for name, value in [("preset", preset)] * (preset is not None) + list(given.items()):
        before = started if name == "preset" else settings[name]
        if rules.get(name, KEEP) == KEEP and spelled(value) != spelled(before):
            raise DuelError(
                f"{out} was trained with {flag(name)} {quoted(spelled(before))}; --resume goes on with the same "
                f"(not {flag(name)} {quoted(spelled(value))})"
            )
    plugins = tuple(name for name, kind in rules.items() if kind == PLUGIN)
    settings.update(resumed_specs(out, settings, given, plugins, words=(LEAGUE,)))
    try:  # checked as the run's start was, before the command line's own
        _checked(check, replace(presets[started], **settings))
    except DuelError as err:
        raise DuelError(f"{out / PROVENANCE}: config: {err}") from None
    changed = {name: value for name, value in given.items() if rules.get(name) == CHANGE}
    return started, _checked(check, replace(presets[started], **{**settings, **changed}))


def _checked(check: Callable[[Any], Any], config: Any) -> Any:
    """``check(config)``, after the checks of the settings every trainer shares."""
    at_least(config, 1, "steps", "eval_every")
    for name in ("games", "eval_games"):  # each is one batch of games played at once
        bounds.games(getattr(config, name), flag(name), most=bounds.MAX_BATCH)
    if widths_problem("hidden", list(config.hidden)):  # the loader's own rule: what is saved must load
        raise DuelError(f"--hidden {spelled(config.hidden)}: must be 1 to 8 widths of 1 to 4096")
    check_threads(config.threads, "--threads")
    MixedStarts(config.scenario.split(","))  # a bad scenario or mix: ScenarioError, one line
    from duel_agents.train.league import check_settings  # league.py stands on this module

    check_settings(config)
    return check(config)


def choose(config: Any, name: str, choices: tuple[str, ...]) -> None:
    """One line if the setting ``name`` is none of ``choices``."""
    if getattr(config, name) not in choices:
        raise DuelError(f"{flag(name)} {getattr(config, name)!r}: choose {', '.join(choices[:-1])} or {choices[-1]}")


def at_least(config: Any, low: int, *names: str) -> None:
    """One line naming the first of the settings ``names`` below ``low``."""
    for name in names:
        if getattr(config, name) < low:
            raise DuelError(f"{flag(name)} {getattr(config, name)}: must be {low} or more")


def _started(record: dict, option: str) -> str | None:
    """What the run's first command gave ``option`` (runs from before the provenance recorded it), or None."""
    try:
        words = shlex.split((record.get("commands") or [record.get("command", "")])[0])
        return words[words.index(option) + 1]
    except (ValueError, IndexError):
        return None


def quoted(value: Any, most: int = 80) -> str:
    """A value read from a file, as an error line may show it: escaped, on one line, and short."""
    text = " ".join(read.shown(value).split())
    return text if len(text) <= most else text[: most - 3] + "..."


def shipped_agents() -> set[str]:
    """The agents duel itself registers, by name: the closed list a resume may take plug-ins from."""
    return {ep.name for ep in entry_points(group=ENTRY_POINT_GROUP) if ep.dist is not None and ep.dist.name == "duel"}


def resumed_specs(out: Path, recorded: dict, given: dict, names: tuple[str, ...], words: tuple[str, ...] = ()) -> dict:
    """The plug-ins a resumed run flies, for each of the settings ``names``: as the command line gives them again
    (``given``), else agents duel ships by bare name (or ``words``, such as ``league``), each as the folder
    recorded. The folder's specs are only ever compared, never loaded: a file, module or parameters it names
    must be given again, and anything given otherwise than recorded is refused; one line either way."""
    closed = shipped_agents() | set(words)
    chosen = {}
    for name in names:
        flag, before = "--" + name.replace("_", "-"), recorded[name]
        if name in given:
            if split_agents(given[name]) != split_agents(before):
                raise DuelError(
                    f"--resume {out}: it was trained with {flag} {quoted(before)}, not "
                    f"{quoted(given[name])}; a resume goes on with the same"
                )
            chosen[name] = given[name]
        elif all(agent in closed for agent in split_agents(before)):
            chosen[name] = ",".join(split_agents(before))  # each a name of the closed list
        else:
            raise DuelError(
                f"--resume {out}: its {PROVENANCE} names {flag} {quoted(before)}, and a resume loads no plug-in "
                f"its folder names but duel's own; give {flag} again"
            )
    return chosen


def descend(optimiser, loss) -> None:
    """One step of ``optimiser`` down the gradient of ``loss``."""
    optimiser.zero_grad()
    loss.backward()
    optimiser.step()


def save_state(state: dict, path: Path) -> None:
    """A trainer's state (plain tensors) to ``path`` under a temporary name: a second Ctrl-C in the middle of
    the save leaves the last whole one."""
    from duel_agents.torch_threads import torch

    with replacing_path(path) as temporary:
        torch.save(state, temporary)


def load_state(path: Path, apply: Callable[[dict], None]) -> None:
    """Give ``apply`` a trainer's saved state (plain tensors: read through the bounded reader, loaded with
    ``weights_only``), or one line naming the file: a state that does not load, or does not fit this run."""

    data = read.read_bytes(path, read.WEIGHTS)
    try:
        state = read.tensors(data)
    except Exception as err:  # noqa: BLE001 - zip, unpickler and torch errors alike: no state in the file
        raise read.FileFault(f"{path}: not a saved state ({type(err).__name__})") from None
    if not isinstance(state, dict):
        raise read.FileFault(f"{path}: not a saved state (a {type(state).__name__}, not a dict)")
    try:
        apply(state)
    except KeyError as err:
        raise read.FileFault(f"{path}: not a state this run goes on from ({quoted(err.args[0])} is missing)") from None
    except (TypeError, ValueError, RuntimeError, AttributeError, IndexError) as err:
        raise read.FileFault(f"{path}: not a state this run goes on from ({quoted(str(err), 160)})") from None


def _trainer_of(record) -> str | None:
    """The trainer that wrote a provenance: its ``trainer``, or for runs from before the loop, its first command's."""
    if not isinstance(record, dict):
        return None
    if isinstance(record.get("trainer"), str):
        return record["trainer"]
    words = str(record.get("command", "")).split()
    return words[2] if words[:2] == ["duel", "train"] and len(words) > 2 else None
