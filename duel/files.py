"""Files written through a temporary name beside them, then moved into place: the one home of that rule.

A reader never sees half a file, and a write that fails (a full disk, a crash, Ctrl-C) leaves what was
there before. Every results file, recording, plot, checkpoint and description duel writes goes through here.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


def temporary_beside(path: Path) -> tuple[int, str]:
    """A new temporary file in ``path``'s folder, (descriptor, name), with the mode a plain ``open`` would
    give it: ``mkstemp`` makes it 0600, and a recording moved into place so would be readable by its owner alone."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    mask = os.umask(0)
    os.umask(mask)
    os.fchmod(fd, 0o666 & ~mask)
    return fd, tmp


@contextmanager
def replacing_path(path: str | Path) -> Iterator[Path]:
    """A temporary path beside ``path`` for a writer that takes a name (torch.save, Rerun's ``save``);
    moved onto ``path`` when the block ends, removed if it raises."""
    path = Path(path)
    fd, tmp = temporary_beside(path)
    os.close(fd)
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


__all__ = ["replacing", "replacing_path", "temporary_beside", "write_text"]
