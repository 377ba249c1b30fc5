"""Bad input gets a PhysicsBridgeError that names the file, element or name and what to do."""

from __future__ import annotations

import pytest

import physics_bridge as pb
from physics_bridge.robots import bundled_robot

PENDULUM = """<robot name="pendulum">
  <link name="base"/>
  <link name="arm"><inertial><origin xyz="0 0 -0.5"/><mass value="1"/>
    <inertia ixx="{ixx}" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="hinge" type="revolute"><parent link="base"/><child link="arm"/>
    <axis xyz="0 1 0"/><limit effort="10" lower="-3" upper="3" velocity="5"/></joint>
</robot>"""


def test_unknown_backend_lists_installed_ones():
    with pytest.raises(pb.BackendNotAvailable) as err:
        pb.make_engine("gazebo", bundled_robot("panda").path)
    for name in pb.available_backends():
        assert name in str(err.value)


def test_missing_file_names_the_file(backend, tmp_path):
    with pytest.raises(pb.ModelLoadError, match="nope.urdf.*not found"):
        pb.make_engine(backend, tmp_path / "nope.urdf")


def test_malformed_xml_gives_line_and_column(backend, tmp_path):
    path = tmp_path / "broken.urdf"
    path.write_text('<robot name="x">\n  <link name="a">\n</robot>\n')
    with pytest.raises(pb.ModelLoadError, match=r"broken.urdf.*line 3"):
        pb.make_engine(backend, path)


def test_dangling_joint_reference_names_the_joint(backend, tmp_path):
    path = tmp_path / "dangling.urdf"
    path.write_text(PENDULUM.format(ixx=0.01).replace('<child link="arm"/>', '<child link="ghost"/>'))
    with pytest.raises(pb.ModelLoadError, match="hinge.*ghost"):
        pb.make_engine(backend, path)


def test_non_physical_inertia_is_refused_in_both_engines(backend, tmp_path):
    path = tmp_path / "triangle.urdf"
    path.write_text(PENDULUM.format(ixx=0.05))  # 0.01 + 0.01 < 0.05
    with pytest.raises(pb.ModelLoadError, match="arm"):
        pb.make_engine(backend, path)


def test_unknown_link_lists_valid_names(backend, tmp_path):
    path = tmp_path / "pendulum.urdf"
    path.write_text(PENDULUM.format(ixx=0.01))
    with pb.make_engine(backend, path, ground=False) as eng:
        with pytest.raises(pb.UnknownNameError, match="valid link names: base, arm"):
            eng.link_pose("hand")


def test_pybullet_refusing_a_joint_without_limits_names_the_joint_and_the_repair(tmp_path):
    """PyBullet refuses a revolute joint with no <limit> (MuJoCo loads it) and says why only
    in its C++ log; the error names the joint and what to do."""
    from urdf_tools.cli import main as urdf_fix

    path = tmp_path / "pendulum.urdf"
    path.write_text(PENDULUM.format(ixx="0.01").replace(
        '<limit effort="10" lower="-3" upper="3" velocity="5"/>', ""))
    with pytest.raises(pb.ModelLoadError, match="joint hinge has no <limit> element.*urdf-fix"):
        pb.make_engine("pybullet", path)
    assert urdf_fix([str(path), "-o", str(tmp_path / "out")]) in (0, 1)
    with pb.make_engine("pybullet", tmp_path / "out" / "pendulum.urdf") as eng:
        assert eng.joint_names == ("hinge",)


def test_a_load_error_sends_to_urdf_fix_only_what_urdf_fix_repairs(backend, tmp_path):
    """A duplicate link name is refused by urdf-fix too (exit 2), so the advice is to fix the
    file; an inverted limit is one urdf-fix repairs, so it is named."""
    fine = PENDULUM.format(ixx="0.01")
    duplicate = tmp_path / "duplicate.urdf"
    duplicate.write_text(fine.replace('<link name="base"/>',
                                      '<link name="base"/><link name="arm"/>'))
    with pytest.raises(pb.ModelLoadError, match="2 links are named 'arm'") as err:
        pb.make_engine(backend, duplicate)
    assert str(err.value).endswith("Fix the element in the file")
    inverted = tmp_path / "inverted.urdf"
    inverted.write_text(fine.replace('lower="-3" upper="3"', 'lower="3" upper="-3"'))
    with pytest.raises(pb.ModelLoadError, match="or run `urdf-fix` on it"):
        pb.make_engine(backend, inverted)
