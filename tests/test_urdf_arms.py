"""The three arms shipped with pybullet_data, end to end, checked in the raw engines."""

import hashlib
import json

import mujoco
import numpy as np
import pybullet as p
import pytest

from physics_bridge.model.inertia import nearest_valid_inertia, principal_moments, triangle_margin
from physics_bridge.robots import ROBOTS
from urdf_tools.cli import main

ARMS = sorted(ROBOTS)


@pytest.fixture(scope="module")
def fixed(tmp_path_factory):
    out = {}
    for name in ARMS:
        src = ROBOTS[name].shipped_path
        before = (hashlib.sha256(src.read_bytes()).hexdigest(), src.stat().st_mtime_ns)
        folder = tmp_path_factory.mktemp(name) / "out"
        # the Panda's picture is drawn by the demo test; here the repair is under test
        rc = main([str(src), "-o", str(folder), "--json", "--no-picture"])
        after = (hashlib.sha256(src.read_bytes()).hexdigest(), src.stat().st_mtime_ns)
        stem = json.loads((folder / "report.json").read_text())["robot"] if rc == 0 else name
        out[name] = (rc, folder, before == after, stem)
    return out


def raw_pybullet(urdf):
    """Masses per link and captured stdout (warnings) of a raw PyBullet load."""
    from urdf_tools.validate import captured_output
    sink = []
    client = p.connect(p.DIRECT)
    try:
        with captured_output(sink):
            body = p.loadURDF(str(urdf), useFixedBase=False, flags=p.URDF_USE_INERTIA_FROM_FILE,
                              physicsClientId=client)
        masses = {p.getBodyInfo(body, physicsClientId=client)[0].decode():
                  p.getDynamicsInfo(body, -1, physicsClientId=client)[0]}
        damping = {}
        for i in range(p.getNumJoints(body, physicsClientId=client)):
            info = p.getJointInfo(body, i, physicsClientId=client)
            masses[info[12].decode()] = p.getDynamicsInfo(body, i, physicsClientId=client)[0]
            damping[info[1].decode()] = info[6]
    finally:
        p.disconnect(client)
    return masses, damping, sink


@pytest.mark.parametrize("name", ARMS)
def test_arm_loads_in_both_raw_engines_with_equal_masses(fixed, name):
    rc, folder, unchanged, stem = fixed[name]
    assert rc == 0 and unchanged
    from urdf_tools.validate import captured_output
    sink = []
    with captured_output(sink):
        model = mujoco.MjModel.from_xml_path(str(folder / f"{stem}.urdf"))
        mjcf = mujoco.MjModel.from_xml_path(str(folder / f"{stem}.xml"))
    masses, _, pb_sink = raw_pybullet(folder / f"{stem}.urdf")
    assert sink == [] and pb_sink == []
    for link, mass in masses.items():
        assert model.body(link).mass[0] == pytest.approx(mass, abs=1e-9)
        assert mjcf.body(link).mass[0] == pytest.approx(mass, abs=1e-9)
    report = json.loads((folder / "report.json").read_text())
    assert report["validation"]["gravity_torque_max_error_Nm"] < 1e-6
    assert report["validation"]["max_inertia_rel_error"] < 1e-6
    # MJCF extras: a motor per non-mimic joint with the URDF effort, home keyframe, site.
    assert mjcf.nkey == 1 and mjcf.key("home") is not None
    assert mjcf.site("end_effector") is not None
    assert mjcf.nexclude > 0


def test_panda_placeholders_replaced_by_mesh_values(fixed):
    rc, folder, _, _ = fixed["panda"]
    report = json.loads((folder / "report.json").read_text())
    flagged = {f["element"].split("/")[0] for f in report["findings"]
               if f["code"] == "INERTIA_IMPLAUSIBLE"}
    assert len(flagged) == 11      # link0..7, hand, two fingers
    model = mujoco.MjModel.from_xml_path(str(folder / "panda.urdf"))
    link7 = np.sort(model.body("panda_link7").inertia)
    assert link7 == pytest.approx([1.34e-4, 2.53e-4, 3.06e-4], rel=0.05)
    assert model.body("panda_link8").inertia.tolist() == [0.0, 0.0, 0.0]
    mjcf = mujoco.MjModel.from_xml_path(str(folder / "panda.xml"))
    assert mjcf.nu == 8 and mjcf.neq == 1   # finger_joint2 follows finger_joint1
    assert mjcf.actuator("panda_joint1_motor").ctrlrange.tolist() == [-87.0, 87.0]
    assert mjcf.actuator("panda_joint7_motor").forcerange.tolist() == [-12.0, 12.0]


def test_xarm_triangle_repaired_with_smallest_change(fixed):
    rc, folder, _, _ = fixed["xarm6"]
    report = json.loads((folder / "report.json").read_text())
    changes = {c["element"]: c for c in report["changes"] if c["code"] == "INERTIA_TRIANGLE"}
    assert set(changes) == {"link[link2]/inertial", "link[link3]/inertial"}
    before = np.array(changes["link[link2]/inertial"]["before"]["principal"])
    after = np.array(changes["link[link2]/inertial"]["after"]["principal"])
    assert triangle_margin(before) == pytest.approx(0.0030579 + 0.023644 - 0.0269, abs=2e-6)
    assert triangle_margin(after) >= 0
    # Equal moves of deficit/3 on each moment: the least-squares optimum.
    deficit = -triangle_margin(before)
    assert np.abs(after - before) == pytest.approx([deficit / 3] * 3, rel=0.03)
    isotropic = np.full(3, before.mean())
    assert np.linalg.norm(after - before) < 0.05 * np.linalg.norm(isotropic - before)


def test_iiwa_damping_preserved(fixed):
    rc, folder, _, _ = fixed["iiwa"]
    _, damping, _ = raw_pybullet(folder / "lbr_iiwa.urdf")
    movable = [v for k, v in damping.items() if "joint" in k and "ee" not in k]
    assert movable and all(v == pytest.approx(0.5) for v in movable[:7])
    mjcf = mujoco.MjModel.from_xml_path(str(folder / "lbr_iiwa.xml"))
    assert mjcf.dof_damping[:7] == pytest.approx([0.5] * 7)


def test_nearest_valid_inertia_keeps_axes_and_beats_random_valid_tensors():
    rng = np.random.default_rng(1)
    for _ in range(50):
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        d = np.sort(rng.uniform(1e-4, 1e-2, 3))
        d[2] = d[0] + d[1] + rng.uniform(1e-5, 5e-3)     # violates the triangle inequality
        t = q @ np.diag(d) @ q.T
        fixed = nearest_valid_inertia(t)
        assert triangle_margin(principal_moments(fixed)) >= 0
        _, v_new = np.linalg.eigh(fixed)
        _, v_old = np.linalg.eigh(t)
        assert np.abs(np.abs(np.sum(v_new * v_old, axis=0)) - 1).max() < 1e-6
        dist = np.linalg.norm(fixed - t)
        for _ in range(20):   # random valid tensors with the same axes are never closer
            e = np.sort(d * rng.uniform(0.7, 1.3, 3))
            if e[0] + e[1] >= e[2]:
                assert np.linalg.norm(q @ np.diag(e) @ q.T - t) >= dist * (1 - 1e-3)
