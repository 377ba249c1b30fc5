"""`diagnose --write-model`: the model with the findings added reproduces the reported gap, its
file holds what a model file can hold, and its drive profile the rest."""

import json
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from commands.cli import main
from physics_bridge.drive_profile import DriveProfile, profile_path
from sim2real.benchmark import robot_path
from sim2real.diagnose import diagnose
from sim2real.mjplant import Planted, PlantSettings, run_plant

PANDA = robot_path("panda")


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    """A second-plant log with friction on two joints, a payload, a delay and an encoder
    offset, diagnosed through the CLI with --write-model."""
    tmp = tmp_path_factory.mktemp("s2r_write")
    planted = [
        Planted("joint_friction", "panda_joint2", params={"phi1": 1.2, "phi2": 40.0,
                                                          "phi3": 0.01, "viscous": 0.4}),
        Planted("joint_friction", "panda_joint5", params={"phi1": 0.6, "phi2": 40.0,
                                                          "phi3": 0.0, "viscous": 0.1}),
        Planted("payload_mass", params={"mass": 1.2, "com": [0.0, 0.02, 0.1]}),
        Planted("actuation_delay", params={"delay": 0.003}),
        Planted("encoder_offset", "panda_joint4", params={"offset": 0.02}),
    ]
    log = tmp / "log.csv"
    run_plant(PANDA, planted, PlantSettings(duration=10.0), seed=41, out=log)
    out, js = tmp / "panda_calibrated.urdf", tmp / "d.json"
    assert main(["diagnose", PANDA, str(log), "--json", str(js), "--write-model",
                 str(out)]) == 1
    return log, out, json.loads(js.read_text())


def test_the_written_model_reproduces_the_reported_gap(calibrated):
    """The log replayed through the written model (file and profile, as the diagnosis reads
    any model) leaves the held-out gap the first diagnosis reported after its findings,
    within 10%, and nothing more to find."""
    log, out, first = calibrated
    assert {(f["effect"], f["joint"]) for f in first["findings"]} >= {
        ("joint_friction", "panda_joint2"), ("joint_friction", "panda_joint5"),
        ("payload_mass", None), ("actuation_delay", None), ("encoder_offset", "panda_joint4")}
    again = diagnose(out, log)
    assert again.gap["total"] == pytest.approx(first["gap"]["total_after"], rel=0.1)
    assert again.gap["total"] < 0.1 * first["gap"]["total"]
    assert again.findings == []


def test_the_model_file_holds_friction_and_payload_and_the_profile_the_rest(calibrated):
    _, out, first = calibrated
    by = {(f["effect"], f["joint"]): f["params"] for f in first["findings"]}
    root = ET.parse(out).getroot()
    joint2 = next(j for j in root.findall("joint") if j.get("name") == "panda_joint2")
    dyn = joint2.find("dynamics")
    assert float(dyn.get("friction")) == pytest.approx(by[("joint_friction", "panda_joint2")]
                                                       ["coulomb"], rel=1e-6)
    assert float(dyn.get("damping")) == pytest.approx(by[("joint_friction", "panda_joint2")]
                                                      ["viscous"], rel=1e-6)
    payload = next(lk for lk in root.findall("link") if lk.get("name") == "fitted_payload")
    assert float(payload.find("inertial/mass").get("value")) == pytest.approx(
        by[("payload_mass", None)]["mass"], rel=1e-6)
    profile = DriveProfile.load(profile_path(out))
    assert profile.delay == pytest.approx(by[("actuation_delay", None)]["delay"], rel=1e-6)
    assert profile.joint("panda_joint4").encoder_offset == pytest.approx(
        by[("encoder_offset", "panda_joint4")]["offset"], rel=1e-6)
    assert profile.joint("panda_joint1").encoder_offset == 0.0
    assert np.isinf(profile.joint("panda_joint4").torque_limit)


def test_an_unwritable_output_is_a_bad_argument(calibrated, tmp_path, capsys):
    log, _, _ = calibrated
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    assert main(["diagnose", PANDA, str(log), "--write-model", str(blocker / "x.urdf")]) == 2
    err = capsys.readouterr().err
    # checked before the log is read, by the output rules every command follows
    assert "--write-model" in err and "is a file, not a folder" in err
    assert "Traceback" not in err


def test_make_engine_steps_the_written_model_through_its_profile(calibrated):
    import physics_bridge as pb
    from physics_bridge.drive_profile import DrivenEngine
    _, out, first = calibrated
    by = {(f["effect"], f["joint"]): f["params"] for f in first["findings"]}
    engine = pb.make_engine("mujoco", out, dt=1e-3, ground=False)
    try:
        assert isinstance(engine, DrivenEngine)
        q = engine.reset(np.zeros(engine.n_joints)).q
        i = engine.joint_names.index("panda_joint4")
        assert q[i] == pytest.approx(by[("encoder_offset", "panda_joint4")]["offset"], rel=1e-6)
        assert engine.link_mass("fitted_payload") == pytest.approx(
            by[("payload_mass", None)]["mass"], rel=1e-6)
    finally:
        engine.close()
    bare = pb.make_engine("mujoco", out, dt=1e-3, ground=False, drive=None)
    assert not isinstance(bare, DrivenEngine)
    bare.close()
