"""Shared helpers: scenarios built in code, with exact (un-randomised) starts."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from duel.sim.scenario import Scenario

# One torch thread: the suite's short trainings then never oversubscribe the two cores.
torch.set_num_threads(1)


def aircraft(x_km, y_km, z_km, speed=100.0, pitch_deg=0.0, yaw_deg=0.0) -> dict:
    return {"position_km": [x_km, y_km, z_km], "pitch_deg": pitch_deg, "yaw_deg": yaw_deg, "speed": speed}


def make_scenario(red: dict, blue: dict, max_steps: int = 2000, **rules) -> Scenario:
    return Scenario.model_validate(
        {
            "name": "test",
            "description": "built by a test",
            "max_steps": max_steps,
            "red": red,
            "blue": blue,
            "rules": rules,
        }
    )


HOLD = np.zeros(3, np.float32)


@pytest.fixture
def hold_actions():
    return {"red": HOLD, "blue": HOLD}
