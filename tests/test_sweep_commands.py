"""Every sweep command gives the same JSON under every executor (apart from the fields that
record time). Runs are kept small: a few jobs, short episodes. The executor's bad input on
the command line: tests/test_sweep_bad_input.py."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from commands.cli import main
from physics_bridge.parallel import Executor

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = ROOT / "tests" / "fixtures" / "urdf"
try:
    import ray
except ModuleNotFoundError:  # the scale extra is not installed: serial and processes only
    ray = None

KINDS = ["serial", "processes", pytest.param("ray", marks=pytest.mark.skipif(
    ray is None, reason='Ray is not installed (pip install "physics-bridge[scale]")'))]


@pytest.fixture(scope="module")
def local_ray():
    """One local Ray cluster (2 CPUs) for the module: every command run joins it."""
    if ray is None:
        yield
        return
    from physics_bridge.ray_executor import RaySession

    if ray.is_initialized():
        pytest.skip("this process is already connected to Ray")
    with RaySession(Executor("ray", workers=2)):
        yield


def run(argv, capsys) -> tuple[int, str, str]:
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def _without(value, keys):
    """`value` without the fields that record time (at any depth)."""
    if isinstance(value, dict):
        return {k: _without(v, keys) for k, v in value.items() if k not in keys}
    if isinstance(value, list):
        return [_without(v, keys) for v in value]
    return value


def _each_executor(tmp_path, capsys, argv_for, json_of, time_fields=()):
    """Run the command under every executor; assert the JSON equal to serial's."""
    seen = {}
    for kind in ["serial", "processes"] + (["ray"] if ray is not None else []):
        code, _, err = run(argv_for(kind, tmp_path / kind), capsys)
        assert code in (0, 1), err
        seen[kind] = _without(json_of(tmp_path / kind), time_fields)
    for kind, value in seen.items():
        assert value == seen["serial"], f"{kind} differs from serial"
    return seen["serial"]


def test_robustness_is_the_same_under_every_executor(tmp_path, capsys, local_ray):
    def argv(kind, out):
        out.mkdir()
        return ["robustness", "reach_pybullet", "--env", "Reach", "--episodes", "3",
                "--episodes-per-job", "2", "--no-progress", "--executor", kind, "--workers",
                "2", "--json", str(out / "r.json")]

    result = _each_executor(tmp_path, capsys, argv,
                            lambda out: json.loads((out / "r.json").read_text()))
    assert len(result["tests"]) == 8 and result["episodes"] == 3  # 32 jobs in each run


def test_validate_is_the_same_under_every_executor(tmp_path, capsys, local_ray):
    def argv(kind, out):
        out.mkdir()
        return ["validate", "reach_pybullet", "--env", "Reach", "--episodes", "5",
                "--episodes-per-job", "2", "--divergence-episodes", "3", "--perturb",
                "mujoco:obs_noise_5mm", "--no-progress", "--executor", kind, "--workers", "2",
                "--json", str(out / "v.json")]

    # the ONNX check's per-step cost is a timing, the one field no run repeats
    result = _each_executor(tmp_path, capsys, argv,
                            lambda out: json.loads((out / "v.json").read_text()),
                            time_fields=("us_per_step",))
    assert result["open_loop"][0]["episodes"] == 3  # replays split over the first two jobs
    assert result["per_backend"]["mujoco"]["episodes"] == 5


def test_validate_split_into_jobs_gives_the_one_job_result():
    from training.validate import validate

    kw = dict(episodes=5, divergence_episodes=4)
    one = validate("reach_pybullet", "Reach", ["pybullet", "mujoco"], episodes_per_job=5, **kw)
    split = validate("reach_pybullet", "Reach", ["pybullet", "mujoco"], episodes_per_job=2, **kw)
    # bitwise: per-episode numbers, summed in seed order (the ONNX timing aside)
    assert _without(dict(split), ("us_per_step",)) == _without(dict(one), ("us_per_step",))


def test_s2r_benchmark_is_the_same_under_every_executor(tmp_path, capsys, local_ray):
    def argv(kind, out):
        out.mkdir()
        return ["s2r-benchmark", "--plant", "proxy", "--cases", "2", "--duration", "3",
                "--robots", "panda,iiwa", "--executor", kind,
                "--workers", "2", "--json", str(out / "s.json")]

    result = _each_executor(tmp_path, capsys, argv,
                            lambda out: json.loads((out / "s.json").read_text()),
                            time_fields=("runtime", "runtime_mean", "runtime_max"))
    assert len(result["proxy"]["results"]) == 2


def test_train_seeds_give_the_same_weights_under_every_executor(tmp_path, capsys, local_ray):
    def argv(kind, out):
        return ["train", "Reach", "--backend", "mujoco", "--steps", "64", "--n-envs", "1",
                "--vec", "dummy", "--seeds", "0,1", "--no-progress", "--out", str(out),
                "--executor", kind, "--workers", "2"]

    def weights(out):
        return {p.parent.name: p.read_bytes() for p in sorted(out.glob("seed_*/actor.pt"))}

    result = _each_executor(tmp_path, capsys, argv, weights)
    assert sorted(result) == ["seed_0", "seed_1"] and result["seed_0"] != result["seed_1"]


def test_urdf_fix_on_a_folder_is_the_same_under_every_executor(tmp_path, capsys, local_ray):
    robots = tmp_path / "robots"
    (robots / "arm").mkdir(parents=True)
    for name in ("clean", "missing_inertial", "no_limit"):
        shutil.copy(FIXTURES / f"{name}.urdf", robots / f"{name}.urdf")
    shutil.copy(FIXTURES / "cycle.urdf", robots / "arm" / "cycle.urdf")
    before = {p: p.read_bytes() for p in robots.rglob("*") if p.is_file()}

    rows = {}
    for kind in ["serial", "processes"] + (["ray"] if ray is not None else []):
        out_dir = tmp_path / kind
        code, out, err = run(["fix", str(robots), "-o", str(out_dir), "--json", "--no-picture",
                              "--executor", kind, "--workers", "2"], capsys)
        assert code == 2, err  # cycle.urdf has a defect only its author can fix
        # each run writes below its own OUT: compare the rows with OUT for it
        rows[kind] = _without(json.loads(out.replace(str(out_dir), "OUT")), ("timings_s",))
    assert all(r == rows["serial"] for r in rows.values())
    got = {Path(r["input"]).name: r for r in rows["serial"]}
    assert list(got) == ["cycle.urdf", "clean.urdf", "missing_inertial.urdf", "no_limit.urdf"]
    assert "a URDF must be a tree" in got["cycle.urdf"]["error"]
    assert got["missing_inertial.urdf"]["outdir"] == "OUT/missing_inertial"
    assert (tmp_path / "serial" / "missing_inertial" / "arm.urdf").is_file()  # the robot is named arm
    assert before == {p: p.read_bytes() for p in robots.rglob("*") if p.is_file()}


def test_urdf_fix_folder_prints_one_table(tmp_path, capsys):
    for name in ("clean", "missing_inertial"):
        shutil.copy(FIXTURES / f"{name}.urdf", tmp_path / f"{name}.urdf")
    code, out, err = run(["fix", str(tmp_path), "-o", str(tmp_path / "out"), "--no-picture"],
                         capsys)
    assert code == 0, err
    lines = out.splitlines()
    assert lines[0].split() == ["robot", "findings", "errors", "fixed", "left", "output"]
    assert lines[-1] == "2 robots: 2 without errors, 0 bad input, 0 with errors left"
