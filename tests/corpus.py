"""The arm corpus: real third-party robot descriptions as packages ship them, plus the bundled
arms. Used by tests/test_arm_corpus.py and bench/arm_corpus.py (the README's table).

Sources: `example-robot-data` (PyPI, installed under cmeel.prefix), `rtb-data` (PyPI, the
Robotics Toolbox's data) and pybullet_data. An arm whose package is not installed is reported
missing with the pip command that installs it.
"""

from __future__ import annotations

import sysconfig
from dataclasses import dataclass
from pathlib import Path

_SITE = Path(sysconfig.get_paths()["purelib"])
ERD = _SITE / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
RTB = _SITE / "rtbdata" / "xacro"


@dataclass(frozen=True)
class Arm:
    name: str
    source: str        # the package that ships it
    relative: str      # path inside the package, or a bundled robot name

    @property
    def bundled(self) -> bool:
        return self.source == "bundled"

    @property
    def path(self) -> Path:
        if self.bundled:
            from physics_bridge.robots import ROBOTS
            return ROBOTS[self.relative].shipped_path
        return (ERD if self.source == "example-robot-data" else RTB) / self.relative

    def missing(self) -> str | None:
        """Why the arm cannot be tested here (its package is not installed), or None."""
        if self.bundled or self.path.is_file():
            return None
        return f"{self.source} is not installed (pip install {self.source})"


ARMS = (
    Arm("ur3", "example-robot-data", "ur_description/urdf/ur3_robot.urdf"),
    Arm("ur5", "example-robot-data", "ur_description/urdf/ur5_robot.urdf"),
    Arm("ur10", "example-robot-data", "ur_description/urdf/ur10_robot.urdf"),
    Arm("ur5_gripper", "example-robot-data", "ur_description/urdf/ur5_gripper.urdf"),
    Arm("panda_erd", "example-robot-data", "panda_description/urdf/panda.urdf"),
    Arm("kinova", "example-robot-data", "kinova_description/robots/kinova.urdf"),
    Arm("xarm7", "example-robot-data", "xarm_description/urdf/xarm7.urdf"),
    Arm("z1", "example-robot-data", "z1_description/urdf/z1.urdf"),
    Arm("so100", "example-robot-data", "so_arm_description/urdf/so100.urdf"),
    Arm("so101", "example-robot-data", "so_arm_description/urdf/so101.urdf"),
    Arm("panda", "bundled", "panda"),
    Arm("iiwa", "bundled", "iiwa"),
    Arm("xarm6", "bundled", "xarm6"),
    Arm("lbr_iiwa_14_r820", "rtb-data", "kuka_description/kuka_lbr_iiwa/urdf/lbr_iiwa_14_r820.urdf"),
    Arm("puma560", "rtb-data", "unimation_puma560_description/urdf/puma560_robot.urdf"),
)
BY_NAME = {a.name: a for a in ARMS}
