"""The diagnosis on arms that the sim-to-real benchmark never draws: robot descriptions as
example-robot-data ships them (UR5, SO-101), simulated by the independent plant. Nothing in
the method is tuned to these arms, so a miss here is a method that only knows its own three
(panda, iiwa, xarm6)."""

from __future__ import annotations

import pytest

from sim2real.diagnose import diagnose
from sim2real.mjplant import Planted, PlantSettings, run_plant
from tests.corpus import ARMS

SETTINGS = PlantSettings(duration=10.0)   # encoder noise 2e-5 rad, a 4-decimal CSV
SEED = 11
# (arm, the elbow joint the effects are planted on, a viscous friction [N·m·s/rad] of the
# size that arm's drives would show): a 5 kg-payload industrial arm and a hobby servo arm
CASES = {"ur5": ("elbow_joint", 2.0), "so101": ("elbow_flex", 0.02)}


def _arm(name):
    arm = next(a for a in ARMS if a.name == name)
    if arm.missing():
        pytest.skip(arm.missing())
    return arm.path


def _diagnose(tmp_path, name, planted):
    model = _arm(name)
    log = tmp_path / f"{name}.csv"
    run_plant(model, planted, SETTINGS, seed=SEED, out=log)
    return diagnose(model, log)


@pytest.mark.parametrize("name", sorted(CASES))
def test_a_clean_log_of_an_arm_the_benchmark_never_draws_gives_no_finding(tmp_path, name):
    d = _diagnose(tmp_path, name, [])
    assert d.findings == [] and not d.misfit


@pytest.mark.parametrize("name", sorted(CASES))
def test_a_friction_on_the_elbow_of_an_unseen_arm_is_named_located_and_fitted(tmp_path, name):
    joint, viscous = CASES[name]
    d = _diagnose(tmp_path, name, [Planted("joint_friction", joint, params={
        "phi1": 0.0, "phi2": 0.0, "phi3": 0.0, "viscous": viscous})])
    assert [(f["effect"], f["joint"]) for f in d.findings] == [("joint_friction", joint)]
    assert d.findings[0]["params"]["viscous"] == pytest.approx(viscous, rel=0.1)
    assert d.findings[0]["reduction"] > 0.8   # of the held-out gap


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(CASES))
def test_an_encoder_offset_on_the_elbow_of_an_unseen_arm_is_named_and_fitted(tmp_path, name):
    joint, _ = CASES[name]
    d = _diagnose(tmp_path, name, [Planted("encoder_offset", joint, params={"offset": 0.02})])
    assert [(f["effect"], f["joint"]) for f in d.findings] == [("encoder_offset", joint)]
    assert d.findings[0]["params"]["offset"] == pytest.approx(0.02, rel=0.1)
