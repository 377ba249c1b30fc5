"""MuJoCo and PyBullet on the same real arms: the numbers the core issue sets as targets."""

from __future__ import annotations

import numpy as np
import pytest

import physics_bridge as pb
from physics_bridge import agreement
from physics_bridge.agreement import TARGETS
from physics_bridge.robots import bundled_robot
from tests.conftest import need_two_backends

ROBOTS = ["panda", "iiwa"]


@pytest.fixture(params=ROBOTS)
def engine_pair(request):
    need_two_backends()
    robot = bundled_robot(request.param)
    engines = [pb.make_engine(b, robot.path, dt=0.001, home=robot.home, ground=False)
               for b in ("mujoco", "pybullet")]
    yield engines
    for eng in engines:
        eng.close()


def test_dynamics_agree_to_1e6_relative(engine_pair):
    result = agreement.compare_dynamics(*engine_pair, n_configs=20)
    assert result.gravity <= TARGETS["gravity_rel"]
    assert result.mass_matrix <= TARGETS["mass_matrix_rel"]
    assert result.inverse_dynamics <= TARGETS["inverse_dynamics_rel"]
    assert result.jacobian <= TARGETS["gravity_rel"]  # held to the same relative target


def test_per_link_inertials_agree(engine_pair):
    for row in agreement.link_inertial_table(engine_pair):
        assert row["mass_diff"] <= 1e-9, row["link"]
        assert row["com_diff"] <= 1e-6, row["link"]
        assert row["inertia_diff"] <= 1e-6, row["link"]


def test_pd_tracking_of_multisine_agrees(engine_pair):
    result, _ = agreement.pd_tracking(engine_pair, duration=5.0)
    assert result.rms <= TARGETS["pd_rms_rad"]
    assert result.max <= TARGETS["pd_max_rad"]


def test_zero_torque_fall_agrees(engine_pair):
    assert agreement.zero_torque_fall(engine_pair, duration=0.25).rms <= TARGETS["fall_rms_rad"]


def test_link_poses_agree_at_random_configurations(engine_pair):
    a, b = engine_pair
    for q in agreement.sample_configurations(a, 10, seed=5):
        a.reset(q)
        b.reset(q)
        for link in a.link_names:
            pa, pb_ = a.link_pose(link), b.link_pose(link)
            np.testing.assert_allclose(pa.position, pb_.position, atol=1e-6, err_msg=link)
            # q and -q are the same rotation
            dot = abs(float(np.dot(pa.quaternion, pb_.quaternion)))
            assert dot == pytest.approx(1.0, abs=1e-6), link


def test_coulomb_friction_emulation_agrees(engine_pair):
    """MuJoCo's frictionloss and PyBullet's capped zero-velocity motor under the same torques."""
    a, b = engine_pair
    out = []
    for eng in (a, b):
        eng.reset()
        for name in eng.joint_names:
            eng.set_joint_dynamics(name, friction=1.0)
        q = []
        for k in range(1000):
            tau = 3.0 * np.sin(2 * np.pi * 1.0 * k * eng.dt + np.arange(eng.n_joints))
            eng.apply_torque(tau + eng.gravity_torques())
            q.append(eng.step().q)
        out.append(np.array(q))
    diff = out[0] - out[1]
    assert np.sqrt(np.mean(diff ** 2)) <= 5e-3


def test_resting_box_agrees_between_engines():
    need_two_backends()
    forces = [agreement.resting_box_force(b)[0] for b in ("mujoco", "pybullet")]
    assert forces[0] == pytest.approx(forces[1], rel=1e-3)


@pytest.mark.parametrize("self_collision", [False, True])
def test_self_collision_setting_means_the_same_in_both_engines(self_collision):
    """One setting, one meaning: welded and adjacent links never collide, other link pairs do
    exactly when asked. 300 random Panda poses measured: 28 with self-contact in both engines,
    none in only one."""
    need_two_backends()
    robot = bundled_robot("panda")
    engines = [pb.make_engine(b, robot.path, home=robot.home, ground=False, gravity=(0, 0, 0),
                              self_collision=self_collision) for b in ("mujoco", "pybullet")]
    links = set(engines[0].link_names)
    touching = []
    for q in agreement.sample_configurations(engines[0], 120, seed=1):
        pairs = []
        for eng in engines:
            eng.reset(q)
            eng.apply_torque(np.zeros(eng.n_joints))
            eng.step()
            pairs.append({tuple(sorted((c.body_a, c.body_b))) for c in eng.contact_forces()
                          if c.body_a in links and c.body_b in links})
        assert bool(pairs[0]) == bool(pairs[1]), (q, pairs)
        touching.append(bool(pairs[0]))
    for eng in engines:
        eng.close()
    assert any(touching) == self_collision


TURNED_BASE = """<robot name="turned"><link name="base"><inertial><origin xyz="0.1 0 0"
  rpy="0.5 0.2 0"/><mass value="1"/><inertia ixx="0.01" iyy="0.02" izz="0.03" ixy="0.004"
  ixz="0" iyz="0"/></inertial></link>
<joint name="j" type="revolute"><parent link="base"/><child link="l"/><axis xyz="0 0 1"/>
  <limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
<link name="l"><inertial><origin xyz="0.2 0 0.1"/><mass value="1"/><inertia ixx="0.01"
  iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
<joint name="k" type="revolute"><parent link="l"/><child link="m"/><axis xyz="0 1 0"/>
  <origin xyz="0.3 0 0"/><limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
<link name="m"><inertial><origin xyz="0.1 0 0"/><mass value="0.5"/><inertia ixx="0.01"
  iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link></robot>"""


def test_gravity_is_right_under_a_fixed_base_with_turned_principal_axes(tmp_path):
    """PyBullet's calculateInverseDynamics tilts gravity by a fixed base's principal axes (a
    full tensor, or a rotated inertial origin): about the vertical joint j it finds a gravity
    torque, where there is none."""
    need_two_backends()
    path = tmp_path / "turned.urdf"
    path.write_text(TURNED_BASE)
    engines = [pb.make_engine(b, path, dt=0.001, ground=False) for b in ("mujoco", "pybullet")]
    try:
        g = [e.gravity_torques([0.3, 0.4]) for e in engines]
        assert abs(g[1][0]) < 1e-12  # nothing turns a vertical axis
        result = agreement.compare_dynamics(*engines, n_configs=10)
        assert max(result.gravity, result.inverse_dynamics) <= TARGETS["gravity_rel"]
    finally:
        for eng in engines:
            eng.close()
