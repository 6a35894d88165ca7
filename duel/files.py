"""Files written through a temporary name beside them, then moved into place."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


def temporary_beside(path: Path) -> tuple[int, str]:
    """A new temporary file in ``path``'s folder, (descriptor, name), with the mode a plain ``open`` would
    give it: ``mkstemp`` makes it 0600, and a recording moved into place so would be readable by its owner alone."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    mask = os.umask(0)
    os.umask(mask)
    os.fchmod(fd, 0o666 & ~mask)
    return fd, tmp


__all__ = ["temporary_beside"]
