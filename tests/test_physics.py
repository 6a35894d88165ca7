"""Eq. 4 and Table 2 by hand: straight flight, full-deflection turns, every clamp, the wrap."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from duel.sim import physics
from duel.sim.physics import advance

DEG = math.pi / 180


def fly(state, action, steps=1):
    for _ in range(steps):
        state = advance(*state, *action)[:6]
    return state


def test_straight_flight_moves_v_dt_along_the_heading():
    x, y, z, v, theta, phi = fly((0.0, 1000.0, 0.0, 100.0, 0.0, 0.0), (0, 0, 0), steps=10)
    assert (x, y, z, v, theta, phi) == pytest.approx((100.0, 1000.0, 0.0, 100.0, 0.0, 0.0), abs=1e-9)


def test_heading_ninety_degrees_flies_east_along_z():
    x, y, z, *_ = fly((0.0, 1000.0, 0.0, 150.0, 0.0, 90 * DEG), (0, 0, 0), steps=4)
    assert (x, y, z) == pytest.approx((0.0, 1000.0, 60.0), abs=1e-9)


def test_full_deflection_turn_adds_ten_degrees_a_step_and_moves_with_the_new_heading():
    x, y, z, v, theta, phi = fly((0.0, 500.0, 0.0, 100.0, 0.0, 0.0), (0, 0, 1), steps=9)
    assert phi == pytest.approx(90 * DEG)
    # Semi-implicit: step k moves 10 m along heading 10k degrees (k = 1..9).
    assert x == pytest.approx(sum(10 * math.cos(10 * k * DEG) for k in range(1, 10)))
    assert z == pytest.approx(sum(10 * math.sin(10 * k * DEG) for k in range(1, 10)))
    assert y == pytest.approx(500.0)


def test_pull_up_climbs_with_the_new_pitch():
    x, y, z, v, theta, phi = fly((0.0, 500.0, 0.0, 100.0, 0.0, 0.0), (0, 1, 0))
    assert theta == pytest.approx(4 * DEG)
    assert y == pytest.approx(500.0 + 10 * math.sin(4 * DEG))
    assert x == pytest.approx(10 * math.cos(4 * DEG))


@pytest.mark.parametrize("v, a_v, expected", [(195.0, 1, 200.0), (45.0, -1, 40.0), (100.0, 0.5, 105.0)])
def test_speed_change_and_its_clamps(v, a_v, expected):
    assert fly((0.0, 500.0, 0.0, v, 0.0, 0.0), (a_v, 0, 0))[3] == pytest.approx(expected)


@pytest.mark.parametrize("theta_deg, a_theta, expected_deg", [(58, 1, 60), (-58, -1, -60), (60, 1, 60), (10, -0.5, 8)])
def test_pitch_change_and_its_clamps(theta_deg, a_theta, expected_deg):
    theta = fly((0.0, 500.0, 0.0, 100.0, theta_deg * DEG, 0.0), (0, a_theta, 0))[4]
    assert theta == pytest.approx(expected_deg * DEG)


def test_actions_beyond_one_are_clipped_to_one():
    big = fly((0.0, 500.0, 0.0, 100.0, 0.0, 0.0), (7.0, -3.0, 2.5))
    unit = fly((0.0, 500.0, 0.0, 100.0, 0.0, 0.0), (1.0, -1.0, 1.0))
    assert big == unit
    assert unit[3:] == pytest.approx((110.0, -4 * DEG, 10 * DEG))


@pytest.mark.parametrize(
    "phi_deg, a_phi, expected_deg", [(175, 1, -175), (-175, -1, 175), (170, 1, 180), (-170, -1, 180), (0, -1, -10)]
)
def test_heading_wraps_to_minus_180_exclusive_plus_180_inclusive(phi_deg, a_phi, expected_deg):
    phi = fly((0.0, 500.0, 0.0, 100.0, 0.0, phi_deg * DEG), (0, 0, a_phi))[5]
    assert phi == pytest.approx(expected_deg * DEG)
    assert -math.pi < phi <= math.pi


def test_wrap_angle_handles_any_angle():
    angles = np.array([-7.0, -math.pi, 0.0, math.pi, 3 * math.pi, 10.0])
    wrapped = physics.wrap_angle(angles)
    assert np.all((wrapped > -math.pi) & (wrapped <= math.pi))
    assert np.allclose(np.cos(wrapped), np.cos(angles)) and np.allclose(np.sin(wrapped), np.sin(angles))


states = st.tuples(
    st.floats(-1e5, 1e5),
    st.floats(0, 2e4),
    st.floats(-1e5, 1e5),
    st.floats(physics.V_MIN, physics.V_MAX),
    st.floats(-physics.THETA_MAX, physics.THETA_MAX),
    st.floats(-math.pi, math.pi, exclude_min=True),
)
actions = st.tuples(*[st.floats(-5, 5)] * 3)


@settings(max_examples=300, deadline=None)
@given(states, actions)
def test_dynamics_properties(state, action):
    x, y, z, v, theta, phi, ux, uy, uz = advance(*state, *action)
    assert physics.V_MIN <= v <= physics.V_MAX
    assert -physics.THETA_MAX <= theta <= physics.THETA_MAX
    assert -math.pi < phi <= math.pi
    # Each control moves at most one step's worth.
    assert abs(v - state[3]) <= physics.DV + 1e-9
    assert abs(theta - state[4]) <= physics.DTHETA + 1e-12
    assert abs(math.remainder(phi - state[5], math.tau)) <= physics.DPHI + 1e-12
    # The aircraft moves exactly v dT along a unit direction.
    assert math.dist((x, y, z), state[:3]) == pytest.approx(v * physics.DT, rel=1e-9, abs=1e-6)
    assert ux * ux + uy * uy + uz * uz == pytest.approx(1.0)


@settings(max_examples=200, deadline=None)
@given(states, actions)
def test_compiled_kinematics_are_eq_4_written_out_again(state, action):
    """Eq. 4 with Table 2's limits, written here from rules §2 alone (numpy, no duel code), against the
    compiled step: the controls move v, theta and phi first, then the aircraft moves v dT along them."""
    x, y, z, v, theta, phi = state
    a = np.clip(action, -1.0, 1.0)
    v2 = float(np.clip(v + 10.0 * a[0], 40.0, 200.0))
    theta2 = float(np.clip(theta + np.radians(4.0) * a[1], -np.radians(60.0), np.radians(60.0)))
    phi2 = float(np.angle(np.exp(1j * (phi + np.radians(10.0) * a[2]))))
    along = np.array([np.cos(theta2) * np.cos(phi2), np.sin(theta2), np.cos(theta2) * np.sin(phi2)])
    expected = (*(np.array([x, y, z]) + v2 * 0.1 * along), v2, theta2, phi2, *along)
    got = advance(*state, *action)
    assert got[:6] == pytest.approx(expected[:6], rel=1e-12, abs=1e-9)
    assert math.remainder(got[5] - phi2, math.tau) == pytest.approx(0.0, abs=1e-12)  # pi and -pi are one heading
    assert got[6:] == pytest.approx(expected[6:], abs=1e-12)
