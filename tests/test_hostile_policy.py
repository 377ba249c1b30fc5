"""Hostile input to train, validate, robustness, export and convert-policy: damaged and malicious
policy files, bad options, and output paths that would destroy a policy. Each case asserts the
exit code, that the message names the file or option, that the inputs are byte-identical
afterwards, that nothing stray is left, and that no traceback is printed (tests/hostile.py)."""

from __future__ import annotations

import hashlib
import json
import os
import pickle
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

import physics_bridge as pb
from commands.cli import main
from tests.hostile import (assert_error, assert_ok, cases, cli, pybullet_data_copy, tree,
                           unwritable)
from training.bundle import bundled_policy

SOURCE = bundled_policy("reach_pybullet")


@pytest.fixture
def bundle(tmp_path):
    """A copy of a bundled policy, in a folder of its own."""
    folder = tmp_path / "policy"
    shutil.copytree(SOURCE, folder)
    return folder


def _rehash(folder: Path, name: str) -> None:
    """Make the manifest vouch for the file as it is now (an attacker can do that too)."""
    manifest = json.loads((folder / "manifest.json").read_text())
    manifest["files"][name] = hashlib.sha256((folder / name).read_bytes()).hexdigest()
    (folder / "manifest.json").write_text(json.dumps(manifest))


def _edit_manifest(folder: Path, **fields) -> None:
    manifest = json.loads((folder / "manifest.json").read_text())
    manifest.update(fields)
    (folder / "manifest.json").write_text(json.dumps(manifest))


class _Payload:
    """Unpickling this runs a shell command that creates `marker`."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return os.system, (f"touch {self.marker}",)


def _validate(policy, *extra):
    return ["validate", policy, "--env", "Reach", "--episodes", "1", "--no-progress", *extra]


# ----- code execution ------------------------------------------------------------------------
@pytest.mark.hostile("code_execution")
def test_actor_weights_holding_a_pickled_command_are_refused(bundle, tmp_path, capsys):
    import torch

    marker = tmp_path / "PWNED"
    torch.save({"policy_net.0.weight": _Payload(marker)}, bundle / "actor.pt")
    _rehash(bundle, "actor.pt")
    before = tree(tmp_path)
    assert_error(cli(main, _validate(bundle), capsys), "actor.pt", "not a plain tensor")
    assert not marker.exists() and tree(tmp_path) == before


@pytest.mark.hostile("code_execution")
def test_a_pickle_beside_the_bundle_is_never_read(bundle, tmp_path, capsys):
    """validate once unpickled vecnormalize.pkl from a policy folder, running what it held."""
    marker = tmp_path / "PWNED"
    (bundle / "vecnormalize.pkl").write_bytes(pickle.dumps(_Payload(marker)))
    before = tree(tmp_path)
    outcome = cli(main, _validate(bundle), capsys)
    assert_ok(outcome)
    assert not marker.exists() and tree(tmp_path) == before


@pytest.mark.hostile("code_execution")
@pytest.mark.parametrize("name", ["policy.zip", "vecnormalize.pkl"])
def test_sb3_files_are_refused_with_the_conversion_command(name, tmp_path, capsys):
    marker = tmp_path / "PWNED"
    path = tmp_path / name
    if name.endswith(".zip"):
        with zipfile.ZipFile(path, "w") as zf:
            zf.writestr("data", pickle.dumps(_Payload(marker)))
    else:
        path.write_bytes(pickle.dumps(_Payload(marker)))
    before = tree(tmp_path)
    assert_error(cli(main, _validate(path), capsys), name, "convert-policy")
    assert_error(cli(main, ["export", path], capsys), name)
    assert not marker.exists() and tree(tmp_path) == before


# ----- damaged bundles -----------------------------------------------------------------------
def _damage(kind: str, folder: Path) -> None:
    import torch

    if kind == "manifest_size_inf":
        (folder / "manifest.json").write_text((folder / "manifest.json").read_text()
                                              .replace('"obs_size": 36', '"obs_size": 1e400'))
    elif kind == "manifest_size_true":
        _edit_manifest(folder, obs_size=True)
    elif kind == "manifest_size_huge":
        _edit_manifest(folder, obs_size=10**9)
    elif kind == "manifest_bound_nan":
        (folder / "manifest.json").write_text((folder / "manifest.json").read_text()
                                              .replace("-1.0", "NaN", 1))
    elif kind == "manifest_bounds_inverted":
        _edit_manifest(folder, action_low=[1.0] * 7, action_high=[-1.0] * 7)
    elif kind == "manifest_layers":
        _edit_manifest(folder, net_arch=[64] * 100)
    elif kind == "manifest_activation":
        _edit_manifest(folder, activation="__import__('os')")
    elif kind == "manifest_not_json":
        (folder / "manifest.json").write_text("{not json")
    elif kind == "manifest_a_list":
        (folder / "manifest.json").write_text("[1, 2, 3]")
    elif kind == "manifest_deep":
        (folder / "manifest.json").write_text("[" * 100_000 + "]" * 100_000)
    elif kind == "manifest_binary":
        (folder / "manifest.json").write_bytes(b"\xff\xfe\x00\x00garbage")
    elif kind == "manifest_missing":
        (folder / "manifest.json").unlink()
    elif kind == "actor_truncated":
        data = (folder / "actor.pt").read_bytes()
        (folder / "actor.pt").write_bytes(data[: len(data) // 2])
        _rehash(folder, "actor.pt")
    elif kind == "actor_changed":
        with open(folder / "actor.pt", "ab") as fh:
            fh.write(b"x")
    elif kind == "actor_missing":
        (folder / "actor.pt").unlink()
    elif kind == "actor_wrong_shapes":
        state = torch.load(folder / "actor.pt", weights_only=True)
        state["action_net.weight"] = torch.zeros(3, 64)
        torch.save(state, folder / "actor.pt")
        _rehash(folder, "actor.pt")
    elif kind == "actor_nan_weights":
        state = torch.load(folder / "actor.pt", weights_only=True)
        state["action_net.bias"] = torch.full_like(state["action_net.bias"], float("nan"))
        torch.save(state, folder / "actor.pt")
        _rehash(folder, "actor.pt")
    elif kind == "actor_a_tensor":
        torch.save(torch.zeros(3), folder / "actor.pt")
        _rehash(folder, "actor.pt")
    elif kind == "norm_garbage":
        (folder / "obs_norm.json").write_text("garbage")
        _rehash(folder, "obs_norm.json")
    elif kind == "norm_wrong_size":
        norm = json.loads((folder / "obs_norm.json").read_text())
        norm["mean"], norm["var"] = norm["mean"][:5], norm["var"][:5]
        (folder / "obs_norm.json").write_text(json.dumps(norm))
        _rehash(folder, "obs_norm.json")
    elif kind == "norm_beyond_float32":
        norm = json.loads((folder / "obs_norm.json").read_text())
        norm["mean"][0], norm["var"][0] = 1e300, 1e308
        (folder / "obs_norm.json").write_text(json.dumps(norm))
        _rehash(folder, "obs_norm.json")
    elif kind == "norm_negative_var":
        norm = json.loads((folder / "obs_norm.json").read_text())
        norm["var"][0] = -1.0
        (folder / "obs_norm.json").write_text(json.dumps(norm))
        _rehash(folder, "obs_norm.json")
    else:
        raise AssertionError(kind)


# id -> (file named in the message, what it says, failure class)
DAMAGED = {
    "manifest_size_inf": ("manifest.json", "whole number", "traceback"),
    "manifest_size_true": ("manifest.json", "whole number", "silent_wrong"),
    "manifest_size_huge": ("manifest.json", "1..65536", "crash"),
    "manifest_bound_nan": ("manifest.json", "finite", "silent_wrong"),
    "manifest_bounds_inverted": ("manifest.json", "low bound", "silent_wrong"),
    "manifest_layers": ("manifest.json", "layers", "crash"),
    "manifest_activation": ("manifest.json", "activation", "traceback"),
    "manifest_not_json": ("manifest.json", "unreadable", "traceback"),
    "manifest_a_list": ("manifest.json", "format", "traceback"),
    "manifest_deep": ("manifest.json", "unreadable", "crash"),
    "manifest_binary": ("manifest.json", "unreadable", "traceback"),
    "manifest_missing": ("policy", "no manifest.json", "traceback"),
    "actor_truncated": ("actor.pt", "not a plain tensor", "traceback"),
    "actor_changed": ("actor.pt", "sha256", "silent_wrong"),
    "actor_missing": ("actor.pt", "missing", "traceback"),
    "actor_wrong_shapes": ("actor.pt", "do not fit", "traceback"),
    "actor_nan_weights": ("actor.pt", "NaN", "silent_wrong"),
    "actor_a_tensor": ("actor.pt", "do not fit", "traceback"),
    "norm_garbage": ("obs_norm.json", "unreadable", "traceback"),
    "norm_wrong_size": ("obs_norm.json", "observations", "silent_wrong"),
    "norm_negative_var": ("obs_norm.json", "var", "silent_wrong"),
    # export wrote an ONNX graph whose every action was NaN, and left it on disk
    "norm_beyond_float32": ("obs_norm.json", "float32", "silent_wrong"),
}


@pytest.mark.parametrize("case", cases(DAMAGED))
@pytest.mark.parametrize("command", ["validate", "export"])
def test_damaged_bundles_exit_2_naming_the_file(case, command, bundle, tmp_path, capsys):
    """A broken file is bad input (exit 2), not validate's transfer failure (exit 1) with a
    traceback."""
    _damage(case, bundle)
    name, says, _cls = DAMAGED[case]
    before = tree(tmp_path)
    argv = _validate(bundle) if command == "validate" else ["export", bundle, "--onnx",
                                                           tmp_path / "out.onnx"]
    assert_error(cli(main, argv, capsys), name, says)
    assert tree(tmp_path) == before


ONNX_FILES = {
    "garbage": (b"\x08\x01garbage", "not an ONNX policy"),
    "empty": (b"", "not an ONNX policy"),
}


@pytest.mark.hostile("traceback")
@pytest.mark.parametrize("case", sorted(ONNX_FILES))
def test_damaged_onnx_exits_2(case, tmp_path, capsys):
    path = tmp_path / "p.onnx"
    path.write_bytes(ONNX_FILES[case][0])
    before = tree(tmp_path)
    assert_error(cli(main, _validate(path), capsys), "p.onnx", ONNX_FILES[case][1])
    assert tree(tmp_path) == before


@pytest.mark.hostile("traceback")
def test_onnx_without_our_metadata_exits_2(tmp_path, capsys):
    import warnings

    import torch

    path = tmp_path / "plain.onnx"
    with warnings.catch_warnings():  # torch calls its TorchScript exporter deprecated
        warnings.simplefilter("ignore")
        torch.onnx.export(torch.nn.Linear(36, 7), (torch.zeros(1, 36),), str(path),
                          dynamo=False)
    assert_error(cli(main, _validate(path), capsys), "plain.onnx", "not an ONNX policy")


@pytest.mark.hostile("traceback")
@pytest.mark.parametrize("source", ["bundle", "onnx"])
def test_a_policy_for_another_env_exits_2_before_any_episode(source, bundle, capsys):
    policy = bundle / "policy.onnx" if source == "onnx" else bundle
    outcome = cli(main, ["validate", policy, "--env", "Pick", "--episodes", "1",
                         "--no-progress"], capsys)
    assert_error(outcome, "does not fit", "observation")


def _panda_copy(tmp_path, forearm: str = "0.384") -> Path:
    """pybullet_data's Panda saved as `panda.urdf`, with the forearm (joint 5's offset from
    joint 4, 0.384 m) as given."""
    return pybullet_data_copy(tmp_path / f"panda_{forearm}", "franka_panda/panda.urdf",
                              replace=('xyz="-0.0825 0.384 0"', f'xyz="-0.0825 {forearm} 0"'))


@pytest.mark.hostile("silent_wrong")
def test_a_policy_refuses_another_arm_saved_under_its_robots_name(bundle, tmp_path, capsys):
    """A model file is known by its name: a Panda with a 5 cm longer forearm saved as
    panda.urdf has the bundled policy's robot name and joints. Its end-effector Jacobian at the
    policy's home is not the one in the manifest, so the policy is refused before any episode;
    the unchanged copy, whose home is derived from the file, runs."""
    longer = _panda_copy(tmp_path, "0.434")
    outcome = cli(main, _validate(bundle, "--robot", str(longer)), capsys)
    assert_error(outcome, "does not fit", "Jacobian", "robot panda")
    assert_ok(cli(main, _validate(bundle, "--robot", str(_panda_copy(tmp_path))), capsys))


def test_the_same_arm_under_another_file_name_runs_and_another_arm_is_named(bundle, tmp_path,
                                                                          capsys):
    """urdf-fix renames a file (xarm7.urdf becomes UF_ROBOT.urdf), and a model's robot name is
    its stem: a policy was refused on its own arm for the name alone. The recorded kinematics
    decide now; another arm is still refused, named with both names."""
    import pybullet_data

    renamed = pybullet_data_copy(tmp_path / "renamed", "franka_panda/panda.urdf", "my_panda.urdf")
    report = tmp_path / "v.json"
    assert_ok(cli(main, _validate(bundle, "--robot", str(renamed), "--json", report), capsys))
    # the report names the arm and the policy by absolute paths (it named neither arm nor cwd)
    recorded = json.loads(report.read_text())
    assert recorded["robot"] == str(renamed) and recorded["policy"] == str(bundle)
    iiwa = f"{pybullet_data.getDataPath()}/kuka_iiwa/model.urdf"
    assert_error(cli(main, _validate(bundle, "--robot", iiwa), capsys),
                 "robot iiwa (policy: panda): joints")


@pytest.mark.hostile("silent_wrong")
def test_the_bundled_robots_own_file_gets_the_bundled_spec():
    """pybullet_data's panda.urdf is the bundled Panda: it got a home and a goal region derived
    from the file (home joint 7 at 2.0 rad, goal centre (0.05, 0.13, 0.51)), so the bundled
    Reach policy succeeded in 10% of its episodes there and in 100% under the name."""
    import pybullet_data

    from physics_bridge.robots import robot_spec

    by_path = robot_spec(Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf")
    by_name = robot_spec("panda")
    assert by_path.home == by_name.home
    assert (by_path.goal_centre, by_path.goal_half_extent) == \
        (by_name.goal_centre, by_name.goal_half_extent)


@pytest.mark.hostile("silent_wrong")
def test_a_copy_of_the_arm_with_its_own_home_is_run_with_a_warning(tmp_path, capsys, caplog):
    """A copy of the Panda fits the policy's kinematics but starts from the home derived from
    its file: the episodes run, but only after a warning naming the joint whose home differs."""
    copy = pybullet_data_copy(tmp_path / "copy", "franka_panda/panda.urdf")
    outcome = cli(main, ["validate", "reach_mujoco", "--env", "Reach", "--robot", copy,
                         "--backends", "mujoco", "--episodes", "2", "--no-progress"], capsys)
    assert_ok(outcome)
    warned = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert any("home pose differs from the policy's" in m and "panda_joint" in m
               and "another task" in m for m in warned), warned
    caplog.clear()
    # the bundled name starts where the policy was trained: no warning
    assert_ok(cli(main, ["validate", "reach_mujoco", "--env", "Reach", "--robot", "panda",
                         "--backends", "mujoco", "--episodes", "2", "--no-progress"], capsys))
    assert not [r for r in caplog.records if "home pose" in r.getMessage()]


@pytest.mark.hostile("silent_wrong")
def test_an_exported_onnx_alone_refuses_another_arm_of_the_same_sizes(bundle, tmp_path, capsys):
    """An .onnx away from its bundle was checked by its sizes alone: a UR10 saved under the
    UR5's name ran a UR5 policy. The export now carries the arm's record in its metadata."""
    import onnx

    bare = tmp_path / "alone" / "reach.onnx"
    assert_ok(cli(main, ["export", bundle, "--onnx", bare, "--n-check", "5"], capsys))
    longer = _panda_copy(tmp_path, "0.434")
    assert_error(cli(main, _validate(bare, "--robot", str(longer)), capsys),
                 "reach.onnx", "does not fit", "Jacobian")
    assert_ok(cli(main, _validate(bare, "--robot", str(_panda_copy(tmp_path))), capsys))
    model = onnx.load(str(bare))
    entry = next(e for e in model.metadata_props if e.key == "robot_kinematics")
    entry.value = json.dumps({"joints": "panda_joint1"})
    onnx.save(model, str(bare))
    assert_error(cli(main, _validate(bare), capsys), "reach.onnx", "not an ONNX policy")


@pytest.mark.hostile("silent_wrong")
def test_robot_kinematics_in_a_manifest_are_checked_when_read(bundle, capsys):
    manifest = json.loads((bundle / "manifest.json").read_text())
    manifest["robot_kinematics"]["ee_jacobian_at_home"][0][0] = float("nan")
    (bundle / "manifest.json").write_text(json.dumps(manifest))
    assert_error(cli(main, _validate(bundle), capsys), "manifest.json", "robot_kinematics")


@pytest.mark.hostile("traceback")
@pytest.mark.parametrize("argv,names", [
    (["--episodes", "0"], ["--episodes"]),
    (["--episodes", "-3"], ["--episodes"]),
    (["--seed", "-1"], ["--seed"]),
    (["--divergence-episodes", "-1"], ["--divergence-episodes"]),
    (["--backends", "gazebo"], ["--backends", "gazebo"]),
    (["--backends", "mujoco,mujoco"], ["twice"]),
    (["--perturb", "mujoco:gravity_x2"], ["gravity_x2", "damping_x10"]),
    (["--perturb", "nowhere"], ["--perturb"]),
], ids=["episodes_zero", "episodes_negative", "seed_negative", "divergence_negative",
        "backend_unknown", "backend_twice", "perturbation_unknown", "perturbation_malformed"])
def test_bad_validate_options_exit_2(argv, names, bundle, tmp_path, capsys):
    before = tree(tmp_path)
    outcome = cli(main, ["validate", bundle, "--env", "Reach", "--no-progress", *argv], capsys)
    assert_error(outcome, *names)
    assert tree(tmp_path) == before


@pytest.mark.hostile("traceback")
@pytest.mark.parametrize("what,names", [("env", ["Fly"]), ("path", ["nope", "not found"]),
                                        ("text", ["notes.txt", "not a policy"])])
def test_bad_policy_arguments_exit_2(what, names, tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("hello")
    policy = {"env": SOURCE, "path": tmp_path / "nope" / "p", "text": tmp_path / "notes.txt"}
    outcome = cli(main, ["validate", policy[what], "--env", "Fly" if what == "env" else "Reach",
                         "--episodes", "1", "--no-progress"], capsys)
    assert_error(outcome, *names)


@pytest.mark.hostile("traceback")
@pytest.mark.parametrize("obs,says", [(np.zeros(10), "size 36"), (np.full(36, np.nan), "NaN"),
                                      (["a"] * 36, "not numeric"), (np.zeros((2, 3, 36)), "36")],
                         ids=["wrong_size", "nan", "strings", "three_dims"])
def test_policy_act_refuses_what_it_cannot_read(obs, says):
    """The size check never ran for a single observation: the reshape failed first."""
    from training.policy import load_policy

    with pytest.raises(pb.InvalidArgument, match=says):
        load_policy(SOURCE).act(obs)


# ----- outputs that would destroy a policy ---------------------------------------------------
def _never(*args, **kwargs):
    raise AssertionError("the work started although an output path was bad")


@pytest.mark.hostile("data_loss")
@pytest.mark.parametrize("target", ["manifest", "actor_hardlink", "actor_symlink", "folder",
                                    "same_as_plot", "under_a_file", "unwritable"])
def test_validate_outputs_are_checked_before_any_episode(target, bundle, tmp_path, capsys,
                                                         monkeypatch):
    """`--json <the bundle's manifest>` overwrote it; `--json <folder>` failed after the work."""
    import training.validate

    monkeypatch.setattr(training.validate, "validate", _never)
    if target == "actor_hardlink":
        os.link(bundle / "actor.pt", tmp_path / "v.json")
    elif target == "actor_symlink":
        (tmp_path / "v.json").symlink_to(bundle / "actor.pt")
    json_path, extra, says = {
        "manifest": (bundle / "manifest.json", [], "is an input"),
        "actor_hardlink": (tmp_path / "v.json", [], "is an input"),
        "actor_symlink": (tmp_path / "v.json", [], "is an input"),
        "folder": (tmp_path, [], "is a folder"),
        "same_as_plot": (tmp_path / "v.json", ["--plot", tmp_path / "v.json"], "same file"),
        "under_a_file": (bundle / "actor.pt" / "v.json", [], "is a file, not a folder"),
        "unwritable": (tmp_path / "locked" / "v.json", [], "no permission"),
    }[target]
    if target == "unwritable":
        with unwritable(tmp_path / "locked"):
            before = tree(tmp_path)
            assert_error(cli(main, _validate(bundle, "--json", json_path, *extra), capsys),
                         says)
            assert tree(tmp_path) == before
        return
    before = tree(tmp_path)
    assert_error(cli(main, _validate(bundle, "--json", json_path, *extra), capsys), says)
    assert tree(tmp_path) == before


@pytest.mark.hostile("data_loss")
def test_robustness_output_is_checked_before_any_episode(bundle, tmp_path, capsys, monkeypatch):
    import training.robustness

    monkeypatch.setattr(training.robustness, "robustness", _never)
    before = tree(tmp_path)
    outcome = cli(main, ["robustness", bundle, "--env", "Reach", "--json",
                         bundle / "obs_norm.json"], capsys)
    assert_error(outcome, "obs_norm.json", "is an input")
    assert tree(tmp_path) == before


@pytest.mark.hostile("data_loss")
@pytest.mark.parametrize("target", ["actor_as_onnx_symlink", "folder", "other_bundle",
                                    "n_check_zero", "not_onnx"])
def test_export_never_writes_over_a_policy(target, bundle, tmp_path, capsys):
    """`export pol/policy.zip --onnx pol/policy.zip` replaced the trained policy and said ok."""
    other = tmp_path / "other"
    shutil.copytree(SOURCE, other)
    if target == "actor_as_onnx_symlink":
        (tmp_path / "a.onnx").symlink_to(bundle / "actor.pt")
    argv, says = {
        "actor_as_onnx_symlink": (["--onnx", tmp_path / "a.onnx"], "is an input"),
        "folder": (["--onnx", tmp_path], "end in .onnx"),
        "other_bundle": (["--onnx", other / "policy.onnx"], "another policy bundle"),
        "n_check_zero": (["--n-check", "0"], "--n-check"),
        "not_onnx": (["--onnx", bundle / "manifest.json"], ".onnx"),
    }[target]
    before = tree(tmp_path)
    assert_error(cli(main, ["export", bundle, *argv], capsys), says)
    assert tree(tmp_path) == before


@pytest.mark.hostile("data_loss")
def test_export_into_its_bundle_keeps_the_bundle_consistent(bundle, tmp_path, capsys):
    before = tree(bundle)
    assert_ok(cli(main, ["export", bundle, "--n-check", "5"], capsys))
    after = tree(bundle)
    assert {k for k in after if after[k] != before[k]} == {"policy.onnx", "manifest.json"}
    from training.policy import load_policy
    load_policy(bundle)  # its manifest vouches for the new policy.onnx


# ----- train ---------------------------------------------------------------------------------
def _train(out, *extra):
    return ["train", "Reach", "--backend", "mujoco", "--steps", "64", "--n-envs", "1",
            "--vec", "dummy", "--no-progress", "--out", out, *extra]


@pytest.mark.hostile("traceback")
@pytest.mark.parametrize("argv,names", [
    (["--lr", "nan"], ["--lr", "nan"]), (["--lr", "0"], ["--lr"]), (["--lr", "-1"], ["--lr"]),
    (["--lr", "inf"], ["--lr"]), (["--seed", "-1"], ["--seed"]),
    (["--seed", str(2**40)], ["--seed"]), (["--randomize", "{bad json"], ["--randomize"]),
    (["--randomize", '{"latency_steps": "many"}'], ["latency_steps"]),
    (["--randomize", '{"friction_scale": 3}'], ["friction_scale"]),
    (["--randomize", '{"obs_noise_std": "loud"}'], ["obs_noise_std"]),
    (["--randomize", '{"gravity": 1}'], ["gravity", "latency_steps"]),
    # accepted in silence before: truncated to (0, 1), 18 s of queue per 1024 steps, clipped noise
    (["--randomize", '{"latency_steps": [0.5, 1.9]}'], ["latency_steps", "whole numbers"]),
    (["--randomize", '{"latency_steps": [0, 100000000]}'], ["latency_steps", "<= 100"]),
    (["--randomize", '{"obs_noise_std": 1e308}'], ["obs_noise_std", "[0, 1]"]),
    # trained, then refused by validate and export; or 80 GB asked of torch (exit 3)
    (["--ppo", '{"net_arch": [0, 0]}'], ["--ppo", "net_arch", "1..4096"]),
    (["--ppo", '{"net_arch": [5000]}'], ["--ppo", "net_arch", "1..4096"]),
    (["--ppo", '{"net_arch": [100000, 100000]}'], ["--ppo", "net_arch", "1..4096"]),
    (["--ppo", '{"net_arch": 64}'], ["--ppo", "net_arch"]),
], ids=["lr_nan", "lr_zero", "lr_negative", "lr_inf", "seed_negative", "seed_too_large",
        "randomize_not_json", "randomize_bad_field", "randomize_not_a_range",
        "randomize_noise_string", "randomize_unknown_field", "randomize_latency_fraction",
        "randomize_latency_huge", "randomize_noise_huge", "net_arch_zero", "net_arch_wide",
        "net_arch_huge", "net_arch_not_a_list"])
def test_bad_train_options_exit_2_and_write_nothing(argv, names, tmp_path, capsys):
    """`train --lr nan` gave a torch traceback; `--lr 0` was silently ignored."""
    before = tree(tmp_path)
    assert_error(cli(main, _train(tmp_path / "run", *argv), capsys), *names)
    assert tree(tmp_path) == before


@pytest.mark.hostile("data_loss")
@pytest.mark.parametrize("target", ["policy", "foreign", "file"])
def test_train_never_replaces_what_is_there(target, bundle, tmp_path, capsys):
    if target == "foreign":
        (tmp_path / "mine").mkdir()
        (tmp_path / "mine" / "data.csv").write_text("1,2,3\n")
    out, says = {"policy": (bundle, "already holds a trained policy"),
                 "foreign": (tmp_path / "mine", "--force"),
                 "file": (bundle / "manifest.json", "is a file")}[target]
    before = tree(tmp_path)
    assert_error(cli(main, _train(out), capsys), says)
    assert tree(tmp_path) == before


@pytest.mark.hostile("traceback")
@pytest.mark.parametrize("sizes", ["0,0", "0", "5000", "100000,100000", "64,x"],
                         ids=["zeros", "zero", "wide", "huge", "not_a_number"])
def test_imitate_refuses_network_sizes_validate_refuses(sizes, tmp_path, capsys):
    """`--net-arch 0,0` trained and wrote a bundle that validate and export refused; 100000,100000
    ran out of memory (exit 3). The bundle loader's rule applies before any episode."""
    before = tree(tmp_path)
    outcome = cli(main, ["imitate", "Reach", "--backend", "mujoco", "--episodes", "1",
                         "--rounds", "0", "--epochs", "1", "--no-progress", "--net-arch", sizes,
                         "--out", tmp_path / "run"], capsys)
    assert_error(outcome, "--net-arch", "128,128")
    assert tree(tmp_path) == before


@pytest.mark.hostile("traceback")
@pytest.mark.parametrize("argv,names", [
    (["--rounds", "-1"], ["--rounds", ">= 0"]), (["--noise", "nan"], ["--noise", "[0, 2)"]),
    (["--beta", "2"], ["--beta", "[0, 1]"]), (["--goal-weight", "-1"], ["--goal-weight", "> 0"]),
], ids=["rounds_negative", "noise_nan", "beta_above_one", "goal_weight_negative"])
def test_bad_imitate_options_exit_2_naming_the_flag(argv, names, tmp_path, capsys):
    """The error printed the whole ImitationConfig repr and called --rounds, where 0 is
    accepted, a size that "must be positive"."""
    before = tree(tmp_path)
    outcome = cli(main, ["imitate", "Reach", "--backend", "mujoco", "--no-progress", "--out",
                         tmp_path / "run", *argv], capsys)
    assert_error(outcome, *names)
    assert "ImitationConfig(" not in outcome.err + outcome.out
    assert tree(tmp_path) == before


@pytest.mark.hostile("data_loss")
def test_imitate_never_writes_into_a_foreign_folder(tmp_path, capsys):
    """imitate --out <a folder of someone's files> wrote its manifest.json and actor.pt among
    them, over an actor.pt of the same name."""
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "actor.pt").write_bytes(b"someone's weights")
    before = tree(tmp_path)
    assert_error(cli(main, ["imitate", "Reach", "--backend", "mujoco", "--no-progress",
                            "--out", mine], capsys), "--force")
    assert tree(tmp_path) == before


@pytest.mark.hostile("data_loss")
def test_forced_retraining_removes_the_old_runs_files_and_nothing_else(tmp_path, capsys):
    """train --out <a policy> --force left the old policy.onnx beside the new policy."""
    run = tmp_path / "run"
    assert_ok(cli(main, _train(run), capsys))
    assert_ok(cli(main, ["export", run, "--n-check", "5"], capsys))
    (run / "NOTES.txt").write_text("why this run\n")
    old_tb = sorted(p.name for p in (run / "tb").iterdir())
    assert_ok(cli(main, _train(run, "--force", "--seed", "1"), capsys))
    assert (run / "NOTES.txt").read_text() == "why this run\n"
    assert not (run / "policy.onnx").exists()
    assert sorted(p.name for p in (run / "tb").iterdir()) != old_tb
    from training.policy import load_policy
    load_policy(run)


@pytest.mark.hostile("data_loss")
def test_convert_never_writes_over_files_of_the_same_name(tmp_path, capsys):
    folder = tmp_path / "sb3"
    folder.mkdir()
    (folder / "policy.zip").write_bytes(b"not read")
    (folder / "actor.pt").write_bytes(b"someone's weights")
    before = tree(tmp_path)
    assert_error(cli(main, ["convert-policy", folder], capsys), "actor.pt")
    assert tree(tmp_path) == before


def _sb3_run(folder: Path) -> Path:
    """An SB3 run folder as SB3 alone writes it (policy.zip, vecnormalize.pkl, no train.json),
    of an untrained PPO on MuJoCo Reach."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from training import make_env

    venv = VecNormalize(DummyVecEnv([lambda: make_env("Reach", "mujoco")]))
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, device="cpu",
                policy_kwargs={"net_arch": [16]})
    folder.mkdir()
    model.save(folder / "policy.zip")
    venv.save(str(folder / "vecnormalize.pkl"))
    venv.close()
    return folder


@pytest.mark.hostile("silent_wrong")
def test_a_converted_sb3_run_is_a_bundle_the_commands_run(tmp_path, capsys):
    """convert-policy recorded env "unknown" and robot "panda" (whatever the run was) and no
    kinematics: exit 0, and then every command refused the bundle. Without train.json it now
    asks for --env; with it, validate runs the bundle."""
    run = _sb3_run(tmp_path / "sb3")
    assert_error(cli(main, ["convert-policy", run, "--out", tmp_path / "a"], capsys),
                 "records no env", "--env")
    assert not (tmp_path / "a").exists()
    assert_error(cli(main, ["convert-policy", run, "--out", tmp_path / "b", "--env", "Pick"],
                     capsys), "observations", "--env, --robot")
    out = tmp_path / "c"
    assert_ok(cli(main, ["convert-policy", run, "--out", out, "--env", "Reach"], capsys))
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["env"] == "physics_bridge/Reach-v0" and manifest["robot"] == "panda"
    assert len(manifest["robot_kinematics"]["joints"]) == 9
    outcome = cli(main, ["validate", out, "--env", "Reach", "--episodes", "2",
                         "--backends", "mujoco"], capsys)
    assert outcome.rc in (0, 1), outcome.err
