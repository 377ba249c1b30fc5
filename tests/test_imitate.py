"""imitate's options for the data it collects and the fit: DART noise in the DAgger rounds,
starts spread around home, a learning rate annealed over each round's epochs (reach_avoid_mujoco
uses all three), and the states near the goal weighted in the fit."""

from __future__ import annotations

import pytest

pytest.importorskip("torch", reason="imitation tests need the rl extra (torch)")
pytest.importorskip("stable_baselines3", reason="imitation tests need the rl extra (sb3)")

from physics_bridge.errors import InvalidArgument
from training.imitate import ImitationConfig, imitate
from training.policy import load_policy

from .conftest import BACKENDS

TINY = {"episodes": 2, "rounds": 1, "epochs": 2, "net_arch": (16, 16)}


def _run(tmp_path, name, **options):
    return imitate("Reach", BACKENDS[0], seed=3, out=tmp_path / name,
                   config=ImitationConfig(**TINY, **options), progress_bar=False)


def _weights(result):
    return [p.detach().clone() for p in load_policy(result.out).module.parameters()]


def test_round_noise_out_of_range_is_refused():
    with pytest.raises(InvalidArgument, match="round_noise"):
        ImitationConfig(round_noise=2.5)
    with pytest.raises(InvalidArgument, match="round_noise"):
        ImitationConfig(round_noise=-0.1)


def test_reset_spread_out_of_range_is_refused():
    with pytest.raises(InvalidArgument, match="reset_spread"):
        ImitationConfig(reset_spread=-0.1)
    with pytest.raises(InvalidArgument, match="reset_spread"):
        ImitationConfig(reset_spread=4.0)


def test_reset_spread_changes_the_starts_from_round_0(tmp_path):
    plain = _run(tmp_path, "plain")
    spread = _run(tmp_path, "spread", reset_spread=0.3)
    # the same seeds and goals, other starting poses: other round-0 data (its normalised fit
    # loss differs) and the option recorded in the manifest
    assert spread.meta["rounds"][0]["loss"] != plain.meta["rounds"][0]["loss"]
    assert spread.meta["imitation"]["reset_spread"] == 0.3
    assert plain.meta["imitation"]["reset_spread"] == 0.0


def test_round_noise_moves_only_the_later_rounds_and_anneal_changes_the_fit(tmp_path):
    plain = _run(tmp_path, "plain")
    noisy = _run(tmp_path, "noisy", round_noise=0.5)
    annealed = _run(tmp_path, "annealed", anneal=True)
    # round 0 is the controller with its own noise in every run: the same samples
    assert noisy.meta["rounds"][0]["samples"] == plain.meta["rounds"][0]["samples"]
    assert noisy.meta["rounds"][0]["loss"] == plain.meta["rounds"][0]["loss"]
    # in round 1 the noise on the acting policy changes the states visited (hence the fit)
    assert noisy.meta["rounds"][1]["loss"] != plain.meta["rounds"][1]["loss"]
    assert noisy.meta["imitation"]["round_noise"] == 0.5
    # the same data, fitted with a falling learning rate: other weights, recorded as such
    assert annealed.meta["rounds"][1]["samples"] == plain.meta["rounds"][1]["samples"]
    assert any((a - b).abs().max() > 1e-6 for a, b in zip(_weights(annealed), _weights(plain)))
    assert annealed.meta["imitation"]["anneal"] is True


@pytest.mark.parametrize("goal_weight,expected", [(1.0, 0.0), (3.0, 0.3)])
def test_goal_weight_weights_the_states_near_the_goal_in_the_fit(goal_weight, expected):
    """Half the samples near the goal ask +0.6 and half far from it -0.6 of the same
    observation: the least-squares action is their mean weighted by goal_weight, within
    0.05 (0 unweighted, (3 x 0.6 - 0.6) / 4 = 0.3 with weight 3)."""
    import gymnasium as gym
    import numpy as np
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from training.imitate import _Student

    venv = VecNormalize(DummyVecEnv([lambda: gym.make("Pendulum-v1")]), norm_reward=False)
    model = PPO("MlpPolicy", venv, seed=0, device="cpu", n_steps=2, batch_size=2,
                policy_kwargs={"net_arch": [8]})
    student = _Student(model, venv, 10.0)
    n = 512
    obs = np.zeros((n, 3))
    near = np.arange(n) % 2 == 0
    actions = np.where(near, 0.6, -0.6)[:, None]
    distance = np.where(near, 0.01, 0.3)
    student.set_statistics(obs)
    cfg = ImitationConfig(epochs=40, batch_size=64, goal_weight=goal_weight, goal_radius=0.04)
    student.fit(obs, actions, cfg, np.random.default_rng(0), distance)
    assert float(student.act(obs[0])[0]) == pytest.approx(expected, abs=0.05)


def test_goal_weight_and_radius_must_be_positive():
    with pytest.raises(InvalidArgument, match="goal_weight"):
        ImitationConfig(goal_weight=0.0)
    with pytest.raises(InvalidArgument, match="goal_radius"):
        ImitationConfig(goal_radius=-0.01)



@pytest.mark.hostile("silent_wrong")
def test_a_demonstrator_that_fails_on_the_arm_is_warned_of(tmp_path, caplog):
    """On Unitree's Z1 the scripted Pick controller never succeeds (round 0: success 0%); the
    run exited 0 in silence, having written a clone of a controller that always fails."""
    from .corpus import ERD

    z1 = ERD / "z1_description" / "urdf" / "z1.urdf"
    if not z1.is_file():
        pytest.skip("example-robot-data is not installed")
    result = imitate("Pick", BACKENDS[0], seed=0, out=tmp_path / "z1",
                     config=ImitationConfig(episodes=2, rounds=0, epochs=1, net_arch=(16,)),
                     env_kwargs={"robot": str(z1)}, progress_bar=False)
    assert result.meta["rounds"][0]["success"] == 0.0
    warned = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert any("succeeds in 0% of round 0's episodes" in m and "cannot do better" in m
               for m in warned), warned


def test_a_new_bundle_records_the_installed_library_versions(tmp_path):
    """pybullet has no __version__: every manifest recorded versions.pybullet as "?"."""
    import json
    from importlib import metadata

    result = imitate("Reach", BACKENDS[0], seed=0, out=tmp_path / "run",
                     config=ImitationConfig(episodes=1, rounds=0, epochs=1, net_arch=(16,)),
                     progress_bar=False)
    versions = json.loads((result.out / "manifest.json").read_text())["provenance"]["versions"]
    assert versions["pybullet"] == metadata.version("pybullet")
    assert versions["mujoco"] == metadata.version("mujoco")
    assert "?" not in versions.values(), versions
