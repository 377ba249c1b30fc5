"""s2r-benchmark: the second plant shares no code with the diagnosis or the first plant, and a
small blind run of each plant scores as the README's full runs do (real engines)."""

import ast
from pathlib import Path

import numpy as np
import pytest

import sim2real.mjplant as mjplant
from commands.cli import main
from sim2real import case_rules, cases_mjplant
from sim2real.benchmark import robot_path, run_benchmark, wilson
from sim2real.mjplant import Planted, PlantSettings, run_plant

ALLOWED = {"numpy", "scipy", "mujoco", "__future__", "collections", "dataclasses", "logging",
           "pathlib", "re", "xml"}


def test_the_second_plant_imports_nothing_of_the_diagnosis_proxy_or_physics_bridge():
    for path in Path(mjplant.__file__).parent.glob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                roots = {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                if node.level:            # relative: only within mjplant itself
                    assert node.level == 1, f"{path.name} imports from outside mjplant"
                    continue
                roots = {node.module.split(".")[0]}
            else:
                continue
            assert roots <= ALLOWED, f"{path.name} imports {roots - ALLOWED}"


def test_wilson_intervals_bracket_the_rate():
    lo, hi = wilson(57, 60)
    assert lo < 57 / 60 < hi and 0.85 < lo < 0.90 and hi < 0.99
    assert wilson(0, 0) is None


@pytest.mark.slow
@pytest.mark.parametrize("plant", ["mjplant", "proxy"])
def test_a_small_blind_run_of_each_plant(plant):
    """8 cases on the Panda (2 null, 1 multi-effect, 5 single): every single effect named,
    null logs clean. Seed 5 is not among the seeds the method was tuned on (101, 102)."""
    s = run_benchmark(cases=8, seed=5, robots=("panda",), plant=plant, duration=8.0,
                      null_fraction=0.25, multi_fraction=0.125)
    assert (s["single_cases"], s["null_cases"], s["multi_cases"]) == (5, 2, 1)
    assert s["failed_cases"] == 0
    assert s["top1_accuracy"]["value"] >= 0.8, s["confusion"]
    assert s["null_clean_rate"]["value"] == 1.0
    assert s["mean_reduction_correct"]["value"] >= 0.6
    lo, hi = s["top1_accuracy"]["ci95"]
    assert lo <= s["top1_accuracy"]["value"] <= hi
    assert all(np.isfinite(r["runtime"]) for r in s["results"])


def test_a_case_whose_experiment_admits_no_fair_draw_gets_another_experiment():
    """An experiment on which no effect can be made fair (a weak excitation under heavy noise)
    is replaced, and the draws refused on it are counted; after EXPERIMENTS the case fails with
    the generator's own error instead of a sweep-wide crash of an unrelated type."""
    from sim2real.benchmark import _first_fair
    tried = []

    def make(k):
        tried.append(k)
        if k < 2:
            raise case_rules.NoFairCase(f"experiment {k}")
        return "case"
    assert _first_fair(make) == ("case", 2 * 4 * case_rules.REDRAWS)
    assert tried == [0, 1, 2]

    def never(k):
        raise case_rules.NoFairCase(f"experiment {k}")
    with pytest.raises(case_rules.NoFairCase, match=f"experiment {case_rules.EXPERIMENTS - 1}"):
        _first_fair(never)


def test_the_benchmark_command_refuses_an_unknown_arm(capsys):
    assert main(["s2r-benchmark", "--robots", "panda,ur5", "--cases", "1"]) == 2
    assert "unknown robot 'ur5'" in capsys.readouterr().err


@pytest.mark.hostile("traceback")
@pytest.mark.parametrize("argv,says", [
    (["--duration", "0"], "--duration must be a number of seconds >= 3"),
    (["--duration", "nan"], "--duration must be"),
    (["--duration", "1"], "--duration must be"),
    (["--robots", ","], "--robots names no robot"),
    (["--null-fraction", "nan"], "--null-fraction must be a share in [0, 1]"),
    (["--null-fraction", "2"], "--null-fraction must be a share"),
    (["--multi-fraction", "-1"], "--multi-fraction must be a share"),
    (["--null-fraction", "0.6", "--multi-fraction", "0.6"], "add up to 1.2"),
], ids=["duration_0", "duration_nan", "duration_1", "no_robot", "null_nan", "null_2",
        "multi_negative", "fractions_over_1"])
def test_the_benchmark_refuses_sizes_it_cannot_draw(argv, says, capsys):
    """--duration 0, -1 or nan, and --robots ',' ended in IndexError, ValueError and
    ZeroDivisionError (exit 3); --duration 1 drew experiments for 13 s before its NoFairCase;
    fractions of 2 or -1 ran."""
    assert main(["s2r-benchmark", "--plant", "proxy", "--cases", "1", *argv]) == 2
    err = capsys.readouterr().err
    assert says in err and "internal error" not in err


# ----- the case rules: a fair case is one whose effect can be seen (`case_rules`) ----------
PANDA = robot_path("panda")


def _twin(duration=5.0, seed=11):
    settings = PlantSettings(duration=duration)
    arm = cases_mjplant._Arm(PANDA, settings, seed)
    clean = run_plant(PANDA, (), settings, seed=seed)
    arm.clean_command = clean["tau"]
    return settings, arm, arm.gaps(clean)


def test_a_single_effect_is_detectable_only_at_three_times_its_clean_twins_floor():
    """The rule on the second plant's Panda: the clean twin's floor is of the issue's order
    (0.001-0.05 N·m per joint); a 0.2 ms delay stays below 3x it, a 5 ms delay reaches it."""
    settings, arm, floor = _twin()
    assert np.all((floor > 0.001) & (floor < 0.05)), floor
    ratio = {}
    for delay in (2e-4, 5e-3):
        log = run_plant(PANDA, [Planted("actuation_delay", params={"delay": delay})], settings,
                        seed=11)
        ratio[delay] = case_rules.detectability(arm.gaps(log), floor)
    assert ratio[2e-4] < case_rules.DETECTABLE_RATIO <= ratio[5e-3], ratio


def test_a_drawn_saturation_clips_the_peaks_of_the_command_only(tmp_path):
    """A saturation case is drawn at the clean command's peaks and kept only if its own command
    is clipped on 2-25% of the samples (not wound up over most of the log)."""
    case = cases_mjplant.run_case(np.random.default_rng(3), "panda", PANDA, 11, "single", 5.0,
                                  "torque_saturation", tmp_path / "sat.csv")
    (sat,) = case.planted
    assert sat.name == "torque_saturation" and case.detectability >= 3.0
    log = run_plant(PANDA, case.planted, case.settings, seed=11)
    j = log["joints"].index(sat.joint)
    assert 0.02 <= case_rules.clipped_fraction(log["tau"][:, j], sat.params["limit"]) <= 0.25


def test_a_plant_run_that_loses_a_joint_is_refused_by_its_own_check():
    """A reading 0.5 rad from its link (a rotor out of its gear) or a link 0.3 rad past its
    range is no log an arm writes: the plant names the joint; a run within them passes."""
    from sim2real.mjplant.model import build_arm
    from sim2real.mjplant.plant import _joint_lost
    arm = build_arm(PANDA)
    m, joints = arm.model, arm.joints
    link = np.zeros((100, len(joints)))
    assert _joint_lost(m, joints, link + 0.01, link) is None
    reading = link.copy()
    reading[50:, 2] += 0.5
    assert "lost panda_joint3: its reading moved 0.5 rad" in _joint_lost(m, joints, reading, link)
    lo, hi = m.jnt_range[m.joint("panda_joint4").id]
    far = link.copy()
    far[10, 3] = hi + 0.3
    assert "lost panda_joint4: its link left the range" in _joint_lost(m, joints, far, far)


@pytest.mark.slow
def test_a_case_whose_plant_lost_a_joint_is_drawn_again():
    """Case 55 of seed 1010 (since reported): its first backlash draw on the iiwa drove a rotor
    out of its gear (the reading of joint 5 reached -12.4 rad) and the case failed to run; the
    draw is now refused and the next one is diagnosed."""
    import dataclasses

    from sim2real.benchmark import benchmark_case
    from sim2real.diagnose import Settings
    r = benchmark_case({"case": 55, "plant": "mjplant", "robot": "iiwa", "kind": "single",
                        "effect": "backlash", "seed": 101003085, "duration": 10.0,
                        "backend": "mujoco", "settings": dataclasses.asdict(Settings())})
    assert r["kind"] == "single" and r["redraws"] >= 1 and not r.get("error")
    assert r["truth"][0][0] == "backlash"
