"""How many threads a process's numerical work may use: one setting for numba and torch alike.

numba's parallel batch step and torch's intra-op pool make every thread wait for the others at each call. When another
process holds a core (a tournament's second worker, a trainer beside an evaluation), a thread left without one stalls
the call for a scheduler slice: on a 2-core machine ``batch_env(1024)`` stepped 5.7M env-steps/s on one thread and 170k
on two with the other core busy, and 40 batched games of ``pg_option`` spent 23.3 s in torch's ``linear`` on two threads
against 1.3 s on one. So the default is one thread, always safe; a lone process on cores of its own may ask for more:

- ``duel --threads N ...`` (any command), ``DUEL_THREADS=N`` in the environment, or :func:`set_threads` for the whole
  process;
- ``threads=N`` on :func:`duel.batch_env` / :func:`duel.vector_env` for one env's step (numba; above one only from 256
  games, where splitting pays);
- every worker process (tournaments, ``duel eval --workers``) runs on one.

torch is held to the same number as soon as ``agents`` (which imports it) is imported, and again by every
:func:`set_threads`; ``duel`` itself never imports torch.
"""

from __future__ import annotations

import os
import sys

from duel.errors import DuelError

_threads: int | None = None


def check_threads(k, what: str = "threads") -> int:
    """``k`` as a thread count, or one line naming it: a whole number of at least 1."""
    if isinstance(k, bool) or not isinstance(k, int) or k < 1:
        raise DuelError(f"{what} {k!r}: must be a whole number, 1 or more")
    return k


def threads() -> int:
    """The process's thread count: the last :func:`set_threads`, else ``DUEL_THREADS``, else 1."""
    if _threads is None:
        text = os.environ.get("DUEL_THREADS", "1")
        try:
            return check_threads(int(text), "DUEL_THREADS")
        except ValueError:
            raise DuelError(f"DUEL_THREADS {text!r}: must be a whole number, 1 or more") from None
    return _threads


def set_threads(k: int) -> None:
    """Every later numba parallel step and torch op of this process on at most ``k`` threads."""
    global _threads
    _threads = check_threads(k)  # numba's pool is sized by each batch step that splits (duel.sim.core), not here:
    if "torch" in sys.modules:  # starting it in a one-thread worker would only leak its semaphores
        sys.modules["torch"].set_num_threads(k)


def apply_numba(k: int) -> None:
    """numba's pool for the calling thread at ``k`` (capped at the threads numba started with)."""
    import numba

    numba.set_num_threads(min(k, numba.config.NUMBA_NUM_THREADS))
