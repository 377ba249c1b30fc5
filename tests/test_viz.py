"""Seeing the engines: the camera convention, robot masks, pictures, side-by-side videos.

Rendering is real and offscreen: MuJoCo through EGL (or OSMesa), PyBullet through TinyRenderer.
"""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image, ImageSequence

import physics_bridge as pb
from physics_bridge import viz
from physics_bridge.errors import CapabilityMissing, InvalidArgument
from physics_bridge.model.inertia import Inertial
from physics_bridge.robots import bundled_robot
from physics_bridge.viz import scenes
from tests.conftest import need_two_backends

SIZE = (200, 150)
MIN_IOU = 0.90


def _random_poses(model, home, n, seed):
    rng = np.random.default_rng(seed)
    poses = [np.asarray(home, dtype=float)]
    for _ in range(n):
        poses.append(np.clip(poses[0] + rng.uniform(-0.6, 0.6, len(home)), model.lower,
                             model.upper))
    return poses


def _engines(path, home):
    return [pb.make_engine(b, path, home=home) for b in ("mujoco", "pybullet")]


@pytest.mark.parametrize("robot", ["panda", "iiwa"])
def test_same_state_puts_the_robot_in_the_same_pixels(robot, tmp_path):
    """Both engines draw the same collision meshes (as visuals) from one Camera: their robot
    masks must coincide, and a camera 3 cm off in one engine must be caught."""
    need_two_backends()
    spec = bundled_robot(robot)
    model = pb.load_robot_model(spec.path, home=spec.home)
    scene = scenes.write_scene(scenes.collision_view(model.source_text), tmp_path, robot)
    engines = _engines(scene, spec.home)
    try:
        camera = viz.camera_for_engine(engines[0], *SIZE)
        for q in _random_poses(model, spec.home, 2, seed=1):
            masks = []
            for e in engines:
                e.reset(q)
                masks.append(e.robot_mask(**camera.kwargs()))
            assert 0.02 < masks[0].mean() < 0.6, "the robot should fill part of the frame"
            iou = viz.mask_iou(*masks)
            assert iou >= MIN_IOU, f"{robot} at {np.round(q, 2)}: mask IoU {iou:.3f}"
        off = dict(camera.kwargs(), target=np.add(camera.target, (0.0, 0.03, 0.0)))
        assert viz.mask_iou(masks[0], engines[1].robot_mask(**off)) < MIN_IOU
    finally:
        for e in engines:
            e.close()


def test_visual_render_of_the_iiwa_agrees_and_projection_hits_the_robot():
    """The plain render (visual meshes) agrees too, and Camera.project puts a link origin on
    the robot in both engines' masks (the convention the video's markers rely on)."""
    need_two_backends()
    spec = bundled_robot("iiwa")
    engines = _engines(spec.path, spec.home)
    try:
        camera = viz.camera_for_engine(engines[0], *SIZE)
        masks = [e.robot_mask(**camera.kwargs()) for e in engines]
        assert viz.mask_iou(*masks) >= MIN_IOU
        image = engines[1].render(**camera.kwargs())
        assert image.shape == (SIZE[1], SIZE[0], 3) and image.dtype == np.uint8
        col, row = camera.project([engines[0].link_pose("lbr_iiwa_link_4").position])[0]
        c, r = int(round(col)), int(round(row))
        for m in masks:  # within 2 px of a robot pixel
            assert m[max(r - 2, 0):r + 3, max(c - 2, 0):c + 3].any()
    finally:
        for e in engines:
            e.close()


def test_inertia_ellipsoid_of_a_box_and_its_rotation():
    """A solid box (x, y, z) has the inertia of the ellipsoid with semi-axes sqrt(5/12)(x, y, z);
    a rotated tensor gives rotated axes; a tensor no solid has gives none."""
    m, size = 2.0, np.array([0.1, 0.3, 0.5])
    x, y, z = size
    tensor = m / 12 * np.diag([y * y + z * z, x * x + z * z, x * x + y * y])
    e = scenes.inertia_ellipsoid("box", Inertial(m, (0.1, 0.0, 0.0), tuple(map(tuple, tensor))))
    rot = np.array(e.rotation)
    # semi-axes come sorted by the principal moments; match each to its box edge by direction
    for axis, semi in zip(rot.T, e.semi_axes):
        k = int(np.argmax(np.abs(axis)))
        assert semi == pytest.approx(np.sqrt(5 / 12) * size[k], rel=1e-9)
    assert np.linalg.det(rot) == pytest.approx(1.0)
    c, s = np.cos(0.7), np.sin(0.7)
    r = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    turned = scenes.inertia_ellipsoid("box", Inertial(m, (0, 0, 0), tuple(map(tuple, r @ tensor
                                                                          @ r.T))))
    longest = np.array(turned.rotation)[:, int(np.argmax(turned.semi_axes))]
    assert abs(longest @ (r @ [0, 0, 1])) == pytest.approx(1.0)
    bad = np.diag([0.01, 0.01, 0.05])  # 0.01 + 0.01 < 0.05
    assert scenes.inertia_ellipsoid("x", Inertial(1.0, (0, 0, 0), tuple(map(tuple, bad)))) is None


def test_frames_and_writers_refuse_bad_input_and_leave_nothing(tmp_path):
    a = np.zeros((20, 30, 3), np.uint8)
    assert viz.side_by_side([a, a]).shape == (20, 64, 3)
    with pytest.raises(InvalidArgument, match="one height"):
        viz.side_by_side([a, np.zeros((21, 30, 3), np.uint8)])
    with pytest.raises(InvalidArgument, match="differ in size"):
        viz.write_video(tmp_path / "v.gif", [a, np.zeros((22, 30, 3), np.uint8)], 25)
    with pytest.raises(InvalidArgument, match=r"\.mp4 or \.gif"):
        viz.write_video(tmp_path / "v.avi", [a], 25)
    assert list(tmp_path.iterdir()) == []


def test_mp4_without_the_video_extra_names_it(tmp_path, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "imageio", None)  # as if not installed
    with pytest.raises(CapabilityMissing, match=r"physics-bridge\[video\]"):
        viz.check_video_path(tmp_path / "v.mp4")


def _lengths(policy, seeds):
    """Each engine's episode lengths for the seeds, run on their own (not through record)."""
    from training.validate import evaluate

    return {b: [ep.length for ep in evaluate(policy, "Reach", b, seeds).episodes]
            for b in ("mujoco", "pybullet")}


@pytest.mark.slow
@pytest.mark.parametrize("suffix,episodes", [(".gif", 1), (".mp4", 2)])
def test_side_by_side_video_frame_count_and_size(suffix, episodes, tmp_path):
    need_two_backends()
    if suffix == ".mp4":
        imageio = pytest.importorskip("imageio.v2", reason="MP4 needs the video extra")
        pytest.importorskip("imageio_ffmpeg", reason="MP4 needs the video extra")
    from training.bundle import bundled_policy
    from training.policy import load_policy
    from training.video import HOLD_S, record

    policy = load_policy(bundled_policy("reach_pybullet"))
    seed, w, h = 1_000_000, 160, 120
    rec = record(policy, "Reach", ("mujoco", "pybullet"), episodes, seed,
                 tmp_path / f"reach{suffix}", width=w, height=h)
    lengths = _lengths(policy, range(seed, seed + episodes))
    hold = int(round(HOLD_S * rec.fps))
    expected = sum(max(a, b) + 1 + hold for a, b in zip(lengths["mujoco"], lengths["pybullet"]))
    assert len(rec.frames) == expected
    width, height = rec.size
    assert width == 2 * w + 4 and height > h  # two panels, the gap, a banner above
    if suffix == ".gif":
        with Image.open(rec.path) as gif:
            assert gif.size == (width, height)
            assert sum(1 for _ in ImageSequence.Iterator(gif)) <= expected
            # identical held frames may be merged by the encoder; their time may not be lost
            total_ms = sum(f.info["duration"] for f in ImageSequence.Iterator(gif))
        assert total_ms == pytest.approx(expected * 1000 / rec.fps, rel=0.02)
    else:
        with imageio.get_reader(rec.path) as reader:
            frames = [f for f in reader]
        assert len(frames) == expected
        assert frames[0].shape == (height + height % 2, width + width % 2, 3)
    assert rec.success == {b: [True] * episodes for b in ("mujoco", "pybullet")}
    assert max(max(g) for g in rec.gaps_mm) < 1.0  # the engines agree on this policy


def test_validate_video_argument_fails_before_any_episode(tmp_path, capsys):
    from commands.cli import main

    for bad in (tmp_path / "v.avi", tmp_path):  # a format we do not write; a folder
        assert main(["validate", "reach_pybullet", "--env", "Reach", "--episodes", "50",
                     "--video", str(bad)]) == 2
    assert main(["validate", "reach_pybullet", "--env", "Reach", "--backends", "mujoco",
                 "--video", str(tmp_path / "v.gif")]) == 2
    out, err = capsys.readouterr()
    assert "--video" in err and "Traceback" not in err
    assert "success" not in out  # no validation report: no episode ran
    assert list(tmp_path.iterdir()) == []
