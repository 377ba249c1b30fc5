"""s2r-benchmark: the second plant shares no code with the diagnosis or the first plant, and a
small blind run of each plant scores as the README's full runs do (real engines)."""

import ast
from pathlib import Path

import numpy as np
import pytest

import sim2real.mjplant as mjplant
from commands.cli import main
from sim2real.benchmark import run_benchmark, wilson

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


def test_the_benchmark_command_refuses_an_unknown_arm(capsys):
    assert main(["s2r-benchmark", "--robots", "panda,ur5", "--cases", "1"]) == 2
    assert "unknown robot 'ur5'" in capsys.readouterr().err
