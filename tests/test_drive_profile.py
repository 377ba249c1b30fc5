"""Drive profiles: the schema round-trips and refuses what is not physical, and an engine seen
through a profile delays, clips and reads as the profile says (real engines)."""

import numpy as np
import pytest

import physics_bridge as pb
from physics_bridge.drive_profile import (DriveProfile, DrivenEngine, JointDrive, find_profile,
                                          profile_path)
from physics_bridge.errors import InvalidArgument, ModelLoadError
from tests.hostile import pybullet_data_copy


def test_a_profile_round_trips_and_lives_beside_its_model(tmp_path):
    profile = DriveProfile(0.003, (0.1, 0.0, -9.8), {
        "j1": JointDrive(encoder_offset=0.02, torque_limit=12.0),
        "j2": JointDrive(backlash=0.01, backlash_form="motion", backlash_threshold=0.01)})
    model = tmp_path / "arm.urdf"
    assert profile_path(model) == tmp_path / "arm.drive.json"
    profile.save(profile_path(model))
    back = find_profile(model)
    assert back == profile
    assert find_profile(tmp_path / "other.urdf") is None


@pytest.mark.parametrize("fields,message", [
    ({"compliance": -1.0}, "compliance must be >= 0"),
    ({"torque_limit": 0.0}, "torque_limit must be > 0"),
    ({"backlash": 0.01}, "needs its backlash_form"),
    ({"backlash_form": "gear"}, "backlash_form must be one of"),
    ({"encoder_offset": 1e308}, "within a turn"),
])
def test_unphysical_joint_drives_are_refused(fields, message):
    with pytest.raises(InvalidArgument, match=message):
        JointDrive(**fields)


def test_a_damaged_profile_file_names_the_joint_and_field(tmp_path):
    path = tmp_path / "arm.drive.json"
    path.write_text('{"version": 1, "delay": 0, "joints": {"j1": {"offset": 1}}}')
    with pytest.raises(ModelLoadError, match=r"joints/j1.*unknown fields \['offset'\]"):
        DriveProfile.load(path)


def test_a_driven_engine_delays_clips_and_offsets(iiwa):
    """Through the profile, a 2 N·m step on the last joint moves it exactly as the bare engine
    moves under 0.5 N·m (the limit) applied 5 steps (the delay) later, read 0.1 rad high."""
    driven = pb.make_engine("mujoco", iiwa.path, dt=1e-3, ground=False)
    bare = pb.make_engine("mujoco", iiwa.path, dt=1e-3, ground=False)
    names = driven.joint_names
    profile = DriveProfile(0.005, (0.0, 0.0, 0.0), {
        names[6]: JointDrive(encoder_offset=0.1, torque_limit=0.5)})
    e = DrivenEngine(driven, profile)
    assert e.reset(np.zeros(7)).q[6] == pytest.approx(0.1, abs=1e-12)   # the reading
    bare.set_gravity((0.0, 0.0, 0.0))
    bare.reset(np.zeros(7))
    step = np.zeros(7)
    step[6] = 2.0
    e.apply_torque(step)
    read = [e.step(1).q[6] for _ in range(15)]
    link = []
    for k in range(15):
        bare.apply_torque(np.clip(step, -0.5, 0.5) if k >= 5 else np.zeros(7))
        link.append(bare.step(1).q[6])
    np.testing.assert_allclose(read, np.array(link) + 0.1, atol=1e-12)
    assert read[-1] > 0.1 + 1e-4          # it did move
    driven.close()
    bare.close()


def test_a_play_taken_up_over_a_torque_band_reads_ahead_by_its_tanh(iiwa):
    """A "load" backlash has no memory: under a held torque the reading leads the link by half
    the play times tanh(torque / band), the same whichever way the torque came."""
    driven = pb.make_engine("mujoco", iiwa.path, dt=1e-3, ground=False)
    names = driven.joint_names
    width, band = 0.01, 0.8
    e = DrivenEngine(driven, DriveProfile(0.0, (0.0, 0.0, 0.0), {
        names[6]: JointDrive(backlash=width, backlash_form="load", backlash_threshold=band)}))
    e.reset(np.zeros(7))
    for tau in (1.5, -0.4, 0.4):
        command = np.zeros(7)
        command[6] = tau
        e.apply_torque(command)
        read = e.step(3).q[6]
        link = driven.sync_state().q[6]
        assert read - link == pytest.approx(0.5 * width * np.tanh(tau / band), abs=1e-12)
    driven.close()


@pytest.mark.parametrize("text,names", [
    ('{"version": 1, "delay": 1e9}', ["delay", "[0, 10] s"]),
    ('{"version": 1, "delay": "soon"}', ["delay is a number"]),
    ('{"version": 1, "joints": [1, 2]}', ["joints must map"]),
    ('{"version": 1, "joints": {"j1": 5}}', ["joints/j1", "must map field names"]),
    ('{"version": 1, "joints": {"j1": {"encoder_offset": 1e400}}}', ["encoder_offset", "finite"]),
    ('{"version": 1, "delay": 0.001, "joints": {"j1": {"timing": -0.002}}}',
     ["j1", "timing", "negative"]),
    ('{"version": 1, "delay": true}', ["delay must be a number", "True"]),
    ('{"version": 1, "delay": "0.01"}', ["delay must be a number", "'0.01'"]),
    ('{"version": 1, "gravity": [0, 0, -1e6]}', ["gravity", "at most 100 m/s²"]),
    ('{"version": 1, "gravity": "down"}', ["gravity must be 3 numbers"]),
    ('{"version": 1, "joints": {"j1": {"backlash": 1e6, "backlash_form": "motion"}}}',
     ["joints/j1", "backlash must be at most 1 rad"]),
    ('{"version": 1, "joints": ' + "[" * 100000 + "]" * 100000 + "}",
     ["cannot read the drive profile"]),
], ids=["delay_1e9", "delay_text", "joints_a_list", "joint_not_a_table", "offset_infinite",
        "timing_before_the_command", "delay_true", "delay_a_string", "gravity_huge",
        "gravity_a_word", "backlash_a_million", "nested_deep"])
def test_a_profile_out_of_range_is_refused_naming_the_file(tmp_path, text, names):
    """A delay of 1e9 s ran make_engine out of memory building its delay line (exit 3 in
    train); a joints table that was a list, or a joint that was a number, raised TypeError.
    `"delay": true` was read as 1 s and "0.01" as a number; a play of 1e6 rad was accepted and
    failed the search later naming another field; 10^5 nested brackets raised RecursionError
    (exit 3); a gravity of 1e6 m/s² failed in the engine without naming the profile."""
    path = tmp_path / "arm.drive.json"
    path.write_text(text)
    with pytest.raises(ModelLoadError) as caught:
        DriveProfile.load(path)
    for name in [str(path), *names]:
        assert name in str(caught.value), str(caught.value)


def test_each_joint_lags_by_the_delay_plus_its_timing(iiwa):
    """A per-joint timing moves that joint's torque by whole engine steps, the others keep the
    common delay: joint 7 under 3 + 2 steps, joint 6 under 3."""
    driven = pb.make_engine("mujoco", iiwa.path, dt=1e-3, ground=False)
    names = driven.joint_names
    e = DrivenEngine(driven, DriveProfile(0.003, (0.0, 0.0, 0.0), {
        names[6]: JointDrive(timing=0.002)}))
    e.reset(np.zeros(7))
    step = np.zeros(7)
    step[5:] = 1.0
    e.apply_torque(step)
    applied = []
    for _ in range(7):
        e.step(1)
        applied.append(e._applied[5:].copy())
    assert [list(a) for a in applied] == [[0, 0]] * 3 + [[1, 0]] * 2 + [[1, 1]] * 2
    driven.close()


@pytest.mark.parametrize("backend", pb.available_backends())
def test_a_profile_for_another_model_is_refused_by_make_engine_naming_its_file(backend,
                                                                              tmp_path):
    """A profile beside the model that names a joint the model lacks: the error names the
    profile file and the joint (it said neither before), and no engine is loaded for it."""
    model = pybullet_data_copy(tmp_path, "kuka_iiwa/model.urdf", "iiwa.urdf")
    profile_path(model).write_text('{"version": 1, "joints": {"panda_joint2": '
                                   '{"encoder_offset": 0.01}}}')
    with pytest.raises(ModelLoadError) as caught:
        pb.make_engine(backend, model)
    for name in ("iiwa.drive.json", "panda_joint2", "lbr_iiwa_joint_1"):
        assert name in str(caught.value), str(caught.value)


def test_a_folder_named_like_the_profile_is_refused_not_ignored(tmp_path):
    """A folder `arm.drive.json` beside the model read as "no profile" without a word."""
    (tmp_path / "arm.drive.json").mkdir()
    with pytest.raises(ModelLoadError, match="arm.drive.json.*is not a file"):
        find_profile(tmp_path / "arm.urdf")
