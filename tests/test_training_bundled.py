"""The bundled Reach policies: cross-engine success, and a deliberate mismatch caught."""

from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip("torch", reason="the bundled policies need the rl extra (torch)")
pytest.importorskip("stable_baselines3", reason="the bundled policies need the rl extra (sb3)")
pytest.importorskip("envs", reason="the envs package provides the tasks")

from physics_bridge.training.policy import load_policy
from physics_bridge.training.robustness import perturbation
from physics_bridge.training.validate import HELD_OUT_SEED, validate

from .conftest import need_two_backends

POLICIES = Path(__file__).resolve().parents[1] / "assets" / "policies"
EPISODES = 40  # the first 40 of the 100 held-out seeds reported in assets/policies/README.md
THRESHOLD = 0.90


@pytest.fixture(params=["reach_pybullet", "reach_mujoco"])
def bundled(request):
    path = POLICIES / request.param
    if not (path / "policy.zip").exists():
        pytest.skip(f"{path} is not bundled")
    return load_policy(path)


def test_bundled_reach_policy_succeeds_in_both_engines(bundled):
    need_two_backends()
    r = validate(bundled, "Reach", ("pybullet", "mujoco"), episodes=EPISODES, seed=HELD_OUT_SEED,
                 divergence_episodes=5)
    for b in ("pybullet", "mujoco"):
        assert r["success_rate"][b] >= THRESHOLD, (b, r["per_backend"][b])
    assert not r["transfer_failure"]
    # the same actions keep both end effectors within 1 cm for the whole replay
    assert r["open_loop"][0]["max_ee_gap_m"] < 0.01


def test_mismatched_engine_is_flagged_as_transfer_failure():
    need_two_backends()
    path = POLICIES / "reach_pybullet"
    if not (path / "policy.zip").exists():
        pytest.skip(f"{path} is not bundled")
    r = validate(path, "Reach", ("pybullet", "mujoco"), episodes=30, seed=HELD_OUT_SEED,
                 wrappers={"mujoco": [perturbation("damping_x10")]}, divergence_episodes=3)
    assert r["transfer_failure"], r["differences"]
    gap = r["differences"][0]
    assert gap["success_gap_ci95"][0] > 0.10  # the whole interval is beyond 10 points
    assert r["open_loop"][0]["diverged_fraction"] > 0.5  # replayed actions drift > 1 cm
