"""Helpers of the hostile-input suite (tests/test_hostile_*.py).

Every case runs the real command or API and asserts the whole outcome: the exit code or the
exception class, that the message names what is wrong, that the inputs are byte-identical
afterwards, that no stray file is left, and that no traceback is printed. Each case is tagged
with the failure class it guards against, `@pytest.mark.hostile(CLASS)`; the suite prints the
count per class at the end (tests/conftest.py).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import stat
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from physics_bridge.exit_codes import EXIT_INTERNAL, INTERNAL_PREFIX

ROOT = Path(__file__).resolve().parents[1]
CLASSES = ("crash", "data_loss", "code_execution", "silent_wrong", "traceback")

PENDULUM = """<robot name="pendulum">
  <link name="base"/>
  <link name="arm"><inertial><origin xyz="0 0 -0.25"/><mass value="1"/>
    <inertia ixx="0.0052" ixy="0" ixz="0" iyy="0.0052" iyz="0" izz="0.0017"/></inertial>
    <collision><origin xyz="0 0 -0.25"/><geometry><box size="0.1 0.1 0.5"/></geometry></collision>
  </link>
  <joint name="hinge" type="revolute"><parent link="base"/><child link="arm"/>
    <origin xyz="0 0 1"/><axis xyz="0 1 0"/>
    <limit effort="10" lower="-2" upper="2" velocity="5"/></joint>
</robot>
"""


def tree(folder: Path) -> dict:
    """Every file and folder below `folder`: relative path -> (kind, mode, sha256 or None)."""
    out = {}
    if not folder.exists():
        return out
    out["."] = ("dir", stat.S_IMODE(folder.stat().st_mode), None)
    for dirpath, dirs, files in os.walk(folder):
        for name in dirs:
            p = Path(dirpath) / name
            out[str(p.relative_to(folder))] = ("dir", stat.S_IMODE(p.stat().st_mode), None)
        for name in files:
            p = Path(dirpath) / name
            out[str(p.relative_to(folder))] = ("file", stat.S_IMODE(p.stat().st_mode),
                                               hashlib.sha256(p.read_bytes()).hexdigest())
    return out


@dataclass
class Outcome:
    rc: int
    out: str
    err: str


def cli(main, argv, capsys) -> Outcome:
    """A command line run in-process (faithful: the same main() the console script calls)."""
    capsys.readouterr()
    rc = main([str(a) for a in argv])
    captured = capsys.readouterr()
    return Outcome(rc, captured.out, captured.err)


def subprocess_cli(module: str, argv, cwd=None, timeout=300) -> Outcome:
    """A command line in its own interpreter, where a crash (a segfault) can be observed."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, "-m", module, *map(str, argv)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=timeout)
    return Outcome(proc.returncode, proc.stdout, proc.stderr)


def python(code: str, timeout=300) -> Outcome:
    """A Python snippet in its own interpreter (for API calls that used to crash the process)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                          text=True, timeout=timeout)
    return Outcome(proc.returncode, proc.stdout, proc.stderr)


def pybullet_data_copy(folder: Path, model: str, name: str | None = None,
                       replace: tuple[str, str] | None = None) -> Path:
    """pybullet_data's `model` (e.g. "kuka_iiwa/model.urdf") saved in `folder` as `name` (its
    own name by default), its meshes linked beside it, with the one occurrence of replace[0]
    replaced by replace[1]. A model file is known by its name and its folder: a copy is how a
    user's own file under a bundled robot's name, or with a profile beside it, is made."""
    import pybullet_data

    src = Path(pybullet_data.getDataPath()) / model
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "meshes").symlink_to(src.parent / "meshes")
    text = src.read_text()
    if replace is not None:
        assert text.count(replace[0]) == 1, replace[0]
        text = text.replace(*replace)
    path = folder / (name or src.name)
    path.write_text(text)
    return path

def cases(table: dict) -> list:
    """pytest.param per entry of {id: (..., failure class)}, tagged with its class."""
    return [pytest.param(key, marks=pytest.mark.hostile(table[key][-1]), id=key)
            for key in sorted(table)]


@contextlib.contextmanager
def unwritable(folder: Path):
    """Make `folder` refuse writes for this process. root writes through any mode, so as root
    the folder is made immutable (chattr +i, which binds root too); skips where neither works."""
    folder.mkdir(parents=True, exist_ok=True)
    if os.geteuid() != 0:
        folder.chmod(0o555)
        try:
            yield folder
        finally:
            folder.chmod(0o755)
        return
    chattr = shutil.which("chattr")
    if chattr is None or subprocess.run([chattr, "+i", str(folder)],
                                        capture_output=True).returncode != 0:
        pytest.skip("running as root without chattr: no folder can refuse a write")
    try:
        yield folder
    finally:
        subprocess.run([chattr, "-i", str(folder)], check=True)


def assert_error(outcome: Outcome, *names: str, code: int = 2) -> None:
    """The run failed cleanly: exit `code`, a message starting with `error: ` that names every
    one of `names`, no traceback, and not reported as an internal error."""
    assert outcome.rc == code, (outcome.rc, outcome.err[-2000:])
    assert outcome.rc != EXIT_INTERNAL and INTERNAL_PREFIX not in outcome.err, outcome.err
    assert "Traceback" not in outcome.err and "Traceback" not in outcome.out
    lines = [line for line in outcome.err.splitlines() if line.strip()
             and not line.startswith("pybullet build time")]
    assert lines and lines[0].startswith("error: "), outcome.err
    for name in names:
        assert name in outcome.err, (name, outcome.err)


def assert_ok(outcome: Outcome, code: int = 0) -> None:
    assert outcome.rc == code, (outcome.rc, outcome.err[-2000:])
    assert "Traceback" not in outcome.err and INTERNAL_PREFIX not in outcome.err
