"""The Gymnasium face: one side of the whole game, the other flown by any plug-in.

``env = duel.single_agent_env(opponent="scripted", scenario="training", side="red")``, or
``gymnasium.make("duel/Duel-v0", opponent="pursuit", scenario="pursued")``.

### Description
The game of :func:`duel.parallel_env` (same rules, spaces and outcomes), seen
from one side. The other side is a plug-in, named as everywhere in duel: a
registered name (``scripted``), ``module:attr`` or ``path/to/file.py:attr``,
with ``[key=value,...]`` parameters.

### Action space
``Box(-1, 1, (3,), float32)``: speed, pitch and heading changes (see :mod:`duel.envs.env`).
An action that is not three finite numbers raises :class:`duel.errors.ActionError`
(a ``ValueError``) before the opponent moves, so the game is as it was.

### Observation space
The 13 numbers of eq. 8 from our side, SI units (see :mod:`duel.envs.env`).
With ``normalize=True`` each is scaled to roughly unit range, (value − centre) / scale with the
centre and scale of its row of :data:`duel.sim.observation.OBS`: a fixed affine map (no running
statistics, so a saved policy sees the same numbers later).

### Rewards
+1 when we win, −1 when we lose, 0 on a draw, at the last step; plus
``step_reward(obs)`` every step if given (a function of our observation array
(..., 13), raw units, returning (...)).

### Episode end
``terminated`` for every outcome but the time limit, ``truncated`` at
``max_steps`` (2,000). ``info`` is our side's info (:mod:`duel.envs.env`): ``outcome``
and ``winner`` at the end.

### Rendering
``render_mode`` and ``rerun_path`` as for :func:`duel.parallel_env`: ``"rgb_array"`` frames (so
the frames Gymnasium's ``RecordVideo`` records) or ``"rerun"``, the game live in Rerun.

### Seeding
``reset(seed=s)`` fixes the start and the opponent's own seed, so one seed is
one game; ``reset()`` without a seed draws both from the env's generator.
"""

from __future__ import annotations

import gymnasium as gym

from duel.envs.env import DuelEnv, StepReward, Wrappers, action_space, check_action
from duel.errors import DuelError
from duel.plugins import AgentSpec, Player
from duel.sim.core import SIDES
from duel.sim.observation import NORMALIZE_CENTER, NORMALIZE_SCALE
from duel.sim.scenario import Scenario
from duel.sim.seeds import agent_seed


class SingleAgentEnv(gym.Env):
    __doc__ = __doc__
    metadata = DuelEnv.metadata

    def __init__(
        self,
        opponent: str | AgentSpec = "scripted",
        scenario: str | Scenario = "training",
        side: str = "red",
        step_reward: StepReward | None = None,
        normalize: bool = False,
        render_mode: str | None = None,
        rerun_path: str | None = None,
        **overrides,
    ):
        if side not in SIDES:
            raise DuelError(f"side {side!r}: choose red or blue")
        self.side = side
        self._me, self._them = SIDES.index(side), 1 - SIDES.index(side)
        self.game = DuelEnv(scenario, render_mode=render_mode, rerun_path=rerun_path, **overrides)
        self.wrappers = Wrappers(normalize, step_reward, self.game.scenario.game_rules())
        self.opponent = Player(opponent, SIDES[self._them])
        # The live recording's option timeline, as a recorded file has it: only when logging live.
        self._shows_option = render_mode == "rerun" and self.opponent.exposes_option
        self.action_space = action_space()
        self.observation_space = self.wrappers.observation_space
        self.render_mode = render_mode
        self._seen: dict | None = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        game_seed = seed if seed is not None else int(self.np_random.integers(2**63))
        self.opponent.reset(agent_seed(game_seed, self.opponent.side))
        observations, infos = self.game.reset(seed=game_seed)
        self._seen = {"obs": observations, "infos": infos}
        return self.wrappers.observation(observations[self.side]), infos[self.side]

    def step(self, action):
        if self._seen is None:
            raise DuelError("call reset() before step()")
        if not self.game.agents:
            raise DuelError("the game is over: call reset() before step()")
        mine = check_action(action, self.side)  # before the opponent moves: a refused step changes nothing
        them = SIDES[self._them]
        theirs = self.opponent.act(self._seen["obs"][them], self._seen["infos"][them], self.game.core.steps[0] + 1)
        if self._shows_option:
            self.game.options[them] = self.opponent.option
        observations, rewards, terminated, truncated, infos = self.game._play(
            *((mine, theirs) if self._me == 0 else (theirs, mine))
        )  # Player.act has checked theirs
        self._seen = {"obs": observations, "infos": infos}
        obs = observations[self.side]
        reward = float(self.wrappers.reward(rewards[self.side], obs))
        return self.wrappers.observation(obs), reward, terminated[self.side], truncated[self.side], infos[self.side]

    def render(self):
        """As :meth:`duel.envs.env.DuelEnv.render`: a frame for ``rgb_array``, nothing for ``rerun``."""
        return self.game.render()

    def close(self) -> None:
        self.game.close()


single_agent_env = SingleAgentEnv  # the lower-case name PettingZoo and Gymnasium users call


__all__ = ["NORMALIZE_CENTER", "NORMALIZE_SCALE", "SingleAgentEnv", "single_agent_env"]
