"""Reach on real engines: API, determinism, cross-engine parity, scripted feasibility."""

from __future__ import annotations

import os
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import envs

BACKENDS = ["mujoco", "pybullet"]
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "examples"))


def rollout(env, seed: int, actions) -> np.ndarray:
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for a in actions:
        obs, *_ = env.step(a)
        out.append(obs)
    return np.array(out)


@pytest.fixture(scope="module", params=BACKENDS)
def reach(request):
    env = gym.make("physics_bridge/Reach-v0", backend=request.param).unwrapped
    yield env
    env.close()


def test_spaces_and_info(reach):
    obs, info = reach.reset(seed=3)
    assert obs.shape == (36,) and obs.dtype == np.float32
    assert reach.action_space.shape == (7,)
    assert reach.observation_space.contains(obs)
    assert set(info) >= {"is_success", "distance", "ground_contact"}
    # goal - EE entry (scaled by 0.25 m) matches the reported distance
    assert np.linalg.norm(obs[30:33]) * 0.25 == pytest.approx(info["distance"], abs=1e-6)


def test_check_env_without_warnings(reach):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(reach)
    assert [str(w.message) for w in caught] == []


def test_gymnasium_make_and_time_limit():
    env = gym.make("physics_bridge/Reach-v0", backend="pybullet")
    env.reset(seed=0)
    steps = 0
    while True:
        _, _, term, trunc, _ = env.step(np.zeros(7, dtype=np.float32))
        steps += 1
        if term or trunc:
            break
    assert trunc and steps == 50
    env.close()


def test_same_seed_same_actions_bitwise(reach):
    actions = np.random.default_rng(7).uniform(-1, 1, (30, 7))
    a = rollout(reach, 11, actions)
    b = rollout(reach, 11, actions)
    assert np.array_equal(a, b)


@pytest.mark.parametrize("backend", BACKENDS)
def test_bitwise_across_processes(backend):
    code = ("import numpy as np, envs; e = envs.ReachEnv(backend=%r); o, _ = e.reset(seed=5);"
            "acts = np.random.default_rng(1).uniform(-1, 1, (20, 7))\n"
            "for a in acts: o, *_ = e.step(a)\n"
            "print(o.tobytes().hex())" % backend)
    env = dict(os.environ, PYTHONPATH=ROOT)
    outs = [subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                           text=True, check=True).stdout.split()[-1] for _ in range(2)]
    assert outs[0] == outs[1]


def test_parity_between_engines():
    actions = np.random.default_rng(0).uniform(-1, 1, (50, 7))
    obs = {}
    for backend in BACKENDS:
        env = envs.ReachEnv(backend=backend)
        obs[backend] = rollout(env, 0, actions)
        env.close()
    rms = float(np.sqrt(np.mean((obs["mujoco"] - obs["pybullet"]) ** 2)))
    assert rms <= 1e-3, rms


@pytest.mark.parametrize("backend", BACKENDS)
def test_ee_delta_moves_the_end_effector_as_commanded(backend):
    env = envs.ReachEnv(backend=backend, control="ee_delta")
    env.reset(seed=0)
    start = env.ee_pose()[0]
    for _ in range(5):
        env.step(np.array([0.0, 1.0, 0.0], dtype=np.float32))
    for _ in range(5):
        env.step(np.zeros(3, dtype=np.float32))
    moved = env.ee_pose()[0] - start
    # 5 steps of 5 cm along +y; the DLS and PD lag may lose some of it
    assert 0.20 <= moved[1] <= 0.27 and abs(moved[0]) < 0.02 and abs(moved[2]) < 0.02, moved
    env.close()


@pytest.mark.parametrize("backend", BACKENDS)
def test_scripted_controller_solves_reach(backend):
    from scripted_controller import run

    # 100 seeds measured 100% in both engines; 15 seeds keep the suite fast
    assert run("Reach", backend, episodes=15, seed=100) >= 0.9


@pytest.mark.parametrize("backend", BACKENDS)
def test_scripted_controller_solves_reach_on_iiwa(backend):
    """The iiwa's light wrist needs inertia-scaled gains; with uniform ones joint 7 diverged."""
    from scripted_controller import run

    # 30 seeds measured 100% in both engines
    assert run("Reach", backend, episodes=10, seed=200, robot="iiwa") >= 0.9


def test_sparse_reward_and_invalid_arguments():
    env = envs.ReachEnv(backend="mujoco", reward="sparse")
    env.reset(seed=0)
    _, r, *_ = env.step(np.zeros(7))
    assert r == -1.0
    env.close()
    with pytest.raises(ValueError, match="valid: joint_delta, ee_delta"):
        envs.ReachEnv(control="torque")
    with pytest.raises(ValueError, match="known robots"):
        envs.ReachEnv(robot="ur5")
