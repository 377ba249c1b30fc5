"""`physics-bridge check`: the agreement battery from the command line."""

from __future__ import annotations

import json

from commands.cli import main
from tests.conftest import need_two_backends
from tests.hostile import pybullet_data_copy


def test_check_writes_json_and_passes_on_iiwa(tmp_path, capsys):
    need_two_backends()
    out = tmp_path / "check.json"
    assert main(["check", "iiwa", "--duration", "1", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    assert result["all_passed"] is True
    assert result["measured"]["gravity_rel"] <= 1e-6
    assert result["measured"]["pd_rms_rad"] <= 1e-3
    assert {row["link"] for row in result["links"]} >= {"lbr_iiwa_link_7"}
    assert "engines agree" in capsys.readouterr().out


def test_check_on_missing_file_exits_2_without_traceback(tmp_path, capsys):
    assert main(["check", str(tmp_path / "missing.urdf")]) == 2
    err = capsys.readouterr().err
    assert "missing.urdf" in err and "not found" in err
    assert "Traceback" not in err


def test_check_on_a_model_with_no_arm_exits_2_naming_its_joints(tmp_path, capsys):
    """pybullet_data's r2d2: wheels, a gripper and a head, no chain to an end effector. The
    home search used to index an empty Jacobian (IndexError, exit 3)."""
    import pybullet_data

    r2d2 = f"{pybullet_data.getDataPath()}/r2d2.urdf"
    assert main(["check", r2d2, "--duration", "1"]) == 2
    err = capsys.readouterr().err
    assert "r2d2.urdf" in err and "no arm found" in err and "head_swivel" in err
    assert "arm_joints" in err and "Traceback" not in err


def test_check_reads_the_drive_profile_beside_the_model(tmp_path, capsys):
    """A profile written by `diagnose --write-model` is read and named; the battery compares
    the engines without it (it acts alike in both)."""
    need_two_backends()
    model = pybullet_data_copy(tmp_path, "kuka_iiwa/model.urdf", "iiwa.urdf")
    profile = tmp_path / "iiwa.drive.json"
    profile.write_text(json.dumps({"version": 1, "delay": 0.004,
                                   "joints": {"lbr_iiwa_joint_2": {"encoder_offset": 0.01}}}))
    out = tmp_path / "check.json"
    assert main(["check", str(model), "--duration", "1", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    assert result["drive_profile"] == str(profile) and result["all_passed"] is True
    assert "drive profile" in capsys.readouterr().out


def test_check_refuses_a_drive_profile_for_another_model(tmp_path, capsys):
    """A profile naming a joint the model lacks would stop make_engine later; check says so
    now, naming the profile and the joint, before any engine runs, and changes no file."""
    model = pybullet_data_copy(tmp_path, "kuka_iiwa/model.urdf", "iiwa.urdf")
    profile = tmp_path / "iiwa.drive.json"
    profile.write_text(json.dumps({"version": 1, "joints": {"panda_joint2": {"encoder_offset": 0.01}}}))
    before = (model.read_bytes(), profile.read_bytes())
    assert main(["check", str(model), "--duration", "1"]) == 2
    err = capsys.readouterr().err
    assert "iiwa.drive.json" in err and "panda_joint2" in err and "lbr_iiwa_joint_1" in err
    assert "Traceback" not in err
    assert (model.read_bytes(), profile.read_bytes()) == before
    profile.write_text("{not json")
    assert main(["check", str(model), "--duration", "1"]) == 2
    err = capsys.readouterr().err
    assert "iiwa.drive.json" in err and "Traceback" not in err
