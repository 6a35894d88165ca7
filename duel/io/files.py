"""Files written through a temporary name beside them, then moved into place: the one home of that rule.

A reader never sees half a file, and a write that fails (a full disk, a crash, Ctrl-C) leaves what was
there before. Every results file, recording, plot, checkpoint and description duel writes goes through here.
"""

from __future__ import annotations

import errno
import json
import os
import stat
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def replacing_path(path: str | Path) -> Iterator[Path]:
    """A temporary path beside ``path``, ``.NAME.tmp``, for a writer that takes a name (torch.save, Rerun's
    ``save``); moved onto ``path`` when the block ends, removed if it raises.

    The name is fixed, not random: torch names a checkpoint's inner archive after the file it writes, and
    the same seed must give the same bytes. It is made with the user's umask, as a plain ``open`` would."""
    with _temporary(Path(path)) as (tmp, fd):
        os.close(fd)
        yield tmp


@contextmanager
def _temporary(path: Path) -> Iterator[tuple[Path, int]]:
    """``.NAME.tmp`` beside ``path`` and a descriptor open on it for writing; moved onto ``path`` when the block
    ends, removed if it raises."""
    tmp = path.with_name(f".{path.name}.tmp")
    fd = _create(tmp)
    try:
        yield tmp, fd
        os.replace(tmp, path)  # a symlink planted at ``path`` is replaced, never written through
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _create(tmp: Path) -> int:
    """A new, empty ``tmp`` of our own, opened for writing: never a file that something else put there.

    ``O_EXCL | O_NOFOLLOW``: a symlink (or anything) planted at the name is not followed. A stale one left by
    a crash is removed first if it is a regular file of this user's; anything else there is refused."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        return os.open(tmp, flags, 0o666)
    except FileExistsError:
        found = os.lstat(tmp)
        if not stat.S_ISREG(found.st_mode) or found.st_uid != os.getuid():
            # An OSError, as any write that cannot be made: callers that go on without the file (the
            # standings printed where standings.json cannot be written) treat it alike.
            raise OSError(
                errno.EEXIST,
                "in the way of the write, and not a file of ours (a link, a folder or another user's file); "
                "remove it and run again",
                str(tmp),
            ) from None
        tmp.unlink()
        return os.open(tmp, flags, 0o666)


@contextmanager
def replacing(path: str | Path, mode: str = "w") -> Iterator:
    """``path`` opened for writing (``"w"`` text in UTF-8, ``"wb"`` bytes) under a temporary name, moved into
    place when the block ends, removed if it raises."""
    # Written through the descriptor made here: the name is not opened a second time.
    with _temporary(Path(path)) as (_tmp, fd), open(fd, mode, encoding=None if "b" in mode else "utf-8") as file:
        yield file


def write_text(path: str | Path, text: str) -> Path:
    """``text`` as the whole of ``path``, atomically."""
    with replacing(path) as file:
        file.write(text)
    return Path(path)


def write_json(path: str | Path, data) -> Path:
    """``data`` as indented JSON, the whole of ``path``, atomically."""
    return write_text(path, json.dumps(data, indent=2) + "\n")
