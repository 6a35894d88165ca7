"""Files written through a temporary name beside them, then moved into place: the one home of that rule.

A reader never sees half a file, and a write that fails (a full disk, a crash, Ctrl-C) leaves what was
there before. Every results file, recording, plot, checkpoint and description duel writes goes through here.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def replacing_path(path: str | Path) -> Iterator[Path]:
    """A temporary path beside ``path``, ``.NAME.tmp``, for a writer that takes a name (torch.save, Rerun's
    ``save``); moved onto ``path`` when the block ends, removed if it raises.

    The name is fixed, not random: torch names a checkpoint's inner archive after the file it writes, and
    the same seed must give the same bytes. It is made with the user's umask, as a plain ``open`` would."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666))
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


@contextmanager
def replacing(path: str | Path, mode: str = "w") -> Iterator:
    """``path`` opened for writing (``"w"`` text in UTF-8, ``"wb"`` bytes) under a temporary name, moved into
    place when the block ends, removed if it raises."""
    with replacing_path(path) as tmp, open(tmp, mode, encoding=None if "b" in mode else "utf-8") as file:
        yield file


def write_text(path: str | Path, text: str) -> Path:
    """``text`` as the whole of ``path``, atomically."""
    with replacing(path) as file:
        file.write(text)
    return Path(path)


__all__ = ["replacing", "replacing_path", "write_json", "write_text"]


def write_json(path: str | Path, data) -> Path:
    """``data`` as indented JSON, the whole of ``path``, atomically."""
    return write_text(path, json.dumps(data, indent=2) + "\n")
