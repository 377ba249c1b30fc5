"""ReachAvoid specifics on real engines: the moving ball, the post, contact, and the reward."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import envs
from envs.reach_avoid import (ACTION_RATE_WEIGHT, BASE_CLEARANCE, COLLISION_PENALTY, LAST_ACTION,
                              OBSTACLE, OBSTACLE_RADIUS,
                              POST, POST_GOAL_CLEARANCE, POST_PARKED, points_to_segment,
                              segment_distance)


@pytest.fixture
def avoid(backend):
    env = gym.make("physics_bridge/ReachAvoid-v0", backend=backend).unwrapped
    yield env
    env.close()


def test_obstacle_follows_its_path(avoid):
    obs, _ = avoid.reset(seed=4)
    assert obs.shape == (avoid.obs_layout.size,) == (60,)
    for _ in range(5):
        avoid.step(np.zeros(7))
    expected = avoid.task.obstacle_position(5 * avoid.dt_control)
    assert np.allclose(avoid.engine.object_pose(OBSTACLE).position, expected, atol=1e-9)
    assert np.allclose(avoid.engine.object_pose(POST).position, avoid.task.post, atol=1e-9)


def test_contact_costs_every_step_and_rules_out_success(avoid):
    avoid.reset(seed=0)
    hand = avoid.engine.link_pose("panda_hand").position
    # park the ball on its path right through the hand: stationary at the hand
    avoid.task.crossing, avoid.task.velocity = hand.copy(), np.zeros(3)
    _, reward, terminated, _, info = avoid.step(np.zeros(7))
    assert info["obstacle_contact"] and info["collided"] and not terminated
    assert not info["is_success"]
    assert reward <= COLLISION_PENALTY - info["distance"] + 1e-9
    # the ball gone and the goal kept at the end effector while the arm settles: reached,
    # but never a success
    avoid.task.crossing = hand + np.array([0.0, 0.0, 5.0])
    distances = []
    for _ in range(10):
        avoid.task.goal = avoid.ee_pose()[0].copy()
        _, reward, terminated, _, info = avoid.step(np.zeros(7))
        distances.append(info["distance"])
        assert not info["obstacle_contact"] and info["collided"]
        assert not info["is_success"] and not terminated
        assert reward > COLLISION_PENALTY  # the per-step charge stops with the contact
    assert min(distances) < 0.02


def test_layouts_leave_a_way_to_the_goal(backend):
    """Over 60 seeds: the ball never starts touching the arm nor passes through the base
    column, and the post stands clear of the goal and of the arm at the start."""
    env = envs.ReachAvoidEnv(backend=backend)
    zero = np.zeros(env.action_space.shape, dtype=np.float32)
    early, posts = 0, 0
    for seed in range(60):
        env.reset(seed=seed)
        task = env.task
        column = task.base_column(env)
        times = np.arange(task.max_episode_steps + 1) * env.dt_control
        path = np.array([task.obstacle_position(t) for t in times])
        assert points_to_segment(path, column[0], column[1]).min() > BASE_CLEARANCE, seed
        if not np.allclose(task.post, POST_PARKED):
            posts += 1
            hand = np.array([task.goal, task.goal + [0.0, 0.0, 0.15]])
            assert segment_distance(hand, task.post)[0] > POST_GOAL_CLEARANCE, seed
        for _ in range(3):
            _, _, _, _, info = env.step(zero)
            if info["obstacle_contact"]:
                early += 1
                break
    env.close()
    assert early == 0
    assert posts >= 55  # parked only where the route is too short to hold it


def test_clearance_is_the_distance_to_the_arm_line(avoid):
    avoid.reset(seed=7)
    line = np.array([avoid.engine.link_pose(n).position for n in avoid.robot.clearance_links])
    centre = avoid.engine.object_pose(OBSTACLE).position
    # densely sampled centre line, 1e4 points per segment
    t = np.linspace(0.0, 1.0, 10001)[:, None]
    dense = np.concatenate([a + t * (b - a) for a, b in zip(line[:-1], line[1:])])
    expected = np.linalg.norm(dense - centre, axis=1).min() - OBSTACLE_RADIUS
    gap, direction = avoid.task.clearance(avoid, OBSTACLE)
    assert gap == pytest.approx(expected, abs=1e-5)
    assert np.linalg.norm(direction) == pytest.approx(gap + OBSTACLE_RADIUS, abs=1e-9)


def test_action_changes_are_charged(avoid):
    """The same episode with and without the action-rate term: the rewards differ by the
    weight times the mean squared action change, step by step."""
    actions = [np.full(7, 0.2), np.full(7, -0.2), np.full(7, -0.2)]
    rewards = {}
    for weight in (ACTION_RATE_WEIGHT, 0.0):
        avoid.task.action_rate_weight = weight
        avoid.reset(seed=11)
        rewards[weight] = [avoid.step(a)[1] for a in actions]
    charged = np.subtract(rewards[0.0], rewards[ACTION_RATE_WEIGHT])
    assert charged == pytest.approx(ACTION_RATE_WEIGHT * np.array([0.04, 0.16, 0.0]), abs=1e-9)


def test_observation_ends_with_the_last_sent_action(backend):
    """Zeros after reset, then the clipped action of the previous step; one step late it is
    the action still queued, which the next step applies."""
    env = envs.ReachAvoidEnv(backend=backend, randomize={"latency_steps": [1, 1],
                                                               "obs_noise_std": 0.0})
    last = env.obs_layout.slice(LAST_ACTION)
    obs, _ = env.reset(seed=2)
    assert last.stop == obs.size and np.all(obs[last] == 0.0)
    for action in (np.full(7, 0.3), np.linspace(-1.5, 1.5, 7)):
        obs, *_ = env.step(action)
        sent = np.clip(action, -1.0, 1.0)
        assert np.array_equal(obs[last], sent.astype(np.float32))
        assert np.array_equal(env.pending_actions[0], sent)
    env.close()


@pytest.mark.parametrize("robot, control, size", [("xarm6", "joint_delta", 6),
                                                  ("panda", "ee_delta", 3)])
def test_last_action_field_has_the_action_size(robot, control, size):
    env = envs.ReachAvoidEnv(backend="mujoco", robot=robot, control=control)
    assert env.action_space.shape == (size,)
    last = env.obs_layout.slice(LAST_ACTION)
    assert last.stop - last.start == size and last.stop == env.observation_space.shape[0]
    env.reset(seed=0)
    obs, *_ = env.step(np.full(size, -0.4))
    assert np.array_equal(obs[last], np.full(size, -0.4, dtype=np.float32))
    env.close()
