"""The batched vector env gives bitwise the rollouts of SB3's make_vec_env + DummyVecEnv, and
ends a diverged episode without stopping the others."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3", reason="the vector env needs the rl extra (sb3)")

from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv

import envs
from training.train import _EnvFactory
from training.vec import BridgeVecEnv

N_ENVS = 3


def _rollout(venv, actions):
    venv.seed(7)
    obs, rewards, dones, ends = [venv.reset()], [], [], []
    for a in actions:
        venv.step_async(a)
        o, r, d, infos = venv.step_wait()
        obs.append(o)
        rewards.append(r)
        dones.append(d)
        ends.append([(i["episode"]["r"], i["episode"]["l"], i["TimeLimit.truncated"],
                      i["terminal_observation"].tobytes()) if "episode" in i else None
                     for i in infos])
    venv.close()
    return np.array(obs), np.array(rewards), np.array(dones), ends


@pytest.mark.parametrize("task", list(envs.TASKS))
def test_same_rollouts_as_dummy_vec_env(task):
    full = envs.env_id(task)
    probe = envs.make(task)
    actions = np.random.default_rng(0).uniform(
        -1, 1, (110, N_ENVS, *probe.action_space.shape)).astype(np.float32)
    probe.close()
    ref = _rollout(make_vec_env(_EnvFactory(full, "mujoco", {}), n_envs=N_ENVS,
                                vec_env_cls=DummyVecEnv), actions)
    got = _rollout(BridgeVecEnv(full, "mujoco", N_ENVS), actions)
    for a, b in zip(ref[:3], got[:3]):
        assert np.array_equal(a, b)
    assert ref[3] == got[3]  # episode returns, lengths, truncation, terminal observations
    assert ref[2].sum() >= 2  # episodes did end inside the rollout


def test_a_diverged_episode_ends_alone(backend):
    venv = BridgeVecEnv("Reach", backend, 2)
    venv.seed(0)
    venv.reset()
    # a real blow-up: a first joint spinning at 10^4 rad/s, far past the divergence speed
    engine = venv.envs[1].engine
    spin = np.zeros(engine.n_joints)
    spin[0] = 1e4
    engine.reset(engine.sync_state().q, spin)
    venv.step_async(np.zeros((2, 7), dtype=np.float32))
    _, _, dones, infos = venv.step_wait()
    assert list(dones) == [False, True]
    assert infos[1]["diverged"] and infos[1]["TimeLimit.truncated"]
    assert "episode" in infos[1] and "diverged" not in infos[0]
    assert venv.get_attr("divergences") == [0, 1]
    venv.step_async(np.zeros((2, 7), dtype=np.float32))
    _, _, dones, infos = venv.step_wait()  # the reset episode runs on
    assert not dones.any() and not any(i.get("diverged") for i in infos)
    venv.close()
