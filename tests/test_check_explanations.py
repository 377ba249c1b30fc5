"""`check` on arms the engines cannot fully agree on: the gap is put down to a feature one
engine emulates or lacks, measured by switching it off, or the check fails."""

from __future__ import annotations

import numpy as np
import pytest

import physics_bridge as pb
from commands.check import run_check
from commands.cli import main
from physics_bridge.engine import Feature
from physics_bridge.neutralise import neutralised
from tests.conftest import need_two_backends


def link(name, mass, length):
    i = mass * length ** 2 / 12
    return (f'<link name="{name}"><inertial><origin xyz="0 0 {length / 2}"/>'
            f'<mass value="{mass}"/><inertia ixx="{i:.6g}" iyy="{i:.6g}" izz="{mass * 4e-4:.6g}"'
            ' ixy="0" ixz="0" iyz="0"/></inertial></link>')


def joint(name, parent, child, z, axis, lower=-2.5, upper=2.5, dynamics=""):
    return (f'<joint name="{name}" type="revolute"><parent link="{parent}"/>'
            f'<child link="{child}"/><origin xyz="0 0 {z}"/><axis xyz="{axis}"/>'
            f'<limit lower="{lower}" upper="{upper}" effort="50" velocity="3"/>{dynamics}</joint>')


def three_link_arm(tmp_path, dynamics="", lower=-2.5, upper=2.5, name="arm"):
    text = ('<robot name="arm">' + link("base", 2, 0.1) + link("l1", 1.5, 0.3)
            + link("l2", 1.0, 0.3) + link("l3", 0.5, 0.2)
            + joint("j1", "base", "l1", 0.1, "0 0 1", dynamics=dynamics)
            + joint("j2", "l1", "l2", 0.3, "0 1 0", lower, upper, dynamics)
            + joint("j3", "l2", "l3", 0.3, "0 1 0", lower, upper, dynamics) + "</robot>")
    path = tmp_path / f"{name}.urdf"
    path.write_text(text)
    return path


def test_armature_gap_is_explained_by_pybullet_lacking_armature(tmp_path, capsys):
    need_two_backends()
    path = three_link_arm(tmp_path, '<dynamics armature="0.05"/>')
    result = run_check(path, home=[0.0, 0.6, -1.0])
    assert not result["all_passed"] and result["explained"] and result["ok"]
    best = result["explanations"][0]
    assert best["feature"] == "armature" and best["support"]["pybullet"] == "unsupported"
    assert best["before"]["pd_rms_rad"] > 10 * best["after"]["pd_rms_rad"]
    assert best["after"]["pd_rms_rad"] <= 1e-3
    assert main(["check", str(path)]) == 0
    assert "armature 0.05 on j1, j2 and j3 not representable in pybullet" in \
        capsys.readouterr().out


def test_a_gap_no_candidate_feature_explains_fails(tmp_path):
    """The same armature gap, offered only a feature that does not cause it."""
    need_two_backends()
    from physics_bridge import agreement
    path = three_link_arm(tmp_path, '<dynamics armature="0.05"/>')
    assert run_check(path, home=[0.0, 0.6, -1.0], explain=False)["ok"] is False
    model = pb.load_robot_model(path, home=[0.0, 0.6, -1.0])
    with pb.make_engine("mujoco", model, dt=0.001, ground=False) as eng:
        gains, dt = agreement.battery_gains(eng, model.home, 0.001)
    failing = agreement.trajectory_gaps(model, ["mujoco", "pybullet"], dt, gains)
    (only,) = agreement.explain(model, ["mujoco", "pybullet"], failing, dt, gains,
                                features=[Feature.EFFORT_LIMITS])
    assert only.feature is Feature.EFFORT_LIMITS and not only.explains


@pytest.mark.parametrize("damping, implicit", [(10.0, True), (0.5, False)])
def test_pybullet_integrates_damping_implicitly_where_explicit_cannot_be_stable(
        tmp_path, damping, implicit):
    """l3's smallest inertia about j3 is 2.5e-3 kg·m²: at 1 ms h d / M_eff = 0.2 (PyBullet's own
    explicit damping) or 4 (past the bound: integrated implicitly by the adapter, as MuJoCo
    does); both track a PD trajectory like MuJoCo."""
    need_two_backends()
    path = three_link_arm(tmp_path, f'<dynamics damping="{damping}"/>', name=f"d{damping}")
    result = run_check(path, home=[0.0, 0.6, -1.0])
    assert result["implicit_joint_dynamics"]["pybullet"] is implicit
    assert result["all_passed"], result["measured"]


def test_neutralised_models_switch_the_feature_off_in_the_file_too(tmp_path):
    path = three_link_arm(tmp_path, '<dynamics damping="0.2" friction="0.3"/>')
    model = pb.load_robot_model(path)
    free = neutralised(model, Feature.POSITION_LIMITS)
    assert np.isinf(free.lower).all() and 'type="revolute"' not in free.source_text
    assert (neutralised(model, Feature.JOINT_FRICTION).friction == 0).all()
    assert (neutralised(model, Feature.JOINT_DAMPING).damping == 0).all()
    assert np.isinf(neutralised(model, Feature.EFFORT_LIMITS).effort_limits).all()
    with pytest.raises(pb.InvalidArgument, match="cannot be switched off"):
        neutralised(model, Feature.RENDERING)
    coasting = neutralised(neutralised(free, Feature.JOINT_FRICTION), Feature.JOINT_DAMPING)
    for backend in pb.available_backends():  # a limit-free model loads and moves past 2.5 rad
        with pb.make_engine(backend, coasting, ground=False, gravity=(0, 0, 0)) as eng:
            eng.reset(dq=[0.0, 3.0, 0.0])
            assert eng.step(1000).q[1] > 2.6
