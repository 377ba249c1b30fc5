"""Inputs that crash or silently corrupt a raw engine load safely through make_engine, or are
refused with an error naming the file and element before any engine sees them."""

from __future__ import annotations

import glob
import os
import struct
import subprocess
import sys
import tempfile
import textwrap

import numpy as np
import pytest

import physics_bridge as pb
from physics_bridge.model.meshes import is_ascii_stl

LINK = """<link name="{name}"><inertial><mass value="1"/>
  <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>{geom}</link>"""
JOINT = """<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>
  <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="10" velocity="1"/></joint>"""


def two_link_urdf(root_last: bool = False, joint_names=("j1",), geom: str = "") -> str:
    links = [LINK.format(name="base", geom=""), LINK.format(name="arm", geom=geom)]
    if root_last:
        links.reverse()
    joints = [JOINT.format(name=n, parent="base", child="arm") for n in joint_names[:1]]
    if len(joint_names) > 1:  # a second arm link under a joint of the same name
        links.append(LINK.format(name="arm2", geom=""))
        joints.append(JOINT.format(name=joint_names[1], parent="arm", child="arm2"))
    return f'<robot name="t">{"".join(links)}{"".join(joints)}</robot>'


def write(tmp_path, text: str, name="robot.urdf"):
    path = tmp_path / name
    path.write_text(text)
    return path


def raw_pybullet_exit_code(path) -> int:
    code = textwrap.dedent(f"""
        import pybullet as p
        p.connect(p.DIRECT)
        p.loadURDF({str(path)!r}, useFixedBase=True, flags=p.URDF_MAINTAIN_LINK_ORDER)
    """)
    return subprocess.run([sys.executable, "-c", code], capture_output=True).returncode


def test_raw_pybullet_crashes_when_the_root_link_is_not_first(tmp_path):
    """The measured hazard behind root_link_first: a crash (negative or 134), not an error."""
    assert raw_pybullet_exit_code(write(tmp_path, two_link_urdf(root_last=False))) == 0
    assert raw_pybullet_exit_code(write(tmp_path, two_link_urdf(root_last=True))) not in (0, 1)


def test_root_link_last_loads_in_both_engines_with_equal_dynamics(tmp_path):
    path = write(tmp_path, two_link_urdf(root_last=True))
    engines = [pb.make_engine(b, path, ground=False) for b in ("mujoco", "pybullet")]
    q = np.array([0.3])
    grav = [e.gravity_torques(q) for e in engines]
    mass = [e.mass_matrix(q) for e in engines]
    assert engines[1].model.root_link == "base"
    np.testing.assert_allclose(grav[0], grav[1], atol=1e-12)
    np.testing.assert_allclose(mass[0], mass[1], atol=1e-12)
    for e in engines:
        e.close()


@pytest.mark.parametrize("backend", ["mujoco", "pybullet"])
def test_duplicate_joint_names_are_refused_before_the_engine(tmp_path, backend):
    """Raw PyBullet segfaults on two joints of one name; make_engine names them instead."""
    path = write(tmp_path, two_link_urdf(joint_names=("j1", "j1")))
    with pytest.raises(pb.ModelLoadError, match=r"joint\[j1\].*2 joints are named 'j1'"):
        pb.make_engine(backend, path)


def ascii_stl(path, size=0.1):
    """A closed box as ASCII STL."""
    import trimesh
    box = trimesh.creation.box(extents=(size, size, size))
    path.write_text(trimesh.exchange.stl.export_stl_ascii(box))
    return path


def test_ascii_stl_gets_its_collision_in_both_engines(tmp_path, monkeypatch):
    monkeypatch.setenv("PHYSICS_BRIDGE_CACHE", str(tmp_path / "cache"))
    mesh = ascii_stl(tmp_path / "box.stl")
    assert is_ascii_stl(mesh)
    geom = ('<collision><origin xyz="0.3 0 0"/><geometry><mesh filename="box.stl"/>'
            "</geometry></collision>")
    path = write(tmp_path, two_link_urdf(geom=geom))
    box = pb.Box("probe", size=(0.05,) * 3, mass=0.0, position=(0.3, 0.0, 0.0))
    for backend in ("mujoco", "pybullet"):
        with pb.make_engine(backend, path, objects=[box], ground=False,
                            gravity=(0, 0, 0)) as eng:
            eng.step()
            touching = {c.body_a for c in eng.contact_forces("probe")}
            assert touching == {"probe"}, backend  # the link's box mesh touches the probe
    converted = glob.glob(str(tmp_path / "cache" / "meshes" / "*" / "box.stl"))
    assert len(converted) == 1 and not is_ascii_stl(converted[0])
    size = os.path.getsize(converted[0])
    assert size == 84 + 50 * struct.unpack("<I", open(converted[0], "rb").read()[80:84])[0]


def test_a_failed_pybullet_load_leaves_no_temporary_file(tmp_path, monkeypatch):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    mesh = tmp_path / "part.ply"  # PyBullet refuses PLY with a clean error
    import trimesh
    trimesh.creation.box().export(mesh)
    geom = '<visual><geometry><mesh filename="part.ply"/></geometry></visual>'
    path = write(tmp_path, two_link_urdf(geom=geom))
    from physics_bridge.backends.pybullet_ import PyBulletEngine
    model = pb.load_robot_model(path)
    monkeypatch.setattr("physics_bridge.backends.pybullet_.with_readable_meshes",
                        lambda root, formats, source=None: None)  # hand PyBullet the PLY
    with pytest.raises(pb.ModelLoadError, match="PyBullet cannot load"):
        PyBulletEngine(model, (), 0.002, (0, 0, -9.81), True, True, False)
    assert list((tmp_path / "tmp").iterdir()) == []


def test_converted_meshes_keep_their_own_materials(tmp_path):
    """trimesh's defaults would write every converted mesh's material to one material.mtl, so
    the last one written would colour them all."""
    import trimesh
    from physics_bridge.model.meshes import convert_mesh
    out = tmp_path / "out"
    out.mkdir()
    for name, colour in (("red", [255, 0, 0, 255]), ("blue", [0, 0, 255, 255])):
        box = trimesh.creation.box()
        box.visual = trimesh.visual.TextureVisuals(
            uv=np.zeros((len(box.vertices), 2)),
            material=trimesh.visual.material.SimpleMaterial(diffuse=colour))
        box.export(tmp_path / f"{name}.glb")
        convert_mesh(tmp_path / f"{name}.glb", out / f"{name}.obj")
    for name, kd in (("red", "Kd 1.00000000 0.00000000 0.00000000"),
                     ("blue", "Kd 0.00000000 0.00000000 1.00000000")):
        assert f"mtllib {name}.mtl" in (out / f"{name}.obj").read_text()
        assert kd in (out / f"{name}.mtl").read_text()
    assert not (out / "material.mtl").exists()


def test_duplicate_joints_exit_2_in_urdf_fix_and_check_with_nothing_written(tmp_path, capsys):
    from commands.cli import main as physics_bridge
    from urdf_tools.cli import main as urdf_fix
    path = write(tmp_path, two_link_urdf(joint_names=("j1", "j1")))
    before = path.read_bytes()
    out = tmp_path / "out"
    assert urdf_fix([str(path), "-o", str(out)]) == 2
    assert physics_bridge(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert "robot.urdf" in err and "joint[j1]" in err and "Traceback" not in err
    assert not out.exists() and [p.name for p in tmp_path.iterdir()] == ["robot.urdf"]
    assert path.read_bytes() == before


def test_a_joint_that_turns_only_a_point_mass_on_its_axis_loads_in_pybullet(tmp_path):
    """M(q) is singular there (the joint moves no inertia); the adapter's damping bound inverts
    M at load and used to fail with numpy's LinAlgError instead of loading a valid URDF."""
    tip = ('<link name="tip"><inertial><mass value="0.5"/><inertia ixx="0" iyy="0" izz="0" '
           'ixy="0" ixz="0" iyz="0"/></inertial></link>')
    joint = JOINT.format(name="j2", parent="arm", child="tip")
    path = tmp_path / "point.urdf"
    path.write_text(two_link_urdf().replace("</robot>", tip + joint + "</robot>"))
    with pb.make_engine("pybullet", path, ground=False) as eng:
        assert eng.joint_names == ("j1", "j2")
        m = eng.mass_matrix(np.zeros(2))
        assert abs(m[1, 1]) < 1e-9 and m[0, 0] == pytest.approx(0.01)  # the arm alone


DEGREE_ARM = """<mujoco model="deg"><worldbody>
 <body name="l1" pos="0 0 0.1"><joint name="j1" type="hinge" axis="0 0 1" range="-90 90"/>
  <geom type="capsule" size="0.03" fromto="0 0 0 0 0 0.3" mass="1"/>
  <body name="l2" pos="0 0 0.3" euler="0 30 0"><joint name="j2" type="hinge" axis="0 1 0"
    range="-90 90"/><geom type="capsule" size="0.03" fromto="0 0 0 0 0 0.3" mass="1"/>
   <body name="l3" pos="0 0 0.3"><joint name="j3" type="slide" axis="0 0 1" range="-0.05 0.1"/>
    <geom type="capsule" size="0.03" fromto="0 0 0 0 0 0.2" mass="0.5"/></body></body></body>
</worldbody></mujoco>"""


def test_an_mjcf_in_degrees_keeps_its_joint_ranges(tmp_path, backend):
    """MuJoCo reads an MJCF's angles in degrees by default; the engine set the model's limits
    (radians) on the spec, which converted them again: ±90° was simulated as ±1.57° while
    `model.lower` said ±90°, and a PD target of 1 rad stopped at 0.03 rad in MuJoCo only."""
    path = tmp_path / "deg.xml"
    path.write_text(DEGREE_ARM)
    eng = pb.make_engine(backend, path, dt=1e-3, ground=False)
    try:
        assert eng.model.upper[:2] == pytest.approx([np.pi / 2] * 2, rel=1e-12)
        assert eng.model.upper[2] == pytest.approx(0.1, rel=1e-12)  # a slide stays in metres
        eng.reset(np.zeros(3))
        eng.apply_pd_control([0.0, 1.0, 0.0], kp=200, kd=10, gravity_compensation=True)
        assert eng.step(2000).q[1] == pytest.approx(1.0, abs=2e-3)
        eng.reset(np.zeros(3))
        eng.apply_pd_control([0.0, 2.5, 0.0], kp=200, kd=10, gravity_compensation=True)
        assert eng.step(2000).q[1] == pytest.approx(np.pi / 2, abs=0.02)  # held at 90°
    finally:
        eng.close()


BOX_STL = struct.pack("<80sI", b"", 1) + struct.pack("<12fH", 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0)


def _mesh_hazard(tmp_path, kind: str) -> str:
    """A mesh reference of the kind, with what the user would have beside the URDF."""
    if kind == "symlink_loop":
        os.symlink("b.stl", tmp_path / "a.stl")
        os.symlink("a.stl", tmp_path / "b.stl")
        return "a.stl"
    if kind == "folder_loop":
        os.symlink("loop", tmp_path / "loop")
        return "loop/x.stl"
    if kind == "no_extension":
        (tmp_path / "box").write_bytes(BOX_STL)
        return "box"
    if kind == "system_file":
        return "/etc/passwd"
    (tmp_path / "junk.dae").write_text("<not-collada")
    return "junk.dae"


# PyBullet reads COLLADA itself, so only MuJoCo converts (and can refuse) a broken one
MESH_HAZARDS = [(b, k) for b in pb.available_backends()
                for k in ("symlink_loop", "folder_loop", "no_extension", "system_file",
                          "junk_collada") if not (k == "junk_collada" and b == "pybullet")]


@pytest.mark.parametrize("backend,kind", MESH_HAZARDS)
def test_a_mesh_no_engine_can_read_is_a_load_error_naming_the_link(tmp_path, backend, kind):
    """A symlink loop (RuntimeError from Path.resolve), a mesh without an extension or at
    /etc/passwd (NotImplementedError from trimesh) and a broken COLLADA file left make_engine,
    check and train with a raw exception: exit 3, 'a bug in physics-bridge'."""
    ref = _mesh_hazard(tmp_path, kind)
    geom = f'<collision><geometry><mesh filename="{ref}"/></geometry></collision>'
    path = write(tmp_path, two_link_urdf(geom=geom))
    with pytest.raises(pb.ModelLoadError) as caught:
        pb.make_engine(backend, path, ground=False).close()
    text = str(caught.value)
    assert str(path) in text and "link[arm]" in text, text
    expected = {"symlink_loop": "symlink", "folder_loop": "symlink", "no_extension": "not a mesh",
                "system_file": "not a mesh", "junk_collada": "cannot read the mesh"}[kind]
    assert expected in text, text


@pytest.mark.parametrize("edit,names", [
    (('mass="1"/>', 'mass="nan"/>'), ["mass='nan'", "<geom", "finite"]),
    (('range="-90 90"/>', 'range="90 -90"/>'), ["<joint name='j1'>", "above upper", "Swap"]),
], ids=["mass_nan", "range_inverted"])
def test_an_mjcf_value_the_urdf_path_refuses_is_refused_too(tmp_path, edit, names):
    """MuJoCo warned about a NaN mass and gave the body its density's mass instead, and left
    a joint whose range was upside down unlimited; both loaded, and check said the engines
    agree. The URDF path refuses both, naming the element."""
    path = tmp_path / "arm.xml"
    path.write_text(DEGREE_ARM.replace(*edit, 1))
    with pytest.raises(pb.ModelLoadError) as caught:
        pb.load_robot_model(path)
    for name in [str(path), *names]:
        assert name in str(caught.value), str(caught.value)
