"""The robot registry: one entry per arm, one name per arm, everything the project knows of it.

Each entry names a model file that an installed package ships (nothing is copied into this
repository), a non-singular home pose, the end-effector link, and what the Gymnasium tasks need:
how many leading joints form the arm, the gripper joints and their travel, and PD gains.
Gains are per joint in the model's joint order; the tasks run them with gravity compensation.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import InvalidArgument

__all__ = ["RobotSpec", "ROBOTS", "bundled_robot", "resolve_robot"]


def _pybullet_data(relative: str) -> Path:
    import pybullet_data

    return Path(pybullet_data.getDataPath()) / relative


@dataclass(frozen=True)
class RobotSpec:
    """One arm. home in [rad] (fingers in [m]); kp in [N·m/rad], kd in [N·m·s/rad];
    joint_delta is the largest joint-position change one task action may ask for, in [rad];
    gripper_joints are the finger joints (driven together by one action), empty for none;
    task_home is where the tasks start, when it differs from home."""

    name: str
    relative_path: str                   # inside pybullet_data
    home: tuple
    ee_link: str
    arm_joints: int
    kp: tuple
    kd: tuple
    gripper_joints: tuple = ()
    gripper_range: tuple = (0.0, 0.0)    # finger joint travel [m]
    joint_delta: float = 0.05
    # links whose origins stand in for the arm when measuring clearance to an obstacle
    clearance_links: tuple = field(default=())
    task_home: tuple | None = None

    @property
    def path(self) -> Path:
        return _pybullet_data(self.relative_path)

    @property
    def end_effector(self) -> str:
        return self.ee_link

    @property
    def start(self) -> tuple:
        """The pose the tasks start from."""
        return self.home if self.task_home is None else self.task_home

    @property
    def has_gripper(self) -> bool:
        return bool(self.gripper_joints)

    def gains(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array(self.kp, dtype=float), np.array(self.kd, dtype=float)


ROBOTS: dict[str, RobotSpec] = {r.name: r for r in (
    RobotSpec(
        name="panda", relative_path="franka_panda/panda.urdf",
        home=(0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785, 0.04, 0.04),
        ee_link="panda_grasptarget", arm_joints=7,
        kp=(400.0,) * 7 + (200.0,) * 2, kd=(40.0,) * 7 + (20.0,) * 2,
        gripper_joints=("panda_finger_joint1", "panda_finger_joint2"),
        gripper_range=(0.0, 0.04),
        clearance_links=("panda_link3", "panda_link4", "panda_link5", "panda_link6",
                         "panda_link7", "panda_hand", "panda_grasptarget"),
    ),
    RobotSpec(
        name="iiwa", relative_path="kuka_iiwa/model.urdf",
        home=(0.0, 0.6, 0.0, -1.2, 0.0, 0.9, 0.0),
        ee_link="lbr_iiwa_link_7", arm_joints=7,
        # Critically damped at about 30 rad/s per joint from the diagonal of M at home
        # (1.76 ... 0.001 kg·m²). The wrist joints are light: a uniform kd = 40 would make the
        # explicit PD update at dt = 2 ms unstable and joint 7 would spin up.
        kp=(1500.0, 2300.0, 450.0, 480.0, 12.0, 8.0, 1.0),
        kd=(100.0, 150.0, 30.0, 32.0, 0.8, 0.5, 0.06),
        clearance_links=("lbr_iiwa_link_3", "lbr_iiwa_link_4", "lbr_iiwa_link_5",
                         "lbr_iiwa_link_6", "lbr_iiwa_link_7"),
        # the tasks start with the elbow bent further: the pose their gains were tuned on
        task_home=(0.0, 0.6, 0.0, -1.6, 0.0, 0.9, 0.0),
    ),
    RobotSpec(
        name="xarm6", relative_path="xarm/xarm6_robot.urdf",
        home=(0.0, -0.5, -0.5, 0.0, 1.0, 0.0), ee_link="link6", arm_joints=6,
        kp=(), kd=(),  # not yet an env robot: its shipped inertias are refused by both engines
    ),
)}


def bundled_robot(name: str) -> RobotSpec:
    """The registry entry for `name`; raises InvalidArgument listing the known robots."""
    try:
        return ROBOTS[name]
    except (KeyError, TypeError):
        raise InvalidArgument(
            f"unknown robot {name!r}; known robots: {', '.join(ROBOTS)}") from None


def resolve_robot(name_or_path) -> tuple[Path, tuple[float, ...] | None]:
    """A bundled robot's model file and home pose, or the given path with no home pose."""
    text = os.fspath(name_or_path)
    if text in ROBOTS:
        robot = ROBOTS[text]
        return robot.path, robot.home
    return Path(text), None
