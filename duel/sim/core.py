"""The game loop shared by every face: physics -> geometry -> rules, then eq. 8.

:class:`Core` holds n games x 2 aircraft as numpy arrays. Its step is one
compiled loop over the games that calls, for each, :func:`duel.sim.physics.advance`
for both aircraft (rules §1: both act before any rule is checked), then
:func:`duel.sim.geometry.relate`, the capture timers and :func:`duel.sim.rules.judge`.
The PettingZoo env is this core at n = 1, the batch env at any n.

An aircraft state is the 6-vector (x, y, z, v, theta, phi) of rules §2; a start
is an array (k, 2, 6) of those, red first.
"""

from __future__ import annotations

import numpy as np
from numba import prange

from duel.errors import DuelError
from duel.sim import observation as ob
from duel.sim.geometry import relate
from duel.sim.observation import META_STATE_INDEX, OBS_FIELDS, OBS_SIZE, SIDES, SNAPSHOT_SIZE, STATE_FIELDS
from duel.sim.physics import advance, direction, jit
from duel.sim.rules import Rules, in_zone, judge
from duel.threads import apply_numba, check_threads
from duel.threads import threads as duel_threads


@jit
def _relate_game(i, state, u, dist, q):
    r, b, ur, ub = state[i, 0], state[i, 1], u[i, 0], u[i, 1]
    dist[i], q[i, 0], q[i, 1] = relate(r[0], r[1], r[2], ur[0], ur[1], ur[2], b[0], b[1], b[2], ub[0], ub[1], ub[2])


@jit
def _observe_game(i, state, dist, q, out):
    """Eq. 8 for both sides of game ``i``, in the OBS_FIELDS order."""
    for own in range(2):
        opp = 1 - own
        o, m, t = out[i, own], state[i, own], state[i, opp]
        o[ob.X_M], o[ob.Y_M], o[ob.Z_M] = m[0], m[1], m[2]
        o[ob.X_T], o[ob.Y_T], o[ob.Z_T] = t[0], t[1], t[2]
        o[ob.V], o[ob.V_T], o[ob.THETA], o[ob.PHI] = m[3], t[3], m[4], m[5]
        o[ob.D], o[ob.Q_M], o[ob.Q_T] = dist[i], q[i, own], q[i, opp]


@jit
def _step_game(i, state, u, timers, steps, dist, q, actions, outcome, max_steps, rules, obs):
    d_min, d_max, q_max, capture_steps, ground = rules
    for side in range(2):
        s, a = state[i, side], actions[i, side]
        s[0], s[1], s[2], s[3], s[4], s[5], u[i, side, 0], u[i, side, 1], u[i, side, 2] = advance(
            s[0], s[1], s[2], s[3], s[4], s[5], a[0], a[1], a[2]
        )
    _relate_game(i, state, u, dist, q)
    for side in range(2):  # consecutive in-zone steps; any step outside resets to 0
        timers[i, side] = timers[i, side] + 1 if in_zone(q[i, side], dist[i], d_min, d_max, q_max) else 0
    steps[i] += 1
    outcome[i] = judge(
        dist[i],
        state[i, 0, 1],
        state[i, 1, 1],
        timers[i, 0],
        timers[i, 1],
        steps[i],
        max_steps,
        d_min,
        capture_steps,
        ground,
    )
    _observe_game(i, state, dist, q, obs)  # while the game is in cache


@jit
def _snapshot(state, dist, q, timers, table, row):
    """Game 0 as row ``row`` of ``table``, in the columns of :data:`duel.sim.observation.SNAPSHOT`."""
    out = table[row]
    out[ob.SNAP_STATE : ob.SNAP_D] = state[0].ravel()
    out[ob.SNAP_D] = dist[0]
    out[ob.SNAP_Q], out[ob.SNAP_Q + 1] = q[0, 0], q[0, 1]
    out[ob.SNAP_TIMERS], out[ob.SNAP_TIMERS + 1] = timers[0, 0], timers[0, 1]


@jit
def _trace_row(state, dist, q, timers, steps, trace):
    """Game 0's row ``steps[0]`` of a recorder's ``trace`` (T, SNAPSHOT_SIZE), while the table has that row."""
    if steps[0] < trace.shape[0]:
        _snapshot(state, dist, q, timers, trace, steps[0])


@jit
def _step_serial(state, u, timers, steps, dist, q, actions, outcome, max_steps, rules, obs, trace):
    for i in range(state.shape[0]):
        _step_game(i, state, u, timers, steps, dist, q, actions, outcome, max_steps, rules, obs)
    _trace_row(state, dist, q, timers, steps, trace)


@jit(parallel=True)
def _step_parallel(state, u, timers, steps, dist, q, actions, outcome, max_steps, rules, obs, trace):
    for i in prange(state.shape[0]):  # games are independent: the result does not depend on the threads
        _step_game(i, state, u, timers, steps, dist, q, actions, outcome, max_steps, rules, obs)
    _trace_row(state, dist, q, timers, steps, trace)


PARALLEL_MIN_GAMES = 256
"""From this many games a step may be split over threads (:mod:`duel.threads`); below, thread start-up costs more."""


@jit
def _first_out_of_range(index, n):
    """Where the first index outside 0..n-1 sits in ``index``, or -1: checked before any game is touched."""
    for k in range(index.shape[0]):
        if index[k] < 0 or index[k] >= n:
            return k
    return -1


@jit
def _reset_games(index, starts, state, u, timers, steps, dist, q, outcome):
    for k in range(index.shape[0]):
        i = index[k]
        state[i] = starts[k]
        for side in range(2):
            u[i, side, 0], u[i, side, 1], u[i, side, 2] = direction(starts[k, side, 4], starts[k, side, 5])
        timers[i] = 0
        steps[i] = 0
        outcome[i] = 0
        _relate_game(i, state, u, dist, q)


@jit
def _observe(rows, state, dist, q, out):
    """Eq. 8 for both sides of games ``rows``, in the OBS_FIELDS order."""
    if _first_out_of_range(rows, state.shape[0]) >= 0:
        return False
    for i in rows:
        _observe_game(i, state, dist, q, out)
    return True


def split_snapshots(table: np.ndarray) -> dict[str, np.ndarray]:
    """Rows written by :meth:`Core.record` (T, SNAPSHOT_SIZE) as ``state`` (T, 2, 6), ``d`` (T,),
    ``q`` (T, 2) red's and blue's q_m, ``timers`` (T, 2)."""
    return {
        "state": table[:, ob.SNAP_STATE : ob.SNAP_D].reshape(-1, 2, len(STATE_FIELDS)),
        "d": table[:, ob.SNAP_D],
        "q": table[:, ob.SNAP_Q : ob.SNAP_TIMERS],
        "timers": table[:, ob.SNAP_TIMERS : SNAPSHOT_SIZE].astype(np.int64),
    }


class Core:
    """n games as arrays; no randomness and no auto-reset (the faces decide those).

    ``threads``: how many threads a step may use (default: :func:`duel.threads.threads`).

    ``state`` (n, 2, 6) and ``timers`` (n, 2) are indexed game, side (red = 0);
    ``outcome`` (n,) holds each game's :class:`duel.sim.rules.Outcome` code after the
    last step.
    """

    def __init__(self, n: int, rules: Rules, max_steps: int, threads: int | None = None):
        self.n = n
        self.threads = check_threads(threads) if threads is not None else duel_threads()
        self.rules = rules
        self.max_steps = max_steps
        self.state = np.zeros((n, 2, 6))
        self.direction = np.zeros((n, 2, 3))
        self.timers = np.zeros((n, 2), dtype=np.int64)
        self.steps = np.zeros(n, dtype=np.int64)
        self.d = np.zeros(n)
        self.q = np.zeros((n, 2))
        self.outcome = np.zeros(n, dtype=np.int8)
        self._rules = rules.compiled()
        self._all = np.arange(n)
        self._actions_shape = (n, 2, 3)
        self._obs_shape = (n, 2, OBS_SIZE)
        self._observations = np.zeros(self._obs_shape, dtype=np.float32)  # where a step not asked for them writes them
        self.parallel = n >= PARALLEL_MIN_GAMES and self.threads > 1
        # numba's own dispatchers, called directly: a step of 64 games takes a few microseconds, and the Kernel
        # wrapper's call would add a tenth to it.
        self._step = (_step_parallel if self.parallel else _step_serial).compiled
        self._observe = _observe.compiled
        self._snapshot = _snapshot.compiled
        self._trace = np.zeros((0, SNAPSHOT_SIZE))  # no recorder: a table without rows

    def reset(self, index: np.ndarray, starts: np.ndarray) -> None:
        """Put games ``index`` (1-D integers, 0 to n - 1) at ``starts`` (k, 2, 6) with clocks and timers at 0.

        The compiled loops do not check their bounds, so everything is checked here: a bad index or shape
        raises :class:`DuelError` and leaves every game as it was."""
        index = np.asarray(index)
        if index.dtype != np.int64:
            if index.size and index.dtype.kind not in "iu":
                raise DuelError(f"game indices must be integers, got {index.dtype}")
            index = index.astype(np.int64)
        starts = np.ascontiguousarray(starts, dtype=np.float64)
        if index.ndim != 1 or starts.shape != (index.shape[0], 2, 6):
            raise DuelError(
                f"game indices of shape {index.shape} with starts of shape {starts.shape}: expected (k,) and (k, 2, 6)"
            )
        bad = _first_out_of_range(index, self.n)
        if bad >= 0:
            raise DuelError(f"game index {index[bad]} is out of range for {self.n} games (0 to {self.n - 1})")
        _reset_games(index, starts, self.state, self.direction, self.timers, self.steps, self.d, self.q, self.outcome)

    def step(self, actions: np.ndarray, observations: np.ndarray | None = None) -> np.ndarray:
        """Advance every game by one step; ``actions`` (n, 2, 3) float64, finite. Returns ``outcome``.

        ``observations`` (n, 2, 13) float32: written with every game's eq. 8 observations after the step, in the
        same pass (what :meth:`observe` would write)."""
        if type(actions) is not np.ndarray or actions.shape != self._actions_shape:
            raise DuelError(f"actions of shape {np.shape(actions)}: expected {self._actions_shape}")
        if observations is None:
            observations = self._observations
        elif (
            type(observations) is not np.ndarray
            or observations.shape != self._obs_shape
            or observations.dtype != np.float32
        ):
            raise DuelError(f"observation array of shape {np.shape(observations)}: expected {self._obs_shape} float32")
        if self.parallel:
            apply_numba(self.threads)
        self._step(
            self.state,
            self.direction,
            self.timers,
            self.steps,
            self.d,
            self.q,
            actions,
            self.outcome,
            self.max_steps,
            self._rules,
            observations,
            self._trace,
        )
        return self.outcome

    def record(self, table: np.ndarray | None) -> None:
        """Keep game 0 in ``table`` (T, SNAPSHOT_SIZE) float64, the recorder's rows (see
        :class:`duel.arena.play.Trace`): its row ``steps[0]`` now, and every later step its own row, written in
        the step's compiled pass. ``None`` stops recording."""
        if table is None:
            self._trace = np.zeros((0, SNAPSHOT_SIZE))
            return
        if type(table) is not np.ndarray or table.ndim != 2 or table.shape[1] != SNAPSHOT_SIZE:
            raise DuelError(f"a trace table of shape {np.shape(table)}: expected (T, {SNAPSHOT_SIZE})")
        if table.dtype != np.float64 or not table.flags.c_contiguous or table.shape[0] <= self.steps[0]:
            raise DuelError(
                f"a trace table of {table.shape[0]} rows of {table.dtype}: expected float64 past step {self.steps[0]}"
            )
        self._trace = table
        self._snapshot(self.state, self.d, self.q, self.timers, table, self.steps[0])

    def observe(self, out: np.ndarray | None = None, rows: np.ndarray | None = None) -> np.ndarray:
        """Both sides' eq. 8 observations, (n, 2, 13) float32; with ``rows``, only those games are written."""
        if out is None:
            out = np.empty(self._obs_shape, dtype=np.float32)
        elif type(out) is not np.ndarray or out.shape != self._obs_shape:
            raise DuelError(f"observation array of shape {np.shape(out)}: expected {self._obs_shape}")
        if rows is None:
            rows = self._all
        elif type(rows) is not np.ndarray or rows.dtype != np.int64 or rows.ndim != 1:
            raise DuelError(
                f"rows must be a 1-D int64 array of game indices, got {np.asarray(rows).dtype} {np.shape(rows)}"
            )
        if not self._observe(rows, self.state, self.d, self.q, out):
            raise DuelError(f"rows {rows.tolist()}: a game index out of range for {self.n} games")
        return out


__all__ = ["META_STATE_INDEX", "OBS_FIELDS", "OBS_SIZE", "SIDES", "STATE_FIELDS", "Core", "split_snapshots"]
