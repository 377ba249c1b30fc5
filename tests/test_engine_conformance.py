"""Behaviour every backend must show, run identically on each installed backend."""

from __future__ import annotations

import numpy as np
import pytest

import physics_bridge as pb
from physics_bridge.agreement import resting_box_force
from physics_bridge.frames import quat_to_matrix

ZERO_G = (0.0, 0.0, 0.0)


@pytest.fixture
def panda_engine(backend, panda):
    with pb.make_engine(backend, panda.path, dt=0.001, home=panda.home, ground=False) as eng:
        yield eng


def test_joint_names_follow_urdf_order(panda_engine):
    assert panda_engine.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8)) + (
        "panda_finger_joint1", "panda_finger_joint2")
    assert panda_engine.backend in pb.available_backends()


def test_reset_to_home_and_to_given_state(panda_engine, panda):
    panda_engine.step(50)
    state = panda_engine.reset()
    assert state.time == 0.0
    np.testing.assert_allclose(state.q, panda.home, atol=1e-12)
    q = np.clip(np.array(panda.home) + 0.1, panda_engine.model.lower, panda_engine.model.upper)
    dq = np.linspace(-0.5, 0.5, 9)
    state = panda_engine.reset(q, dq)
    np.testing.assert_allclose(state.q, q, atol=1e-12)
    np.testing.assert_allclose(state.dq, dq, atol=1e-12)
    np.testing.assert_allclose(state.tau, 0.0)


def test_torque_is_clipped_to_effort_and_held(backend, panda):
    with pb.make_engine(backend, panda.path, dt=0.001, gravity=ZERO_G, home=panda.home,
                        ground=False) as eng:
        tau = np.zeros(9)
        tau[4] = 500.0  # joint 5 is rated 12 N·m
        eng.apply_torque(tau)
        first = eng.step()
        assert first.tau[4] == pytest.approx(12.0, abs=1e-9)
        later = eng.step(20)
        assert later.tau[4] == pytest.approx(12.0, abs=1e-9), "torque must be held across steps"
        assert later.dq[4] > first.dq[4] > 0


def test_constant_torque_accelerates_as_mass_matrix_predicts(backend, panda):
    with pb.make_engine(backend, panda.path, dt=0.001, gravity=ZERO_G, home=panda.home,
                        ground=False) as eng:
        tau = np.r_[[2.0, -1.0, 1.0, 1.0, 0.5, 0.5, 0.2], [0.0, 0.0]]
        expected = np.linalg.solve(eng.mass_matrix()[:7, :7], tau[:7])
        eng.apply_torque(tau)
        state = eng.step(10)  # 10 ms: velocities small enough that M stays constant
        np.testing.assert_allclose(state.dq[:7] / 0.01, expected, rtol=2e-2, atol=5e-3)


def test_pd_with_gravity_compensation_holds_pose(panda_engine, panda):
    panda_engine.apply_pd_control(panda.home, kp=400.0, kd=40.0, gravity_compensation=True)
    state = panda_engine.step(1000)
    assert np.abs(state.q - panda.home).max() < 1e-6
    np.testing.assert_allclose(state.tau, panda_engine.gravity_torques(), atol=1e-4)


def test_pd_without_gravity_compensation_sags(panda_engine, panda):
    panda_engine.apply_pd_control(panda.home, kp=400.0, kd=40.0)
    state = panda_engine.step(2000)
    sag = state.q - panda.home
    # steady state: kp * error = -g(q)  ->  error ≈ g / kp (joints 2 and 4 carry the load)
    np.testing.assert_allclose(sag[:7], -panda_engine.gravity_torques()[:7] / 400.0, atol=2e-3)
    assert np.abs(sag[:7]).max() > 0.01


def test_divergence_raises_with_time_and_joint(panda_engine, panda):
    dq = np.zeros(9)
    dq[2] = 200.0  # above the divergence speed, and above PyBullet's silent 100 rad/s clamp
    panda_engine.reset(panda.home, dq)
    with pytest.raises(pb.SimulationDiverged) as err:
        panda_engine.step()
    assert "panda_joint" in str(err.value) and "t=" in str(err.value)


def test_absurd_gains_are_rejected(panda_engine, panda):
    with pytest.raises(pb.InvalidArgument, match="kp"):
        panda_engine.apply_pd_control(panda.home, kp=1e12, kd=0.0)


def test_unstable_pd_raises_divergence(backend, iiwa):
    """Stiff PD on the iiwa's 1e-3 kg·m² wrist at dt = 10 ms is numerically unstable; the run
    must stop with SimulationDiverged, not return garbage (or MuJoCo's silent reset)."""
    with pb.make_engine(backend, iiwa.path, dt=0.01, home=iiwa.home, ground=False) as eng:
        eng.apply_pd_control(np.array(iiwa.home) + 0.1, kp=1e4, kd=1e3)
        with pytest.raises(pb.SimulationDiverged, match="lbr_iiwa_joint"):
            eng.step(200)


def test_nan_command_is_rejected(panda_engine):
    with pytest.raises(pb.InvalidArgument, match="NaN"):
        panda_engine.apply_torque([np.nan] * 9)
    with pytest.raises(pb.InvalidArgument, match="one entry per joint"):
        panda_engine.apply_pd_control(np.zeros(3))


def test_link_pose_is_link_frame_in_wxyz(backend, panda):
    q = np.array(panda.home)
    q[0] = 0.7
    with pb.make_engine(backend, panda.path, home=q, ground=False) as eng:
        base = eng.link_pose("panda_link0")
        np.testing.assert_allclose(base.position, 0.0, atol=1e-9)  # link frame, not COM
        np.testing.assert_allclose(base.quaternion, [1, 0, 0, 0], atol=1e-9)
        link1 = eng.link_pose("panda_link1")
        np.testing.assert_allclose(link1.position, [0, 0, 0.333], atol=1e-6)
        np.testing.assert_allclose(link1.quaternion, [np.cos(0.35), 0, 0, np.sin(0.35)],
                                   atol=1e-6)
        # fixed links survive the import in both engines
        assert eng.link_pose("panda_grasptarget").position[2] > 0.3


def test_jacobian_matches_finite_differences(backend, panda):
    with pb.make_engine(backend, panda.path, home=panda.home, ground=False) as eng:
        q = np.array(panda.home) + 0.1
        q[7:] = 0.02  # fingers mid-travel, so that q ± eps stays inside their limits
        jac = eng.jacobian("panda_hand", q)
        eps = 1e-4  # PyBullet link positions carry single-precision noise
        numeric = np.zeros((3, 9))
        for i in range(9):
            step = np.zeros(9)
            step[i] = eps
            eng.reset(q + step)
            up = eng.link_pose("panda_hand").position
            eng.reset(q - step)
            numeric[:, i] = (up - eng.link_pose("panda_hand").position) / (2 * eps)
        np.testing.assert_allclose(jac[:3], numeric, atol=1e-3)


def test_inverse_dynamics_is_consistent_with_mass_matrix_and_gravity(panda_engine, panda):
    rng = np.random.default_rng(3)
    q = np.array(panda.home) + rng.normal(0, 0.2, 9)
    ddq = rng.normal(0, 1, 9)
    g = panda_engine.gravity_torques(q)
    np.testing.assert_allclose(panda_engine.inverse_dynamics(q, np.zeros(9), np.zeros(9)), g,
                               atol=1e-9)
    np.testing.assert_allclose(panda_engine.inverse_dynamics(q, np.zeros(9), ddq) - g,
                               panda_engine.mass_matrix(q) @ ddq, atol=1e-9)


def test_resting_box_normal_force(backend):
    force, normal = resting_box_force(backend, mass=2.0)
    assert force == pytest.approx(19.62, rel=0.01)
    assert normal[2] > 0.999  # the ground pushes the box up


def test_contacts_name_bodies_and_orient_from_queried_body(backend, panda):
    box = pb.Box("cube", size=(0.05,) * 3, mass=0.1, position=(0.6, 0.0, 0.025))
    with pb.make_engine(backend, panda.path, objects=[box], home=panda.home) as eng:
        eng.apply_pd_control(panda.home, kp=400, kd=40, gravity_compensation=True)
        eng.step(200)
        contacts = eng.contact_forces("cube")
        assert contacts and all(c.body_a == "cube" and c.body_b == "ground" for c in contacts)
        assert all(c.normal_force >= 0 and c.normal[2] < -0.999 for c in contacts)
        assert sum(c.normal_force for c in contacts) == pytest.approx(0.981, rel=0.02)
        friction = sum(np.linalg.norm(c.friction_force) for c in contacts)
        assert friction < 0.01  # nothing pushes the cube sideways


def test_contacts_follow_an_object_moved_by_hand_before_any_step(backend, panda):
    """PyBullet reported the contacts of its last step: a box moved onto the hand (as a
    task's reset places an obstacle) touched nothing until the next step, where MuJoCo
    reported the contact at once; and a box moved away still touched."""
    box = pb.Box("cube", size=(0.06,) * 3, mass=0.0, position=(0.0, 0.6, 0.5))
    with pb.make_engine(backend, panda.path, objects=[box], home=panda.home,
                        ground=False) as eng:
        eng.reset(panda.home)
        assert eng.touching("cube") == frozenset()
        hand = eng.link_pose("panda_hand").position
        eng.set_object_pose("cube", hand)
        assert "panda_hand" in eng.touching("cube")
        assert any(c.body_b == "panda_hand" for c in eng.contact_forces("cube"))
        eng.set_object_pose("cube", hand + [0.0, 0.6, 0.0])
        assert eng.touching("cube") == frozenset()


def test_joint_damping_from_urdf_brakes_motion(backend, iiwa):
    with pb.make_engine(backend, iiwa.path, gravity=ZERO_G, home=iiwa.home, ground=False) as eng:
        assert eng.model.damping == pytest.approx([0.5] * 7)
        dq = np.zeros(7)
        dq[0] = 1.0
        eng.reset(dq=dq)
        damped = eng.step(200).dq[0]
        eng.set_joint_dynamics("lbr_iiwa_joint_1", damping=0.0)
        eng.reset(dq=dq)
        free = eng.step(200).dq[0]
        assert free > 0.8  # only the coupling to the other free joints slows it
        assert damped < 0.9 * free


def test_coulomb_friction_holds_below_and_slips_above(backend, iiwa):
    with pb.make_engine(backend, iiwa.path, gravity=ZERO_G, home=iiwa.home, ground=False) as eng:
        eng.set_joint_dynamics("lbr_iiwa_joint_1", damping=0.0, friction=2.0)
        eng.apply_torque([1.0, 0, 0, 0, 0, 0, 0])
        stuck = eng.step(500)
        # MuJoCo's friction constraint is soft and creeps by a few mrad
        assert abs(stuck.q[0] - iiwa.home[0]) < 1e-2
        eng.reset()
        eng.apply_torque([4.0, 0, 0, 0, 0, 0, 0])
        assert eng.step(500).q[0] - iiwa.home[0] > 0.05


def test_mimic_finger_follows_leader(backend, panda):
    with pb.make_engine(backend, panda.path, gravity=ZERO_G, home=panda.home,
                        ground=False) as eng:
        q_des = np.array(panda.home)
        q_des[7] = 0.01
        kp = np.r_[[400.0] * 7, [200.0, 0.0]]  # only the leader finger is driven
        eng.apply_pd_control(q_des, kp=kp, kd=np.r_[[40.0] * 7, [20.0, 0.0]])
        state = eng.step(1000)
        assert state.q[7] == pytest.approx(0.01, abs=2e-3)
        assert state.q[8] == pytest.approx(state.q[7], abs=2e-3)


def test_engines_in_one_process_do_not_interfere(backend, panda):
    a = pb.make_engine(backend, panda.path, gravity=ZERO_G, home=panda.home, ground=False)
    b = pb.make_engine(backend, panda.path, gravity=ZERO_G, home=panda.home, ground=False)
    try:
        a.apply_torque(np.r_[[5.0] * 7, 0, 0])
        a.step(100)
        state_b = b.step(100)
        np.testing.assert_allclose(state_b.q, panda.home, atol=1e-9)
        assert np.abs(a.sync_state().q - panda.home).max() > 0.01
    finally:
        a.close()
        b.close()


def test_capabilities_are_class_data_covering_every_feature(panda_engine):
    caps = panda_engine.capabilities
    assert caps is panda_engine.capabilities is type(panda_engine).CAPABILITIES
    assert set(caps.features) == set(pb.Feature)
    assert caps["armature"] in set(pb.Support) and caps[pb.Feature.ARMATURE] is caps["armature"]


def test_render_gives_an_image(panda_engine):
    try:
        img = panda_engine.render(96, 64)
    except pb.CapabilityMissing as exc:
        pytest.skip(f"no offscreen OpenGL for MuJoCo: {exc}")
    assert img.shape == (64, 96, 3) and img.dtype == np.uint8
    assert img.std() > 5  # the robot is visible against the background


def test_set_link_mass_changes_gravity_torque(panda_engine):
    before = panda_engine.gravity_torques()
    panda_engine.set_link_mass("panda_hand", 0.81 + 1.0)
    assert panda_engine.link_mass("panda_hand") == pytest.approx(1.81)
    # joint 1's axis is vertical (no gravity load); joint 2's is horizontal through the base:
    # one more kg at the hand's COM adds about 9.81 * (horizontal lever) N·m
    # statics: the extra 1 kg at the hand's COM c loads joint i with J_c,i^T (0, 0, m g)
    c = quat_to_matrix(panda_engine.link_pose("panda_hand").quaternion) @ np.array(
        panda_engine.link_inertial("panda_hand").com)
    jac = panda_engine.jacobian("panda_hand")
    jac_com = jac[:3] - np.cross(c, jac[3:].T).T
    expected = jac_com.T @ np.array([0.0, 0.0, 9.81])
    change = panda_engine.gravity_torques() - before
    np.testing.assert_allclose(change, expected, atol=1e-6)
    assert change[0] == pytest.approx(0.0, abs=1e-9)  # joint 1's axis is vertical
    state_before = panda_engine.sync_state().q
    panda_engine.apply_pd_control(state_before, kp=400, kd=40, gravity_compensation=True)
    assert np.abs(panda_engine.step(500).q - state_before).max() < 1e-5


def test_set_link_mass_back_to_the_loaded_mass_restores_the_inertia_exactly(panda_engine):
    """Domain randomisation sets every link's mass at each reset; the inertia must follow the
    loaded model, not the last setting, or an episode depends on the resets before it."""
    loaded = panda_engine.link_inertial("panda_link4")
    rng = np.random.default_rng(0)
    for factor in rng.uniform(0.8, 1.2, size=200):
        panda_engine.set_link_mass("panda_link4", loaded.mass * factor)
    changed = panda_engine.link_inertial("panda_link4")
    # the last setting scales the loaded inertia (radius of gyration kept), to round-off
    np.testing.assert_allclose(changed.matrix, loaded.matrix * factor, rtol=1e-12, atol=1e-15)
    panda_engine.set_link_mass("panda_link4", loaded.mass)
    back = panda_engine.link_inertial("panda_link4")
    assert back.mass == loaded.mass
    np.testing.assert_array_equal(back.matrix, loaded.matrix)  # bitwise, after 200 settings


def test_joint_limit_overshoot_is_small(backend, panda):
    """MuJoCo's limits are soft constraints, PyBullet's stiffer. Joint 4 starts 50 mrad from its
    upper limit (0 rad) and is pushed with its full 87 N·m: measured peak overshoot is 11 mrad
    in MuJoCo and 5 mrad in PyBullet; at rest, under 1 mrad in both."""
    q = np.array(panda.home)
    q[3] = -0.05
    with pb.make_engine(backend, panda.path, dt=0.001, gravity=ZERO_G, home=q,
                        ground=False) as eng:
        tau = np.zeros(9)
        tau[3] = 87.0
        eng.apply_torque(tau)
        trace = [eng.step().q[3] for _ in range(1000)]
        assert max(trace) < 0.015
        assert abs(trace[-1]) < 1e-3


MJCF_PENDULUM = """<mujoco model="pendulum">
  <worldbody>
    <body name="arm" pos="0 0 1">
      <joint name="hinge" type="hinge" axis="0 1 0" range="-3 3" damping="0.1"
             actuatorfrcrange="-5 5"/>
      <geom type="capsule" fromto="0 0 0 0 0 -0.5" size="0.02" mass="1"/>
    </body>
  </worldbody>
  <actuator><motor joint="hinge"/></actuator>
</mujoco>"""


def test_mjcf_loads_in_every_engine(backend, tmp_path, monkeypatch):
    """PyBullet runs an MJCF robot as its URDF twin, converted on the fly and cached."""
    monkeypatch.setenv("PHYSICS_BRIDGE_CACHE", str(tmp_path / "cache"))
    path = tmp_path / "pendulum.xml"
    path.write_text(MJCF_PENDULUM)
    with pb.make_engine(backend, path, ground=False) as eng:
        assert eng.joint_names == ("hinge",)
        assert "arm" in eng.link_names
        assert eng.model.effort_limits == pytest.approx([5.0])
        assert eng.model.damping == pytest.approx([0.1])
        # the file's own motor is replaced by the interface's actuator: no double actuation
        eng.apply_torque([100.0])
        assert eng.step().tau == pytest.approx([5.0])
        # a 1 kg rod of 0.5 m hanging straight down has no gravity torque; at 90° it has 2.45
        assert eng.gravity_torques([0.0]) == pytest.approx([0.0], abs=1e-9)
        assert abs(eng.gravity_torques([np.pi / 2])[0]) == pytest.approx(1.0 * 9.81 * 0.25,
                                                                         rel=1e-9)


def test_reset_after_contacts_is_bitwise_repeatable(backend, panda):
    """Contact caches and warm starts must not leak from one episode into the next (PyBullet's
    contact manifolds survive resetJointState and restoreState)."""
    box = pb.Box("cube", size=(0.05,) * 3, mass=0.1, position=(0.45, 0.0, 0.025))
    with pb.make_engine(backend, panda.path, objects=[box], home=panda.home) as eng:
        def episode():
            eng.reset()
            eng.apply_pd_control(panda.home, kp=400, kd=40, gravity_compensation=True)
            eng.step(300)  # the cube rests on the ground: contacts and warm starts build up
            return eng.sync_state().q, eng.object_pose("cube").position
        first = episode()
        second = episode()
        assert np.array_equal(first[0], second[0])
        assert np.array_equal(first[1], second[1])


def test_fixed_base_mass_reads_the_same_in_every_engine(panda_engine):
    assert panda_engine.link_mass("panda_link0") == pytest.approx(2.9)


def _box_scene(backend, panda, **kwargs):
    box = pb.Box("box", size=(0.1, 0.06, 0.04), mass=0.5, **kwargs)
    # the arm stands 1.5 m away: the box meets only the ground
    return pb.make_engine(backend, panda.path, objects=[box], dt=0.001, home=panda.home)


def test_set_object_pose_moves_and_sets_velocity(backend, panda):
    with _box_scene(backend, panda, position=(1.5, 0.0, 0.5)) as eng:
        quat = np.array([np.cos(0.3), 0.0, 0.0, np.sin(0.3)])
        eng.set_object_pose("box", (1.4, 0.2, 0.8), 2.0 * quat, linear_velocity=(0.3, 0, 0))
        pose = eng.object_pose("box")
        np.testing.assert_allclose(pose.position, [1.4, 0.2, 0.8], atol=1e-9)
        # normalised, and the same rotation (q or -q)
        assert abs(abs(float(pose.quaternion @ quat)) - 1.0) < 1e-9
        lin, ang = eng.object_velocity("box")
        np.testing.assert_allclose(lin, [0.3, 0, 0], atol=1e-9)
        np.testing.assert_allclose(ang, 0.0, atol=1e-9)
        with pytest.raises(pb.InvalidArgument, match="zero quaternion"):
            eng.set_object_pose("box", (1.4, 0.2, 0.8), (0, 0, 0, 0))


def test_free_fall_follows_set_gravity(backend, panda):
    with _box_scene(backend, panda, position=(1.5, 0.0, 5.0)) as eng:
        eng.set_gravity((1.0, -2.0, -5.0))
        eng.apply_pd_control(panda.home, kp=400, kd=40, gravity_compensation=True)
        eng.step(200)  # 0.2 s of free fall, far above the ground
        lin, _ = eng.object_velocity("box")
        np.testing.assert_allclose(lin, 0.2 * np.array([1.0, -2.0, -5.0]), rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("friction, slides", [(1.0, False), (0.1, True)])
def test_friction_decides_whether_a_box_slides_on_a_tilted_ground(backend, panda, friction,
                                                                  slides):
    """Gravity tilted by 20°: the box holds when mu > tan 20° = 0.36 and slides when below.
    (MuJoCo combines two geoms' friction by their maximum, PyBullet by their product; with
    both set alike each side of the threshold is the same.)"""
    with _box_scene(backend, panda, position=(1.5, 0.0, 0.02)) as eng:
        tilt = np.radians(20.0)
        for body in ("box", pb.GROUND):
            eng.set_friction(body, friction)
        eng.apply_pd_control(panda.home, kp=400, kd=40, gravity_compensation=True)
        eng.step(300)  # settle on the ground first, under straight gravity
        eng.set_gravity((9.81 * np.sin(tilt), 0.0, -9.81 * np.cos(tilt)))
        start = eng.object_pose("box").position
        eng.step(500)
        moved = float(eng.object_pose("box").position[0] - start[0])
        if slides:
            # a = g (sin - mu cos) at the lower combined friction; at least half of it in 0.5 s
            assert moved > 0.25 * 9.81 * (np.sin(tilt) - friction * np.cos(tilt)) * 0.5 ** 2
        else:
            assert abs(moved) < 1e-3


def _world_angular_velocity(q0, q1, dt: float) -> np.ndarray:
    """From two (w, x, y, z) orientations dt apart: omega = 2 (q1 - q0)/dt * conj(q_mid)."""
    if q0 @ q1 < 0:
        q1 = -q1
    qd, qm = (q1 - q0) / dt, (q0 + q1) / 2
    w, x, y, z = qm
    conj = np.array([w, -x, -y, -z])
    a, b = qd, conj
    prod = np.array([a[0] * b[0] - a[1:] @ b[1:],
                     *(a[0] * b[1:] + b[0] * a[1:] + np.cross(a[1:], b[1:]))])
    return 2 * prod[1:] / (qm @ qm)


def test_object_angular_velocity_is_in_the_world_frame(backend, panda):
    """A domino, yawed 30° and tilted 12°, toppling about its bottom edge: the reported angular
    velocity matches the one differentiated from its world orientation. (MuJoCo stores a free
    body's angular velocity in the body frame; the interface converts it. Reported in the body
    frame it would be off by about half its size at this pose.)"""
    tilt = np.radians(12.0)
    yaw = (np.cos(np.radians(15.0)), 0.0, 0.0, np.sin(np.radians(15.0)))
    roll = (np.cos(tilt / 2), np.sin(tilt / 2), 0.0, 0.0)
    w1, v1, w2, v2 = yaw[0], np.array(yaw[1:]), roll[0], np.array(roll[1:])
    quat = (w1 * w2 - v1 @ v2, *(w1 * v2 + w2 * v1 + np.cross(v1, v2)))
    height = 0.2 * np.cos(tilt) + 0.05 * np.sin(tilt) + 0.001  # its lowest edge 1 mm up
    domino = pb.Box("box", size=(0.04, 0.1, 0.4), mass=0.5, position=(1.5, 0.0, height),
                    orientation=quat)
    with pb.make_engine(backend, panda.path, objects=[domino], dt=0.001, home=panda.home) as eng:
        eng.apply_pd_control(panda.home, kp=400, kd=40, gravity_compensation=True)
        eng.step(20)  # landed on its edge
        worst, peak = 0.0, 0.0
        for _ in range(280):
            q0 = eng.object_pose("box").quaternion
            _, omega = eng.object_velocity("box")
            eng.step(1)
            _, omega_next = eng.object_velocity("box")
            numeric = _world_angular_velocity(q0, eng.object_pose("box").quaternion, eng.dt)
            worst = max(worst, float(np.abs(numeric - (omega + omega_next) / 2).max()))
            peak = max(peak, float(np.abs(omega).max()))
        assert peak > 0.3, "the domino should be toppling"
        assert worst < 0.05 * peak  # measured 0.3% (MuJoCo) and 3% (PyBullet) of the peak
