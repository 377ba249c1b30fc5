"""One broken URDF per defect class: its finding code, and the repair or clean error expected."""

import hashlib
import json
from pathlib import Path

import mujoco
import numpy as np
import pybullet as p
import pytest

from urdf_tools import check, load
from urdf_tools.cli import main
from physics_bridge.model.inertia import triangle_margin

FIX = Path(__file__).parent / "fixtures" / "urdf"

# fixture -> (expected finding code, expected outcome). Outcome "fixed" means exit 0, a change
# with that code, and the finding marked fixed; "exit2" means a clean error; "reported" means
# exit 0 with the finding reported but no automatic repair (it needs information we lack).
DEFECTS = {
    "missing_inertial": ("INERTIAL_MISSING", "fixed"),
    "zero_mass": ("MASS_INVALID", "fixed"),
    "negative_mass": ("MASS_INVALID", "fixed"),
    "bad_number": ("MASS_INVALID", "fixed"),
    "not_positive_definite": ("INERTIA_NOT_PD", "fixed"),
    "triangle": ("INERTIA_TRIANGLE", "fixed"),
    "placeholder_inertia": ("INERTIA_IMPLAUSIBLE", "fixed"),
    "massless_inertia": ("INERTIA_MASSLESS", "fixed"),
    "com_outside": ("COM_OUTSIDE", "fixed"),
    "no_collision": ("COLLISION_MISSING", "fixed"),
    "nonconvex_collision": ("COLLISION_NONCONVEX", "reported"),
    "no_limit": ("LIMIT_MISSING", "fixed"),
    "inverted_limit": ("LIMIT_INVERTED", "fixed"),
    "zero_effort": ("EFFORT_MISSING", "reported"),
    "zero_velocity": ("VELOCITY_MISSING", "reported"),
    "continuous": ("JOINT_CONTINUOUS", "reported"),
    "no_dynamics": ("DYNAMICS_MISSING", "reported"),
    "mimic": ("MIMIC_JOINT", "reported"),
    "mimic_broken": ("MIMIC_BROKEN", "fixed"),
    "gazebo_tag": ("GAZEBO_TAG", "fixed"),
    "transmission_tag": ("TRANSMISSION_TAG", "fixed"),
    "ply_mesh": ("MESH_FORMAT", "converted"),
    "mm_units": ("MESH_UNITS", "fixed"),
    "missing_mesh": ("MESH_MISSING", "exit2"),
    "package_uri": ("MESH_MISSING", "exit2"),
    "two_roots": ("TREE_MULTIPLE_ROOTS", "exit2"),
    "cycle": ("TREE_CYCLE", "exit2"),
    "duplicate_link": ("NAME_DUPLICATE", "exit2"),
    "dangling_joint": ("JOINT_DANGLING", "exit2"),
    "bad_joint_type": ("JOINT_TYPE_INVALID", "exit2"),
}


def fingerprint(path: Path):
    return hashlib.sha256(path.read_bytes()).hexdigest(), path.stat().st_mtime_ns


def load_both(urdf: Path):
    """Load in raw MuJoCo and raw PyBullet; returns (MjModel, pybullet masses per link)."""
    model = mujoco.MjModel.from_xml_path(str(urdf))
    client = p.connect(p.DIRECT)
    try:
        body = p.loadURDF(str(urdf), useFixedBase=True, flags=p.URDF_USE_INERTIA_FROM_FILE,
                          physicsClientId=client)
        masses = {p.getJointInfo(body, i, physicsClientId=client)[12].decode():
                  p.getDynamicsInfo(body, i, physicsClientId=client)[0]
                  for i in range(p.getNumJoints(body, physicsClientId=client))}
    finally:
        p.disconnect(client)
    return model, masses


@pytest.mark.parametrize("name,advice,not_advised", [
    ("package_uri", "--package fixture_meshes=DIR", None),
    ("missing_mesh", "read from the URDF's folder", "--package")])
def test_a_missing_mesh_gets_advice_that_can_help(name, advice, not_advised, capsys):
    """A missing relative mesh path was told to pass --package NAME=DIR, which only redirects
    package:// URIs."""
    assert main([str(FIX / f"{name}.urdf"), "--check"]) == 2
    err = capsys.readouterr().err
    assert advice in err and (not_advised is None or not_advised not in err), err


def test_fixture_set_has_one_file_per_defect_class():
    files = {f.stem for f in FIX.glob("*.urdf")} - {"clean", "malformed"}
    assert files == set(DEFECTS)
    assert len({code for code, _ in DEFECTS.values()}) >= 20


@pytest.mark.parametrize("name", sorted(DEFECTS))
def test_finding_code(name):
    code, _ = DEFECTS[name]
    result = check(load(FIX / f"{name}.urdf"))
    assert code in result.codes()


def test_clean_fixture_has_no_errors_or_warnings(capsys):
    result = check(load(FIX / "clean.urdf"))
    assert [f.code for f in result.findings if f.severity != "info"] == []
    assert main([str(FIX / "clean.urdf"), "--check"]) == 0


@pytest.mark.parametrize("name", sorted(DEFECTS))
def test_outcome(name, tmp_path, capsys):
    code, outcome = DEFECTS[name]
    src = FIX / f"{name}.urdf"
    before = fingerprint(src)
    out = tmp_path / "out"
    # the repair is under test here; tests/test_urdf_picture.py draws pictures of odd fixtures
    rc = main([str(src), "-o", str(out), "--json", "--no-picture"])
    captured = capsys.readouterr()
    assert fingerprint(src) == before
    assert "Traceback" not in captured.err
    if outcome == "exit2":
        assert rc == 2
        assert not out.exists()
        assert str(src) in captured.err and "line " in captured.err
        return
    assert rc == 0, captured.err
    report = json.loads((out / "report.json").read_text())
    rows = [f for f in report["findings"] if f["code"] == code]
    assert rows
    changes = {c["code"] for c in report["changes"]}
    if outcome == "fixed":
        assert code in changes
        assert all(f["fixed"] for f in rows)
    urdf = out / "arm.urdf"
    model, masses = load_both(urdf)
    mj = mujoco.MjModel.from_xml_path(str(out / "arm.xml"))
    for link, mass in masses.items():
        assert model.body(link).mass[0] == pytest.approx(mass, abs=1e-9)
    assert mj.nkey == 1 and mj.nu >= 1
    assert report["validation"]["warnings"] == []
    assert report["validation"]["gravity_torque_max_error_Nm"] < 1e-6
    if outcome == "converted":
        assert not list(out.rglob("*.ply")) and list(out.rglob("*.obj"))


def test_triangle_fix_is_small_and_valid(tmp_path, capsys):
    assert main([str(FIX / "triangle.urdf"), "-o", str(tmp_path / "o"), "--json"]) == 0
    model = mujoco.MjModel.from_xml_path(str(tmp_path / "o" / "arm.urdf"))
    d = np.sort(model.body("link2").inertia)
    assert triangle_margin(d) >= 0
    # before: (0.001, 0.001, 0.0035) violates by 0.0015; the least-squares fix moves each moment
    # by 0.0015/3 = 5e-4, where an isotropic average would move 1.67e-3.
    assert np.abs(d - [0.0015, 0.0015, 0.003]).max() == pytest.approx(0, abs=2e-6)


def test_mimic_becomes_equality_and_no_motor(tmp_path, capsys):
    assert main([str(FIX / "mimic.urdf"), "-o", str(tmp_path / "o")]) == 0
    m = mujoco.MjModel.from_xml_path(str(tmp_path / "o" / "arm.xml"))
    assert m.neq == 1 and m.nu == 1
    assert m.actuator_ctrlrange[0].tolist() == pytest.approx([-50, 50])


def test_package_uri_resolves_with_package_argument(tmp_path, capsys):
    rc = main([str(FIX / "package_uri.urdf"), "-o", str(tmp_path / "o"),
               "--package", f"fixture_meshes={FIX / 'meshes'}"])
    assert rc == 0
    text = (tmp_path / "o" / "arm.urdf").read_text()
    assert "package://" not in text and 'filename="meshes/collision/box.stl"' in text


def test_malformed_xml_reports_line_and_column(capsys):
    assert main([str(FIX / "malformed.urdf")]) == 2
    err = capsys.readouterr().err
    assert "line 7, column 1" in err and "Traceback" not in err


def test_unreadable_and_missing_input(tmp_path, capsys):
    assert main([str(tmp_path / "nope.urdf")]) == 2
    binary = tmp_path / "bin.urdf"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    assert main([str(binary)]) == 2
    err = capsys.readouterr().err
    assert "file not found" in err and "UTF-8" in err and "Traceback" not in err


def test_check_mode_writes_nothing_and_exits_1(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main([str(FIX / "triangle.urdf"), "--check"]) == 1
    assert list(tmp_path.iterdir()) == []


def test_profile_sets_dynamics(tmp_path, capsys):
    prof = tmp_path / "p.yaml"
    prof.write_text("robot: arm\nsource: test\njoints:\n  joint2: {damping: 2.5, frictionloss: "
                    "0.3, armature: 0.05}\n")
    assert main([str(FIX / "no_dynamics.urdf"), "-o", str(tmp_path / "o"), "--profile",
                 str(prof)]) == 0
    m = mujoco.MjModel.from_xml_path(str(tmp_path / "o" / "arm.xml"))
    j = m.joint("joint2")
    assert m.dof_damping[j.dofadr[0]] == pytest.approx(2.5)
    assert m.dof_frictionloss[j.dofadr[0]] == pytest.approx(0.3)
    assert m.dof_armature[j.dofadr[0]] == pytest.approx(0.05)
