"""Training-area pieces that need neither torch nor an engine: names, statistics, CLI wiring."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from physics_bridge.errors import InvalidArgument
from training import env_id
from training.validate import (
    TRANSFER_GAP,
    EngineReport,
    Episode,
    compare,
    paired_bootstrap_gap,
    wilson_interval,
)


def test_env_names_resolve_to_full_ids():
    assert env_id("Reach") == "physics_bridge/Reach-v0"
    assert env_id("reachavoid") == "physics_bridge/ReachAvoid-v0"
    assert env_id("physics_bridge/Pick-v0") == "physics_bridge/Pick-v0"
    with pytest.raises(InvalidArgument, match="Reach, Pick, ReachAvoid"):
        env_id("Reech")


def test_wilson_interval_matches_reference_values():
    # reference: statsmodels proportion_confint(method="wilson")
    lo, hi = wilson_interval(45, 50)
    assert lo == pytest.approx(0.78640, abs=1e-4) and hi == pytest.approx(0.95653, abs=1e-4)
    lo, hi = wilson_interval(50, 50)
    assert hi == pytest.approx(1.0) and lo == pytest.approx(0.92865, abs=1e-4)
    assert wilson_interval(0, 20)[0] == 0.0


def test_paired_bootstrap_sees_a_real_gap_and_not_a_tie():
    a = np.ones(40)
    b = np.r_[np.ones(20), np.zeros(20)]
    gap, lo, hi = paired_bootstrap_gap(a, b)
    assert gap == pytest.approx(0.5) and lo > TRANSFER_GAP and hi <= 0.75
    gap, lo, hi = paired_bootstrap_gap(b, b)
    assert gap == lo == hi == 0.0


def _report(backend, successes):
    return EngineReport(backend, [Episode(i, bool(s), -1.0, 10, np.zeros((10, 7)))
                                  for i, s in enumerate(successes)])


def test_transfer_failure_needs_the_interval_beyond_10_points():
    same = compare([_report("a", [1] * 30), _report("b", [1] * 29 + [0])])[0]
    assert not same["transfer_failure"] and not same["transfer_warning"]
    far = compare([_report("a", [1] * 30), _report("b", [1] * 10 + [0] * 20)])[0]
    assert far["transfer_failure"]
    # 12 points apart on 25 episodes: beyond 10 points, but the interval includes 0
    near = compare([_report("a", [1] * 25), _report("b", [1] * 22 + [0] * 3)])[0]
    assert not near["transfer_failure"] and near["transfer_warning"]


def test_importing_the_training_package_does_not_import_torch():
    code = ("import sys, training, training.cli, "
            "training.validate, training.policy; "
            "print('torch' in sys.modules, 'stable_baselines3' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


def test_cli_bad_input_exits_2_without_traceback(tmp_path):
    from commands.cli import main

    assert main(["validate", str(tmp_path / "missing.zip"), "--env", "Reach"]) == 2
    assert main(["validate", str(tmp_path), "--env", "Reach", "--backends", "bullet"]) == 2
