"""What every task must do, on every installed engine: one suite over ENV_IDS x backends."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import envs
from envs.registration import TASKS
from envs.scripted import run

# The scripted IK controller's success on a few seeds: 100 seeds measured 100% on Reach and
# Pick in both engines, 48% / 43% on ReachAvoid (it does not plan around the ball).
SCRIPTED_SUCCESS = {"Reach": (15, 0.9), "Pick": (10, 0.8), "ReachAvoid": (20, 0.25)}
PARITY_RMS = 1e-3  # observation RMS between engines over 50 identical random actions


@pytest.fixture(params=envs.ENV_IDS)
def env_id(request) -> str:
    return request.param


@pytest.fixture
def env(env_id, backend):
    e = gym.make(env_id, backend=backend).unwrapped
    yield e
    e.close()


def rollout(env, seed: int, actions) -> np.ndarray:
    """Observations of one episode, stopping when it ends."""
    out = [env.reset(seed=seed)[0]]
    for a in actions:
        obs, _, terminated, truncated, _ = env.step(a)
        out.append(obs)
        if terminated or truncated:
            break
    return np.array(out)


def random_actions(env, n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1, 1, (n, *env.action_space.shape))


def test_every_task_is_registered():
    assert set(envs.ENV_IDS) == {envs.env_id(t) for t in TASKS}


def test_spaces_follow_the_declared_layout(env):
    obs, info = env.reset(seed=3)
    assert obs.shape == (env.obs_layout.size,) and obs.dtype == np.float32
    assert env.observation_space.contains(obs)
    assert {"is_success", "distance", "ground_contact"} <= set(info)


def test_check_env_without_warnings(env):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    assert [str(w.message) for w in caught] == []


def test_time_limit_is_the_tasks(env_id, backend):
    e = gym.make(env_id, backend=backend)
    e.reset(seed=0)
    limit = e.unwrapped.task.max_episode_steps
    steps = 0
    while True:
        _, _, term, trunc, _ = e.step(np.zeros(e.action_space.shape, dtype=np.float32))
        steps += 1
        if term or trunc:
            break
    assert (trunc and steps == limit) or (term and steps <= limit)
    e.close()


def test_same_seed_same_actions_bitwise_after_other_episodes(env):
    """Random actions hit objects and the ground; the next episode must not remember it."""
    acts = random_actions(env, 50, seed=0)
    first = rollout(env, 0, acts)
    rollout(env, 1, acts)
    assert np.array_equal(first, rollout(env, 0, acts))


def test_randomised_episode_does_not_depend_on_the_episodes_before_it(env_id, backend):
    """Domain randomisation sets masses, frictions and damping at every reset; a seed's
    episode must be the same whether the env is fresh or has run other episodes, down to the
    last bit of every link's inertia (a drift there flips outcomes near a contact)."""
    fresh = gym.make(env_id, backend=backend, randomize={}).unwrapped
    used = gym.make(env_id, backend=backend, randomize={}).unwrapped
    try:
        acts = random_actions(fresh, 50, seed=0)
        expected = rollout(fresh, 7, acts)
        for seed in range(20):
            rollout(used, seed, acts)
        assert np.array_equal(expected, rollout(used, 7, acts))
        fresh.reset(seed=7)
        used.reset(seed=7)
        for link in fresh.engine.link_names:
            a, b = fresh.engine.link_inertial(link), used.engine.link_inertial(link)
            assert a.mass == b.mass and np.array_equal(a.matrix, b.matrix), link
    finally:
        fresh.close()
        used.close()


def test_parity_between_engines(env_id):
    from tests.conftest import need_two_backends

    need_two_backends()
    runs = []
    for backend in ("mujoco", "pybullet"):
        e = gym.make(env_id, backend=backend).unwrapped
        runs.append(rollout(e, 1, random_actions(e, 50, seed=2)))
        e.close()
    assert runs[0].shape == runs[1].shape
    assert float(np.sqrt(np.mean((runs[0] - runs[1]) ** 2))) <= PARITY_RMS


def test_scripted_controller(env_id, backend):
    task = env_id.split("/")[1].split("-")[0]
    episodes, target = SCRIPTED_SUCCESS[task]
    assert run(task, backend, episodes=episodes, seed=200) >= target


def test_readme_observation_tables_are_the_declared_layout():
    from pathlib import Path

    from envs.__main__ import layout_tables

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    start = readme.index("<!-- observation tables: python -m envs -->")
    end = readme.index("<!-- end of observation tables -->")
    assert readme[start:end].split("\n", 1)[1].strip() == layout_tables().strip()
