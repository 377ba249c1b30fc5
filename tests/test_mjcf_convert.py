"""The MJCF -> URDF converter on small MJCF models written for the purpose (tests/fixtures/mjcf)
and on random arms: refusals, options, the arithmetic of refs, off-origin hinges, multi-joint
bodies and couplings, the effort rule, and PyBullet matching MuJoCo to round-off."""

from __future__ import annotations

import hashlib
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import pybullet as p
import pytest

import physics_bridge as pb
from physics_bridge import agreement
from physics_bridge.errors import MjcfConversionError
from physics_bridge.frames import matrix_rpy, rpy_matrix
from physics_bridge.model.mjcf import joint_effort
from physics_bridge.model.mjcf_to_urdf import ConversionOptions, convert_mjcf
from tests.conftest import need_two_backends

FIXTURES = Path(__file__).parent / "fixtures" / "mjcf"
ROUND_OFF = 1e-9   # relative; the converter is exact, the engines differ by ~1e-15
FK_TOL = 1e-6      # [m]; PyBullet returns link frames in float32


@pytest.fixture(autouse=True)
def _private_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("PHYSICS_BRIDGE_CACHE", str(tmp_path / "cache"))


def _write(tmp_path: Path, body: str, extra: str = "", name: str = "m.xml") -> Path:
    path = tmp_path / name
    path.write_text(f'<mujoco model="m"><compiler autolimits="true"/>{extra}<worldbody>{body}'
                    '</worldbody></mujoco>')
    return path


def test_matrix_rpy_reproduces_every_rotation_to_round_off():
    from scipy.spatial.transform import Rotation
    rotations = list(Rotation.random(3000, random_state=1).as_matrix())
    rng = np.random.default_rng(0)
    for pitch in (np.pi / 2, -np.pi / 2, np.pi / 2 - 1e-8):  # where textbook formulas fail
        rotations += [rpy_matrix([r, pitch, y]) for r, y in rng.uniform(-3, 3, (50, 2))]
    worst = max(np.abs(rpy_matrix(matrix_rpy(r)) - r).max() for r in rotations)
    assert worst < 1e-15


ARM = '<body name="a"><joint name="j" axis="0 0 1"/><geom type="box" size=".1 .1 .1"/></body>'
REFUSALS = [
    ('<body name="b"><freejoint name="fj"/><geom size=".1"/>' + ARM + '</body>', "",
     "joint 'fj' (free joint of body 'b')", "--drop free"),
    ('<body name="b"><joint name="bj" type="ball"/><geom size=".1"/>' + ARM + '</body>', "",
     "joint 'bj' (ball joint of body 'b')", "hinges"),
    ('<body name="b"><joint name="j"/><site name="s1"/><inertial mass="1" pos="0 0 0" '
     'diaginertia="1 1 1"/></body>', "", "worldbody", "site"),
    ('<body name="a"><joint name="j1"/><geom size=".1"/><body name="b" pos="0 0 .3">'
     '<joint name="j2"/><geom size=".1"/></body></body>',
     '<tendon><fixed name="tt"><joint joint="j1" coef="1"/><joint joint="j2" coef="-1"/>'
     '</fixed></tendon>', "tendon 'tt'", "--drop tendon"),
    ('<body name="a"><joint name="j1"/><geom size=".1"/><body name="b" pos="0 0 .3">'
     '<joint name="j2"/><geom size=".1"/></body></body>',
     '<equality><connect name="loop" body1="a" body2="b" anchor="0 0 0"/></equality>',
     "equality 'loop'", "closed loop"),
    ('<body name="a"><joint name="j"/><geom size=".1"/></body>',
     '<extension><plugin plugin="mujoco.pid"><instance name="pid1"><config key="kp" '
     'value="10"/></instance></plugin></extension><actuator><plugin joint="j" '
     'plugin="mujoco.pid" instance="pid1"/></actuator>', "plugin 'pid1'", "--drop plugin"),
]


@pytest.mark.parametrize("body,extra,element,hint", REFUSALS)
def test_unsupported_mjcf_is_refused_naming_file_element_and_what_to_do(tmp_path, body, extra,
                                                                        element, hint):
    path = _write(tmp_path, body, extra, "robot.xml")
    with pytest.raises(MjcfConversionError) as exc:
        convert_mjcf(path, tmp_path / "out")
    assert isinstance(exc.value, pb.ModelLoadError)
    message = str(exc.value)
    assert str(path) in message and element in message and hint in message
    assert not (tmp_path / "out").exists()  # refused before anything is written
    # the same refusal from make_engine, whose PyBullet backend converts on the fly
    with pytest.raises(MjcfConversionError, match=element.split(" ")[0]):
        pb.make_engine("pybullet", path)


@pytest.mark.parametrize("body,extra,element,hint", REFUSALS)
def test_urdf_fix_and_check_exit_2_on_unsupported_mjcf_and_write_nothing(
        tmp_path, capsys, body, extra, element, hint):
    from commands.cli import main as physics_bridge
    from urdf_tools.cli import main as urdf_fix
    path = _write(tmp_path, body, extra, "robot.xml")
    before = hashlib.sha256(path.read_bytes()).hexdigest()
    assert urdf_fix([str(path), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert element in err and hint in err
    assert [f.name for f in tmp_path.iterdir()] == ["robot.xml"]  # no half-written folder
    assert hashlib.sha256(path.read_bytes()).hexdigest() == before
    assert physics_bridge(["check", str(path)]) == 2
    assert element in capsys.readouterr().err


def test_drop_converts_the_rest_and_the_report_says_what_was_left_out(tmp_path):
    import json

    from urdf_tools.cli import main as urdf_fix
    body, extra, _, _ = REFUSALS[3]
    path = _write(tmp_path, body, extra, "robot.xml")
    assert urdf_fix([str(path), "-o", str(tmp_path / "out"), "--drop", "tendon"]) == 0
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    dropped = [f for f in report["findings"] if f["code"] == "MJCF_NO_URDF_EQUIVALENT"
               and f["element"] == "tendon 'tt'"]
    assert dropped and "dropped" in dropped[0]["message"]


def test_unparsable_mjcf_names_the_file(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body><joint type='nope'/></body></worldbody></mujoco>")
    with pytest.raises(pb.ModelLoadError, match="bad.xml.*MuJoCo cannot load the MJCF"):
        convert_mjcf(bad, tmp_path / "out")


def test_free_joint_welded_on_request_at_its_pose(tmp_path):
    path = _write(tmp_path, '<body name="b" pos="0 0 1"><freejoint name="fj"/>'
                  '<geom size=".1"/>' + ARM + '</body>')
    result = convert_mjcf(path, tmp_path / "o", options=ConversionOptions(drop={"free"}))
    assert result.extras["welded_joints"] == ["fj"] and result.joint_names == ("j",)
    assert ("free joint", "joint 'fj'") in [(u.property, u.element) for u in result.unsupported]
    joint = ET.parse(result.urdf).getroot().find("joint[@name='world__to__b']")
    assert joint.find("origin").get("xyz") == "0 0 1.0"


@pytest.mark.parametrize("mode,n_collision", [("primitives", 3), ("mesh", 1), ("capsule_tag", 1)])
def test_capsule_modes_load_in_both_raw_engines(tmp_path, mode, n_collision):
    path = _write(tmp_path, '<body name="a"><joint name="j"/><geom type="capsule" '
                  'fromto="0 0 0 0 0 .3" size=".05"/></body>')
    result = convert_mjcf(path, tmp_path / mode, options=ConversionOptions(capsule=mode))
    link = ET.parse(result.urdf).getroot().find("link[@name='a']")
    assert len(link.findall("collision")) == n_collision
    cid = p.connect(p.DIRECT)
    try:
        p.loadURDF(str(result.urdf), useFixedBase=True, physicsClientId=cid,
                   flags=p.URDF_USE_INERTIA_FROM_FILE | p.URDF_MAINTAIN_LINK_ORDER)
    finally:
        p.disconnect(cid)
    assert mujoco.MjModel.from_xml_path(str(result.urdf)).njnt == 1


def test_mimic_offset_carries_both_refs(tmp_path):
    result = convert_mjcf(FIXTURES / "mimic.xml", tmp_path / "o")
    leader, multiplier, offset = result.extras["mimic"]["right"]
    # MuJoCo: right - 0.01 = 0.002 + 0.9 (left - 0), so right = 0.9 left + 0.012
    assert leader == "left" and multiplier == 0.9 and offset == pytest.approx(0.012, abs=1e-15)
    mimic = ET.parse(result.urdf).getroot().find("joint[@name='right']/mimic")
    assert mimic.get("joint") == "left" and float(mimic.get("offset")) == offset


def test_follower_moves_with_its_leader_in_both_engines():
    need_two_backends()
    q = {}
    for backend in pb.available_backends():
        with pb.make_engine(backend, FIXTURES / "mimic.xml", ground=False, dt=0.001) as eng:
            assert eng.model.joints[2].mimic[0] == "left"
            eng.reset([0.0, 0.01, 0.021])
            eng.apply_pd_control([0.0, 0.03, 0.039], kp=[5, 50, 0], kd=[0.5, 2, 0],
                                 gravity_compensation=True)
            q[backend] = eng.step(1500).q
    for backend, qb in q.items():
        # the follower holds right = 0.9 left + 0.012 (MuJoCo's soft equality to ~1e-4)
        assert qb[2] == pytest.approx(0.9 * qb[1] + 0.012, abs=2e-4), backend


def test_effort_rule_is_shared_by_the_reader_and_the_urdf(tmp_path):
    body = ('<body name="a"><joint name="j1"/><geom size=".1"/><body name="b" pos="0 0 .3">'
            '<joint name="j2" actuatorfrcrange="-7 7"/><geom size=".1"/><body name="c" '
            'pos="0 0 .3"><joint name="j3"/><geom size=".1"/><body name="d" pos="0 0 .3">'
            '<joint name="j4"/><geom size=".1"/></body></body></body></body>')
    path = tmp_path / "e.xml"
    path.write_text(f'<mujoco><worldbody>{body}</worldbody><actuator>'
                    '<motor joint="j1" gear="10" ctrlrange="-2 2"/>'
                    '<position joint="j3" kp="5" ctrlrange="-1 1"/>'
                    '<motor joint="j4" gear="2" forcerange="-3 3"/></actuator></mujoco>')
    result = convert_mjcf(path, tmp_path / "o")
    written = {j.get("name"): float(j.find("limit").get("effort"))
               for j in ET.parse(result.urdf).getroot().findall("joint[@type='continuous']")}
    assert written == {"j1": 20.0, "j2": 7.0, "j3": 0.0, "j4": 6.0}  # 0: no limit in URDF
    model = pb.load_robot_model(path)
    assert model.effort_limits.tolist() == [20.0, 7.0, np.inf, 6.0]
    m = mujoco.MjModel.from_xml_path(str(path))
    assert "servo" in joint_effort(m, 2)[1]


def _agreement(path, dt=0.001):
    engines = [pb.make_engine(b, path, ground=False, dt=dt) for b in ("mujoco", "pybullet")]
    try:
        dyn = agreement.compare_dynamics(*engines, n_configs=10)
        fk = 0.0
        for q in agreement.sample_configurations(engines[0], 5, seed=4):
            for e in engines:
                e.reset(q)
            for link in engines[0].link_names:
                a, b = (e.link_pose(link).position for e in engines)
                fk = max(fk, float(np.abs(a - b).max()))
        inertials = agreement.link_inertial_table(engines)
    finally:
        for e in engines:
            e.close()
    return dyn, fk, inertials


def test_every_feature_of_the_synthetic_model_agrees_to_round_off():
    """Degrees, classes, refs, off-origin hinges, two joints in one body, a hinge and a slide in
    one body, an unlimited hinge, fromto capsules, a scaled mesh, an ellipsoid, fullinertia."""
    need_two_backends()
    dyn, fk, inertials = _agreement(FIXTURES / "torture.xml")
    assert max(dyn.gravity, dyn.mass_matrix, dyn.inverse_dynamics, dyn.jacobian) < ROUND_OFF
    assert fk < FK_TOL
    for row in inertials:
        assert row["mass_diff"] < 1e-12 and row["com_diff"] < 1e-12, row["link"]
        assert row["inertia_diff"] < 1e-12, row["link"]


def random_arm(seed: int) -> str:
    """A random serial MJCF robot: hinges and slides with random axes, positions and refs,
    sometimes two joints in one body, random geoms, inertia from geometry or given."""
    rng = np.random.default_rng(seed)
    shapes = ('type="box" size="{a} {b} {c}"', 'type="sphere" size="{a}"',
              'type="capsule" size="{a} {b}"', 'type="cylinder" size="{a} {b}"',
              'type="ellipsoid" size="{a} {b} {c}"')

    def numbers(n, lo=-1.0, hi=1.0):
        return " ".join(f"{v:.4f}" for v in rng.uniform(lo, hi, n))

    body = ""
    for k in reversed(range(int(rng.integers(2, 6)))):
        joints = ""
        for i in range(1 + int(rng.random() < 0.25)):
            kind = "slide" if rng.random() < 0.2 else "hinge"
            lim = rng.uniform(0.5, 2.0)
            limits = f'range="{-lim:.3f} {lim:.3f}"' if rng.random() < 0.8 else ""
            joints += (f'<joint name="j{k}_{i}" type="{kind}" axis="{numbers(3)}" '
                       f'pos="{numbers(3, -0.05, 0.05)}" ref="{rng.uniform(-0.3, 0.3):.3f}" '
                       f'{limits} damping="{rng.uniform(0, 0.5):.3f}"/>')
        shape = shapes[int(rng.integers(len(shapes)))].format(
            a=f"{rng.uniform(0.02, 0.06):.3f}", b=f"{rng.uniform(0.02, 0.08):.3f}",
            c=f"{rng.uniform(0.02, 0.06):.3f}")
        inertial = (f'<inertial pos="{numbers(3, -0.02, 0.02)}" quat="{numbers(4)}" '
                    f'mass="{rng.uniform(0.2, 2):.3f}" diaginertia="0.003 0.004 0.005"/>'
                    if rng.random() < 0.4 else "")
        body = (f'<body name="b{k}" pos="{numbers(3, -0.1, 0.2)}" quat="{numbers(4)}">'
                f'{joints}{inertial}<geom {shape} pos="{numbers(3, -0.03, 0.03)}" '
                f'euler="{numbers(3, -1.5, 1.5)}"/>{body}</body>')
    return f'<mujoco model="r{seed}"><worldbody>{body}</worldbody></mujoco>'


@pytest.mark.parametrize("seed", range(8))
def test_random_mjcf_arms_agree_to_round_off(tmp_path, seed):
    """Models the project never sees: random chains converted and compared."""
    need_two_backends()
    path = tmp_path / f"r{seed}.xml"
    path.write_text(random_arm(seed))
    dyn, fk, _ = _agreement(path)
    assert max(dyn.gravity, dyn.mass_matrix, dyn.inverse_dynamics, dyn.jacobian) < ROUND_OFF
    assert fk < FK_TOL


def test_pybullet_converts_once_per_content(tmp_path):
    from physics_bridge.cache import cache_root
    path = tmp_path / "torture.xml"
    path.write_text((FIXTURES / "torture.xml").read_text())
    (tmp_path / "meshes").mkdir()
    mesh = tmp_path / "meshes" / "blob.stl"
    mesh.write_bytes((FIXTURES / "meshes" / "blob.stl").read_bytes())
    entries = lambda: sorted(d.name for d in cache_root("mjcf").iterdir())  # noqa: E731
    pb.make_engine("pybullet", path, ground=False).close()
    first = entries()
    pb.make_engine("pybullet", path, ground=False).close()
    assert entries() == first and len(first) == 1
    # a changed asset (here the mesh the MJCF names) is another robot: converted again
    import trimesh
    blob = trimesh.load(mesh)
    blob.apply_scale(1.5)
    blob.export(mesh)
    pb.make_engine("pybullet", path, ground=False).close()
    assert len(entries()) == 2


def test_round_trip_through_urdf_fix_keeps_dynamics_and_armature(tmp_path):
    """MJCF -> URDF -> MJCF (urdf-fix's writer): the written MJCF has the original's rigid-body
    dynamics and armature; the report lists what URDF could not hold (the spring on j3)."""
    import json

    from urdf_tools.cli import main as urdf_fix
    source = FIXTURES / "torture.xml"
    before = hashlib.sha256(source.read_bytes()).hexdigest()
    assert urdf_fix([str(source), "-o", str(tmp_path / "out"), "--json"]) == 0
    assert hashlib.sha256(source.read_bytes()).hexdigest() == before
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert report["input"] == str(source)
    lost = {f["message"].split(":")[0] for f in report["findings"]
            if f["code"] == "MJCF_NO_URDF_EQUIVALENT"}
    assert {"armature", "stiffness/springref", "multi-joint body", "ellipsoid"} <= lost
    assert not report["changes"]  # the MJCF is the reference: nothing repaired
    written = tmp_path / "out" / report["outputs"]["mjcf"]
    with pb.make_engine("mujoco", source, ground=False) as a, \
            pb.make_engine("mujoco", written, ground=False) as b:
        assert b.joint_names == a.joint_names
        assert b.model.armature.tolist() == a.model.armature.tolist()
        dyn = agreement.compare_dynamics(a, b, n_configs=10)
        # the dummy links of the two multi-joint bodies carry 1e-9 kg
        assert max(dyn.gravity, dyn.mass_matrix, dyn.inverse_dynamics) < 1e-7
    # and the URDF in PyBullet against the original in MuJoCo
    urdf = tmp_path / "out" / report["outputs"]["urdf"]
    with pb.make_engine("mujoco", source, ground=False) as a, \
            pb.make_engine("pybullet", urdf, ground=False) as b:
        dyn = agreement.compare_dynamics(a, b, n_configs=10)
        assert max(dyn.gravity, dyn.mass_matrix, dyn.inverse_dynamics) < 1e-7


def test_a_flat_mesh_becomes_a_thin_closed_slab_both_engines_load(tmp_path):
    """A display or decal: MJCF compiles it as a shell, a URDF cannot say so and neither engine
    loads a mesh without volume from one (model/meshes.py)."""
    import trimesh

    from physics_bridge.model.mjcf_geometry import FLAT_THICKNESS
    path = _write(tmp_path, '<body name="a"><joint name="j" axis="1 0 0"/><geom type="box" '
                  'size=".05 .05 .05" pos="0 .1 0"/><geom type="mesh" mesh="screen" '
                  'contype="0" conaffinity="0"/></body>',
                  '<asset><mesh name="screen" inertia="shell" vertex="0 0 0  .2 0 0  .2 .1 0  '
                  '0 .1 0" face="0 1 2  0 2 3"/></asset>')
    result = convert_mjcf(path, tmp_path / "out")
    assert "flat mesh" in {u.property for u in result.unsupported}
    slab = trimesh.load(next(p for p in result.meshes if "screen" in p.name), process=False)
    assert slab.is_watertight and slab.volume == pytest.approx(0.02 * FLAT_THICKNESS, rel=1e-6)
    need_two_backends()
    dyn, fk, _ = _agreement(path)
    assert max(dyn.gravity, dyn.mass_matrix, dyn.inverse_dynamics) < ROUND_OFF and fk < FK_TOL


def test_urdf_fix_keeps_what_the_mjcf_means_by_a_body_that_collides_with_nothing(tmp_path):
    """A body whose geoms are seen only (contype = conaffinity = 0, robosuite's Baxter screen):
    MuJoCo never collides it, so urdf-fix gives it no <collision>; MJCF has no speed limits, so
    the URDF's velocity 0 is a note, not a warning."""
    import json

    from urdf_tools.cli import main as urdf_fix
    path = _write(tmp_path, '<body name="a"><joint name="j" axis="1 0 0"/><geom type="box" '
                  'size=".05 .05 .05"/><body name="screen" pos="0 0 .2"><geom type="box" '
                  'size=".1 .01 .1" contype="0" conaffinity="0"/></body></body>')
    assert urdf_fix([str(path), "-o", str(tmp_path / "out"), "--json"]) == 0
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert not report["changes"]
    urdf = ET.parse(tmp_path / "out" / report["outputs"]["urdf"]).getroot()
    screen = next(link for link in urdf.iter("link") if link.get("name") == "screen")
    assert screen.find("visual") is not None and screen.find("collision") is None
    severity = {f["code"]: f["severity"] for f in report["findings"]}
    assert severity["COLLISION_MISSING"] == "info" and severity["VELOCITY_MISSING"] == "info"


TORSO_ARMS = ''.join(
    f'<body name="{side}1" pos="0 {y} .5"><joint name="{side}_j1" axis="0 0 1"/>'
    f'<geom type="capsule" fromto="0 0 0 0 0 .2" size=".03"/>'
    f'<body name="{side}2" pos="0 0 .2"><joint name="{side}_j2" axis="0 1 0"/>'
    f'<geom type="capsule" fromto="0 0 0 .2 0 0" size=".03"/>'
    f'<body name="{side}3" pos=".2 0 0"><joint name="{side}_j3" axis="0 1 0"/>'
    f'<geom type="capsule" fromto="0 0 0 .2 0 0" size=".03"/>{hand}'
    '</body></body></body>'
    for side, y, hand in (
        ("right", -.2, '<body name="hand" pos=".2 0 0"><geom type="box" size=".02 .04 .02"/>'
                       '<body name="lf"><joint name="lf_j" type="slide" axis="0 1 0" '
                       'range="0 .04"/><geom type="box" size=".01 .01 .02"/></body>'
                       '<body name="rf"><joint name="rf_j" type="slide" axis="0 -1 0" '
                       'range="0 .04"/><geom type="box" size=".01 .01 .02"/></body></body>'),
        ("left", .2, "")))


@pytest.mark.parametrize("lift", ["", '<joint name="lift" type="slide" axis="0 0 1" '
                                      'range="0 .3"/>'])
def test_two_arms_on_a_torso_give_one_arm_and_its_fingers(tmp_path, lift):
    """A Baxter's two arms branch off its torso, a TIAGo's off its lift joint: the branches
    are arms, not fingers, and the lift is the torso's, not the arm's (derive.classify); the
    first arm is the one the tasks drive."""
    from physics_bridge.derive import classify
    path = _write(tmp_path, '<body name="base"><geom type="box" size=".2 .2 .05"/>'
                  f'<body name="torso">{lift}<geom type="box" size=".1 .1 .3" pos="0 0 .3"/>'
                  f'{TORSO_ARMS}</body></body>')
    chain = classify(pb.load_robot_model(path))
    assert chain.arm_joints == ("right_j1", "right_j2", "right_j3")
    assert chain.gripper_joints == ("lf_j", "rf_j")


def test_gains_for_both_engines_hold_where_pybullet_has_no_armature(tmp_path):
    """A wrist whose armature is 30 times its rigid inertia (as Baxter's): gains designed
    with it diverge in PyBullet, which cannot simulate it; gains designed for both engines
    lower that joint's bandwidth alone and hold in both (gains.stable_gains)."""
    from physics_bridge.errors import SimulationDiverged
    from physics_bridge.gains import stable_gains
    need_two_backends()
    path = _write(tmp_path, '<body name="a"><joint name="j1" axis="0 0 1"/><geom type="capsule" '
                  'fromto="0 0 0 .3 0 0" size=".04"/><body name="b" pos=".3 0 0"><joint '
                  'name="j2" axis="0 1 0"/><geom type="capsule" fromto="0 0 0 .3 0 0" '
                  'size=".03"/><body name="c" pos=".3 0 0"><joint name="j3" axis="1 0 0" '
                  'armature="1e-5"/><geom type="cylinder" size=".01 .01"/></body></body></body>')
    dt, home = 0.002, np.array([0.1, -0.2, 0.3])
    with pb.make_engine("mujoco", path, ground=False, dt=dt) as probe:
        rigid_inertia = probe.mass_matrix(home)[2, 2]
        assert 1e-5 / rigid_inertia > 20
        one, both = (stable_gains(probe, home, dt, without_armature=flag) for flag in (0, 1))
    assert np.allclose(both.kp[:2], one.kp[:2]) and both.kp[2] < one.kp[2]

    def hold(backend, gains):
        with pb.make_engine(backend, path, ground=False, dt=dt, home=list(home)) as eng:
            eng.reset()
            for _ in range(500):
                eng.apply_pd_control(home + 0.1, kp=gains.kp, kd=gains.kd)
                eng.step(1)
            return eng.sync_state().q

    with pytest.raises(SimulationDiverged):
        hold("pybullet", one)
    for backend in ("pybullet", "mujoco"):  # after 1 s, j1 and the wrist (no gravity) settled
        assert np.abs(hold(backend, both) - (home + 0.1))[[0, 2]].max() < 0.01
