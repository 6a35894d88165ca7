"""The PettingZoo env and the batch env: API, determinism, agreement, auto-reset, infos."""

import math
import subprocess
import sys
import textwrap
import tracemalloc

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

import duel
from duel.errors import ActionError, DuelError
from duel.sim.core import META_STATE_INDEX, OBS_FIELDS, PARALLEL_MIN_GAMES, Core
from tests.conftest import HOLD, aircraft, make_scenario


def random_actions(seed, steps, n=None):
    rng = np.random.default_rng(seed)
    shape = (steps, 2, 3) if n is None else (steps, n, 2, 3)
    return rng.uniform(-1, 1, shape).astype(np.float32)


def play(env, seed, actions):
    """Observations of a whole episode under a fixed action sequence."""
    obs, _ = env.reset(seed=seed)
    trajectory = [np.stack([obs["red"], obs["blue"]])]
    outcome = None
    for a in actions:
        obs, _, _, _, infos = env.step({"red": a[0], "blue": a[1]})
        trajectory.append(np.stack([obs["red"], obs["blue"]]))
        if not env.agents:
            outcome = infos["red"]["outcome"]
            break
    return np.array(trajectory), outcome


def test_pettingzoo_parallel_api():
    parallel_api_test(duel.parallel_env(), num_cycles=300)


def test_spaces_are_built_once_and_match_the_spec():
    env = duel.parallel_env()
    assert env.possible_agents == ["red", "blue"]
    assert env.action_space("red") is env.action_space("red")
    assert env.action_space("red").shape == (3,) and env.action_space("red").dtype == np.float32
    assert env.observation_space("blue").shape == (13,)
    assert len(OBS_FIELDS) == 13 and [OBS_FIELDS[i] for i in META_STATE_INDEX] == [
        "x_m",
        "y_m",
        "z_m",
        "v",
        "theta",
        "phi",
        "d",
        "q_m",
        "q_t",
    ]


def test_observation_is_eq8_from_each_side():
    env = duel.parallel_env("training", position_m=0.0)
    obs, infos = env.reset(seed=0)
    red, blue = obs["red"], obs["blue"]
    # Table 4 exactly.
    assert red[:6] == pytest.approx([2000, 3500, -3000, -3500, 3000, 2000])
    assert (red[6], red[7], red[8], red[9]) == pytest.approx((70, 75, math.radians(2), math.radians(50)))
    assert red[10] == pytest.approx(math.dist((2000, 3500, -3000), (-3500, 3000, 2000)))
    assert blue[:3] == pytest.approx(red[3:6]) and blue[3:6] == pytest.approx(red[:3])
    assert (blue[11], blue[12]) == pytest.approx((red[12], red[11]))
    # q_m of eq. 2 by hand for red: rules §10 quotes 87.9 degrees.
    assert math.degrees(red[11]) == pytest.approx(87.9, abs=0.05)
    assert infos["red"]["red"]["v"] == 70 and infos["red"]["blue"]["phi"] == pytest.approx(math.radians(-40))


def test_randomisation_stays_within_position_m():
    env = duel.parallel_env("training")
    exact = duel.load_scenario("training").nominal_start()
    offsets = []
    for seed in range(50):
        env.reset(seed=seed)
        offsets.append(env.state()[:, :3] - exact[:, :3])
    offsets = np.array(offsets)
    assert np.abs(offsets).max() <= 1000 and np.abs(offsets).max() > 900
    assert np.abs(offsets.mean()) < 200


def test_whole_episodes_repeat_bit_for_bit_under_a_seed():
    actions = random_actions(1, 3000)
    first, outcome_a = play(duel.parallel_env("pursued"), 42, actions)
    second, outcome_b = play(duel.parallel_env("pursued"), 42, actions)
    assert len(first) > 50
    assert np.array_equal(first, second) and outcome_a == outcome_b
    other, _ = play(duel.parallel_env("pursued"), 43, actions)
    assert not np.array_equal(first[0], other[0])


def test_reset_without_seed_continues_the_generator():
    env = duel.parallel_env()
    a, _ = env.reset(seed=5)
    b, _ = env.reset()
    c, _ = env.reset(seed=5)
    assert np.array_equal(a["red"], c["red"]) and not np.array_equal(a["red"], b["red"])


def test_batch_env_agrees_step_for_step_with_the_pettingzoo_env():
    steps = 400
    actions = random_actions(7, steps)
    pz, outcome = play(duel.parallel_env("active_capture"), 11, actions)
    batch = duel.batch_env(1, "active_capture", seed=11)
    obs, _ = batch.reset()
    got = [obs[0]]
    for a in actions[: len(pz) - 1]:
        obs, _, term, trunc, info = batch.step(a[None])
        got.append(info["final_obs"][0].copy())  # the env's own buffer: the next step rewrites it
    assert np.allclose(np.array(got), pz, rtol=1e-6, atol=1e-3)
    assert duel.Outcome(info["outcome"][0]).label == outcome


def test_batch_env_games_match_single_games_with_the_same_starts():
    n, steps = 8, 1500
    actions = random_actions(3, steps, n)
    batch = duel.batch_env(n, "active_capture", seed=0, max_steps=steps)
    batch.reset()
    starts = batch.core.state.copy()
    outcomes = np.zeros(n, np.int8)
    for k in range(steps):
        _, _, _, _, info = batch.step(actions[k])
        outcomes = np.where(outcomes == 0, info["outcome"], outcomes)
    assert len(set(outcomes.tolist())) > 1
    for i in range(n):
        game = Core(1, batch.scenario.game_rules(), steps)
        game.reset(np.zeros(1, np.int64), starts[i : i + 1])
        k = 0
        while game.outcome[0] == duel.Outcome.NONE:
            game.step(actions[k, i][None].astype(np.float64))
            k += 1
        assert game.outcome[0] == outcomes[i]


def test_parallel_kernel_equals_serial_kernel():
    n = PARALLEL_MIN_GAMES
    actions = random_actions(4, 50, n).astype(np.float64)
    parallel, serial = duel.batch_env(n, "pursued", seed=2, threads=2), duel.batch_env(n, "pursued", seed=2)
    assert parallel.core.parallel and not serial.core.parallel
    assert not duel.batch_env(n - 1, "pursued", threads=2).core.parallel  # too few games to split
    for env in (parallel, serial):
        env.reset()
    for a in actions:
        p, s = parallel.step(a), serial.step(a)
        assert np.array_equal(p[0], s[0]) and np.array_equal(p[4]["outcome"], s[4]["outcome"])


def test_batch_env_resets_finished_games_and_reports_them():
    # Head-on at 1010 m: every game collides on step 1.
    scenario = make_scenario(aircraft(0, 3, 0), aircraft(1.01, 3, 0, yaw_deg=180))
    env = duel.batch_env(4, scenario, seed=0)
    obs0, _ = env.reset()
    obs, rewards, terminated, truncated, info = env.step(np.zeros((4, 2, 3)))
    assert terminated.all() and not truncated.any()
    assert (info["outcome"] == duel.Outcome.COLLISION).all()
    assert np.array_equal(info["episode_steps"], [1, 1, 1, 1])
    assert (info["final_obs"][:, 0, 10] < 1000).all()  # the final distance
    assert np.allclose(info["final_state"][:, 0, 0], 10.0)  # red has flown one step at 100 m/s
    assert (info["state"][:, 0, 0] == 0).all()  # ...while the state is the new start's
    assert np.array_equal(obs, obs0)  # reset to the (exact) start
    assert np.array_equal(rewards, np.zeros((4, 2)))


def test_batch_env_step_writes_its_own_arrays_in_place():
    env = duel.batch_env(256, "training", seed=0)
    env.reset()
    actions = np.random.default_rng(0).uniform(-1, 1, (256, 2, 3))
    first = env.step(actions)
    tracemalloc.start()
    for _ in range(20):
        again = env.step(actions)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    # One observation array of 256 games is 26 kB; the old step made ten new arrays a step.
    assert peak < 8_000
    for old, new in zip((first[1], first[2], first[3]), (again[1], again[2], again[3])):
        assert old is new
    for key in ("outcome", "final_obs", "episode_steps", "capture_timer", "step"):
        assert first[4][key] is again[4][key], key


def test_batch_env_timeouts_are_truncations_with_winner_rewards_zero():
    env = duel.batch_env(3, make_scenario(aircraft(0, 3, 0), aircraft(0, 3, 8), max_steps=4))
    env.reset(seed=1)
    for _ in range(3):
        _, _, terminated, truncated, _ = env.step(np.zeros((3, 2, 3)))
        assert not terminated.any() and not truncated.any()
    _, rewards, terminated, truncated, info = env.step(np.zeros((3, 2, 3)))
    assert truncated.all() and not terminated.any() and not rewards.any()


def test_batch_env_rewards_the_capturing_side():
    env = duel.batch_env(2, make_scenario(aircraft(0, 3, 0), aircraft(2, 3, 0)))
    env.reset()
    for _ in range(21):
        _, rewards, terminated, _, info = env.step(np.zeros((2, 2, 3)))
    assert terminated.all() and np.array_equal(rewards, [[1, -1], [1, -1]])
    assert np.array_equal(info["episode_steps"], [21, 21])


def test_step_reward_is_added_every_step_on_both_faces():
    def closeness(obs):
        return -obs[..., 10] / 1000.0

    env = duel.parallel_env("training", step_reward=closeness, position_m=0.0)
    obs, _ = env.reset(seed=0)
    obs, rewards, *_ = env.step({"red": HOLD, "blue": HOLD})
    assert rewards["red"] == pytest.approx(-obs["red"][10] / 1000.0)
    batch = duel.batch_env(2, "training", step_reward=closeness, position_m=0.0)
    batch.reset()
    b_obs, b_rewards, *_ = batch.step(np.zeros((2, 2, 3)))
    assert b_rewards == pytest.approx(-b_obs[..., 10] / 1000.0)


@pytest.mark.parametrize(
    "bad, message",
    [
        (np.array([0.0, np.nan, 0.0], np.float32), "blue: action is not finite"),
        (np.array([0.0, np.inf, 0.0]), "blue: action is not finite"),
        (np.zeros(2), r"blue: action has shape \(2,\)"),
        ("left", "blue: action is not numeric"),
    ],
)
def test_bad_actions_name_the_side_and_leave_the_state_alone(bad, message):
    env = duel.parallel_env()
    env.reset(seed=0)
    before = env.state().copy()
    with pytest.raises(ActionError, match=message):
        env.step({"red": HOLD, "blue": bad})
    assert np.array_equal(env.state(), before)


def test_batch_env_refuses_bad_actions():
    env = duel.batch_env(2)
    env.reset(seed=0)
    bad = np.zeros((2, 2, 3))
    bad[1, 0, 2] = np.nan
    with pytest.raises(ActionError, match="game 1, red: action is not finite"):
        env.step(bad)
    with pytest.raises(ActionError, match=r"actions have shape \(3, 2, 3\), expected \(2, 2, 3\)"):
        env.step(np.zeros((3, 2, 3)))
    with pytest.raises(ActionError, match="actions are not numbers: list"):
        env.step([[["up", 0, 0]] * 2] * 2)
    assert env.core.steps.tolist() == [0, 0]


def run_python(code: str) -> subprocess.CompletedProcess:
    """``code`` in a fresh interpreter: a check that is missing crashes that one, not the test run."""
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, timeout=300)


def test_bad_game_numbers_are_refused_before_they_reach_compiled_code():
    proc = run_python("""
        import numpy as np
        import duel
        from duel.errors import DuelError

        env = duel.batch_env(2, seed=0)
        env.reset()
        env.step(np.zeros((2, 2, 3)))
        for games in ([2], [5], [10**6], [-1], [0, 5], [1.5], [True, False, True], [[0]], 1, "0", [0, None]):
            try:
                env.restart(games)
                print("restarted", games)
            except DuelError as err:
                print(err)
        assert env.core.steps.tolist() == [1, 1], env.core.steps  # no refused call touched game 0
        env.step(np.zeros((2, 2, 3)))
        print("stepped")
    """)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines() == [
        "restart: game 2 is out of range: the games are 0 to 1",
        "restart: game 5 is out of range: the games are 0 to 1",
        "restart: game 1000000 is out of range: the games are 0 to 1",
        "restart: game -1 is out of range: the games are 0 to 1 (a negative number does not count from the end)",
        "restart: game 5 is out of range: the games are 0 to 1",
        "restart: game numbers must be integers, got float64 [1.5]",
        "restart: a boolean mask of games has shape (3,), expected (2,)",
        "restart: games must be a 1-D array of game numbers, got shape (1, 1)",
        "restart: games must be a 1-D array of game numbers, got shape ()",
        "restart: games must be a 1-D array of game numbers, got shape ()",
        "restart: game numbers must be integers, got object [0, None]",
        "stepped",
    ]


def test_restart_takes_game_numbers_or_a_mask_and_restarts_only_those():
    env = duel.batch_env(4, seed=0)
    env.reset()
    for _ in range(3):
        env.step(np.zeros((4, 2, 3)))
    env.restart(np.array([1], np.int32))
    assert env.core.steps.tolist() == [3, 0, 3, 3]
    env.restart(np.array([False, False, True, True]))
    assert env.core.steps.tolist() == [3, 0, 0, 0]
    env.restart([])
    assert env.core.steps.tolist() == [3, 0, 0, 0]


def test_the_batch_env_refuses_to_play_or_restart_before_reset():
    env = duel.batch_env(2)
    with pytest.raises(DuelError, match=r"call reset\(\) before step\(\)"):
        env.step(np.zeros((2, 2, 3)))
    with pytest.raises(DuelError, match=r"call reset\(\) before restart\(\)"):
        env.restart([0])
    env.reset(seed=0)
    _, _, terminated, _, info = env.step(np.zeros((2, 2, 3)))
    assert not terminated.any() and not info["outcome"].any()


def test_a_starts_function_of_the_wrong_shape_and_direct_core_calls_are_refused():
    proc = run_python("""
        import numpy as np
        import duel
        from duel.sim.core import Core
        from duel.errors import DuelError

        def short(rng, k):
            return np.zeros((1, 2, 6))

        def nan(rng, k):
            return np.full((k, 2, 6), np.nan)

        for starts in (short, nan):
            try:
                duel.batch_env(64, starts=starts).reset()
            except DuelError as err:
                print(err)
        core = Core(2, duel.Rules(), 100)
        core.reset(np.arange(2), np.zeros((2, 2, 6)))
        calls = (lambda: core.step(np.zeros((1, 2, 3))), lambda: core.reset(np.array([7]), np.zeros((1, 2, 6))),
                 lambda: core.reset(np.array([0, 1]), np.zeros((1, 2, 6))),
                 lambda: core.reset(np.array([0.5]), np.zeros((1, 2, 6))),
                 lambda: core.observe(np.empty((1, 2, 13), np.float32)), lambda: core.observe(rows=np.array([9])),
                 lambda: core.record(np.empty(3)), lambda: core.record(np.empty((2, 17), np.float32)))
        for call in calls:
            try:
                call()
            except DuelError as err:
                print(err)
    """)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines() == [
        "starts returned shape (1, 2, 6) for 64 games, expected (64, 2, 6)",
        "starts returned a start that is not finite (row 0 of 64)",
        "actions of shape (1, 2, 3): expected (2, 2, 3)",
        "game index 7 is out of range for 2 games (0 to 1)",
        "game indices of shape (2,) with starts of shape (1, 2, 6): expected (k,) and (k, 2, 6)",
        "game indices must be integers, got float64",
        "observation array of shape (1, 2, 13): expected (2, 2, 13)",
        "rows [9]: a game index out of range for 2 games",
        "a trace table of shape (3,): expected (T, 17)",
        "a trace table of 2 rows of float32: expected float64 past step 0",
    ]


@pytest.mark.parametrize(
    "actions, message",
    [
        ([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]], "step takes a dict {agent: action} for the agents red and blue, got list"),
        ((HOLD, HOLD), "step takes a dict {agent: action} for the agents red and blue, got tuple"),
        ({"red": HOLD}, "blue: no action given"),
        (
            {"red": HOLD, "blue": HOLD, "green": HOLD},
            "'green': not an agent of this game (the agents are red and blue)",
        ),
        ({"red": HOLD, "blue": [0.0, "up", 0.0]}, "blue: action is not numeric"),
        ({"red": HOLD, "blue": ["0", "0", "0"]}, "blue: action is not numeric"),
        ({"red": [True, False, True], "blue": HOLD}, "red: action is not numeric"),
        ({"red": np.zeros((1, 3)), "blue": HOLD}, r"red: action has shape (1, 3), expected (3,)"),
    ],
)
def test_parallel_env_step_takes_a_dict_of_actions(actions, message):
    env = duel.parallel_env()
    env.reset(seed=0)
    before = env.state().copy()
    with pytest.raises(ActionError) as caught:
        env.step(actions)
    assert str(caught.value).startswith(message) and isinstance(caught.value, ValueError)
    assert np.array_equal(env.state(), before) and env.core.steps[0] == 0


@pytest.mark.parametrize(
    "step_reward, message",
    [
        ("closeness", "step_reward 'closeness': no such shaping set; known: pursuit, escape, advantage, turnaround"),
        (3.5, "step_reward 3.5: not a function; pass a function of an observation array (..., 13)"),
        (lambda obs, scale: obs[..., 10] * scale, "step_reward <lambda>(obs, scale): it is called with one argument"),
        (lambda: 0.0, "step_reward <lambda>(): it is called with one argument"),
    ],
)
@pytest.mark.parametrize("face", ["parallel", "single", "batch", "vector"])
def test_step_reward_is_checked_when_the_env_is_made(face, step_reward, message):
    make = {
        "parallel": lambda: duel.parallel_env(step_reward=step_reward),
        "single": lambda: duel.single_agent_env("hold", step_reward=step_reward),
        "batch": lambda: duel.batch_env(2, step_reward=step_reward),
        "vector": lambda: duel.vector_env(2, "hold", step_reward=step_reward),
    }[face]
    with pytest.raises(DuelError) as caught:
        make()
    assert str(caught.value).startswith(message)


def test_step_rewards_of_one_argument_are_taken_in_every_form():
    import functools

    def scaled(obs, scale=1.0):
        return obs[..., 6] * scale

    for step_reward in (scaled, functools.partial(scaled, scale=2.0), np.sum, lambda *obs: 0.0):
        assert duel.batch_env(1, step_reward=step_reward).step_reward is step_reward


@pytest.mark.parametrize(
    "actions, message",
    [
        (np.full((2, 2, 3), "0.5"), "actions are not numbers: ndarray of <U3"),
        (np.zeros((2, 2, 3), bool), "actions are not numbers: ndarray of bool"),
        ([[[0, 0, None]] * 2] * 2, "actions are not numbers: list"),
    ],
)
def test_batch_env_takes_numbers_only(actions, message):
    env = duel.batch_env(2)
    env.reset(seed=0)
    with pytest.raises(ActionError) as caught:
        env.step(actions)
    assert str(caught.value) == message and env.core.steps.tolist() == [0, 0]
    env.step([[[0, 0, 0]] * 2] * 2)  # integers are numbers
    assert env.core.steps.tolist() == [1, 1]


@pytest.mark.parametrize("n", [0, -3, 2.5, 10**9])
def test_a_batch_of_impossible_size_is_one_line_before_anything_is_allocated(n):
    with pytest.raises(DuelError, match=rf"^n {n}: must be a whole number from 1 to 65,536$"):
        duel.batch_env(n)


class Seat:
    """A batched player that flies ``value`` and writes down what it is given."""

    def __init__(self, value):
        self.value, self.seen, self.resets, self.scores = value, [], [], []

    def reset(self, seeds, games=None):
        self.resets.append((seeds, None if games is None else games.tolist()))

    def finished(self, games, scores):
        self.scores.append((games.tolist(), scores.tolist()))

    def act(self, obs, info):
        self.seen.append((obs.copy(), info["state"].copy()))
        return np.full((len(obs), 3), self.value)


def test_learner_games_fly_the_learners_rows_and_a_player_at_every_other_seat():
    from duel.envs.batch import LearnerGames

    # Game 0: both sides the learner's; game 1: red; game 2: blue; game 3: neither. Seeds: 100 + the game.
    red, blue = Seat(0.25), Seat(-0.25)
    players = [(np.array([2, 3]), 0, red), (np.array([1, 3]), 1, blue)]
    learner = LearnerGames(duel.batch_env(4, seed=0), [0, 0, 1, 2], [0, 1, 0, 1], players, lambda g, side: 100 + g)
    learner.reset()
    assert red.resets == [([102, 103], None)] and blue.resets == [([101, 103], None)]  # all its games, first
    start, state = learner.obs.copy(), learner.info["state"].copy()
    assert np.array_equal(learner.mine(), start[[0, 0, 1, 2], [0, 1, 0, 1]])
    mine = np.array([[0.1] * 3, [0.2] * 3, [0.3] * 3, [0.4] * 3])
    rewards, terminated, truncated = learner.play(mine)
    flown = learner.actions[..., 0]  # every seat's speed change: the learner's rows, then each player's games
    assert flown.tolist() == [[0.1, 0.2], [0.3, -0.25], [0.25, 0.4], [0.25, -0.25]]
    assert np.array_equal(red.seen[0][0], start[[2, 3], 0]) and np.array_equal(red.seen[0][1], state[[2, 3]])
    assert rewards.shape == (4,) and terminated.shape == truncated.shape == (4,)
    with pytest.raises(ActionError, match=r"^game 0, blue: action is not finite: \[nan, 0.0, 0.0\]$"):
        learner.play(np.array([[0.0] * 3, [np.nan, 0, 0], [0.0] * 3, [0.0] * 3]))
    with pytest.raises(ActionError, match=r"expected \(4, 3\): one action per game and side$"):
        learner.play(np.zeros((2, 3)))
    assert len(red.seen) == 1 and learner.env.core.steps.tolist() == [1, 1, 1, 1]  # refused before anyone flew
    # Games 1 and 3 end (the learner's episode, not the game): the batch env restarts them, their players learn
    # how they ended and start them with their seeds; games 0 and 2 play on.
    before = learner.obs.copy()
    learner.restart(np.array([False, True, False, True]), scores=np.array([9.0, 1.0, 9.0, 0.5]))
    assert red.scores == [([1], [0.5])] and red.resets[1] == ([103], [1])
    assert blue.scores == [([0, 1], [1.0, 0.5])] and blue.resets[1] == ([101, 103], [0, 1])
    assert np.array_equal(learner.obs[[0, 2]], before[[0, 2]]) and not np.array_equal(learner.obs[1], before[1])
    assert learner.env.core.steps.tolist() == [1, 0, 1, 0] and learner.info["step"].tolist() == [1, 0, 1, 0]
    # Blue in every game (a plain slice of the batch env's arrays): what it is given is still its own.
    blue = LearnerGames(duel.batch_env(3, seed=0), [0, 1, 2], [1, 1, 1], [(np.arange(3), 0, Seat(0.0))], lambda g, s: g)
    blue.reset()
    rewards, _, _ = blue.play(np.zeros((3, 3)))
    assert np.array_equal(blue.mine(), blue.obs[:, 1]) and not np.shares_memory(blue.mine(), blue.obs)
    assert not np.shares_memory(rewards, blue.env._buffers["rewards"])


def test_the_wrappers_normalise_and_shape_in_float64():
    from duel.envs.env import Wrappers
    from duel.sim.observation import normalize

    obs = np.linspace(1.0, 13.0, 13, dtype=np.float32)
    plain, both = Wrappers(), Wrappers(True, lambda o: np.float32(0.1))
    assert plain.observation(obs) is obs and plain.reward(1.0, obs) == 1.0
    assert np.array_equal(both.observation(obs), normalize(obs)) and both.observation_space.shape == (13,)
    # A Python float plus a float32 would be a float32 (1.1 to 7 digits): the reward is added in float64.
    assert float(both.reward(1.0, obs)) == 1.0 + float(np.float32(0.1)) != float(np.float32(1.0) + np.float32(0.1))
