"""`physics-bridge check`: the agreement battery from the command line."""

from __future__ import annotations

import json

from commands.cli import main
from tests.conftest import need_two_backends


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
