"""Plug-ins that misbehave on purpose, for the tournament's fault isolation tests."""

import os
import signal
import time

import numpy as np


class Faulty:
    """Flies straight, then at step ``at`` commits its fault."""

    def __init__(self, at: int = 3):
        self.at, self.step = at, 0

    def act(self, obs, info):
        self.step += 1
        if self.step >= self.at:
            return self.fault()
        return np.zeros(3)


class Raises(Faulty):
    def fault(self):
        raise RuntimeError("boom")


class NaN(Faulty):
    def fault(self):
        return np.array([0.0, np.nan, 0.0])


class WrongShape(Faulty):
    def fault(self):
        return np.zeros(2)


class Slow(Faulty):
    def fault(self):
        time.sleep(3.0)  # interrupted at the decision time limit
        return np.zeros(3)


class Swallows(Faulty):
    def fault(self):
        try:
            time.sleep(3.0)
        except Exception:  # a plug-in's own blanket handler must not hide the time limit
            pass
        return np.zeros(3)


class Hangs(Faulty):
    def fault(self):
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGALRM})  # deaf to the alarm: only a kill stops it
        time.sleep(60.0)


class Dies(Faulty):
    def fault(self):
        os._exit(3)


class DiesLoading:
    """Ends its process while it is being built, before any side is called: nobody to blame."""

    def __init__(self):
        os._exit(3)


class SlowReset:
    """Takes longer to reset than a decision may take, as loading a checkpoint can: not a fault."""

    def __init__(self, seconds: float = 5.6):  # past a 0.3 s decision limit and the 5 s grace of a hang
        self.seconds = seconds

    def reset(self, side, seed):
        time.sleep(self.seconds)

    def act(self, obs, info):
        return np.zeros(3)


class Exits(Faulty):
    def fault(self):
        raise SystemExit(0)


class Interrupts(Faulty):
    def fault(self):
        raise KeyboardInterrupt


class _Unprintable(Exception):
    def __str__(self):
        raise RuntimeError("no message for you")


class Unprintable(Faulty):
    def fault(self):
        raise _Unprintable()


class Chatty:
    """Plays fine, but talks on stdout: from Python and from below it."""

    def act(self, obs, info):
        print("chatty: thinking")
        os.write(1, b"chatty: fd 1\n")
        return np.zeros(3)


class Segfaults(Faulty):
    def fault(self):
        os.kill(os.getpid(), signal.SIGSEGV)


class SlowStart:
    """Takes 0.6 s over its first decision (as a plug-in compiling on its first call does), then none."""

    def __init__(self):
        self.started = False

    def act(self, obs, info):
        if not self.started:
            time.sleep(0.6)
            self.started = True
        return np.zeros(3)
