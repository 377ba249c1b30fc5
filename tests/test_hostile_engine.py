"""Hostile input to the engine API, in every installed backend: wrong types, shapes and values,
calls after close(), models one engine used to load and the other refused, and simulations
that blow up inside a batch. Each case asserts the exception class and that the message names
the argument, joint, link or file (tests/hostile.py)."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import physics_bridge as pb
from physics_bridge.robots import bundled_robot
from tests.hostile import PENDULUM, ROOT, python, tree

NAN, INF = float("nan"), float("inf")


@pytest.fixture
def pendulum_path(tmp_path):
    path = tmp_path / "pendulum.urdf"
    path.write_text(PENDULUM)
    return path


@pytest.fixture
def engine(backend, pendulum_path):
    eng = pb.make_engine(backend, pendulum_path, objects=[pb.Box("cube", position=(1, 0, 0.5))],
                         ground=True)
    yield eng
    eng.close()


def raises(exc, call, *names):
    """`call()` raises `exc` (a PhysicsBridgeError) whose message names every one of `names`."""
    with pytest.raises(exc) as err:
        call()
    assert isinstance(err.value, pb.PhysicsBridgeError)
    for name in names:
        assert name in str(err.value), (name, str(err.value))
    return err.value


# ----- arguments that used to pass as plain ValueError/TypeError or silently -----------------
MAKE_ARGS = {
    "dt_string": ({"dt": "0.001"}, ["dt", "str"], "traceback"),
    "dt_zero": ({"dt": 0.0}, ["dt"], "silent_wrong"),
    "dt_negative": ({"dt": -0.001}, ["dt"], "silent_wrong"),
    "dt_nan": ({"dt": NAN}, ["dt", "finite"], "silent_wrong"),
    "dt_too_long": ({"dt": 0.5}, ["dt", "0.1"], "silent_wrong"),
    "dt_bool": ({"dt": True}, ["dt"], "silent_wrong"),
    "gravity_two_components": ({"gravity": (0, -9.81)}, ["gravity", "3"], "traceback"),
    "gravity_nan": ({"gravity": (0, 0, NAN)}, ["gravity", "NaN"], "silent_wrong"),
    "gravity_string": ({"gravity": "down"}, ["gravity"], "traceback"),
    "gravity_in_mm": ({"gravity": (0, 0, -9810)}, ["gravity", "mm/s²"], "silent_wrong"),
    "home_nan": ({"home": [NAN]}, ["home", "NaN"], "silent_wrong"),
    "home_outside_limits": ({"home": [3.0]}, ["home", "hinge", "limits"], "silent_wrong"),
    "home_wrong_length": ({"home": [0.0, 0.0]}, ["home", "hinge"], "traceback"),
    "object_named_ground": ({"objects": [pb.Box("ground")]}, ["ground"], "traceback"),
    "object_named_like_a_link": ({"objects": [pb.Box("arm")]}, ["arm"], "traceback"),
    "objects_with_one_name": ({"objects": [pb.Box("c"), pb.Sphere("c")]}, ["unique"],
                              "traceback"),
    "object_not_a_scene_object": ({"objects": [{"name": "cube"}]}, ["dict"], "traceback"),
}


@pytest.mark.parametrize("case", [pytest.param(k, marks=pytest.mark.hostile(v[-1]), id=k)
                                  for k, v in sorted(MAKE_ARGS.items())])
def test_bad_engine_arguments_are_invalid_arguments(case, backend, pendulum_path):
    kwargs, names, _cls = MAKE_ARGS[case]
    before = tree(pendulum_path.parent)
    raises((pb.InvalidArgument, pb.ModelLoadError),
           lambda: pb.make_engine(backend, pendulum_path, **kwargs), *names)
    assert tree(pendulum_path.parent) == before


SCENE_OBJECTS = {
    "box_size_zero": (lambda: pb.Box("b", size=(0, 0, 0)), ["b", "> 0"]),
    "box_size_nan": (lambda: pb.Box("b", size=(NAN, 1, 1)), ["b", "size"]),
    "sphere_radius_negative": (lambda: pb.Sphere("s", radius=-1), ["s", "radius"]),
    "mass_nan": (lambda: pb.Box("b", mass=NAN), ["b", "mass"]),
    "mass_negative": (lambda: pb.Box("b", mass=-1), ["b", "mass"]),
    "orientation_zero": (lambda: pb.Box("b", orientation=(0, 0, 0, 0)), ["b", "zero"]),
    "position_inf": (lambda: pb.Box("b", position=(INF, 0, 0)), ["b", "position"]),
    "friction_nan": (lambda: pb.Box("b", friction=NAN), ["b", "friction"]),
    "empty_name": (lambda: pb.Box(""), ["name"]),
}


@pytest.mark.hostile("silent_wrong")
@pytest.mark.parametrize("case", sorted(SCENE_OBJECTS))
def test_bad_scene_objects_are_refused(case):
    make, names = SCENE_OBJECTS[case]
    raises(pb.InvalidArgument, make, *names)


def _calls(eng):
    """(id, call, names, class) of calls with bad arguments on an open engine."""
    n = eng.n_joints
    return {
        "reset_outside_limits": (lambda: eng.reset([2.5]), ["hinge", "limits"], "silent_wrong"),
        "reset_nan": (lambda: eng.reset([NAN]), ["q", "NaN"], "silent_wrong"),
        "reset_string": (lambda: eng.reset("zero"), ["q"], "traceback"),
        "reset_wrong_length": (lambda: eng.reset([0.0] * (n + 1)), ["q", "hinge"], "traceback"),
        "reset_dq_inf": (lambda: eng.reset(None, [INF]), ["dq", "inf"], "silent_wrong"),
        "step_fraction": (lambda: eng.step(2.9), ["step", "2.9"], "silent_wrong"),
        "step_nan": (lambda: eng.step(NAN), ["step"], "traceback"),
        "step_string": (lambda: eng.step("3"), ["step"], "traceback"),
        "step_zero": (lambda: eng.step(0), ["step"], "silent_wrong"),
        "step_bool": (lambda: eng.step(True), ["step"], "silent_wrong"),
        "torque_wrong_shape": (lambda: eng.apply_torque([1.0, 2.0]), ["tau", "hinge"],
                               "traceback"),
        "torque_nan": (lambda: eng.apply_torque([NAN]), ["tau", "NaN"], "silent_wrong"),
        "torque_string": (lambda: eng.apply_torque(["a"]), ["tau"], "traceback"),
        "pd_negative_gain": (lambda: eng.apply_pd_control([0.0], kp=-1.0), ["kp"],
                             "silent_wrong"),
        "pd_nan_gain": (lambda: eng.apply_pd_control([0.0], kd=NAN), ["kd"], "silent_wrong"),
        "pd_absurd_gain": (lambda: eng.apply_pd_control([0.0], kp=1e12), ["kp"], "silent_wrong"),
        "pd_target_inf": (lambda: eng.apply_pd_control([INF]), ["q_des"], "silent_wrong"),
        "damping_nan": (lambda: eng.set_joint_dynamics("hinge", damping=NAN), ["hinge",
                                                                                "damping"],
                        "silent_wrong"),
        "damping_negative": (lambda: eng.set_joint_dynamics("hinge", damping=-500.0),
                             ["hinge", "damping"], "silent_wrong"),
        "friction_inf": (lambda: eng.set_joint_dynamics("hinge", friction=INF), ["hinge",
                                                                                  "friction"],
                         "silent_wrong"),
        "dynamics_unknown_joint": (lambda: eng.set_joint_dynamics("elbow", damping=1.0),
                                   ["elbow", "hinge"], "traceback"),
        "dynamics_joint_not_a_name": (lambda: eng.set_joint_dynamics(["hinge"], damping=1.0),
                                      ["joint"], "traceback"),
        "surface_friction_nan": (lambda: eng.set_friction("arm", NAN), ["arm", "friction"],
                                 "silent_wrong"),
        "surface_friction_negative": (lambda: eng.set_friction("ground", -1.0), ["ground"],
                                      "silent_wrong"),
        "surface_friction_unknown_body": (lambda: eng.set_friction("table", 0.5), ["table",
                                                                                   "cube"],
                                          "traceback"),
        "surface_friction_unhashable_body": (lambda: eng.set_friction(["arm"], 0.5), ["body"],
                                             "traceback"),
        "mass_zero": (lambda: eng.set_link_mass("arm", 0.0), ["arm", "mass"], "silent_wrong"),
        "mass_nan": (lambda: eng.set_link_mass("arm", NAN), ["arm", "mass"], "silent_wrong"),
        "mass_string": (lambda: eng.set_link_mass("arm", "1"), ["arm", "mass"], "traceback"),
        "mass_unknown_link": (lambda: eng.set_link_mass("hand", 1.0), ["hand", "arm"],
                              "traceback"),
        "gravity_nan": (lambda: eng.set_gravity([0, 0, NAN]), ["gravity"], "silent_wrong"),
        "gravity_two_components": (lambda: eng.set_gravity([0, 1]), ["gravity"], "traceback"),
        "object_pose_nan": (lambda: eng.set_object_pose("cube", [NAN, 0, 0]), ["cube",
                                                                              "position"],
                            "silent_wrong"),
        "object_pose_zero_quaternion": (lambda: eng.set_object_pose("cube", [0, 0, 1],
                                                                    [0, 0, 0, 0]),
                                        ["cube", "zero quaternion"], "silent_wrong"),
        "object_velocity_inf": (lambda: eng.set_object_pose("cube", [0, 0, 1],
                                                            linear_velocity=[INF, 0, 0]),
                                ["cube", "velocity"], "silent_wrong"),
        "object_unknown": (lambda: eng.object_pose("ball"), ["ball", "cube"], "traceback"),
        "link_unknown": (lambda: eng.link_pose("hand"), ["hand", "base, arm"], "traceback"),
        "jacobian_wrong_q": (lambda: eng.jacobian("arm", [0.0, 0.0]), ["q", "hinge"],
                             "traceback"),
        "mass_matrix_nan_q": (lambda: eng.mass_matrix([NAN]), ["q", "NaN"], "silent_wrong"),
        "inverse_dynamics_short": (lambda: eng.inverse_dynamics([0.0], [0.0], []), ["ddq"],
                                   "traceback"),
        "contacts_unknown_body": (lambda: eng.contact_forces("table"), ["table"], "traceback"),
        # numpy dropped the imaginary part with a ComplexWarning
        "torque_complex": (lambda: eng.apply_torque(np.array([1 + 1j])), ["tau", "real numbers"],
                           "silent_wrong"),
        "render_tiny": (lambda: eng.render(width=0, height=10), ["image size"], "traceback"),
        "render_fraction": (lambda: eng.render(width=100.5), ["image size"], "traceback"),
        "render_eye_is_target": (lambda: eng.render(eye=(0, 0, 1), target=(0, 0, 1)),
                                 ["eye", "target"], "traceback"),
        "render_fovy_flat": (lambda: eng.render(fovy=0.0), ["fovy"], "traceback"),
    }


CALL_IDS = sorted(_calls(type("E", (), {"n_joints": 1})()))
CALL_CLASS = {k: v[-1] for k, v in _calls(type("E", (), {"n_joints": 1})()).items()}


@pytest.mark.parametrize("case", [pytest.param(k, marks=pytest.mark.hostile(CALL_CLASS[k]), id=k)
                                  for k in CALL_IDS])
def test_bad_call_arguments_are_invalid_arguments(case, engine):
    call, names, _cls = _calls(engine)[case]
    before = engine.sync_state()
    exc = (pb.UnknownNameError if "unknown" in case or "not_a_name" in case
           or "unhashable" in case else pb.InvalidArgument)
    raises(exc, call, *names)
    after = engine.sync_state()  # the refused call changed nothing
    assert np.array_equal(before.q, after.q) and before.time == after.time


@pytest.mark.hostile("silent_wrong")
def test_a_huge_quaternion_is_normalised_not_zeroed(engine):
    """(1e308, 1e308, 0, 0) is a 90° turn about x; its norm overflows to inf, and dividing by it
    gave the zero quaternion (the fuzz found it)."""
    engine.set_object_pose("cube", [1, 0, 0.5], [1e308, 1e308, 0, 0])
    quat = engine.object_pose("cube").quaternion
    assert np.allclose(np.abs(quat), [np.sqrt(0.5), np.sqrt(0.5), 0, 0], atol=1e-6)


# ----- every call after close() --------------------------------------------------------------
AFTER_CLOSE = {
    "sync_state": lambda e: e.sync_state(),
    "time": lambda e: e.time,
    "reset": lambda e: e.reset(),
    "step": lambda e: e.step(),
    "apply_torque": lambda e: e.apply_torque([0.0]),
    "apply_pd_control": lambda e: e.apply_pd_control([0.0]),
    "link_pose": lambda e: e.link_pose("arm"),
    "object_pose": lambda e: e.object_pose("cube"),
    "object_velocity": lambda e: e.object_velocity("cube"),
    "set_object_pose": lambda e: e.set_object_pose("cube", [0, 0, 1]),
    "contact_forces": lambda e: e.contact_forces(),
    "jacobian": lambda e: e.jacobian("arm"),
    "mass_matrix": lambda e: e.mass_matrix(),
    "gravity_torques": lambda e: e.gravity_torques(),
    "inverse_dynamics": lambda e: e.inverse_dynamics([0.0], [0.0], [0.0]),
    "link_inertial": lambda e: e.link_inertial("arm"),
    "link_mass": lambda e: e.link_mass("arm"),
    "set_link_mass": lambda e: e.set_link_mass("arm", 1.0),
    "set_joint_dynamics": lambda e: e.set_joint_dynamics("hinge", damping=1.0),
    "set_gravity": lambda e: e.set_gravity([0, 0, -9.81]),
    "set_friction": lambda e: e.set_friction("arm", 0.5),
    "render": lambda e: e.render(),
}


@pytest.mark.hostile("crash")
@pytest.mark.parametrize("method", sorted(AFTER_CLOSE))
def test_every_call_after_close_says_so(method, backend, pendulum_path):
    eng = pb.make_engine(backend, pendulum_path, objects=[pb.Box("cube", position=(1, 0, 0.5))])
    eng.close()
    raises(pb.InvalidArgument, lambda: AFTER_CLOSE[method](eng), "closed", backend)
    eng.close()  # closing twice is harmless


# ----- files one engine loaded and the other refused -----------------------------------------
def _mesh_robot(tmp_path, name: str, data: bytes | str, role: str = "collision"):
    (tmp_path / name).write_bytes(data if isinstance(data, bytes) else data.encode())
    geometry = f'<geometry><mesh filename="{name}"/></geometry>'
    text = PENDULUM.replace('<box size="0.1 0.1 0.5"/>', f'<mesh filename="{name}"/>') \
        if role == "collision" else PENDULUM.replace(
            "</link>\n  <joint", f"<visual>{geometry}</visual></link>\n  <joint", 1)
    path = tmp_path / "robot.urdf"
    path.write_text(text)
    return path


BAD_MESHES = {
    "empty_stl": ("m.stl", b"", "is empty"),
    "garbage_stl": ("m.stl", b"\x00garbage" * 50, "not an STL"),
    "ascii_stl_without_triangles": ("m.stl", b"solid x\nendsolid x\n", "no triangles"),
    "ascii_stl_with_garbage_vertices": ("m.stl", b"solid x\nfacet normal 0 0 1\nouter loop\n"
                                        b"vertex a b c\n", "not three numbers"),
    "obj_without_faces": ("m.obj", b"v 0 0 0\nv 1 0 0\n", "no faces"),
    "flat_obj": ("m.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 4 3\n", "one plane"),
    "flat_visual_obj": ("m.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "one plane"),
}


@pytest.mark.hostile("silent_wrong")
@pytest.mark.parametrize("case", sorted(BAD_MESHES))
def test_meshes_no_engine_can_use_are_refused_by_both(case, backend, tmp_path):
    """PyBullet loaded these (dropping the shape or keeping a degenerate one); MuJoCo refused."""
    name, data, problem = BAD_MESHES[case]
    path = _mesh_robot(tmp_path, name, data, "visual" if "visual" in case else "collision")
    before = tree(tmp_path)
    raises(pb.ModelLoadError, lambda: pb.make_engine(backend, path), "robot.urdf", "link[arm]",
           name, problem)
    assert tree(tmp_path) == before


BAD_SHAPES = {
    "box_zero": ('<box size="0.1 0.1 0.5"/>', '<box size="0 0 0"/>', "> 0"),
    "sphere_1e30": ('<box size="0.1 0.1 0.5"/>', '<sphere radius="1e30"/>', "1 km"),
    "cylinder_nan": ('<box size="0.1 0.1 0.5"/>', '<cylinder radius="nan" length="1"/>',
                     "finite"),
    "origin_1e30": ('<origin xyz="0 0 1"/>', '<origin xyz="0 1e30 0"/>', "1 km"),
}


@pytest.mark.hostile("silent_wrong")
@pytest.mark.parametrize("case", sorted(BAD_SHAPES))
def test_absurd_shapes_are_refused_by_both(case, backend, tmp_path):
    old, new, problem = BAD_SHAPES[case]
    path = tmp_path / "robot.urdf"
    path.write_text(PENDULUM.replace(old, new))
    raises(pb.ModelLoadError, lambda: pb.make_engine(backend, path), "robot.urdf", problem)


@pytest.mark.hostile("crash")
def test_duplicate_joint_names_do_not_crash_the_process(tmp_path):
    """Two joints of one name segfaulted PyBullet inside make_engine."""
    path = tmp_path / "dup.urdf"
    path.write_text(PENDULUM.replace("</robot>", """<link name="arm2"><inertial>
      <mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
      </inertial></link><joint name="hinge" type="revolute"><parent link="arm"/>
      <child link="arm2"/><axis xyz="0 1 0"/><limit effort="1" lower="-1" upper="1"
      velocity="1"/></joint></robot>"""))
    outcome = python(f"""
import physics_bridge as pb
for backend in pb.available_backends():
    try:
        pb.make_engine(backend, {str(path)!r})
    except pb.ModelLoadError as exc:
        print(backend, "refused:", exc)
""")
    assert outcome.rc == 0, outcome.err
    assert outcome.out.count("refused:") == len(pb.available_backends())
    assert "joint[hinge]" in outcome.out and "cycle" not in outcome.out


@pytest.mark.hostile("crash")
def test_deep_nesting_is_a_load_error(backend, tmp_path):
    path = tmp_path / "deep.urdf"
    path.write_text('<robot name="d">' + "<a>" * 2000 + "</a>" * 2000 + "</robot>")
    raises(pb.ModelLoadError, lambda: pb.make_engine(backend, path), "deep.urdf", "nested")


@pytest.mark.hostile("silent_wrong")
def test_pybullet_refuses_more_joints_than_its_dynamics_handle(tmp_path):
    """PyBullet's inverse dynamics, mass matrix and Jacobian stop at 128 degrees of freedom and
    return wrong values beyond (measured: 3.8 N·m off on a 140-joint chain)."""
    parts = ['<robot name="c">', '<link name="l0"/>']
    for i in range(1, 131):
        parts.append(f'<link name="l{i}"><inertial><mass value="0.1"/><inertia ixx="1e-4" '
                     'ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial></link>'
                     f'<joint name="j{i}" type="revolute"><parent link="l{i - 1}"/>'
                     f'<child link="l{i}"/><origin xyz="0 0 0.1"/><axis xyz="0 1 0"/>'
                     '<limit lower="-1" upper="1" effort="10" velocity="1"/></joint>')
    path = tmp_path / "chain.urdf"
    path.write_text("\n".join(parts + ["</robot>"]))
    raises(pb.ModelLoadError, lambda: pb.make_engine("pybullet", path), "130", "128", "mujoco")
    with pb.make_engine("mujoco", path, ground=False) as eng:  # MuJoCo has no such limit
        assert eng.n_joints == 130


# ----- divergence inside a batch -------------------------------------------------------------
LIGHT = PENDULUM.replace('<mass value="1"/>', '<mass value="0.01"/>').replace(
    'ixx="0.0052" ixy="0" ixz="0" iyy="0.0052" iyz="0" izz="0.0017"',
    'ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"').replace(
    'effort="10"', 'effort="1000"')


@pytest.mark.hostile("silent_wrong")
def test_a_blow_up_inside_a_batch_is_reported_at_its_first_step(backend, tmp_path):
    """1000 N·m on a 0.01 kg link: PyBullet clamped the joint at 100 rad/s and the batch ended
    calm at the stop; MuJoCo ended 10 rad past the limit. Both now stop at the first step."""
    path = tmp_path / "light.urdf"
    path.write_text(LIGHT)
    with pb.make_engine(backend, path, dt=0.001, ground=False) as eng:
        eng.reset([-1.99])
        eng.apply_torque([1000.0])
        err = raises(pb.SimulationDiverged, lambda: eng.step(500), "hinge", backend)
        assert err.time == pytest.approx(0.001) and err.joint == "hinge"


@pytest.mark.hostile("silent_wrong")
def test_an_unstable_state_reports_the_time_it_happened(backend, tmp_path):
    """MuJoCo resets a NaN state to qpos0 and time to 0, then runs the rest of the batch: a
    blow-up at t=0 was reported at t=1.0000 after step(500) at dt = 2 ms."""
    path = tmp_path / "p.urdf"
    path.write_text(PENDULUM)
    with pb.make_engine(backend, path, dt=0.002, ground=False) as eng:
        eng.reset([0.0], [1e12])
        err = raises(pb.SimulationDiverged, lambda: eng.step(500), "hinge")
        assert err.time <= 0.002 + 1e-12


_NAN_STATE = """
import sys
import physics_bridge as pb
{setup}
with pb.make_engine("mujoco", sys.argv[1], ground=False) as eng:
    eng.reset([0.0], [1e300])
    try:
        eng.step(1)
    except pb.SimulationDiverged as err:
        print("diverged at", err.time)
"""


def _nan_state_in(folder, urdf, setup=""):
    """A MuJoCo engine stepped from a NaN state, in its own interpreter with `folder` as the
    working directory: (stdout, stderr, the files left in `folder`)."""
    proc = subprocess.run([sys.executable, "-c", _NAN_STATE.format(setup=setup), str(urdf)],
                          cwd=folder, capture_output=True, text=True, timeout=300,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 0, proc.stderr
    return proc.stdout, proc.stderr, sorted(p.name for p in folder.iterdir())


@pytest.mark.hostile("data_loss")
def test_a_diverged_mujoco_step_writes_no_log_file_and_nothing_on_stdout(tmp_path, pendulum_path):
    """MuJoCo's own handler printed "WARNING: Nan, Inf or huge value in QVEL ..." on stdout,
    where a command's JSON goes, and wrote MUJOCO_LOG.TXT into the user's working directory.
    The error still names the time; MuJoCo's text goes to the debug log."""
    folder = tmp_path / "cwd"
    folder.mkdir()
    stdout, stderr, files = _nan_state_in(folder, pendulum_path)
    assert stdout.strip() == "diverged at 0.0" and files == []
    assert "WARNING" not in stderr


@pytest.mark.hostile("silent_wrong")
def test_a_mujoco_warning_handler_the_user_installed_is_kept(tmp_path, pendulum_path):
    folder = tmp_path / "cwd"
    folder.mkdir()
    setup = ("import mujoco\nmujoco.set_mju_user_warning("
             "lambda text: print('mine:', text.split('.')[0]))")
    stdout, _, files = _nan_state_in(folder, pendulum_path, setup)
    assert stdout.splitlines() == ["mine: Nan, Inf or huge value in QVEL at DOF 0",
                                   "diverged at 0.0"] and files == []


@pytest.mark.hostile("silent_wrong")
def test_a_joint_far_past_its_limit_is_divergence(backend, panda):
    """At dt = 0.1 the engines stop holding the limits: PyBullet left panda_joint3 at 5.09 rad
    against a 2.9 rad limit without a word."""
    with pb.make_engine(backend, panda.path, dt=0.1, home=panda.home) as eng:
        with pytest.raises(pb.SimulationDiverged) as err:
            for _ in range(100):
                state = eng.step(1)
                assert np.all(state.q >= eng.model.lower - pb.engine.LIMIT_BREACH)
                assert np.all(state.q <= eng.model.upper + pb.engine.LIMIT_BREACH)
        assert "panda_joint" in str(err.value) and "t=" in str(err.value)


@pytest.mark.hostile("silent_wrong")
def test_normal_operation_never_trips_the_checks(backend, panda):
    """The divergence checks stay silent on the sane case: PD to home, full-effort pushes into
    the limits, and a free fall, at dt = 1 ms."""
    with pb.make_engine(backend, panda.path, dt=0.001, home=panda.home) as eng:
        eng.apply_pd_control(panda.home, kp=400, kd=40, gravity_compensation=True)
        eng.step(500)
        eng.apply_torque(eng.effort_limit)
        eng.step(500)
        eng.apply_torque(np.zeros(eng.n_joints))
        assert eng.step(500).time == pytest.approx(1.5)


# ----- inputs the suite does not list: any value of any type --------------------------------
def _bounded_count(n):
    """A step count as drawn, except that a valid count too long to wait for (up to 2**31 - 1
    steps: hours) is cut to 1000; counts past the engine's limit are passed as they are and
    must be refused without running."""
    if isinstance(n, int) and not isinstance(n, bool) and 1000 < n <= pb.MAX_STEPS_PER_CALL:
        return 1000
    return n


ODD = st.one_of(
    st.none(), st.booleans(), st.text(max_size=4),
    st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**12, 10**12),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=4),
    st.just([]), st.just({}), st.just(object()), st.just(np.zeros((2, 2))),
)
METHODS = {
    "reset": lambda e, a, b: e.reset(a, b), "step": lambda e, a, b: e.step(_bounded_count(a)),
    "apply_torque": lambda e, a, b: e.apply_torque(a),
    "apply_pd_control": lambda e, a, b: e.apply_pd_control(a, kp=b),
    "link_pose": lambda e, a, b: e.link_pose(a), "jacobian": lambda e, a, b: e.jacobian("arm", a),
    "mass_matrix": lambda e, a, b: e.mass_matrix(a),
    "gravity_torques": lambda e, a, b: e.gravity_torques(a),
    "inverse_dynamics": lambda e, a, b: e.inverse_dynamics(a, b, a),
    "set_link_mass": lambda e, a, b: e.set_link_mass("arm", a),
    "set_joint_dynamics": lambda e, a, b: e.set_joint_dynamics("hinge", a, b),
    "set_gravity": lambda e, a, b: e.set_gravity(a), "set_friction": lambda e, a, b:
    e.set_friction(a, b),
    "set_object_pose": lambda e, a, b: e.set_object_pose("cube", a, b),
    "contact_forces": lambda e, a, b: e.contact_forces(a),
}


@pytest.mark.hostile("traceback")
@settings(max_examples=100, deadline=None, suppress_health_check=list(HealthCheck))
@given(calls=st.lists(st.tuples(st.sampled_from(sorted(METHODS)), ODD, ODD), min_size=1,
                      max_size=6))
def test_any_argument_gives_a_result_or_a_physics_bridge_error(calls, backend, tmp_path_factory):
    """Whatever a caller passes, the engine answers or raises one of its own errors, and is
    still usable afterwards (a reset puts it back at home)."""
    path = tmp_path_factory.mktemp("fuzz") / "p.urdf"
    path.write_text(PENDULUM)
    with pb.make_engine(backend, path, objects=[pb.Box("cube", position=(1, 0, 0.5))]) as eng:
        for name, a, b in calls:
            try:
                METHODS[name](eng, a, b)
            except pb.PhysicsBridgeError:
                pass
        state = eng.reset()
        assert np.all(np.isfinite(state.q)) and state.time == 0.0
        try:  # the calls may have left extreme (valid) parameters: a blow-up is then named
            assert math.isfinite(eng.step(5).q[0])
        except pb.SimulationDiverged:
            pass


@pytest.mark.hostile("traceback")
@pytest.mark.parametrize("n", [2**31, 34_996_165_434, np.int64(2**40)])
def test_a_step_count_past_the_per_call_limit_is_refused_without_running(backend, n):
    """MuJoCo's mj_step counts in a C int: a larger count was a TypeError from its binding."""
    with pb.make_engine(backend, bundled_robot("panda").path) as eng:
        with pytest.raises(pb.InvalidArgument, match="at most 2147483647 steps per call"):
            eng.step(n)
        assert eng.sync_state().time == 0.0


def test_the_bundled_robot_paths_load(backend):
    """A sanity anchor for this file: the shared fixtures load in each backend."""
    with pb.make_engine(backend, bundled_robot("panda").path) as eng:
        assert eng.n_joints == 9
