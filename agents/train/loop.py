"""What every trainer shares, so that a trainer's own file holds only its algorithm.

    run = Run("ppo", config, out, command=[...], resume=False, total_steps=config.steps, save_last=...)
    with run:                                  # Ctrl-C / SIGTERM: save_last, provenance, exit
        while run.env_steps < config.steps:
            ...                                # collect, update
            run.advance(env_steps_done)        # progress bar (env steps, steps/s), TensorBoard clock
            if run.due(config.eval_every):     # every N env steps, and at the end
                run.evaluated(score, save_best)  # keeps the best: save_best, save_last, then provenance.json

The output folder holds ``provenance.json`` (the trainer, every command in
order, the settings as ``asdict``, commit, env steps, wall time, evaluations,
the best), ``tb/`` and whatever the trainer saves; the provenance is written
after the files it describes. ``--resume`` of a folder written by another
trainer, or a fresh run into a folder that holds one, is refused in one line
before anything is written.
"""

from __future__ import annotations

import json
import shlex
import sys
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

from agents.train.config import as_flags, git_commit
from duel.errors import DuelError
from duel.io.files import write_json

PROVENANCE = "provenance.json"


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
        command: list[str],
        resume: bool,
        total_steps: int | None,
        progress: bool = True,
        save_last: Callable[[], None] | None = None,
        score_key: str = "score",
        flags: bool = True,
        count_key: str = "env_steps",
    ):
        self.trainer, self.config, self.out = trainer, config, Path(out)
        self.total_steps, self.score_key, self.save_last = total_steps, score_key, save_last
        # flags=False: a resumed run that goes on with its own settings is spelled as typed
        self.command = shlex.join(["duel", "train", trainer, *command, *(as_flags(config) if flags else [])])
        if not resume and (self.out / PROVENANCE).exists():
            raise DuelError(
                f"{self.out}: holds a run already ({PROVENANCE}); add --resume to go on with it, "
                "or choose another --out"
            )
        self.record = previous_record(self.out, trainer) if resume else {}
        self.record.update(trainer=trainer, config=asdict(config), git_commit=git_commit())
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
    """The provenance of the run in ``out`` that ``trainer`` is to go on with, or one line saying why not."""
    path = Path(out) / PROVENANCE
    try:
        record = json.loads(path.read_text())
    except FileNotFoundError:
        raise DuelError(f"--resume {out}: no {PROVENANCE} there, nothing to resume") from None
    except (OSError, ValueError) as err:
        raise DuelError(f"--resume {out}: {PROVENANCE} is unreadable ({type(err).__name__})") from None
    written_by = _trainer_of(record)
    if written_by != trainer:
        writer = f"duel train {written_by}" if written_by else "another trainer"
        raise DuelError(f"--resume {out}: written by {writer}, not duel train {trainer}")
    return record


def _trainer_of(record) -> str | None:
    """The trainer that wrote a provenance: its ``trainer``, or for runs from before the loop, its first command's."""
    if not isinstance(record, dict):
        return None
    if isinstance(record.get("trainer"), str):
        return record["trainer"]
    words = str(record.get("command", "")).split()
    return words[2] if words[:2] == ["duel", "train"] and len(words) > 2 else None


__all__ = ["PROVENANCE", "Run", "previous_record"]
