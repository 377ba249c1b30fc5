"""`physics-bridge demo` end to end, and its failure message naming the stage."""

from __future__ import annotations

import json

import pytest

from commands import demo
from commands.cli import main
from tests.conftest import need_two_backends


@pytest.mark.slow
def test_demo_runs_every_stage_and_writes_the_report(tmp_path):
    need_two_backends()
    pytest.importorskip("onnxruntime", reason="the bundled policy runs through the rl extra")
    assert main(["demo", "--out", str(tmp_path), "--episodes", "20"]) == 0
    results = json.loads((tmp_path / "demo.json").read_text())
    assert results["agreement"]["all_passed"] is True
    assert min(results["validation"]["success_rate"].values()) >= 0.9
    # seed 3 hides armature on panda_joint2; the diagnosis must name it and close the gap
    assert results["diagnosis"]["correct"] is True
    assert results["diagnosis"]["found"]["reduction"] >= 0.7
    for name in ("report.md", "agreement.png", "validation.png", "diagnosis.md",
                 "panda_fixed/panda.urdf", "panda_fixed/panda.xml", "proxy_log.csv"):
        assert (tmp_path / name).is_file(), name
    # --force checks these names before any stage runs, so they must be all the demo writes
    from physics_bridge.outputs import MANIFEST
    written = {p.name for p in tmp_path.iterdir()} - {"panda_fixed", MANIFEST}
    assert written == set(demo.demo_files())


def test_a_failing_stage_is_named_and_exits_2(tmp_path, monkeypatch, capsys):
    need_two_backends()
    monkeypatch.setattr(demo, "POLICY", tmp_path / "no_policy_here")
    assert main(["demo", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "demo stage 'validation' failed" in err and "Traceback" not in err
