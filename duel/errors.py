"""The package's error types. The library raises them; the CLI prints them as one line."""


class DuelError(Exception):
    """Base of every error the CLI reports as a single line."""


class ScenarioError(DuelError):
    """A scenario file or name that cannot be used."""


class PluginError(DuelError):
    """An agent that cannot be loaded, or that misbehaved during a game."""


class RecordingError(DuelError):
    """A recording that cannot be written or read."""


class ActionError(DuelError, ValueError):
    """An action that is not three finite numbers; the message names the side."""


class UserInterrupt(KeyboardInterrupt):
    """Ctrl-C (SIGINT) at the keyboard, told apart from a plug-in that raises KeyboardInterrupt itself
    (that one is the plug-in's fault). :func:`catch_user_interrupt` makes SIGINT raise it."""


class DecisionOverTime(BaseException):
    """A decision ran past the referee's time limit (its alarm). Not an Exception, so that a plug-in's
    own ``except Exception`` cannot swallow it."""


def catch_user_interrupt() -> None:
    """Make SIGINT raise :class:`UserInterrupt` (main thread only; elsewhere nothing changes)."""
    import signal
    import threading

    if (
        threading.current_thread() is threading.main_thread()
        and signal.getsignal(signal.SIGINT) is signal.default_int_handler
    ):
        signal.signal(signal.SIGINT, raise_user_interrupt)


def catch_termination() -> None:
    """Make SIGTERM (a cluster's or a user's kill) stop a command as Ctrl-C does: tidily, finished work kept."""
    import signal

    if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
        signal.signal(signal.SIGTERM, raise_user_interrupt)


def raise_user_interrupt(signum, frame):
    """A signal handler: stop as Ctrl-C does (SIGTERM from a cluster or a user saves and exits like it)."""
    raise UserInterrupt
