"""The bundled policies: cross-engine success, each task's floor, ONNX parity, and a deliberate
mismatch caught."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

pytest.importorskip("torch", reason="the bundled policies need the rl extra (torch)")
pytest.importorskip("stable_baselines3", reason="the bundled policies need the rl extra (sb3)")

from training.bundle import bundled_policies, bundled_policy
from training.policy import load_policy
from training.robustness import perturbation
from training.validate import HELD_OUT_SEED, validate

from .conftest import need_two_backends

EPISODES = 40  # the first 40 of the 100 held-out seeds reported in training/policies/README.md
THRESHOLD = 0.90


@pytest.fixture(params=["reach_pybullet", "reach_mujoco"])
def bundled(request):
    return load_policy(bundled_policy(request.param))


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
    path = bundled_policy("reach_pybullet")
    r = validate(path, "Reach", ("pybullet", "mujoco"), episodes=30, seed=HELD_OUT_SEED,
                 wrappers={"mujoco": [perturbation("damping_x10")]}, divergence_episodes=3)
    assert r["transfer_failure"], r["differences"]
    gap = r["differences"][0]
    assert gap["success_gap_ci95"][0] > 0.10  # the whole interval is beyond 10 points
    assert r["open_loop"][0]["diverged_fraction"] > 0.5  # replayed actions drift > 1 cm


def test_commands_write_json_plot_and_onnx(tmp_path, capsys):
    from commands.cli import main

    path = bundled_policy("reach_pybullet")
    out_json, out_png = tmp_path / "v.json", tmp_path / "v.png"
    assert main(["validate", str(path), "--env", "Reach", "--episodes", "5", "--no-progress",
                 "--json", str(out_json), "--plot", str(out_png)]) == 0
    import json

    data = json.loads(out_json.read_text())
    assert set(data["success_rate"]) == {"pybullet", "mujoco"}
    assert out_png.stat().st_size > 10_000
    assert main(["robustness", str(path), "--env", "physics_bridge/Reach-v0", "--backend",
                 "mujoco", "--episodes", "2", "--no-progress"]) == 0
    table = capsys.readouterr().out
    assert "latency 2 steps" in table and "damping ±20%" in table
    assert main(["export", str(path), "--onnx", str(tmp_path / "p.onnx")]) == 0
    assert "max abs diff" in capsys.readouterr().out
    # a mismatch through the command line: exit 1 (findings), not 0
    assert main(["validate", str(path), "--env", "Reach", "--episodes", "20", "--no-progress",
                 "--divergence-episodes", "2", "--perturb", "mujoco:damping_x10"]) == 1


def _bundles() -> list[str]:
    return sorted(bundled_policies())


@pytest.mark.parametrize("name", _bundles())
def test_each_bundle_onnx_matches_its_torch_actor(name):
    pytest.importorskip("onnxruntime", reason="ONNX parity needs the rl extra (onnxruntime)")
    from training.export import PARITY_TOLERANCE, check_onnx

    r = check_onnx(bundled_policy(name), n_check=500, timing_steps=10)
    assert r is not None, f"{name} ships no policy.onnx"
    assert r["max_abs_diff"] <= PARITY_TOLERANCE, r


TASK_EPISODES = 20  # the first 20 of the 100 held-out seeds in training/policies/README.md


@dataclass(frozen=True)
class Floor:
    """What a task bundle must keep on TASK_EPISODES held-out seeds in each engine, nominal
    and (on half as many) with one step of action latency, and the largest share of episodes
    ending with its outcome flag (dropped, collided) set."""

    task: str
    success: float
    latency_success: float
    flag: str
    flag_ceiling: float


# by bundle-name prefix. Pick's floors are its targets. reach_avoid_mujoco: 87% with 2%
# collisions in both engines on the README's 100 seeds, 90% with 5% collisions on these 20 and
# 70% one step late on the first 10 (80% on the first 50); the bundle before it: 80% / 10% on
# these 20, 50% one step late. Its floors sit one episode under those measurements and guard
# against regressions
FLOORS = {"pick_": Floor("Pick", 0.80, 0.80, "dropped", 0.20),
          "reach_avoid_": Floor("ReachAvoid", 0.85, 0.60, "collided", 0.10)}


def _floor(name: str) -> Floor | None:
    return next((f for prefix, f in FLOORS.items() if name.startswith(prefix)), None)


@pytest.mark.slow
@pytest.mark.parametrize("name", [n for n in _bundles() if _floor(n)])
def test_bundled_task_policy_keeps_its_floor_in_both_engines_also_with_latency(name):
    need_two_backends()
    from training.robustness import TESTS, robustness

    floor = _floor(name)
    both = ("pybullet", "mujoco")
    r = validate(bundled_policy(name), floor.task, both, episodes=TASK_EPISODES,
                 seed=HELD_OUT_SEED, divergence_episodes=0)
    for b in both:
        assert r["success_rate"][b] >= floor.success, (b, r["per_backend"][b])
        assert r["per_backend"][b]["outcomes"][floor.flag]["rate"] <= floor.flag_ceiling, \
            (b, r["per_backend"][b])
    assert abs(r["success_rate"]["pybullet"] - r["success_rate"]["mujoco"]) <= 0.10
    latency = [t for t in TESTS if t.name == "latency 1 step"]
    late = robustness(bundled_policy(name), floor.task, both, episodes=TASK_EPISODES // 2,
                      tests=latency)
    for b in both:
        assert late["tests"][0][b]["success_rate"] >= floor.latency_success, \
            (b, late["tests"][0])


@pytest.mark.parametrize("name", ["reach_pybullet", "reach_mujoco"])
def test_latency_trained_reach_keeps_its_success_one_step_late(name):
    """Both Reach bundles were collected with 0-1 steps of action latency (the earlier PPO
    bundles were not, and fell to 48% and 86% one step late)."""
    need_two_backends()
    from training.robustness import TESTS, robustness

    latency = [t for t in TESTS if t.name == "latency 1 step"]
    r = robustness(bundled_policy(name), "Reach", ("pybullet", "mujoco"),
                   episodes=20, tests=latency)
    for b in ("pybullet", "mujoco"):
        assert r["tests"][0][b]["success_rate"] >= 0.90, (b, r["tests"][0])
