"""Pick specifics on real engines: the gripper observation and a cube at rest."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest


@pytest.fixture
def pick(backend):
    env = gym.make("physics_bridge/Pick-v0", backend=backend).unwrapped
    yield env
    env.close()


def test_gripper_open_and_cube_at_rest(pick):
    obs, info = pick.reset(seed=2)
    assert pick.action_space.shape == (8,)
    opening = obs[pick.obs_layout.slice("gripper opening (0 closed .. 1 open)")]
    assert opening[0] == pytest.approx(1.0)  # gripper fully open at home
    for _ in range(5):
        _, _, _, _, info = pick.step(np.zeros(8))
    # the cube rests on the ground: within 1 mm of its resting height, nobody touching it
    assert abs(info["lift"]) < 1e-3 and not info["cube_contact"]
