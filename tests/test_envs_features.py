"""Randomisation, rendering and vector envs, on real engines."""

from __future__ import annotations

import os

import gymnasium as gym
import numpy as np
import pytest

import envs
import physics_bridge as pb
from envs.randomization import Randomization
from tests.conftest import need_two_backends

def test_randomisation_is_seeded_applied_and_restored(backend):
    env = envs.PickEnv(backend=backend, randomize=True)
    env.reset(seed=3)
    first = env.params
    masses = {n: env.engine.link_mass(n) for n in first.link_masses}
    assert masses == pytest.approx(first.link_masses, rel=1e-9)
    env.reset(seed=4)
    assert env.params.kp[0] != first.kp[0]
    env.reset(seed=3)
    assert np.array_equal(env.params.kp, first.kp) and env.params.latency == first.latency
    nominal = envs.PickEnv(backend=backend)
    nominal.reset(seed=3)
    assert nominal.params.latency == 0 and np.array_equal(nominal.params.kp, nominal.nominal.kp)
    env.close()
    nominal.close()


def test_same_seed_gives_same_parameters_in_both_engines():
    need_two_backends()
    draws = []
    for backend in ("mujoco", "pybullet"):
        env = envs.ReachEnv(backend=backend, randomize={"latency_steps": (0, 3)})
        env.reset(seed=9)
        draws.append(env.params)
        env.close()
    a, b = draws
    assert np.array_equal(a.kp, b.kp) and np.array_equal(a.joint_damping, b.joint_damping)
    assert a.link_masses == b.link_masses and a.latency == b.latency


def test_latency_delays_actions_by_whole_control_steps(backend):
    cfg = Randomization(link_mass_scale=(1, 1), friction_scale=(1, 1), joint_damping=(0, 0),
                        gain_scale=(1, 1), obs_noise_std=0.0, latency_steps=(2, 2))
    env = envs.ReachEnv(backend=backend, randomize=cfg)
    plain = envs.ReachEnv(backend=backend)
    acts = np.random.default_rng(0).uniform(-1, 1, (8, 7))
    env.reset(seed=0)
    plain.reset(seed=0)
    delayed = [env.step(a)[0] for a in acts]
    zero_first = [plain.step(a)[0] for a in [np.zeros(7), np.zeros(7), *acts[:6]]]
    # zero damping differs from the Panda's nominal 0 only by representation: bitwise equal
    assert np.array_equal(np.array(delayed), np.array(zero_first))
    env.close()
    plain.close()


def test_observation_noise_is_seeded():
    env = envs.ReachEnv(backend="mujoco", randomize={"obs_noise_std": 0.01})
    a = env.reset(seed=1)[0]
    b = env.reset(seed=1)[0]
    c = env.reset(seed=2)[0]
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    env.close()


def test_invalid_randomisation_is_rejected():
    with pytest.raises(pb.InvalidArgument, match="valid"):
        envs.ReachEnv(randomize={"mass": (1, 2)})
    with pytest.raises(pb.InvalidArgument):
        Randomization(gain_scale=(1.2, 0.8))


def _mujoco_gl_available() -> tuple[bool, str]:
    os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        env = envs.ReachEnv(backend="mujoco", render_mode="rgb_array")
        env.reset(seed=0)
        env.render()
        env.close()
        return True, ""
    except pb.PhysicsBridgeError as exc:
        return False, str(exc)


def test_rgb_array_rendering(backend):
    if backend == "mujoco":
        ok, why = _mujoco_gl_available()
        if not ok:
            pytest.skip(f"no offscreen OpenGL for MuJoCo: {why}")
    env = envs.ReachEnv(backend=backend, render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    assert img.shape == (240, 320, 3) and img.dtype == np.uint8
    assert img.std() > 10  # a scene, not a blank frame
    env.close()


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec(mode):
    vec = gym.make_vec("physics_bridge/Reach-v0", num_envs=2, vectorization_mode=mode,
                       backend="mujoco")
    obs, _ = vec.reset(seed=[0, 1])
    assert obs.shape == (2, 36) and not np.array_equal(obs[0], obs[1])
    obs, rew, term, trunc, info = vec.step(np.zeros((2, 7), dtype=np.float32))
    assert rew.shape == (2,) and "is_success" in info
    vec.close()


def test_async_vector_env_matches_single_env(backend):
    vec = gym.vector.AsyncVectorEnv(
        [lambda: gym.make("physics_bridge/Pick-v0", backend=backend)] * 2)
    single = gym.make("physics_bridge/Pick-v0", backend=backend)
    obs, _ = vec.reset(seed=[5, 6])
    ref, _ = single.reset(seed=5)
    act = np.full((2, 8), 0.3, dtype=np.float32)
    obs, *_ = vec.step(act)
    ref, *_ = single.step(act[0])
    assert np.array_equal(obs[0], ref)
    vec.close()
    single.close()


def test_sync_vector_env_runs_both_engines_side_by_side():
    need_two_backends()
    vec = gym.vector.SyncVectorEnv(
        [lambda b=b: gym.make("physics_bridge/Reach-v0", backend=b) for b in ("mujoco", "pybullet")])
    obs, _ = vec.reset(seed=[0, 0])
    for _ in range(10):
        obs, *_ = vec.step(np.full((2, 7), 0.5, dtype=np.float32))
    assert float(np.abs(obs[0] - obs[1]).max()) < 1e-3
    vec.close()


def test_joint_spread_reset_option_moves_the_start_not_the_goal():
    env = envs.ReachEnv(backend="mujoco")
    plain, info_plain = env.reset(seed=11)
    spread, info_spread = env.reset(seed=11, options={"joint_spread": 0.15})
    again, _ = env.reset(seed=11, options={"joint_spread": 0.15})
    start = env.unwrapped.engine.sync_state().q[:7]
    home = env.unwrapped.home[:7]
    assert np.array_equal(spread, again)  # seeded
    assert 0.01 < np.abs(start - home).max() <= 0.15 + 1e-12
    np.testing.assert_array_equal(info_plain["goal"], info_spread["goal"])
    env.close()
