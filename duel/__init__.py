"""duel: one-on-one UAV pursuit-evasion in 3D (see README.md and SPEC)."""

from duel.batch import BatchEnv, batch_env
from duel.env import DuelEnv, parallel_env
from duel.errors import DuelError, PluginError, RecordingError, ScenarioError
from duel.rules import Outcome, Rules
from duel.scenario import Scenario, load_scenario

__all__ = [
    "BatchEnv", "DuelEnv", "DuelError", "Outcome", "PluginError", "RecordingError", "Rules",
    "Scenario", "ScenarioError", "batch_env", "load_agent", "load_scenario", "parallel_env",
]


def load_agent(spec: str, **params):
    """An agent from a registered name, ``module:attr`` or ``path/file.py:attr``."""
    from duel.plugins import load_agent as _load

    return _load(spec, **params)
