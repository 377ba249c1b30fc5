"""Every arm of the corpus (tests/corpus.py) through the whole pipeline: urdf-fix with no flags,
both engines load, `check`, the scripted controller reaching in both engines, Reach parity,
and the other tasks running. The numbers are the issue's targets."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

import envs
import physics_bridge as pb
from envs.registration import make
from envs.scripted import IKController, run
from tests.conftest import need_two_backends
from tests.corpus import ARMS, BY_NAME
from urdf_tools.cli import main as urdf_fix

NAMES = [a.name for a in ARMS]
SCRIPTED_SEEDS = 30
SCRIPTED_TARGET = 0.95
PARITY_STEPS = 50
PARITY_RMS = 1e-3


def arm_or_skip(name: str):
    arm = BY_NAME[name]
    reason = arm.missing()
    if reason:
        pytest.skip(reason)
    return arm


@pytest.fixture(scope="module")
def fixed(tmp_path_factory):
    """urdf-fix, no flags, on each arm once: name -> (exit code, repaired URDF, input intact,
    report)."""
    out = {}

    def get(name):
        if name not in out:
            arm = arm_or_skip(name)
            src = arm.path
            before = hashlib.sha256(src.read_bytes()).hexdigest()
            folder = tmp_path_factory.mktemp(name) / "out"
            rc = urdf_fix([str(src), "-o", str(folder), "--json"])
            report = json.loads((folder / "report.json").read_text()) if rc == 0 else None
            urdf = folder / report["outputs"]["urdf"] if report else None
            out[name] = (rc, urdf, hashlib.sha256(src.read_bytes()).hexdigest() == before,
                         report)
        return out[name]
    return get


@pytest.mark.parametrize("name", NAMES)
def test_urdf_fix_with_no_flags_repairs_and_says_where_packages_are(fixed, name):
    rc, urdf, intact, report = fixed(name)
    assert rc in (0, 1) and intact
    assert report["validation"]["mujoco_urdf_ok"] and report["validation"]["pybullet_ok"]
    assert report["validation"]["gravity_torque_max_error_Nm"] < 1e-6
    for package, where in report["packages"].items():
        assert where["folder"] and where["rule"] != "not found", package
    text = urdf.read_text()  # the written file lists its root link first (PyBullet needs it)
    root = pb.load_robot_model(urdf).root_link
    assert text.index(f'<link name="{root}"') == text.index("<link ")


@pytest.mark.parametrize("name", NAMES)
def test_both_engines_load_the_repaired_and_the_shipped_file(fixed, name):
    _, urdf, _, _ = fixed(name)
    arm = BY_NAME[name]
    files = [urdf]
    if arm.source == "example-robot-data":
        files.append(arm.path)  # these ship complete inertials: loadable as they are
    for path in files:
        for backend in pb.available_backends():
            with pb.make_engine(backend, path) as eng:
                state = eng.step(10)
                assert np.isfinite(state.q).all(), (path, backend)


@pytest.mark.parametrize("name", NAMES)
def test_the_written_mjcf_loads_in_both_engines_with_self_collision_on(fixed, name):
    """urdf-fix's MJCF already holds the interface's self-collision excludes. Loading it with
    self_collision=True (as `check`, the tasks and the home search do) used to add them again
    under the same names, which MuJoCo refuses ("repeated name ... in exclude")."""
    _, urdf, _, report = fixed(name)
    mjcf = urdf.parent / report["outputs"]["mjcf"]
    for backend in pb.available_backends():
        with pb.make_engine(backend, mjcf, self_collision=True) as eng:
            assert np.isfinite(eng.step(10).q).all(), (mjcf, backend)
            if backend == "mujoco":  # each body pair excluded once (signature: b1 << 16 | b2)
                pairs = [frozenset((int(s) >> 16, int(s) & 0xFFFF))
                         for s in eng.m.exclude_signature]
                assert pairs and len(pairs) == len(set(pairs)), mjcf


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_check_passes_or_every_gap_is_explained(fixed, name):
    need_two_backends()
    from commands.check import run_check
    _, urdf, _, _ = fixed(name)
    robot = name if BY_NAME[name].bundled else urdf
    result = run_check(robot)
    assert result["ok"], (result["measured"], result["explanations"], result["diverged"])
    assert result["dt"] == 0.001  # no arm here needs a smaller step
    for key in ("gravity_rel", "mass_matrix_rel", "inverse_dynamics_rel"):
        assert result["measured"][key] <= 1e-6, key


def robot_of(fixed, name):
    return name if BY_NAME[name].bundled else str(fixed(name)[1])


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_scripted_controller_reaches_in_both_engines(fixed, name):
    robot = robot_of(fixed, name)
    for backend in pb.available_backends():
        rate = run("Reach", backend, SCRIPTED_SEEDS, seed=0, robot=robot)
        assert rate >= SCRIPTED_TARGET, (backend, rate)


def rollout(robot, backend, actions, damping_off: bool = False):
    env = make("Reach", backend=backend, robot=robot)
    obs = [env.reset(seed=3)[0]]
    if damping_off:
        for joint in env.unwrapped.engine.joint_names:
            env.unwrapped.engine.set_joint_dynamics(joint, damping=0.0)
    for a in actions:
        o, _, terminated, truncated, _ = env.step(a)
        obs.append(o)
        if terminated or truncated:
            break
    env.close()
    return np.array(obs)


def parity(robot, damping_off: bool = False) -> float:
    env = make("Reach", backend="mujoco", robot=robot)
    actions = np.random.default_rng(7).uniform(-1, 1, (PARITY_STEPS,) + env.action_space.shape)
    env.close()
    a, b = (rollout(robot, backend, actions, damping_off) for backend in ("mujoco", "pybullet"))
    n = min(len(a), len(b))
    assert n > 10
    return float(np.sqrt(np.mean((a[:n] - b[:n]) ** 2)))


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_reach_observations_agree_between_engines(fixed, name):
    """Within 1e-3 over 50 random actions (the iiwa's wrist damping, at h d / M_eff = 1.1 at the
    tasks' 2 ms step, gave 2.0e-3 before the adapter's implicit path took over from 1)."""
    need_two_backends()
    assert parity(robot_of(fixed, name)) <= PARITY_RMS


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_reach_avoid_and_pick_run(fixed, name):
    """ReachAvoid on every arm; Pick where the arm has a gripper (no success target)."""
    robot = robot_of(fixed, name)
    tasks = ["ReachAvoid"]
    spec = pb.robots.robot_spec(robot)
    if spec.has_gripper:
        tasks.append("Pick")
    for task in tasks:
        for backend in pb.available_backends():
            env = make(task, backend=backend, robot=robot)
            ctrl = IKController(env)
            obs, _ = env.reset(seed=1)
            assert env.observation_space.contains(obs)
            for _ in range(30):
                obs, reward, terminated, truncated, _ = env.step(ctrl.act())
                assert np.isfinite(obs).all() and np.isfinite(reward)
                if terminated or truncated:
                    break
            env.close()


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_reach_avoid_starts_with_both_obstacles_clear_of_the_arm(fixed, name):
    """On the UR10, 4 of 20 held-out seeds began with the ball on the upper arm (between two
    link origins, which were all the start test looked at) and on the xArm7 2 of 20 (no path
    fitted, and the last draw was kept): MuJoCo's contact threw the arm at once, PyBullet's
    did not. Every start is now at least START_CLEARANCE clear, in both engines alike."""
    from envs.reach_avoid import START_CLEARANCE

    robot = robot_of(fixed, name)
    for backend in pb.available_backends():
        env = make("ReachAvoid", backend=backend, robot=robot)
        for seed in range(1_000_000, 1_000_020):
            _, info = env.reset(seed=seed)
            assert info["clearance"] > 0.9 * START_CLEARANCE, (backend, seed, info["clearance"])
            assert not (info["collided"] or info["obstacle_contact"]), (backend, seed)
        env.close()


def test_gym_make_takes_a_shipped_file_path():
    """The issue's example: a UR5 file as a user finds it, straight into gym.make."""
    import gymnasium as gym
    arm = arm_or_skip("ur5")
    envs.register_all()
    for backend in pb.available_backends():
        env = gym.make("physics_bridge/Reach-v0", backend=backend, robot=str(arm.path))
        obs, _ = env.reset(seed=0)
        assert obs.shape == env.observation_space.shape == (6 * 3 + 3 + 6 + 6,)
        env.close()


def test_spec_fields_can_be_overridden():
    arm = arm_or_skip("z1")
    spec = pb.robots.robot_spec(arm.path)
    assert spec.gripper_joints == ("jointGripper",) and spec.ee_link == "gripperStator"
    other = pb.robots.robot_spec(arm.path, ee_link="link06", gripper_joints=())
    assert other.ee_link == "link06" and not other.has_gripper
    assert other.arm_joints == tuple(f"joint{i}" for i in range(1, 7))
    with pytest.raises(pb.InvalidArgument, match="ee_link 'nope' is not a link"):
        pb.robots.robot_spec(arm.path, ee_link="nope")
    with pytest.raises(pb.InvalidArgument, match="unknown RobotSpec fields"):
        pb.robots.robot_spec(arm.path, gains=1)


@pytest.mark.slow
def test_train_and_validate_take_a_robot_file(tmp_path, capsys):
    pytest.importorskip("torch", reason="training needs the rl extra (torch)")
    pytest.importorskip("stable_baselines3", reason="training needs the rl extra (sb3)")
    from commands.cli import main
    arm = arm_or_skip("ur5")
    out = tmp_path / "run"
    assert main(["train", "Reach", "--backend", "mujoco", "--robot", str(arm.path), "--steps",
                 "512", "--n-envs", "1", "--vec", "dummy", "--out", str(out),
                 "--no-progress"]) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["robot"] == "ur5_robot"
    assert main(["validate", str(out), "--env", "Reach", "--robot", str(arm.path),
                 "--episodes", "2", "--no-progress"]) in (0, 1)
    assert "success" in capsys.readouterr().out
    assert main(["validate", str(out), "--env", "Reach", "--episodes", "2",
                 "--no-progress"]) == 2  # the Panda is not the arm it was trained on
