"""The env's per-step quick paths compute bitwise what the plain array code computes.

The quick paths (BridgeEnv's joint targets on plain floats, the observation written as plain
floats, ReachAvoid's clearances to both obstacles in one pass, Pick's cube pose read once per
step) only reorganise the work; these tests run every task in every engine, with actions that
drive joints onto their limits and the gripper through its range, and compare each quick path
with the plain computation it replaces (written out here, or kept beside it in the module) at
every step, bitwise."""

from __future__ import annotations

import numpy as np
import pytest

import envs
from envs import observation as ob
from envs.reach_avoid import (BODIES, OBSTACLE_RADIUS, POST_RADIUS, segment_distance,
                              segments_distance)

STEPS = 90


def _actions(shape, rng):
    """Random actions past the bounds, with runs of full-scale actions that push joints
    onto their limits (where the targets are clipped and the feed-forward dropped)."""
    for k in range(STEPS):
        if k % 30 < 12:
            yield np.full(shape, 1.0 if k % 60 < 30 else -1.0) * rng.uniform(0.9, 1.3, shape)
        else:
            yield rng.uniform(-1.3, 1.3, shape).astype(np.float32)


def _plain_observation(env) -> np.ndarray:
    """The observation as its layout defines it (envs.observation), by concatenation."""
    arm = env.arm_index
    pos, rot = env.ee_pose()
    parts = [np.sin(env.state.q[arm]), np.cos(env.state.q[arm]),
             env.state.dq[arm] / ob.VELOCITY_SCALE, pos / ob.POSITION_SCALE, rot[:, 0], rot[:, 1]]
    if env.task.uses_gripper:
        lo, hi = env.robot.gripper_range
        fingers = env.state.q[np.array([env.engine.joint_names.index(j)
                                        for j in env.robot.gripper_joints])]
        parts.append([float((np.mean(fingers) - lo) / (hi - lo))])
    parts.append(env.task.observation(env))
    return np.clip(np.concatenate(parts), -ob.OBS_LIMIT, ob.OBS_LIMIT).astype(np.float32)


def _same(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


@pytest.mark.parametrize("task", list(envs.registration.TASKS))
def test_quick_paths_match_the_plain_computation_every_step(task, backend):
    env = envs.make(task, backend=backend).unwrapped
    rng = np.random.default_rng(11)
    obs, _ = env.reset(seed=3)
    assert _same(obs, _plain_observation(env))
    clipped_steps = 0
    for action in _actions(env.action_space.shape, rng):
        a = np.minimum(np.maximum(np.asarray(action, dtype=float), -1.0), 1.0)
        quick, general = env._joint_delta_targets(a), env._general_targets(a)
        assert _same(quick[0], general[0]) and _same(quick[1], general[1])
        clipped_steps += bool(np.any(general[0] == env.lower) or np.any(general[0] == env.upper))
        obs, reward, terminated, truncated, info = env.step(action)
        assert _same(env._last_action, a)
        assert _same(obs, _plain_observation(env))
        assert _same(np.asarray(env.task.observation_values(env), dtype=float),
                     env.task.observation(env))
        pos = env.ee_pose()[0]
        if task == "Pick":
            cube = env.engine.object_pose("cube").position
            assert info["lift"] == float(cube[2] - env.task.rest_position[2])
            assert reward == -(float(np.linalg.norm(cube - pos))
                               + float(np.linalg.norm(env.task.goal - cube)))
        else:
            assert info["distance"] == float(np.linalg.norm(env.task.goal - pos))
        if task == "ReachAvoid":
            assert _same(obs[env.obs_layout.slice("last sent action")], a.astype(np.float32))
            line = env.task.arm_line(env)
            for body, radius in zip(BODIES, (OBSTACLE_RADIUS, POST_RADIUS)):
                centre = env.engine.object_pose(body).position
                distance, near = segment_distance(line, centre)
                gap, direction = env.task.clearance(env, body)
                assert gap == distance - radius and _same(direction, centre - near)
        if terminated or truncated:
            env.reset()
    assert clipped_steps > 0  # the limit branch ran
    env.close()


def test_segments_distance_gives_segment_distance_for_each_centre():
    rng = np.random.default_rng(5)
    cases = 0
    for _ in range(1500):
        k = int(rng.integers(1, 9))
        points = rng.normal(0.0, 0.3, (k, 3))
        if k > 2 and rng.random() < 0.3:
            points[1] = points[2]  # a zero-length segment
        centres = rng.normal(0.0, 0.3, (2, 3))
        if rng.random() < 0.2:
            centres[1] = points[int(rng.integers(k))]  # on a vertex
        if k > 1 and rng.random() < 0.2:
            centres[0] = points[0] + 0.5 * (points[1] - points[0])  # on a segment
        distances, nearest = segments_distance(points, centres.tolist())
        for centre, d, near in zip(centres, distances, nearest):
            d_ref, near_ref = segment_distance(points, centre)
            assert d == d_ref and _same(np.array(near), near_ref)
            cases += 1
    assert cases == 3000
