"""The arms the tasks can use: URDF, home pose, end-effector link, gripper joints and PD gains.

Every entry is one of physics_bridge's bundled pybullet_data models, referenced in place (never
copied into the repository); the home pose here is the task's starting pose.
Gains are per joint in the model's joint order; the PD law runs with gravity compensation.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from physics_bridge import InvalidArgument
from physics_bridge.robots import bundled_robot


@dataclass(frozen=True)
class RobotSpec:
    """One arm. home in [rad] (fingers in [m]); kp in [N·m/rad], kd in [N·m·s/rad];
    joint_delta is the largest joint-position change one action may ask for, in [rad];
    gripper_joints are the finger joints (driven together by one action), empty for none."""

    name: str
    bundled: str  # the physics_bridge.robots entry that holds the URDF
    home: tuple
    ee_link: str
    arm_joints: int
    kp: tuple
    kd: tuple
    gripper_joints: tuple = ()
    gripper_range: tuple = (0.0, 0.0)  # finger joint travel [m]
    joint_delta: float = 0.05
    # links whose origins stand in for the arm when measuring clearance to an obstacle
    clearance_links: tuple = field(default=())

    @property
    def urdf(self) -> str:
        return str(bundled_robot(self.bundled).path)

    @property
    def has_gripper(self) -> bool:
        return bool(self.gripper_joints)

    def gains(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array(self.kp, dtype=float), np.array(self.kd, dtype=float)


ROBOTS: dict[str, RobotSpec] = {
    "panda": RobotSpec(
        name="panda",
        bundled="panda",
        home=(0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785, 0.04, 0.04),
        ee_link="panda_grasptarget",
        arm_joints=7,
        kp=(400.0,) * 7 + (200.0,) * 2,
        kd=(40.0,) * 7 + (20.0,) * 2,
        gripper_joints=("panda_finger_joint1", "panda_finger_joint2"),
        gripper_range=(0.0, 0.04),
        clearance_links=("panda_link3", "panda_link4", "panda_link5", "panda_link6",
                         "panda_link7", "panda_hand", "panda_grasptarget"),
    ),
    "kuka_iiwa": RobotSpec(
        name="kuka_iiwa",
        bundled="iiwa",
        home=(0.0, 0.6, 0.0, -1.6, 0.0, 0.9, 0.0),
        ee_link="lbr_iiwa_link_7",
        arm_joints=7,
        # Critically damped at about 30 rad/s per joint from the diagonal of M at home
        # (1.76 ... 0.001 kg·m²). The wrist joints are light: a uniform kd = 40 would make the
        # explicit PD update at dt = 2 ms unstable and joint 7 would spin up.
        kp=(1500.0, 2300.0, 450.0, 480.0, 12.0, 8.0, 1.0),
        kd=(100.0, 150.0, 30.0, 32.0, 0.8, 0.5, 0.06),
        clearance_links=("lbr_iiwa_link_3", "lbr_iiwa_link_4", "lbr_iiwa_link_5",
                         "lbr_iiwa_link_6", "lbr_iiwa_link_7"),
    ),
}


def get_robot(name: str) -> RobotSpec:
    """The spec for `name`; raises InvalidArgument listing the known robots."""
    try:
        return ROBOTS[name]
    except KeyError:
        raise InvalidArgument(
            f"unknown robot {name!r}; known robots: {', '.join(ROBOTS)}") from None
