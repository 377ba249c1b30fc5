"""ReachAvoid specifics on real engines: the moving kinematic obstacle and contact."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import envs
from envs.reach_avoid import COLLISION_PENALTY, OBSTACLE


@pytest.fixture
def avoid(backend):
    env = gym.make("physics_bridge/ReachAvoid-v0", backend=backend).unwrapped
    yield env
    env.close()


def test_obstacle_follows_its_path(avoid):
    obs, _ = avoid.reset(seed=4)
    assert obs.shape == (43,)
    for _ in range(5):
        avoid.step(np.zeros(7))
    expected = avoid.task.obstacle_position(5 * avoid.dt_control)
    assert np.allclose(avoid.engine.object_pose(OBSTACLE).position, expected, atol=1e-9)


def test_contact_ends_the_episode_with_penalty(avoid):
    avoid.reset(seed=0)
    hand = avoid.engine.link_pose("panda_hand").position
    # park the ball on its path right through the hand: stationary at the hand
    avoid.task.crossing, avoid.task.velocity = hand.copy(), np.zeros(3)
    _, reward, terminated, _, info = avoid.step(np.zeros(7))
    assert info["obstacle_contact"] and terminated and not info["is_success"]
    assert reward <= COLLISION_PENALTY


def test_ball_never_starts_inside_the_arm(backend):
    """Paths whose start overlaps the arm used to throw the arm off (SimulationDiverged 40 ms
    after a reset); 300 seeds measured 0 early contacts after the fix, 7 before."""
    env = envs.ReachAvoidEnv(backend=backend)
    zero = np.zeros(env.action_space.shape, dtype=np.float32)
    early = 0
    for seed in range(60):
        env.reset(seed=seed)
        for _ in range(3):
            _, _, _, _, info = env.step(zero)
            if info["obstacle_contact"]:
                early += 1
                break
    env.close()
    assert early == 0
