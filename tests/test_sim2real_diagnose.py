"""Diagnosis on hardware-proxy logs (real MuJoCo engine): a clean log gives no finding, hidden
effects are named with their joint and parameters, and the CLI writes the JSON schema."""

import json

import pytest

from commands.cli import main
from sim2real.benchmark import robot_path, run_benchmark
from sim2real.diagnose import diagnose, diagnose_log
from sim2real.log_io import write_log
from sim2real.proxy import HiddenEffect, run_proxy

PANDA = robot_path("panda")
IIWA = robot_path("iiwa")


@pytest.fixture(scope="module")
def clean_panda_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("s2r") / "clean.csv"
    run_proxy(PANDA, [], duration=8.0, seed=3, out=path)
    return path


def test_clean_log_gives_empty_findings_and_small_gap(clean_panda_log):
    d = diagnose(PANDA, clean_panda_log)
    assert d.findings == []
    # encoder noise and 0.03 N·m torque noise only: the held-out residual stays below 0.05 N·m
    assert d.gap["total"] < 0.05
    assert any("lags" in w for w in d.warnings)  # the proxy's filtered dq is detected as late


@pytest.mark.parametrize("robot,effect,key,true,rtol", [
    (PANDA, HiddenEffect("joint_friction", "panda_joint6", params={"coulomb": 0.4, "viscous": 0.2}),
     "coulomb", 0.4, 0.25),
    (IIWA, HiddenEffect("payload_mass", params={"mass": 1.5, "com": [0.0, 0.02, 0.15]}),
     "mass", 1.5, 0.1),
    (PANDA, HiddenEffect("actuation_delay", params={"delay": 0.003}), "delay", 0.003, 0.34),
])
def test_hidden_effect_is_named_located_and_fitted(robot, effect, key, true, rtol):
    traj = run_proxy(robot, [effect], duration=8.0, seed=5)
    d = diagnose_log(robot, traj)
    assert d.findings, "the effect was not found"
    top = d.findings[0]
    assert top["effect"] == effect.name
    assert top["joint"] == effect.joint
    assert top["params"][key] == pytest.approx(true, rel=rtol)
    assert top["reduction"] >= 0.7
    assert top["gap_after"] < top["gap_before"]


def test_cli_writes_json_schema_and_report(clean_panda_log, tmp_path, capsys):
    traj = run_proxy(PANDA, [HiddenEffect("link_mass_error", link="panda_link3",
                                          params={"ratio": 1.3})], duration=8.0, seed=7)
    log = write_log(tmp_path / "mass.csv", traj)
    out, rep = tmp_path / "d.json", tmp_path / "r.md"
    assert main(["diagnose", PANDA, str(log), "--json", str(out), "--report", str(rep)]) == 0
    data = json.loads(out.read_text())
    assert set(data) >= {"gap", "where", "findings", "unexplained"}
    assert set(data["gap"]["per_joint"]) == set(traj.joint_names)
    f = data["findings"][0]
    assert (f["effect"], f["link"], f["joint"]) == ("link_mass_error", "panda_link3", "panda_joint3")
    assert f["params"]["ratio"] == pytest.approx(1.3, abs=0.05)
    assert 0.0 <= data["unexplained"] < 0.3
    assert all(w["phase"] for w in data["where"]) and abs(sum(w["share"] for w in data["where"])) <= 1.0001
    assert (tmp_path / "r_residual.png").stat().st_size > 10_000
    assert "link_mass_error" in rep.read_text()
    assert "link_mass_error at panda_link3" in capsys.readouterr().out


def test_cli_bad_log_exits_2_with_message(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("time,panda_joint1.q,wrist.tau\n" + "\n".join(f"{k/1000},0,0" for k in range(3000)))
    assert main(["diagnose", PANDA, str(bad)]) == 2
    err = capsys.readouterr().err
    assert "unknown joint 'wrist'" in err and "panda_joint1.tau" in err and "Traceback" not in err


@pytest.mark.slow
def test_small_blind_benchmark_meets_thresholds():
    s = run_benchmark(cases=10, seed=11, duration=8.0, null_fraction=0.2)
    assert s["effect_cases"] >= 6
    assert s["top1_accuracy"] >= 0.75, s["confusion"]
    if s["joint_accuracy"] is not None:
        assert s["joint_accuracy"] >= 0.75
    assert s["null_false_positives"] == 0
    assert s["mean_reduction_correct"] >= 0.6


def test_two_hidden_effects_are_both_reported():
    effects = [HiddenEffect("joint_friction", "panda_joint4", params={"coulomb": 1.5, "viscous": 0.6}),
               HiddenEffect("payload_mass", params={"mass": 1.2, "com": [0.0, 0.02, 0.15]})]
    d = diagnose_log(PANDA, run_proxy(PANDA, effects, duration=8.0, seed=4))
    named = {(f["effect"], f["joint"]) for f in d.findings}
    assert {("payload_mass", None), ("joint_friction", "panda_joint4")} <= named
    assert d.unexplained < 0.1


def test_pybullet_backend_names_friction_on_the_iiwa():
    effect = HiddenEffect("joint_friction", "lbr_iiwa_joint_2", params={"coulomb": 1.5, "viscous": 0.6})
    traj = run_proxy(IIWA, [effect], duration=8.0, seed=4, backend="pybullet")
    d = diagnose_log(IIWA, traj, backend="pybullet")
    top = d.findings[0]
    assert (top["effect"], top["joint"]) == ("joint_friction", "lbr_iiwa_joint_2")
    assert top["params"]["coulomb"] == pytest.approx(1.5, rel=0.2)
    assert top["reduction"] >= 0.7


def test_a_log_without_motion_is_rejected_as_not_exciting():
    traj = run_proxy(PANDA, [], duration=3.0, seed=1)
    traj.q[:] = traj.q[0]
    from sim2real.log_io import LogError
    with pytest.raises(LogError, match="not exciting enough"):
        diagnose_log(PANDA, traj)
