"""The observation's one table (duel.sim.observation.OBS) against eq. 8, the spaces, the normalisation and the
recorder's columns: each read from a hand-built state with numpy, not from the kernel."""

import math

import numpy as np
import pytest

import duel
from duel.envs.env import observation_space
from duel.sim import observation
from duel.sim.core import Core, split_snapshots
from duel.sim.observation import NORMALIZE_CENTER, NORMALIZE_SCALE, OBS, OBS_FIELDS, normalize
from duel.sim.physics import THETA_MAX, V_MAX, V_MIN
from duel.sim.rewards import terms
from duel.sim.rules import DEFAULT_RULES

# Red and blue (x, y, z, v, theta, phi): every field of either side's observation differs from every other.
STATE = np.array([[[120.0, 3100.0, -250.0, 150.0, 0.1, 0.5], [2130.0, 3470.0, 940.0, 90.0, -0.2, -2.5]]])


def eq8(state, own):
    """Eq. 8 from side ``own`` by hand: positions, speeds, attitude, d = |R_t - R_m|, q = acos(u . line / d)."""
    me, it = state[own], state[1 - own]

    def off_nose(of, to):
        theta, phi = of[4], of[5]
        u = np.array([math.cos(theta) * math.cos(phi), math.sin(theta), math.cos(theta) * math.sin(phi)])
        line = to[:3] - of[:3]
        return math.acos(u @ line / np.linalg.norm(line))

    return {
        **dict(zip(("x_m", "y_m", "z_m", "v", "theta", "phi"), me)),
        **dict(zip(("x_t", "y_t", "z_t", "v_t"), it[:4])),
        "d": np.linalg.norm(it[:3] - me[:3]),
        "q_m": off_nose(me, it),
        "q_t": off_nose(it, me),
    }


def core_at(state, steps=0):
    core = Core(1, DEFAULT_RULES, 100)
    core.reset(np.zeros(1, np.int64), state)
    obs = core.observe()
    for _ in range(steps):
        core.step(np.array([[[0.5, 0.3, -0.4], [-0.2, -0.6, 0.9]]]), obs)
    return core, obs


@pytest.mark.parametrize("steps", [0, 3])  # observe() and the step's own pass write it
def test_the_kernel_writes_each_field_of_eq8_where_the_table_says(steps):
    core, obs = core_at(STATE, steps)
    for own in range(2):
        expected = eq8(core.state[0], own)
        assert set(expected) == set(OBS_FIELDS)
        for i, field in enumerate(OBS):
            assert obs[0, own, i] == pytest.approx(expected[field.name], rel=1e-6, abs=1e-4), (own, field.name)
            assert getattr(observation, field.name.upper()) == i  # the constant named after it points at it


def test_the_reward_terms_read_d_q_m_and_q_t_where_they_sit():
    _, obs = core_at(STATE)
    hand = eq8(STATE[0], 0)
    got = terms(obs[0, 0])
    assert got["R_mq1"] == pytest.approx(-math.degrees(hand["q_m"]) / 180, rel=1e-6)
    assert got["R_tq1"] == pytest.approx(-math.degrees(hand["q_t"]) / 180, rel=1e-6)
    assert got["R_d3"] == pytest.approx(hand["d"] / DEFAULT_RULES.d_max, rel=1e-6)


def test_the_bounds_are_eq8s_and_every_space_has_them():
    bounds = {field.name: (field.low, field.high) for field in OBS}
    for name in ("x_m", "y_m", "z_m", "x_t", "y_t", "z_t"):
        assert bounds[name] == (-math.inf, math.inf)
    assert bounds["v"] == bounds["v_t"] == (V_MIN, V_MAX)
    assert bounds["theta"] == (-THETA_MAX, THETA_MAX) and bounds["phi"] == (-math.pi, math.pi)
    assert bounds["d"] == (0.0, math.inf) and bounds["q_m"] == bounds["q_t"] == (0.0, math.pi)
    low = np.array([b[0] for b in bounds.values()], np.float32)
    high = np.array([b[1] for b in bounds.values()], np.float32)
    spaces = [
        observation_space(),
        duel.parallel_env().observation_space("red"),
        duel.single_agent_env("hold").observation_space,
        duel.vector_env(2, "hold").single_observation_space,
        duel.batch_env(2).single_observation_space,
    ]
    for space in spaces:
        assert np.array_equal(space.low, low) and np.array_equal(space.high, high)
    normalized = duel.single_agent_env("hold", normalize=True).observation_space
    assert np.isinf(normalized.low).all() and np.isinf(normalized.high).all()
    from duel_agents.envs.option_env import observation_space as option_space

    option = option_space()  # eq. 8, then the opponent's pitch and heading, bounded as ours
    assert np.array_equal(option.low, np.r_[low, low[[8, 9]]]) and np.array_equal(
        option.high, np.r_[high, high[[8, 9]]]
    )


def test_games_stay_inside_the_bounds():
    batch = duel.batch_env(64, "open", seed=1)
    obs, _ = batch.reset()
    rng = np.random.default_rng(0)
    space = observation_space()
    for _ in range(50):
        obs, *_ = batch.step(rng.uniform(-1, 1, (64, 2, 3)))
        assert all(space.contains(o) for o in obs.reshape(-1, 13))


def test_normalisation_maps_centre_to_0_and_centre_plus_minus_scale_to_plus_minus_1():
    centre = np.array([field.centre for field in OBS], np.float32)
    scale = np.array([field.scale for field in OBS], np.float32)
    assert np.array_equal(NORMALIZE_CENTER, centre) and np.array_equal(NORMALIZE_SCALE, scale)
    assert np.array_equal(normalize(centre), np.zeros(13, np.float32))
    assert normalize(centre + scale) == pytest.approx(np.ones(13), abs=1e-6)
    assert normalize(centre - scale) == pytest.approx(-np.ones(13), abs=1e-6)
    assert normalize(centre).dtype == np.float32
    # The map saved policies were trained on, field by field: positions over 10 km (height about 5 km), speeds
    # over their 40-200 m/s, pitch over 60 degrees, heading over pi, d about 3 km, the angles about pi/2.
    raw = [10_000, 10_000, -10_000, 0, 0, 0, V_MAX, V_MIN, math.pi / 3, -math.pi, 6000, math.pi, 0]
    expected = [1, 1, -1, 0, -1, 0, 1, -1, 1, -1, 1, 1, -1]
    assert normalize(np.array(raw, np.float32)) == pytest.approx(expected, abs=1e-6)
    one, plain = duel.single_agent_env("hold", normalize=True), duel.single_agent_env("hold")
    assert np.array_equal(one.reset(seed=4)[0], normalize(plain.reset(seed=4)[0]))


def test_the_recorders_columns_hold_the_state_d_q_and_timers():
    core, _ = core_at(STATE)
    table = np.zeros((4, observation.SNAPSHOT_SIZE))
    core.record(table)
    for _ in range(3):
        core.step(np.array([[[0.5, 0.3, -0.4], [-0.2, -0.6, 0.9]]]))
    core.timers[0] = (7, 2)  # not reachable from this start: distinct numbers in the timers' columns
    core.record(table)
    rows = split_snapshots(table)
    assert np.array_equal(rows["state"][3], core.state[0]) and rows["d"][3] == core.d[0]
    assert np.array_equal(rows["q"][3], core.q[0]) and rows["timers"][3].tolist() == [7, 2]
    hand = eq8(STATE[0], 0)
    assert np.array_equal(rows["state"][0], STATE[0])
    assert rows["d"][0] == pytest.approx(hand["d"]) and rows["q"][0] == pytest.approx([hand["q_m"], hand["q_t"]])
    assert table.shape[1] == sum(observation.SNAPSHOT.values()) == 17


def test_the_eq6_features_are_centred_and_scaled_as_the_table_with_the_pitch_in_radians():
    from duel_agents.envs.option_env import observation_space as option_space
    from duel_agents.policies.features import OptionFeatures
    from duel_agents.torch_threads import torch

    obs = np.zeros((1, 15), np.float32)
    obs[0, :13] = NORMALIZE_CENTER + NORMALIZE_SCALE
    obs[0, observation.THETA], obs[0, observation.PHI] = 0.5, math.pi / 2
    features = OptionFeatures(option_space(), "eq6")(torch.tensor(obs))[0]
    # [X_m, Y_m, Z_m, v, theta, cos phi, sin phi, d, q_m, q_t]
    assert features.tolist() == pytest.approx([1, 1, 1, 1, 0.5, 0, 1, 1, 1, 1], abs=1e-6)
