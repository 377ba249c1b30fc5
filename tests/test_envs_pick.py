"""Pick on real engines: API, check_env, determinism with contacts, scripted grasp success."""

from __future__ import annotations

import os
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env


BACKENDS = ["mujoco", "pybullet"]
sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                                "examples"))


@pytest.fixture(scope="module", params=BACKENDS)
def pick(request):
    env = gym.make("physics_bridge/Pick-v0", backend=request.param).unwrapped
    yield env
    env.close()


def test_spaces_and_cube_at_rest(pick):
    obs, info = pick.reset(seed=2)
    assert obs.shape == (49,) and pick.action_space.shape == (8,)
    assert obs[30] == pytest.approx(1.0)  # gripper fully open at home
    for _ in range(5):
        _, _, _, _, info = pick.step(np.zeros(8))
    # the cube rests on the ground: within 1 mm of its resting height, nobody touching it
    assert abs(info["lift"]) < 1e-3 and not info["cube_contact"]


def test_check_env_without_warnings(pick):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(pick)
    assert [str(w.message) for w in caught] == []


def test_bitwise_after_contact_rich_episodes(pick):
    """Random actions hit the cube and the ground; the next episode must not remember it."""
    acts = np.random.default_rng(0).uniform(-1, 1, (50, 8))

    def roll(seed):
        out = [pick.reset(seed=seed)[0]]
        out += [pick.step(a)[0] for a in acts]
        return np.array(out)

    first = roll(0)
    roll(1)
    assert np.array_equal(first, roll(0))


@pytest.mark.parametrize("backend", BACKENDS)
def test_scripted_controller_picks(backend):
    from scripted_controller import run

    # 100 seeds measured 100% in both engines; 10 seeds keep the suite fast
    assert run("Pick", backend, episodes=10, seed=200) >= 0.8
