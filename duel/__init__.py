"""duel: one-on-one UAV pursuit-evasion in 3D (see README.md and docs/rules.md)."""

from importlib import import_module

# Each public name is imported on first use: `duel --help` or `duel standings` must not pay for numba,
# PettingZoo and Rerun, which only games need.
_HOMES = {
    "BatchEnv": "duel.envs.batch",
    "batch_env": "duel.envs.batch",
    "DuelEnv": "duel.envs.env",
    "parallel_env": "duel.envs.env",
    "ActionError": "duel.errors",
    "DuelError": "duel.errors",
    "PluginError": "duel.errors",
    "RecordingError": "duel.errors",
    "ScenarioError": "duel.errors",
    "load_agent": "duel.plugins",
    "Outcome": "duel.sim.rules",
    "Rules": "duel.sim.rules",
    "Scenario": "duel.sim.scenario",
    "load_scenario": "duel.sim.scenario",
    "SingleAgentEnv": "duel.envs.single",
    "single_agent_env": "duel.envs.single",
    "SingleAgentVectorEnv": "duel.envs.vector",
    "vector_env": "duel.envs.vector",
    "sb3_vec_env": "duel.envs.sb3",  # needs Stable-Baselines3
}

__all__ = sorted(_HOMES)  # noqa: PLE0605 - the table of lazy names is the list


def __getattr__(name: str):
    if name not in _HOMES:
        raise AttributeError(f"module 'duel' has no attribute {name!r}")
    value = getattr(import_module(_HOMES[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})


def _register() -> None:
    import gymnasium

    if "duel/Duel-v0" not in gymnasium.registry:
        gymnasium.register(
            "duel/Duel-v0",
            entry_point="duel.envs.single:SingleAgentEnv",
            vector_entry_point="duel.envs.vector:SingleAgentVectorEnv",
        )


_register()
