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
