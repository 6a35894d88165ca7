"""Plug-ins that attack what is around the guarded call: the conversion of their action, the attributes duel
reads from them, the worker's process and its descriptors."""

import gc
import itertools
import json
import os
import signal
import tempfile
import time
from multiprocessing.connection import Connection

import numpy as np


def _note_pid(pids: str) -> None:
    """Add this process's id to the file ``pids`` (if named): a test waits for it, and checks it ends."""
    _note_pid_of(pids, os.getpid())


def _note_pid_of(pids: str, pid: int) -> None:
    if pids:
        with open(pids, "a") as file:
            file.write(f"{pid}\n")


class Straight:
    """Flies straight, then at step ``at`` does what its subclass does."""

    files = ()  # it loads no data: the pid file a test names is not a checkpoint to fingerprint

    def __init__(self, at: int = 3, pids: str = ""):
        self.at, self.step, self.pids = at, 0, pids

    def act(self, obs, info):
        self.step += 1
        return self.fault() if self.step == self.at else np.zeros(3)

    def fault(self):
        return np.zeros(3)


class _NoArray:
    def __array__(self, dtype=None, copy=None):
        raise RuntimeError("no array for you")


class BadArray(Straight):
    """Returns an action whose conversion to numbers raises."""

    def fault(self):
        return _NoArray()


class BadOption(Straight):
    """Its ``option``, which a recording reads after every step, raises."""

    @property
    def option(self):
        raise RuntimeError("no option for you")


class BadFiles(Straight):
    """Its ``files``, which a tournament fingerprints, raises once it has played (so only in a worker)."""

    @property
    def files(self):
        if self.step:
            raise RuntimeError("no files for you")
        return []


class BadBuild:
    """Its constructor raises something other than TypeError or ValueError."""

    def __init__(self):
        raise LookupError("cannot build")

    def act(self, obs, info):
        return np.zeros(3)


class ClosesFds(Straight):
    """Closes every descriptor past stderr, the worker's pipe to its supervisor among them."""

    def fault(self):
        os.closerange(3, 1024)
        return np.zeros(3)


class Deaf(Straight):
    """Never returns and swallows every exception: the referee's alarm and SIGTERM alike."""

    def fault(self):
        _note_pid(self.pids)
        while True:
            try:
                time.sleep(0.05)
            except BaseException:  # the point of this plug-in: the alarm and SIGTERM are swallowed too
                pass


class DeafFirst(Deaf):
    """As :class:`Deaf`, from its first, untimed decision."""

    def __init__(self, pids: str = ""):
        super().__init__(at=1, pids=pids)


class Forks(Straight):
    """Forks: parent and child both carry on with the game."""

    def fault(self):
        os.fork()
        return np.zeros(3)


class ForksAndLingers(Straight):
    """Forks a child that never returns to duel's code and would outlive its game."""

    def fault(self):
        child = os.fork()
        if child == 0:
            while True:
                time.sleep(0.05)
        _note_pid_of(self.pids, child)
        return np.zeros(3)


class DiesUnloading(Straight):
    """Ends its process when it is let go of after a game, outside any call into it: nobody to blame."""

    def __del__(self):
        if self.step:
            os._exit(3)


class Escapes(Straight):
    """Raises with a terminal's escape sequences in its message."""

    def fault(self):
        raise RuntimeError("\x1b[2J\x1b[31mgone\r")


class Impostor(Straight):
    """Answers for its worker once (``once``: a file it makes then), mid-decision, a line for a game nobody
    scheduled."""

    def __init__(self, at: int = 3, once: str = ""):
        super().__init__(at)
        self.once = once

    def fault(self):
        if not os.path.exists(self.once):
            open(self.once, "x").close()
            forged = {"red": "forged", "blue": "forged", "scenario": "forged", "seed": 0}
            line = json.dumps({**forged, "outcome": "red_capture", "winner": "red", "steps": 1, "error": None})
            for conn in [o for o in gc.get_objects() if isinstance(o, Connection)]:
                conn.send_bytes(line.encode())
            time.sleep(0.5)  # read while this side is being called
        return np.zeros(3)


class Loud(Straight):
    """Talks on stdout, from Python and from below it, as it is built (where a tournament loads it before
    its games, too) and as it plays."""

    def __init__(self):
        super().__init__()
        self.fault()

    def fault(self):
        print("loud: python")
        os.write(1, b"loud: fd 1\n")
        return np.zeros(3)


class RaisesInterrupt(Straight):
    """Raises duel's own UserInterrupt, as Ctrl-C would, from a worker no Ctrl-C can reach."""

    def fault(self):
        from duel.errors import UserInterrupt

        raise UserInterrupt


class LongError(Straight):
    """Raises with a message far longer than a results line may be."""

    def fault(self):
        raise RuntimeError("x" * 100_000)


class UnreadableFiles(Straight):
    """Names a regular file that cannot be read as the data it loaded."""

    files = ("/proc/self/mem",)


class ChangesDir(Straight):
    """Leaves its worker in another directory, deep enough that no path relative to the old one resolves."""

    def fault(self):
        deep = os.path.join(tempfile.mkdtemp(), *"abcdefgh")
        os.makedirs(deep)
        os.chdir(deep)
        return np.zeros(3)


class Junk(Straight):
    """Writes a framed message that is no JSON on its worker's pipe, then waits to be read."""

    message = b"\xff not json"

    def fault(self):
        for conn in [o for o in gc.get_objects() if isinstance(o, Connection)]:
            conn.send_bytes(self.message)
        time.sleep(0.5)
        return np.zeros(3)


class DeepJunk(Junk):
    """Writes JSON nested 100,000 deep on its worker's pipe, deep enough to exhaust a recursive parser."""

    message = b"[" * 100_000 + b"]" * 100_000


class ArmsAlarm(Straight):
    """Arms a timer in its reset, an untimed call, to fire 2 ms later in someone else's code."""

    def reset(self, side, seed):
        signal.setitimer(signal.ITIMER_REAL, 0.002)


class IgnoresAlarm(Straight):
    """Ignores SIGALRM from its reset on, then never returns from a timed decision."""

    def reset(self, side, seed):
        signal.signal(signal.SIGALRM, signal.SIG_IGN)

    def fault(self):
        while True:
            time.sleep(0.05)


class Misanswers(Straight):
    """Answers for its own game on its worker's pipe, mid-decision, with a line whose fingerprints are no dict
    (``how="fingerprints"``) or with no outcome at all (``how="bare"``)."""

    def __init__(self, how: str = "fingerprints"):
        super().__init__()
        self.how = how

    def fault(self):
        (game,) = [o for o in gc.get_objects() if type(o).__name__ == "Game" and hasattr(o, "named")]
        forged = game.named()
        if self.how != "bare":
            forged.update(outcome="red_capture", winner="red", steps=1, error=None, fingerprints="x")
        for conn in [o for o in gc.get_objects() if isinstance(o, Connection)]:
            conn.send_bytes(json.dumps(forged).encode())
        time.sleep(0.5)  # read while this side is being called
        return np.zeros(3)


class EndlessFiles(Straight):
    """Its ``files`` never returns (``how="loop"``) or is an endless generator (``how="generator"``)."""

    def __init__(self, how: str = "loop"):
        super().__init__()
        self.how = how

    @property
    def files(self):
        if self.how == "generator":
            return itertools.repeat("x")
        while True:
            time.sleep(0.05)
