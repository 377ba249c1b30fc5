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
