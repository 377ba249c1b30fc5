"""The real arms that ship with pybullet_data, by short name, with a non-singular home pose."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from .errors import InvalidArgument


@dataclass(frozen=True)
class BundledRobot:
    name: str
    relative_path: str
    home: tuple[float, ...]
    end_effector: str

    @property
    def path(self) -> Path:
        import pybullet_data

        return Path(pybullet_data.getDataPath()) / self.relative_path


BUNDLED_ROBOTS = {
    r.name: r for r in (
        BundledRobot("panda", "franka_panda/panda.urdf",
                     (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785, 0.04, 0.04), "panda_grasptarget"),
        BundledRobot("iiwa", "kuka_iiwa/model.urdf",
                     (0.0, 0.6, 0.0, -1.2, 0.0, 0.9, 0.0), "lbr_iiwa_link_7"),
        BundledRobot("xarm6", "xarm/xarm6_robot.urdf",
                     (0.0, -0.5, -0.5, 0.0, 1.0, 0.0), "link6"),
    )
}


def bundled_robot(name: str) -> BundledRobot:
    try:
        return BUNDLED_ROBOTS[name]
    except KeyError:
        raise InvalidArgument(
            f"unknown robot {name!r}; bundled robots: {', '.join(BUNDLED_ROBOTS)}") from None


def resolve_robot(name_or_path) -> tuple[Path, tuple[float, ...] | None]:
    """A bundled robot's URDF and home pose, or the given path with no home pose."""
    text = os.fspath(name_or_path)
    if text in BUNDLED_ROBOTS:
        robot = BUNDLED_ROBOTS[text]
        return robot.path, robot.home
    return Path(text), None
