"""`physics-bridge view`: no display, offscreen frames, and the real viewers under Xvfb."""

from __future__ import annotations

import json
import os
import shutil
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from tests.conftest import need_two_backends

ROOT = Path(__file__).resolve().parents[1]


def _env(**changes):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    for k, v in changes.items():
        if v is None:
            env.pop(k, None)
        else:
            env[k] = v
    return env


def _view(*args, env=None, timeout=180):
    return subprocess.run([sys.executable, "-m", "commands.cli", "view", *args], cwd=ROOT,
                          env=env or _env(), capture_output=True, text=True, timeout=timeout)


def test_without_a_display_it_exits_2_and_names_offscreen(tmp_path):
    r = _view("panda", env=_env(DISPLAY=None, WAYLAND_DISPLAY=None))
    assert r.returncode == 2
    assert "--offscreen" in r.stderr and "Traceback" not in r.stderr


def test_bad_input_exits_2_without_traceback(tmp_path):
    from commands.cli import main

    assert main(["view", str(tmp_path / "nope.urdf"), "--offscreen", str(tmp_path / "o")]) == 2
    mjcf = tmp_path / "arm.xml"
    mjcf.write_text("<mujoco/>")
    assert main(["view", str(mjcf), "--backend", "pybullet", "--offscreen",
                 str(tmp_path / "o")]) == 2
    assert main(["view", "panda", "--policy", "x", "--offscreen", str(tmp_path / "o")]) == 2
    assert not (tmp_path / "o").exists()


def test_a_policy_for_another_robot_names_views_robot_argument(tmp_path, capsys):
    """view's robot is its positional ROBOT argument; the error told the user to fix --robot,
    which view does not have."""
    from commands.cli import main

    assert main(["view", "iiwa", "--policy", "reach_mujoco", "--env", "Reach", "--backend",
                 "mujoco", "--offscreen", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "does not fit" in err and "ROBOT argument" in err and "--robot" not in err, err
    assert "Traceback" not in err and not (tmp_path / "o").exists()


def test_an_mjcf_runs_in_pybullet_as_its_twin(tmp_path):
    """view refused an MJCF in PyBullet ("PyBullet loads URDF only"), under the default
    --backend both too, where make_engine, check and validate run its URDF twin."""
    from commands.cli import main
    from tests.test_engine_load_hazards import DEGREE_ARM

    mjcf = tmp_path / "arm.xml"
    mjcf.write_text(DEGREE_ARM)
    out = tmp_path / "frames"
    assert main(["view", str(mjcf), "--backend", "pybullet", "--offscreen", str(out),
                 "--seconds", "0.08", "--width", "64", "--height", "48"]) == 0
    assert json.loads((out / "frames.json").read_text())["backends"] == ["pybullet"]


def test_offscreen_writes_side_by_side_frames_that_move(tmp_path):
    need_two_backends()
    from commands.cli import main

    out = tmp_path / "frames"
    assert main(["view", "panda", "--offscreen", str(out), "--seconds", "0.4",
                 "--width", "160", "--height", "120"]) == 0
    manifest = json.loads((out / "frames.json").read_text())
    assert manifest["backends"] == ["mujoco", "pybullet"]
    assert len(manifest["frames"]) == 11  # 0.4 s at 25 Hz, plus the start
    first, last = (np.asarray(Image.open(out / manifest["frames"][k])) for k in (0, -1))
    assert first.shape == (120, 2 * 160 + 4, 3)
    # the sway moved the arm: the frames differ beyond the text overlay
    assert np.abs(first[40:].astype(int) - last[40:]).mean() > 0.5
    # written again into a folder of its own making: replaced, nothing left beside it
    assert main(["view", "panda", "--backend", "mujoco", "--offscreen", str(out),
                 "--seconds", "0.04", "--width", "160", "--height", "120"]) == 0
    assert len(list(out.glob("frame_*.png"))) == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["frames"]


# ----- the real viewers, under a virtual X display --------------------------------------------
def _xwd_rgb(path: Path) -> np.ndarray:
    """The screen of an Xvfb started with -fbdir (an XWD file of a 24-bit TrueColor screen)."""
    raw = path.read_bytes()
    header = struct.unpack(">25I", raw[:100])
    size, width, height = header[0], header[4], header[5]
    bits, line, order, colors = header[11], header[12], header[7], header[19]
    assert bits == 32, f"expected a 32-bit framebuffer, got {bits}"
    start = size + 12 * colors
    px = np.frombuffer(raw[start:start + line * height], np.uint8).reshape(height, line)
    px = px[:, :4 * width].reshape(height, width, 4)
    return px[:, :, [2, 1, 0]] if order == 0 else px[:, :, [1, 2, 3]]


@pytest.fixture
def xvfb(tmp_path):
    if shutil.which("Xvfb") is None:
        pytest.skip("Xvfb is not installed (.ci/run installs the xvfb package)")
    fb = tmp_path / "fb"
    fb.mkdir()
    proc = subprocess.Popen(["Xvfb", "-displayfd", "1", "-screen", "0", "1280x1024x24",
                             "-fbdir", str(fb), "-nolisten", "tcp"], stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True)
    try:
        display = proc.stdout.readline().strip()
        assert display, "Xvfb did not report a display number"
        yield f":{display}", fb / "Xvfb_screen0"
    finally:
        proc.terminate()
        proc.wait(10)


@pytest.mark.slow
def test_both_viewers_open_step_2s_close_and_show_the_robot(xvfb):
    need_two_backends()
    display, screen = xvfb
    proc = subprocess.Popen([sys.executable, "-m", "commands.cli", "view", "panda",
                             "--backend", "both", "--seconds", "2"], cwd=ROOT,
                            env=_env(DISPLAY=display, MUJOCO_GL=None), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        opened = proc.stdout.readline()
        assert opened.startswith("viewer open"), opened + proc.stderr.read()
        print(opened.strip())
        time.sleep(1.0)  # mid-run: both windows up and stepping
        shot = _xwd_rgb(screen)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert "closed" in out and "Traceback" not in err
    stepped = float(out.split("simulation in ")[1].split(" s")[0])
    assert stepped >= 2.0
    # not blank: a large part of the screen is drawn, with real contrast in it
    drawn = shot.max(axis=2) > 0
    assert drawn.mean() > 0.15, f"only {drawn.mean():.1%} of the screen is drawn"
    assert shot[drawn].std() > 20
    Image.fromarray(shot).save(screen.with_suffix(".png"))  # kept in tmp_path for a look
