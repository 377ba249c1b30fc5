"""The arms the sim-to-real benchmark runs on, as model files a diagnosis can be given.

Panda and iiwa are used as pybullet_data ships them. The xArm6's shipped URDF has inertia
tensors that break the triangle inequality (MuJoCo refuses it, PyBullet zeroes them), so it is
run through the project's own repair pipeline (urdf_tools: load, check, repair, write) once and
cached: ~/.cache/physics_bridge/s2r_arms/<name>-<hash of the source>/ (PHYSICS_BRIDGE_CACHE
overrides the root).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
from pathlib import Path

from physics_bridge.errors import InvalidArgument
from physics_bridge.robots import BUNDLED_ROBOTS, bundled_robot

ARMS = ("panda", "iiwa", "xarm6")
NEEDS_REPAIR = {"xarm6"}


def _cache_root() -> Path:
    base = os.environ.get("PHYSICS_BRIDGE_CACHE")
    return (Path(base) if base else Path.home() / ".cache" / "physics_bridge") / "s2r_arms"


def _repaired(name: str, source: Path) -> Path:
    """The URDF written by the repair pipeline for `source`, built once per source content."""
    key = hashlib.sha256(source.read_bytes()).hexdigest()[:16]
    folder = _cache_root() / f"{name}-{key}"
    urdf = folder / f"{name}.urdf"
    if urdf.is_file():
        return urdf
    from urdf_tools.checks import check
    from urdf_tools.load import load
    from urdf_tools.mjcf import write_urdf
    from urdf_tools.repairs import repair

    loaded = load(source)
    repaired = repair(loaded, check(loaded))
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{name}.", dir=folder.parent))
    try:
        write_urdf(repaired, tmp, name)
        if folder.exists():  # another process finished first
            shutil.rmtree(tmp)
        else:
            tmp.rename(folder)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return urdf


def arm_path(name: str) -> str:
    """Model file of a benchmark arm (repaired where the shipped file is not physical)."""
    if name not in ARMS:
        raise InvalidArgument(f"unknown arm {name!r}; choose from {', '.join(ARMS)}")
    robot = bundled_robot(name)
    return str(_repaired(name, robot.path) if name in NEEDS_REPAIR else robot.path)


def home_pose(name: str) -> tuple[float, ...]:
    return BUNDLED_ROBOTS[name].home
