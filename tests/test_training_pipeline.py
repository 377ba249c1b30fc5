"""End to end on the real engines: a short PPO run in each backend, reproducibility, ONNX
parity, and the ONNX policy acting like the SB3 one in an env."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("torch", reason="training tests need the rl extra (torch)")
pytest.importorskip("stable_baselines3", reason="training tests need the rl extra (sb3)")
pytest.importorskip("onnxruntime", reason="export tests need the rl extra (onnxruntime)")

from training.export import PARITY_TOLERANCE, export
from training.policy import load_policy
from training.train import config_for, train
from training.validate import validate

from .conftest import BACKENDS

# Small rollouts so that a few thousand steps still make several PPO updates.
TINY = {"n_steps": 256, "batch_size": 128, "n_epochs": 2}
STEPS = 2048


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = {}
    for b in BACKENDS:
        d = tmp_path_factory.mktemp(f"train_{b}")
        out[b] = train("Reach", b, STEPS, seed=3, out=d, n_envs=2, config=config_for("Reach", **TINY),
                       checkpoints=2, progress_bar=False)
    return out


@pytest.mark.slow
def test_short_training_runs_end_to_end_in_each_backend(runs):
    for b, r in runs.items():
        assert r.steps == STEPS, b
        assert (r.out / "manifest.json").is_file() and (r.out / "actor.pt").is_file()
        assert (r.out / "actor.pt").stat().st_size < 100_000, "the bundle must stay small"
        assert any((r.out / "checkpoints").glob("*.zip")), "checkpoints are written"
        assert any((r.out / "tb").rglob("events.out.tfevents.*")), "TensorBoard logs are written"
        assert r.meta["backend"] == b and r.meta["seed"] == 3
        # the normalisation statistics saw the training data
        pol = load_policy(r.out)
        assert pol.normalizer is not None and np.all(pol.normalizer.var > 0)


@pytest.mark.slow
@pytest.mark.parametrize("task", ["Pick", "ReachAvoid"])
def test_short_training_of_each_task_end_to_end(task, backend, tmp_path):
    r = train(task, backend, 512, seed=1, out=tmp_path / "run", n_envs=4,
              config=config_for(task, rollout=256, batch_size=128, n_epochs=2), checkpoints=0,
              progress_bar=False)
    assert r.steps == 512 and r.meta["n_steps_per_env"] == 64 and r.meta["vec"] == "batched"
    pol = load_policy(r.out)
    assert (pol.manifest.env, pol.manifest.robot, pol.manifest.control) == (
        f"physics_bridge/{task}-v0", "panda", "joint_delta")
    # the arm it was trained on, as the bundled policies record it
    bundled = load_policy(f"reach_{backend}").manifest.robot_kinematics
    assert pol.manifest.robot_kinematics["ee_jacobian_at_home"] == bundled["ee_jacobian_at_home"]
    v = validate(r.out, task, [backend], episodes=2, seed=1_000_000)
    assert v["per_backend"][backend]["episodes"] == 2
    flag = {"Pick": "dropped", "ReachAvoid": "collided"}[task]
    assert flag in v["per_backend"][backend]["outcomes"]


@pytest.mark.slow
def test_same_seed_reproduces_the_run(runs, tmp_path):
    b = BACKENDS[0]
    again = train("Reach", b, STEPS, seed=3, out=tmp_path / "again", n_envs=2,
                  config=config_for("Reach", **TINY), checkpoints=0, progress_bar=False)
    a, c = load_policy(runs[b].out), load_policy(again.out)
    for (name, pa), (_, pc) in zip(a.module.state_dict().items(), c.module.state_dict().items()):
        assert np.array_equal(pa.numpy(), pc.numpy()), name
    assert np.array_equal(a.normalizer.mean, c.normalizer.mean)


def test_onnx_export_matches_torch_within_1e_5(runs, tmp_path):
    r = export(runs[BACKENDS[0]].out, tmp_path / "p.onnx", n_check=1000)
    assert r.n_checked == 1000
    assert r.max_abs_diff <= PARITY_TOLERANCE
    assert 0 < r.inference_us_per_step < 5_000  # [us]; a 64x64 MLP on one thread


def test_onnx_policy_acts_like_the_sb3_policy_in_the_env(runs, tmp_path):
    src = runs[BACKENDS[0]].out
    onnx_path = export(src, tmp_path / "p.onnx", n_check=10).path
    a = validate(src, "Reach", BACKENDS[:1], episodes=3, seed=1_000_000)
    b = validate(onnx_path, "Reach", BACKENDS[:1], episodes=3, seed=1_000_000)
    ra, rb = a["per_backend"][BACKENDS[0]], b["per_backend"][BACKENDS[0]]
    assert ra["mean_length"] == rb["mean_length"]
    assert ra["mean_return"] == pytest.approx(rb["mean_return"], abs=1e-3)


@pytest.mark.slow
def test_reach_avoid_imitation_clones_the_avoiding_controller(tmp_path):
    from training.imitate import ImitationConfig, imitate

    cfg = ImitationConfig(episodes=2, rounds=1, epochs=2, net_arch=(16, 16))
    r = imitate("ReachAvoid", BACKENDS[0], seed=5, out=tmp_path / "ra", config=cfg,
                progress_bar=False)
    assert r.meta["method"].endswith("envs.avoiding.AvoidingController")
    assert r.meta["rounds"][1]["samples"] > r.meta["rounds"][0]["samples"] > 0
    pol = load_policy(r.out)
    assert pol.manifest.env == "physics_bridge/ReachAvoid-v0" and pol.manifest.obs_size == 60


@pytest.mark.slow
def test_imitation_end_to_end(tmp_path):
    from training.imitate import ImitationConfig, imitate

    cfg = ImitationConfig(episodes=3, rounds=1, epochs=3, net_arch=(32, 32))
    r = imitate("Pick", BACKENDS[0], seed=5, out=tmp_path / "bc", config=cfg,
                progress_bar=False)
    rounds = r.meta["rounds"]
    assert [x["round"] for x in rounds] == [0, 1]
    assert rounds[1]["samples"] > rounds[0]["samples"] > 0  # DAgger adds the policy's states
    pol = load_policy(r.out)
    assert pol.manifest.net_arch == (32, 32) and pol.manifest.env == "physics_bridge/Pick-v0"
    assert pol.manifest.robot_kinematics["joints"][:1] == ["panda_joint1"]
    assert pol.normalizer is not None and pol.normalizer.var.max() > 0  # from the data
    ex = export(r.out, tmp_path / "bc.onnx", n_check=50)
    assert ex.max_abs_diff <= PARITY_TOLERANCE
    again = imitate("Pick", BACKENDS[0], seed=5, out=tmp_path / "bc2", config=cfg,
                    progress_bar=False)
    a, b = load_policy(r.out), load_policy(again.out)
    for (name, pa), (_, pb_) in zip(a.module.state_dict().items(), b.module.state_dict().items()):
        assert np.array_equal(pa.numpy(), pb_.numpy()), name  # the seed reproduces the policy


@pytest.mark.slow
def test_robustness_runs_a_policy_of_another_robot_with_its_robot(tmp_path, capsys):
    """robustness had no --robot: a policy trained on any arm but the Panda could not be
    checked, and the error told the user to pick the robot it was trained for."""
    from commands.cli import main

    run = tmp_path / "iiwa_run"
    train("Reach", "mujoco", 256, seed=1, out=run, n_envs=1, vec="dummy",
          config=config_for("Reach", **TINY), checkpoints=0, progress_bar=False,
          env_kwargs={"robot": "iiwa"})
    argv = ["robustness", str(run), "--env", "Reach", "--backend", "mujoco", "--episodes", "1",
            "--no-progress"]
    assert main(argv) == 2
    assert "robot panda (policy: iiwa" in capsys.readouterr().err
    assert main([*argv, "--robot", "iiwa", "--json", str(tmp_path / "r.json")]) == 0
    import json
    result = json.loads((tmp_path / "r.json").read_text())
    assert result["env_kwargs"] == {"robot": "iiwa"}
    assert len(result["tests"]) > 5 and all("mujoco" in row for row in result["tests"])
