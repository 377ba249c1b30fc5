"""Hostile input to urdf-fix: broken, absurd and malicious files, and output folders that
hold someone's data. Each case asserts the exit code, that the message names the file, element
or option, that the inputs are byte-identical afterwards, that nothing stray is left, and that
no traceback is printed (tests/hostile.py)."""

from __future__ import annotations

import json
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import trimesh

from physics_bridge.outputs import MANIFEST
from tests.hostile import (PENDULUM, assert_error, assert_ok, cases, cli, subprocess_cli, tree,
                           unwritable)
from urdf_tools.cli import main

FIX = Path(__file__).parent / "fixtures" / "urdf"
BOX_STL = FIX / "meshes" / "box.stl"


def pendulum(**replace) -> str:
    text = PENDULUM
    for old, new in replace.items():
        text = text.replace(old.replace("_", " "), new)
    return text


def with_mesh(mesh: str, scale: str | None = None) -> str:
    extra = f' scale="{scale}"' if scale else ""
    return PENDULUM.replace('<box size="0.1 0.1 0.5"/>', f'<mesh filename="{mesh}"{extra}/>')


def box_obj() -> str:
    return trimesh.exchange.obj.export_obj(trimesh.creation.box(extents=(0.1, 0.1, 0.1)))


def flat_ascii_stl() -> bytes:
    flat = trimesh.Trimesh(vertices=[[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]],
                           faces=[[0, 1, 2], [1, 3, 2]], process=False)
    return trimesh.exchange.stl.export_stl_ascii(flat).encode()


def chain(n: int) -> str:
    parts = ['<robot name="chain">', '<link name="l0"/>']
    for i in range(1, n + 1):
        parts.append(f'<link name="l{i}"><inertial><origin xyz="0 0 0.05"/><mass value="0.1"/>'
                     '<inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/>'
                     '</inertial></link>')
        parts.append(f'<joint name="j{i}" type="revolute"><parent link="l{i - 1}"/>'
                     f'<child link="l{i}"/><origin xyz="0 0 0.1"/><axis xyz="0 1 0"/>'
                     '<limit lower="-1" upper="1" effort="10" velocity="1"/></joint>')
    return "\n".join(parts + ["</robot>"])


def sphere_arm(radius: str, inertial: bool = True) -> str:
    """Three links of 3, 1 and 2 kg; the 1 kg one carries a collision sphere of `radius`."""
    inert = ('<inertial><mass value="1"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" '
             'iyz="0" izz="0.001"/></inertial>') if inertial else ""
    return f"""<robot name="sph">
<link name="base"><inertial><mass value="3"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01"
  iyz="0" izz="0.01"/></inertial><collision><geometry><box size="0.1 0.1 0.1"/></geometry>
  </collision></link>
<link name="a">{inert}<collision><geometry><sphere radius="{radius}"/></geometry></collision></link>
<link name="b"><inertial><mass value="2"/><inertia ixx="0.004" ixy="0" ixz="0" iyy="0.004"
  iyz="0" izz="0.004"/></inertial><collision><geometry><box size="0.1 0.1 0.2"/></geometry>
  </collision></link>
<joint name="j1" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/>
  <limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
<joint name="j2" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>
  <limit lower="-1" upper="1" effort="10" velocity="1"/></joint></robot>"""


BOMB = """<?xml version="1.0"?>
<!DOCTYPE lolz [<!ENTITY a "aaaaaaaaaa">""" + "".join(
    f'<!ENTITY {chr(98 + i)} "{("&" + chr(97 + i) + ";") * 10}">' for i in range(9)) + """]>
<robot name="&j;"><link name="a"/></robot>"""

DUPLICATE_JOINT = PENDULUM.replace("</robot>", """<link name="arm2"><inertial><mass value="1"/>
  <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="hinge" type="revolute"><parent link="arm"/><child link="arm2"/><axis xyz="0 1 0"/>
  <limit effort="10" lower="-2" upper="2" velocity="5"/></joint></robot>""")

# id -> (files to write, expected names in the message, forbidden text, failure class).
# `in.urdf` is the input; other entries are its meshes.
BAD_INPUT = {
    "malformed_xml": ({"in.urdf": "<robot name='x'>\n<link name='a'>\n</robot>"},
                      ["line 3", "column"], [], "traceback"),
    "empty_file": ({"in.urdf": ""}, ["in.urdf", "malformed XML"], [], "traceback"),
    "binary_garbage": ({"in.urdf": b"\x00\xff\xfe garbage \x89PNG"}, ["in.urdf"], [],
                       "traceback"),
    "undeclared_latin1": ({"in.urdf": PENDULUM.replace("pendulum", "pendul\xe9")
                           .encode("latin-1")}, ["in.urdf", "UTF-8"], [], "traceback"),
    "root_is_not_robot": ({"in.urdf": "<html><body/></html>"}, ["<html>", "expected <robot>"],
                          [], "traceback"),
    "no_link": ({"in.urdf": "<robot name='x'/>"}, ["no <link>"], [], "traceback"),
    "duplicate_joint_name": ({"in.urdf": DUPLICATE_JOINT},
                             ["joint[hinge]", "names must be unique", "line"], ["cycle"],
                             "crash"),
    "duplicate_link_name": ({"in.urdf": PENDULUM.replace('<link name="base"/>',
                                                         '<link name="base"/><link name="base"/>')},
                            ["link[base]", "names must be unique"], ["cycle"], "crash"),
    "missing_parent_link": ({"in.urdf": pendulum(**{'<parent link="base"/>':
                                                    '<parent link="ghost"/>'})},
                            ["joint[hinge]", "ghost"], ["cycle"], "silent_wrong"),
    "missing_child_link": ({"in.urdf": pendulum(**{'<child link="arm"/>':
                                                   '<child link="ghost"/>'})},
                           ["joint[hinge]", "ghost"], ["cycle"], "silent_wrong"),
    "real_cycle": ({"in.urdf": PENDULUM.replace("</robot>", '<joint name="back" type="fixed">'
                                                '<parent link="arm"/><child link="base"/></joint>'
                                                '</robot>')}, ["cycle"], [], "crash"),
    "joint_type_floating": ({"in.urdf": pendulum(**{'type="revolute"': 'type="floating"'})},
                            ["joint[hinge]", "floating"], [], "traceback"),
    "joint_axis_zero": ({"in.urdf": pendulum(**{'<axis xyz="0 1 0"/>': '<axis xyz="0 0 0"/>'})},
                        ["joint[hinge]/axis", "zero"], [], "silent_wrong"),
    "joint_origin_1e30": ({"in.urdf": pendulum(**{'<origin xyz="0 0 1"/>':
                                                  '<origin xyz="1e30 0 0"/>'})},
                          ["joint[hinge]", "1 km"], [], "silent_wrong"),
    "joint_origin_nan": ({"in.urdf": pendulum(**{'<origin xyz="0 0 1"/>':
                                                 '<origin xyz="nan 0 0"/>'})},
                         ["joint[hinge]", "finite"], [], "silent_wrong"),
    "sphere_radius_1e30": ({"in.urdf": sphere_arm("1e30")}, ["link[a]/collision[0]", "1 km"],
                           [], "silent_wrong"),
    "box_size_zero": ({"in.urdf": pendulum(**{'size="0.1 0.1 0.5"': 'size="0 0 0"'})},
                      ["link[arm]/collision[0]", "> 0"], [], "silent_wrong"),
    "box_size_nan": ({"in.urdf": pendulum(**{'size="0.1 0.1 0.5"': 'size="nan 1 1"'})},
                     ["link[arm]/collision[0]", "finite"], [], "silent_wrong"),
    "mesh_scale_zero": ({"in.urdf": with_mesh("box.stl", "0 1 1"), "box.stl": BOX_STL},
                        ["link[arm]/collision[0]", "zero"], ["could not be processed"],
                        "traceback"),
    "mesh_scale_nan": ({"in.urdf": with_mesh("box.stl", "nan 1 1"), "box.stl": BOX_STL},
                       ["link[arm]/collision[0]", "finite"], [], "traceback"),
    # was scaled by 0.001 as millimetres, still 100 km across, and exited 0
    "mesh_scale_1e9": ({"in.urdf": with_mesh("box.stl", "1e9 1e9 1e9"), "box.stl": BOX_STL},
                       ["link[arm]/collision[0]/mesh", "even read as millimetres",
                        "scale attribute"], [], "silent_wrong"),
    "mesh_missing": ({"in.urdf": with_mesh("nope.stl")}, ["link[arm]/collision[0]/mesh",
                                                          "not found"], [], "traceback"),
    "mesh_empty_filename": ({"in.urdf": with_mesh("")}, ["link[arm]/collision[0]/mesh",
                                                         "no filename"], [], "traceback"),
    "mesh_empty_stl": ({"in.urdf": with_mesh("e.stl"), "e.stl": b""},
                       ["link[arm]/collision[0]/mesh", "is empty"], [], "silent_wrong"),
    "mesh_garbage_stl": ({"in.urdf": with_mesh("g.stl"), "g.stl": b"\x00garbage" * 50},
                         ["link[arm]/collision[0]/mesh", "not an STL"], [], "silent_wrong"),
    "mesh_ascii_stl_without_triangles": ({"in.urdf": with_mesh("a.stl"),
                                          "a.stl": b"solid empty\nendsolid empty\n"},
                                         ["link[arm]/collision[0]/mesh", "no triangles"], [],
                                         "silent_wrong"),
    "mesh_flat_ascii_stl": ({"in.urdf": with_mesh("a.stl"), "a.stl": flat_ascii_stl()},
                            ["link[arm]/collision[0]/mesh", "one plane"], [], "silent_wrong"),
    "mesh_obj_without_faces": ({"in.urdf": with_mesh("n.obj"), "n.obj": "v 0 0 0\nhello\n"},
                               ["link[arm]/collision[0]/mesh", "no faces"], [], "silent_wrong"),
    "mesh_flat_obj": ({"in.urdf": with_mesh("f.obj"),
                       "f.obj": "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 4 3\n"},
                      ["link[arm]/collision[0]/mesh", "one plane"], ["encloses no volume, so"],
                      "traceback"),
    "mesh_is_a_directory": ({"in.urdf": with_mesh("d.stl"), "d.stl/x": b"x"},
                            ["link[arm]/collision[0]/mesh", "not found"], [], "traceback"),
    "xml_bomb": ({"in.urdf": BOMB}, ["in.urdf", "amplification"], [], "crash"),
    "external_entity_in_attribute": (
        {"in.urdf": '<?xml version="1.0"?><!DOCTYPE r [<!ENTITY x SYSTEM "file:///etc/passwd">]>'
                    '<robot name="&x;"><link name="a"/></robot>'}, ["in.urdf", "external entity"],
        ["root:"], "code_execution"),
    "xacro_import_os": ({"in.xacro": '<robot xmlns:xacro="http://www.ros.org/wiki/xacro" '
                         'name="r"><link name="${__import__(\'os\').system(\'touch PWNED\')}"/>'
                         '</robot>'}, ["in.xacro", "xacro expansion failed"], [],
                        "code_execution"),
    "xacro_subclasses_escape": (
        {"in.xacro": '<robot xmlns:xacro="http://www.ros.org/wiki/xacro" name="r"><link name="'
                     "${[c for c in ().__class__.__base__.__subclasses__() if c.__name__ == "
                     "'Popen'][0](['touch', 'PWNED'])}\"/></robot>"},
        ["in.xacro", "xacro expansion failed"], [], "code_execution"),
    "xacro_includes_a_file_that_is_not_xml": (
        {"in.xacro": '<robot xmlns:xacro="http://www.ros.org/wiki/xacro" name="r"><link '
                     'name="a"/><xacro:include filename="notes.txt"/></robot>',
         "notes.txt": "user: me\npassword: hunter2\n"},
        ["in.xacro", "xacro expansion failed (in ", "notes.txt", "line and column are in that "
         "file"], ["hunter2"], "silent_wrong"),
    "xacro_open_file": ({"in.xacro": '<robot xmlns:xacro="http://www.ros.org/wiki/xacro" '
                         'name="r"><link name="${open(\'/etc/passwd\').read()}"/></robot>'},
                        ["in.xacro", "xacro expansion failed"], ["root:"], "code_execution"),
}


def _write(folder: Path, files: dict) -> Path:
    for name, content in files.items():
        path = folder / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(content, Path):
            shutil.copyfile(content, path)
        elif isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content)
    return folder / next(iter(files))


@pytest.mark.parametrize("case", cases(BAD_INPUT))
def test_bad_input_exits_2_naming_the_element(case, tmp_path, capsys):
    files, names, forbidden, _cls = BAD_INPUT[case]
    src = _write(tmp_path / "in", files)
    before = tree(tmp_path)
    outcome = cli(main, [src, "-o", tmp_path / "out"], capsys)
    assert_error(outcome, *names)
    for text in forbidden:
        assert text not in outcome.err and text not in outcome.out
    assert tree(tmp_path) == before  # input untouched, no output folder, no temporary left
    assert not (tmp_path / "in" / "PWNED").exists() and not Path("PWNED").exists()


@pytest.mark.hostile("traceback")
@pytest.mark.parametrize("argv,names", [
    (["--density", "nan"], ["--density", "nan"]),
    (["--density", "-5"], ["--density"]),
    (["--density", "0"], ["--density"]),
    (["--profile", "missing.yaml"], ["missing.yaml"]),
    (["--package", "noequals"], ["--package", "NAME=DIR"]),
    (["--package", "pkg=/no/such/folder"], ["/no/such/folder"]),
    (["--xacro-arg", "novalue"], ["--xacro-arg", "name:=value"]),
], ids=["density_nan", "density_negative", "density_zero", "profile_missing",
        "package_malformed", "package_missing_folder", "xacro_arg_malformed"])
def test_bad_options_exit_2_naming_the_option(argv, names, tmp_path, capsys):
    src = _write(tmp_path / "in", {"in.urdf": PENDULUM})
    before = tree(tmp_path)
    outcome = cli(main, [src, "-o", tmp_path / "out", *argv], capsys)
    assert_error(outcome, *names)
    assert tree(tmp_path) == before


@pytest.mark.hostile("traceback")
@pytest.mark.parametrize("profile", ["joints: [1, 2", "just a string", "joints:\n  hinge: 5\n"],
                         ids=["profile_broken_yaml", "profile_not_a_mapping",
                              "profile_joint_not_a_mapping"])
def test_broken_profile_exits_2_naming_it(profile, tmp_path, capsys):
    src = _write(tmp_path / "in", {"in.urdf": PENDULUM, "p.yaml": profile})
    before = tree(tmp_path)
    outcome = cli(main, [src, "-o", tmp_path / "out", "--profile", tmp_path / "in" / "p.yaml"],
                  capsys)
    assert_error(outcome, "p.yaml")
    assert tree(tmp_path) == before


@pytest.mark.hostile("silent_wrong")
def test_profile_with_an_unknown_top_level_key_exits_2_naming_it(tmp_path, capsys):
    """`nosuchjoint: {damping: 1}` without `joints:` exited 0 with '0 changes' and no message:
    the table was skipped in silence."""
    src = _write(tmp_path / "in", {"in.urdf": PENDULUM, "p.yaml": "nosuchjoint: {damping: 1}\n"})
    before = tree(tmp_path)
    outcome = cli(main, [src, "-o", tmp_path / "out", "--profile", tmp_path / "in" / "p.yaml"],
                  capsys)
    assert_error(outcome, "p.yaml", "nosuchjoint", "joints", "links", "density", "under 'joints:'")
    assert tree(tmp_path) == before


@pytest.mark.hostile("silent_wrong")
@pytest.mark.parametrize("table,name,near", [("joints", "hinj", "hinge"), ("links", "arm_2", "arm"),
                                             ("joints", "panda_joint1", None)],
                         ids=["joint_misspelt", "link_misspelt", "another_robots_profile"])
def test_profile_naming_what_the_model_lacks_exits_2(table, name, near, tmp_path, capsys):
    """A profile joint missing from the model was a log warning and an exit 0: its damping was
    dropped, and the report did not say so."""
    key = "damping: 1" if table == "joints" else "density: 500"
    src = _write(tmp_path / "in", {"in.urdf": PENDULUM,
                                   "p.yaml": f"{table}:\n  {name}: {{{key}}}\n"})
    before = tree(tmp_path)
    outcome = cli(main, [src, "-o", tmp_path / "out", "--profile", tmp_path / "in" / "p.yaml"],
                  capsys)
    assert_error(outcome, "p.yaml", repr(name), "not in the model",
                 "hinge" if table == "joints" else "base, arm")
    assert (f"did you mean {near!r}" in outcome.err) == (near is not None)
    assert tree(tmp_path) == before


@pytest.mark.hostile("silent_wrong")
def test_profile_effort_reaches_a_joint_without_a_limit(tmp_path, capsys):
    """A profile's effort and velocity for a continuous joint with no <limit> were dropped in
    silence; the joint now gets a <limit> with just those values."""
    spin = PENDULUM.replace('type="revolute"', 'type="continuous"').replace(
        '<limit effort="10" lower="-2" upper="2" velocity="5"/>', "")
    src = _write(tmp_path / "in", {"in.urdf": spin,
                                   "p.yaml": "joints:\n  hinge: {effort: 7, velocity: 3}\n"})
    assert_ok(cli(main, [src, "-o", tmp_path / "out", "--profile", tmp_path / "in" / "p.yaml"],
                  capsys))
    written = next((tmp_path / "out").glob("*.urdf")).read_text()
    limit = ET.fromstring(written).find("joint/limit")
    assert float(limit.get("effort")) == 7.0 and float(limit.get("velocity")) == 3.0
    assert limit.get("lower") is None and limit.get("upper") is None


@pytest.mark.hostile("traceback")
@pytest.mark.parametrize("what", ["missing", "directory"])
def test_missing_or_directory_input_exits_2(what, tmp_path, capsys):
    src = tmp_path / "robot.urdf"
    if what == "directory":
        src.mkdir()
    outcome = cli(main, [src], capsys)
    assert_error(outcome, "robot.urdf", "not found" if what == "missing" else "not a file")


@pytest.mark.hostile("silent_wrong")
@pytest.mark.parametrize("encoding", ["iso-8859-1", "utf-16"])
def test_declared_encodings_are_read_as_declared(encoding, tmp_path, capsys):
    text = f'<?xml version="1.0" encoding="{encoding.upper()}"?>\n' + \
        PENDULUM.replace('name="arm"', 'name="arm\xe9"').replace('link="arm"', 'link="arm\xe9"')
    src = tmp_path / "in.urdf"
    src.write_bytes(text.encode(encoding))
    outcome = cli(main, [src, "-o", tmp_path / "out", "--json"], capsys)
    assert_ok(outcome)
    assert ET.parse(tmp_path / "out" / "pendulum.urdf").getroot().find("link[@name='arm\xe9']") \
        is not None


# ----- exit codes that tell the truth --------------------------------------------------------
def _report(folder: Path) -> dict:
    return json.loads((folder / "report.json").read_text())


@pytest.mark.hostile("silent_wrong")
def test_chain_beyond_pybullet_dof_limit_exits_1_with_the_limit_named(tmp_path, capsys):
    """A 300-link chain exited 0 with an ENGINE_MISMATCH error in its own report: PyBullet's
    dynamics queries stop at 128 degrees of freedom. 130 joints show the same."""
    src = tmp_path / "chain.urdf"
    src.write_text(chain(130))
    outcome = cli(main, [src, "-o", tmp_path / "out", "--json"], capsys)
    assert_ok(outcome, code=1)
    remaining = _report(tmp_path / "out")["remaining_errors"]
    assert [f["code"] for f in remaining] == ["ENGINE_LIMIT"] and "128" in remaining[0]["message"]


@pytest.mark.hostile("silent_wrong")
@pytest.mark.parametrize("name,code,error", [("triangle", 1, "INERTIA_TRIANGLE"),
                                             ("duplicate_link", 2, "NAME_DUPLICATE")],
                         ids=["errors_left", "fatal"])
def test_check_json_lists_the_errors_it_exits_on(name, code, error, capsys):
    """--json --check exited 1 (or 2) with "remaining_errors": [] and a count of 0 beside
    "error": 1: a CI script reading the JSON passed a broken file."""
    outcome = cli(main, [FIX / f"{name}.urdf", "--json", "--check"], capsys)
    assert outcome.rc == code and "Traceback" not in outcome.err
    report = json.loads(outcome.out)
    errors = [f for f in report["findings"] if f["severity"] == "error"]
    assert [f["code"] for f in report["remaining_errors"]] == [error]
    assert report["remaining_errors"] == errors
    assert report["summary"]["remaining_errors"] == report["summary"]["error"] == 1


@pytest.mark.hostile("silent_wrong")
def test_absurd_collision_sphere_keeps_the_declared_mass_and_exits_1(tmp_path, capsys):
    """A 2 m sphere on a 1 kg link was 'repaired' to 33,222 kg (1e30 m gave 4e93 kg)."""
    src = tmp_path / "sph.urdf"
    src.write_text(sphere_arm("2"))
    outcome = cli(main, [src, "-o", tmp_path / "out", "--json"], capsys)
    assert_ok(outcome, code=1)
    report = _report(tmp_path / "out")
    codes = {f["code"] for f in report["remaining_errors"]}
    assert "GEOMETRY_IMPLAUSIBLE" in codes
    written = ET.parse(tmp_path / "out" / "sph.urdf").getroot()
    mass = written.find("link[@name='a']/inertial/mass").get("value")
    assert float(mass) == 1.0


@pytest.mark.hostile("silent_wrong")
def test_absurd_geometry_without_inertial_gets_a_bounded_mass(tmp_path, capsys):
    src = tmp_path / "sph.urdf"
    src.write_text(sphere_arm("2", inertial=False))
    outcome = cli(main, [src, "-o", tmp_path / "out", "--json"], capsys)
    assert_ok(outcome, code=1)
    written = ET.parse(tmp_path / "out" / "sph.urdf").getroot()
    mass = float(written.find("link[@name='a']/inertial/mass").get("value"))
    # bounded by the other links: max(3 + 2, 10 x 3) kg, not 33 t
    assert mass == pytest.approx(30.0)
    assert "GEOMETRY_IMPLAUSIBLE" in {f["code"] for f in _report(tmp_path / "out")["findings"]}


@pytest.mark.hostile("traceback")
def test_an_output_no_engine_loads_names_what_is_left(tmp_path, capsys):
    """A prismatic joint without <limit>: its travel cannot be guessed, and PyBullet refuses
    the result with 'Cannot load URDF file.'; the message names the joint left to fix."""
    text = PENDULUM.replace('type="revolute"', 'type="prismatic"').replace(
        '<limit effort="10" lower="-2" upper="2" velocity="5"/>', "")
    src = tmp_path / "p.urdf"
    src.write_text(text)
    before = tree(tmp_path)
    outcome = cli(main, [src, "-o", tmp_path / "out", "--json"], capsys)
    assert_error(outcome, "p.urdf", "does not load", "joint[hinge]/limit", "no <limit>")
    assert tree(tmp_path) == before


@pytest.mark.hostile("silent_wrong")
def test_check_mode_reports_an_absurd_origin(tmp_path, capsys):
    """`--check` on a joint origin of 1e30 reported 0 findings."""
    src = tmp_path / "far.urdf"
    src.write_text(pendulum(**{'<origin xyz="0 0 1"/>': '<origin xyz="1e30 0 0"/>'}))
    assert_error(cli(main, [src, "--check"], capsys), "joint[hinge]", "1 km")


@pytest.mark.hostile("silent_wrong")
def test_verbose_log_lines_are_not_engine_warnings(tmp_path, capsys):
    """With -v, Python log lines written while engine output was captured (OpenGL's loader,
    the loader's own warnings) were recorded as ENGINE_WARNING errors in report.json."""
    import logging

    outcome = cli(main, [FIX / "zero_effort.urdf", "-o", tmp_path / "out", "-v"], capsys)
    logging.getLogger().setLevel(logging.WARNING)
    assert_ok(outcome)
    report = _report(tmp_path / "out")
    assert not [f for f in report["findings"] if f["code"] == "ENGINE_WARNING"]
    assert report["validation"]["warnings"] == []


@pytest.mark.hostile("silent_wrong")
def test_element_names_in_brackets_are_printed(tmp_path, capsys):
    """rich read `link[a]` as markup and printed `link/inertial/mass`."""
    src = tmp_path / "sph.urdf"
    src.write_text(sphere_arm("2"))
    outcome = cli(main, [src, "-o", tmp_path / "out"], capsys)
    assert outcome.rc == 1
    flat = "".join(outcome.out.split())
    assert "link[a]" in flat and "errorsremain(exit1)" in flat


# ----- output folders hold the user's data ---------------------------------------------------
def _fix(src, out, capsys, *extra):
    return cli(main, [src, "-o", out, *extra], capsys)


@pytest.mark.hostile("data_loss")
def test_refresh_keeps_user_files_and_the_folder_mode(tmp_path, capsys):
    """urdf-fix -o <an earlier output> deleted NOTES.txt and mydata/calib.yaml and left 0700."""
    out = tmp_path / "out"
    assert_ok(_fix(FIX / "ply_mesh.urdf", out, capsys))
    out.chmod(0o750)
    (out / "NOTES.txt").write_text("my notes\n")
    (out / "mydata").mkdir()
    (out / "mydata" / "calib.yaml").write_text("offset: 0.1\n")
    assert_ok(_fix(FIX / "clean.urdf", out, capsys))
    assert (out / "NOTES.txt").read_text() == "my notes\n"
    assert (out / "mydata" / "calib.yaml").read_text() == "offset: 0.1\n"
    assert oct(out.stat().st_mode & 0o777) == oct(0o750)
    # the first run's meshes were its own and are gone; the files listed are the second run's
    assert not (out / "meshes").exists()
    listed = json.loads((out / MANIFEST).read_text())["files"]
    assert sorted(listed) == ["arm.urdf", "arm.xml", "picture.png", "report.json", "report.md"]


@pytest.mark.hostile("data_loss")
def test_foreign_folder_is_refused_without_force(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.tex").write_text("years of work")
    before = tree(tmp_path)
    outcome = _fix(FIX / "clean.urdf", out, capsys)
    assert_error(outcome, str(out), "thesis.tex", "--force")
    assert tree(tmp_path) == before


@pytest.mark.hostile("data_loss")
def test_force_writes_beside_foreign_files_and_deletes_none(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.tex").write_text("years of work")
    assert_ok(_fix(FIX / "clean.urdf", out, capsys, "--force"))
    assert (out / "thesis.tex").read_text() == "years of work"
    assert (out / "arm.urdf").is_file()


@pytest.mark.hostile("data_loss")
def test_force_never_replaces_a_file_it_did_not_write(tmp_path, capsys):
    """--force in a folder urdf-fix did not write replaced the user's arm.urdf and report.md
    (the refusal without --force had promised that none of them is touched)."""
    out = tmp_path / "mine"
    out.mkdir()
    for name, text in {"arm.urdf": "my hand-tuned arm", "report.md": "my notes",
                       "thesis.tex": "years of work"}.items():
        (out / name).write_text(text)
    before = tree(tmp_path)
    outcome = _fix(FIX / "clean.urdf", out, capsys, "--force")
    assert_error(outcome, "-o", str(out), "arm.urdf", "report.md", "another -o", "move")
    assert "thesis.tex" not in outcome.err  # not a clash: --force may write beside it
    assert tree(tmp_path) == before  # nothing replaced, nothing added, no staging left


@pytest.mark.hostile("data_loss")
def test_a_hand_edited_output_is_not_replaced_without_force(tmp_path, capsys):
    out = tmp_path / "out"
    assert_ok(_fix(FIX / "clean.urdf", out, capsys))
    with open(out / "arm.urdf", "a") as fh:
        fh.write("<!-- tuned by hand -->\n")
    before = tree(tmp_path)
    assert_error(_fix(FIX / "clean.urdf", out, capsys), "arm.urdf", "changed since")
    assert tree(tmp_path) == before
    assert_ok(_fix(FIX / "clean.urdf", out, capsys, "--force"))
    assert "tuned by hand" not in (out / "arm.urdf").read_text()


@pytest.mark.hostile("data_loss")
def test_a_failed_run_leaves_an_earlier_output_as_it_was(tmp_path, capsys):
    out = tmp_path / "out"
    assert_ok(_fix(FIX / "clean.urdf", out, capsys))
    before = tree(tmp_path)
    assert_error(_fix(FIX / "cycle.urdf", out, capsys), "cycle.urdf")
    assert tree(tmp_path) == before


@pytest.mark.hostile("data_loss")
def test_a_failed_run_creates_no_folders(tmp_path, capsys):
    before = tree(tmp_path)
    assert_error(_fix(FIX / "cycle.urdf", tmp_path / "a" / "b" / "c", capsys), "cycle.urdf")
    assert tree(tmp_path) == before


@pytest.mark.hostile("data_loss")
@pytest.mark.parametrize("where", ["input_folder", "under_a_file", "the_input_file"])
def test_output_folders_that_would_cost_data_are_refused(where, tmp_path, capsys):
    src = tmp_path / "robot" / "arm.urdf"
    src.parent.mkdir()
    shutil.copyfile(FIX / "clean.urdf", src)
    out, names = {"input_folder": (src.parent, ["holds an input", "arm.urdf"]),
                  "under_a_file": (src / "out", ["is a file, not a folder"]),
                  "the_input_file": (src, ["is a file"])}[where]
    before = tree(tmp_path)
    assert_error(_fix(src, out, capsys, "--force"), *names)
    assert tree(tmp_path) == before


@pytest.mark.hostile("data_loss")
def test_obj_material_names_cannot_write_outside_the_output(tmp_path, capsys):
    """An OBJ naming `mtllib ../../../victim.txt` made urdf-fix copy over a file outside its
    output folder."""
    meshes = tmp_path / "src" / "a" / "b" / "meshes"
    meshes.mkdir(parents=True)
    (tmp_path / "src" / "victim.txt").write_text("attacker's copy\n")
    (meshes / "box.obj").write_text("mtllib ../../../victim.txt\n" + box_obj())
    src = meshes.parent / "robot.urdf"
    src.write_text(PENDULUM.replace('<box size="0.1 0.1 0.5"/>',
                                    '<mesh filename="meshes/box.obj"/>'))
    victim = tmp_path / "work" / "victim.txt"
    victim.parent.mkdir()
    victim.write_text("precious\n")
    outcome = _fix(src, tmp_path / "work" / "out", capsys)
    assert_ok(outcome)
    assert victim.read_text() == "precious\n"
    assert sorted(p.name for p in victim.parent.iterdir()) == ["out", "victim.txt"]


@pytest.mark.hostile("traceback")
def test_unwritable_output_folder_is_named(tmp_path, capsys):
    """A folder that refuses writes gave 'could not be processed (PermissionError: ...)'."""
    with unwritable(tmp_path / "locked") as locked:
        before = tree(tmp_path)
        outcome = _fix(FIX / "clean.urdf", locked / "out", capsys)
        assert_error(outcome, str(locked), "no permission")
        assert tree(tmp_path) == before


@pytest.mark.hostile("crash")
def test_deep_nesting_is_refused_without_crashing(tmp_path):
    """200,000 nested elements crashed the interpreter (exit 139) in a subprocess."""
    src = tmp_path / "deep.urdf"
    src.write_text('<robot name="d">' + "<a>" * 200_000 + "</a>" * 200_000 + "</robot>")
    before = tree(tmp_path)
    outcome = subprocess_cli("urdf_tools.cli", [src, "-o", tmp_path / "out"])
    assert_error(outcome, "deep.urdf", "nested more than 500")
    assert tree(tmp_path) == before


@pytest.mark.hostile("traceback")
def test_an_internal_error_has_its_own_exit_code(tmp_path, capsys, monkeypatch):
    import urdf_tools.pipeline

    def broken(*args, **kwargs):
        raise KeyError("injected")

    monkeypatch.setattr(urdf_tools.pipeline, "repair", broken)
    outcome = cli(main, [FIX / "clean.urdf", "-o", tmp_path / "out"], capsys)
    assert outcome.rc == 3 and "Traceback" not in outcome.err
    assert outcome.err.startswith("internal error: KeyError") and "bug" in outcome.err
    assert not (tmp_path / "out").exists() and list(tmp_path.iterdir()) == []


def test_the_bundled_panda_fully_repaired_exits_0(tmp_path, capsys, panda):
    outcome = cli(main, [panda.path, "-o", tmp_path / "out", "--json"], capsys)
    assert_ok(outcome)
    report = json.loads(outcome.out)
    assert report["remaining_errors"] == [] and report["summary"]["error"] == 13
    assert np.all([f["fixed"] for f in report["findings"] if f["severity"] == "error"])


def test_a_warning_about_the_model_is_printed_once(tmp_path):
    """urdf-fix loads the model four times (input, staged output, both engines) and printed
    `joint hinge has no effort limit` at each load, from the staged copy as from the input."""
    src = tmp_path / "in" / "robot.urdf"
    _write(src.parent, {src.name: PENDULUM.replace('effort="10" ', "")})
    outcome = subprocess_cli("urdf_tools.cli", [src, "-o", tmp_path / "out"])
    assert_ok(outcome)
    lines = [line for line in outcome.err.splitlines() if "has no effort limit" in line]
    assert lines == [f"WARNING physics_bridge.model.loader: {src}: joint hinge has no effort "
                     "limit; torques will not be clipped"], outcome.err


NO_MOVABLE_JOINT = """<robot name="block"><link name="base"><inertial><mass value="1"/>
  <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  <collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision></link></robot>"""


@pytest.mark.hostile("silent_wrong")
@pytest.mark.parametrize("what", ["error", "warning"])
def test_messages_name_the_input_not_the_staging_folder(what, tmp_path):
    """`error: .../.out.tmpnbcn2hh3/cube.urdf (joint): the robot has no movable joint` and
    `WARNING ...: .../.out.tmpx_f5yd8g/so_arm100.urdf: joint shoulder_lift has no effort limit`
    named the temporary folder the output is built in, gone by the time the user reads it."""
    src = tmp_path / "in" / "robot.urdf"
    if what == "error":
        _write(src.parent, {src.name: NO_MOVABLE_JOINT})
    else:
        _write(src.parent, {src.name: FIX / "zero_effort.urdf"})
    outcome = subprocess_cli("urdf_tools.cli", [src, "-o", tmp_path / "out"])
    expected = "the robot has no movable joint" if what == "error" else "has no effort limit"
    lines = [line for line in outcome.err.splitlines() if expected in line]
    assert lines, outcome.err
    assert all(f"{src}: " in line or f"{src} (" in line for line in lines), lines
    assert ".tmp" not in outcome.err and "urdf_fix_picture_" not in outcome.err, outcome.err
    if what == "error":
        assert_error(outcome, str(src))
    else:
        assert_ok(outcome)
