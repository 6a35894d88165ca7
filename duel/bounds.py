"""What a command may ask for: every count and time limit is checked here, where it enters, the same way
for the CLI and for Python.

A bound is there so that a typo costs one line, not a machine: ``--games 1000000000`` would build its
schedule until killed, ``--workers 1000`` start a thousand 200 MB processes, and an infinite time limit
overflow the alarm that enforces it.
"""

from __future__ import annotations

import numbers
import os

from duel.errors import DuelError

MAX_TIME_LIMIT_S = 3600.0
"""The longest a decision may be given (an hour): the alarm that enforces it takes a finite number."""
MAX_GAMES = 1_000_000
"""The most games one command may schedule; standings of this many take seconds."""
WORKERS_PER_CORE = 4
"""Worker processes per core at most: more only wait on the same cores, at ~200 MB each."""
MAX_BATCH = 65_536
"""The most games played at once in one process (``--batch``, ``batch_env(n)``)."""


def time_limit(seconds: float, flag: str = "--time-limit") -> float:
    """A decision time limit: more than 0 and at most an hour (so never infinite or NaN)."""
    if not isinstance(seconds, numbers.Real) or isinstance(seconds, bool) or not 0 < seconds <= MAX_TIME_LIMIT_S:
        raise DuelError(f"{flag} {_shown(seconds)}: must be more than 0 and at most {MAX_TIME_LIMIT_S:g} seconds")
    return float(seconds)


def games(count: int, flag: str, least: int = 1, most: int = MAX_GAMES) -> int:
    """A number of games (or episodes, or starts) between ``least`` and ``most``."""
    if not _whole(count) or not least <= count <= most:
        raise DuelError(f"{flag} {_shown(count)}: must be a whole number from {least:,} to {most:,}")
    return int(count)


def scheduled(total: int, flag: str) -> int:
    """The games a schedule adds up to (pairs x scenarios x starts x colours): at most :data:`MAX_GAMES`."""
    if total > MAX_GAMES:
        raise DuelError(f"{flag}: schedules {total:,} games; at most {MAX_GAMES:,} in one run")
    return total


def workers(count: int, flag: str = "--workers") -> int:
    """Worker processes: at least 1, at most :data:`WORKERS_PER_CORE` per core of this machine."""
    most = WORKERS_PER_CORE * (os.cpu_count() or 1)
    if not _whole(count) or not 1 <= count <= most:
        raise DuelError(
            f"{flag} {_shown(count)}: must be from 1 to {most} ({WORKERS_PER_CORE} per core on "
            f"this machine's {os.cpu_count() or 1})"
        )
    return int(count)


def _whole(value) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def _shown(value) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value) if isinstance(value, int) else repr(value)
