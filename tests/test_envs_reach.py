"""Reach specifics on real engines: goal observation, EE control, the iiwa, arguments."""

from __future__ import annotations

import os
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

import envs
from envs.scripted import run

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture
def reach(backend):
    env = gym.make("physics_bridge/Reach-v0", backend=backend).unwrapped
    yield env
    env.close()


def test_goal_entry_matches_the_reported_distance(reach):
    obs, info = reach.reset(seed=3)
    field = next(f for f in reach.obs_layout.fields if f.name == "goal - end effector")
    rel = obs[reach.obs_layout.slice(field.name)] * field.scale
    assert np.linalg.norm(rel) == pytest.approx(info["distance"], abs=1e-6)
    assert reach.action_space.shape == (7,)


def test_bitwise_across_processes(backend):
    code = ("import numpy as np, envs; e = envs.ReachEnv(backend=%r); o, _ = e.reset(seed=5);"
            "acts = np.random.default_rng(1).uniform(-1, 1, (20, 7))\n"
            "for a in acts: o, *_ = e.step(a)\n"
            "print(o.tobytes().hex())" % backend)
    env = dict(os.environ, PYTHONPATH=ROOT)
    outs = [subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                           text=True, check=True).stdout.split()[-1] for _ in range(2)]
    assert outs[0] == outs[1]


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


def test_scripted_controller_solves_reach_on_iiwa(backend):
    """The iiwa's light wrist needs inertia-scaled gains; with uniform ones joint 7 diverged."""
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


def test_a_goal_region_about_the_success_radius_is_warned_of_once(caplog, monkeypatch):
    """example-robot-data's double pendulum (joint ranges of zero width in its file) gets a goal
    box 7 cm across: 60% of seeds started within the 2 cm success radius, and imitate reported
    100% success without a word. Its envs are built with a warning, logged once per process;
    the Panda's 30 cm box gives none."""
    from tests.corpus import ERD

    pendulum = ERD / "double_pendulum_description" / "urdf" / "double_pendulum.urdf"
    monkeypatch.setattr(envs.core, "_DOUBTS_SAID", set())  # as in a fresh process
    with caplog.at_level("WARNING", logger="envs.core"):
        for robot in (pendulum, pendulum, "panda"):
            envs.make("Reach", backend="mujoco", robot=str(robot)).close()
    said = [r.getMessage() for r in caplog.records if r.name == "envs.core"]
    assert len(said) == 1 and "goal region is 7.4 cm across" in said[0], said
    assert "2 cm success radius" in said[0]
